"""Validate spec files and sample folders in bulk (``gcdts validate``): one result per item,
never stopping at the first bad one."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from gcdts.errors import GcdtsError


@dataclass
class ItemResult:
    path: str
    kind: str                       # "spec" | "sample" | "folder"
    ok: bool
    error: dict | None = None
    warnings: list[str] = field(default_factory=list)
    metrics: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"path": self.path, "kind": self.kind, "ok": self.ok, "error": self.error,
                "warnings": self.warnings, "metrics": self.metrics}


def find_items(paths) -> list[tuple[str, Path]]:
    """(kind, path) for every spec file and sample folder under ``paths``.

    A folder holding ``*_boxmesh.ply`` next to its spec is a sample; other specs are checked as
    specs. A directory argument with no spec at all yields a ("folder", dir) item that fails.
    """
    items: list[tuple[str, Path]] = []
    for p in map(Path, paths):
        if p.is_file():
            items.append(("spec", p))
            continue
        specs = sorted(p.rglob("*_specification.json")) or sorted(p.rglob("*.json"))
        if not specs:
            items.append(("folder", p))
            continue
        seen_samples = set()
        for s in specs:
            folder = s.parent
            if any(folder.glob("*_boxmesh.ply")):
                if folder not in seen_samples:
                    seen_samples.add(folder)
                    items.append(("sample", folder))
            else:
                items.append(("spec", s))
    return items


def validate_item(kind: str, path: Path) -> ItemResult:
    try:
        if kind == "folder":
            raise GcdtsError("directory has no pattern specification (*_specification.json)", file=path)
        if kind == "spec":
            from gcdts.pattern import load_pattern
            p = load_pattern(path)
            return ItemResult(str(path), kind, True, warnings=list(p.warnings),
                              metrics={"panels": len(p.panels), "stitches": len(p.stitches)})
        return _validate_sample(path)
    except GcdtsError as exc:
        return ItemResult(str(path), kind, False, error={**exc.to_dict(), "text": str(exc)})
    except (OSError, ValueError, KeyError, IndexError) as exc:   # defensive: report, never crash
        return ItemResult(str(path), kind, False,
                          error={"type": type(exc).__name__, "message": str(exc),
                                 "text": f"{path}: {type(exc).__name__}: {exc}"})


def _validate_sample(folder: Path) -> ItemResult:
    from gcdts.errors import SampleError
    from gcdts.gcd import check_body, find_body_mesh, read_body, read_sample
    from gcdts.gcd.check import require_consistent
    sample = read_sample(folder)
    try:
        check = require_consistent(sample)
        warnings = list(sample.warnings)
        if sample.sim_path is not None:
            _ = sample.sim_vertices          # raises when the sim mesh disagrees with the box mesh
        else:
            warnings.append("no _sim.ply: garment not draped")
        stem = sample.pattern.name
        if sample.measurements_path is None:
            # GCD_FORMAT: every sample carries the body it was draped on
            raise SampleError(f"missing {stem}_body_measurements.yaml (which body the garment "
                              "was draped on)", file=folder)
        body, note = find_body_mesh(sample.folder, sample.measurements)
        if body is None or "not found" in note:
            warnings.append(note)
        if body is not None:
            check_body(read_body(body), sample.measurements)
        texture = folder / f"{stem}_texture.png"
        if texture.is_file():
            from gcdts.textures.gcd_style import check_layout
            from gcdts.textures.library import check_image
            check_layout(check_image(texture, "garment texture"), sample.uv_scale, file=texture)
    except GcdtsError as exc:
        if exc.sample is None:
            exc.sample = sample.name
        raise
    metrics = check.to_dict()
    metrics.update(vertices=int(sample.orig_id[-1] + 1), panels=len(sample.panel_names))
    return ItemResult(str(folder), "sample", True, warnings=warnings, metrics=metrics)


def validate_paths(paths, progress: bool = False):
    """Yield an :class:`ItemResult` per item (a generator, so callers can stream)."""
    items = find_items(paths)
    it = items
    if progress:
        from tqdm import tqdm
        it = tqdm(items, unit="item", disable=not os.isatty(2) and not progress, leave=False)
    for kind, path in it:
        yield validate_item(kind, path)
