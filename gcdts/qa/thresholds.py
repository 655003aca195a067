"""QA thresholds: defaults documented here and in ``docs/qa.md``; override with a TOML file.

Each threshold turns a per-sample figure into a flag: ``error`` (the sample's labels or images
are wrong) or ``warning`` (suspicious; look at it). A gathered seam's two edges differ in
length on purpose: ``seam_ratio`` compares their ratio with the spec's, so gathers pass.
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from gcdts.errors import ConfigError


@dataclass
class Thresholds:
    # annotation ↔ render agreement (errors: the labels do not land on the pixels). Set from
    # real Cycles renders (docs/qa.md: tools/bench_qa_real.py): clean samples measure at most
    # 1.12 px (25 at 518²) and 2.06 px (131 at 112²); curves moved 3 cm measure at least 2.61 px
    # at 518². Clean patch agreement ≥ 0.9929; two largest patches swapped ≤ 0.945.
    curve_boundary_px: float = 2.5          # mean px distance, visible curve points → label boundary
    patch_agreement: float = 0.97           # min share of visible patch points on their panel's pixels
    patch_depth_tol_m: float = 0.01         # a patch point is visible if within this of the depth map
    layered_fraction: float = 0.02          # warning above: visible patch points within the depth
                                            # tolerance of another panel's surface (touching layers)
    # annotation geometry (errors)
    loop_closure_rel: float = 1e-3          # max 2D gap between consecutive edges / panel size
    corner_gap_m: float = 0.005             # max 3D gap between curve ends meeting at a corner
    edge_length_rel: float = 0.005          # |2D edge points' polyline length − spec length| / spec length
    edge_end_rel: float = 0.001             # 2D edge ends vs the spec's vertices / spec length
    seam_ratio_rel: float = 0.01            # stitched 2D edges vs the spec's length ratio
    # annotation geometry (warnings)
    stretch_low: float = 0.65               # 3D curve length / shorter 2D edge length
    stretch_high: float = 1.6
    # images (warnings unless said)
    clipped_fraction: float = 0.02          # share of foreground pixels with a channel at 255
    dark_fraction: float = 0.05             # share of foreground pixels with every channel ≤ 5
    min_garment_coverage: float = 0.002     # error below: garment not visible in a view
    seam_leak_ratio: float = 3.0            # colour jump across seams / inside panels
    # the model's query budget (warnings)
    max_patches: int = 70
    max_curves: int = 200

    def to_dict(self) -> dict:
        return asdict(self)


def load_thresholds(path: str | Path | None) -> Thresholds:
    if path is None:
        return Thresholds()
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read thresholds: {exc}", file=path) from exc
    known = {f.name: f.type for f in fields(Thresholds)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(f"unknown threshold {unknown[0]!r} (known: {', '.join(sorted(known))})",
                          file=path)
    out = Thresholds()
    for k, v in data.items():
        default = getattr(out, k)
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            raise ConfigError(f"threshold {k!r} must be a number, got {v!r}", file=path)
        setattr(out, k, type(default)(v))
    return out
