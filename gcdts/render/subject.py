"""Read what one sample renders: the draped garment and its body, in metres, checked.

A garment folder is GCD's format (or ``gcdts synth``/``drape`` output in the same format): the
draped mesh is ``_sim.ply`` (cm; same vertex order and faces as the box mesh), the panels and
exact 2D coordinates come from :func:`gcdts.gcd.read_sample`, the body mesh from
:func:`gcdts.gcd.read_sample_body` (an `_apart` mesh standing in for a `_straight` body is
reposed) and its provenance from ``body_meta.json`` when present.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcdts.errors import GcdtsError, SampleError
from gcdts.gcd import read_sample, read_sample_body
from gcdts.textures.skin import uv_layout

MIN_PANEL_AREA_M2 = 1e-6      # 1 cm²: a panel smaller than this on the mesh is degenerate
GCD_BODY = {"source": "gcd", "licence": "GarmentCodeData dataset licence "
            "(ETH Research Collection, doi:10.3929/ethz-b-000690432)"}
SMPL_AVERAGE_BODY = {"source": "smpl", "licence": "CC BY 4.0 (SMPL average body, GarmentCode assets)"}


@dataclass
class Subject:
    """One garment on one body. Arrays in metres, dataset world frame (y up).

    ``garment_vertices`` [N, 3], ``garment_faces`` [F, 3], ``vertex_panel`` [N] (index into
    ``panel_names``), ``uv2d`` [N, 2] exact panel-local 2D coordinates in **cm** (as read);
    ``body_uv`` [T, 2] + ``body_face_uv`` [G, 3] when the body mesh has UVs; ``texture_uv``
    (the PLY's ``s, t``), ``uv_scale`` and ``texture_path`` for the ``gcd`` garment texture."""

    sample_id: str
    folder: Path
    spec_path: Path
    panel_names: list[str]
    garment_vertices: np.ndarray
    garment_faces: np.ndarray
    vertex_panel: np.ndarray
    uv2d: np.ndarray
    body_vertices: np.ndarray
    body_faces: np.ndarray
    body_path: Path
    body_note: str
    body_meta: dict
    body_uv: np.ndarray | None = None
    body_face_uv: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    texture_uv: np.ndarray | None = None      # [N, 2] the PLY's own UVs (s, t) in [0, 1]
    uv_scale: np.ndarray | None = None        # [2] cm per UV unit along s and t (GCD_FORMAT §2.4)
    texture_path: Path | None = None          # GCD's ``<name>_texture.png`` when the folder has one

    @property
    def body_layout(self) -> str:
        return uv_layout(self.body_meta, len(self.body_vertices)) if self.body_uv is not None else "none"

    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box [3], [3] m of body ∪ garment."""
        pts = np.concatenate([self.garment_vertices, self.body_vertices])
        return pts.min(axis=0), pts.max(axis=0)


def read_body_meta(folder: Path, body_path: Path) -> dict:
    """``body_meta.json`` beside the garment (synth/drape output), else GCD's/SMPL's defaults."""
    meta_path = folder / "body_meta.json"
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise SampleError(f"cannot read body_meta.json: {exc}", file=meta_path) from exc
        if not isinstance(meta, dict) or "source" not in meta:
            raise SampleError("body_meta.json must be an object with a 'source' key", file=meta_path)
        return meta
    if "smpl" in body_path.stem.lower():
        return dict(SMPL_AVERAGE_BODY)
    return dict(GCD_BODY)


def _panel_areas(vertices: np.ndarray, faces: np.ndarray, vertex_panel: np.ndarray, n: int) -> np.ndarray:
    tri = vertices[faces]
    a = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return np.bincount(vertex_panel[faces[:, 0]], weights=a, minlength=n)


def load_subject(folder: str | os.PathLike, body_dirs=()) -> Subject:
    """Read and check a garment folder and its body. Raises :class:`GcdtsError` subclasses that
    name the file and the sample (corrupt PLY, no draped mesh, no body, degenerate panels)."""
    folder = Path(folder)
    name = folder.name
    try:
        gs = read_sample(folder)
        if gs.sim_path is None:
            raise SampleError(f"no {gs.pattern.name}_sim.ply: the garment is not draped (run "
                              "gcdts drape first)", file=folder)
        sim_m = gs.sim_vertices / 100.0
        # an _apart mesh standing in for a _straight body is reposed when body_dirs hold
        # GarmentCode's template bodies (gcdts.gcd.read_sample_body)
        body, note = read_sample_body(folder, gs.measurements, list(body_dirs))
        if body is None:
            raise SampleError(f"{note} (looked in the garment folder"
                              f"{' and ' + ', '.join(map(str, body_dirs)) if body_dirs else ''})",
                              file=folder)
        body_path = body.path
        n_panels = len(gs.panel_names)
        area3 = _panel_areas(sim_m, gs.faces, gs.vertex_panel, n_panels)
        area2 = _panel_areas(np.concatenate([gs.uv2d / 100.0, np.zeros((len(gs.uv2d), 1))], axis=1),
                             gs.faces, gs.vertex_panel, n_panels)
        for k, pname in enumerate(gs.panel_names):
            if area3[k] < MIN_PANEL_AREA_M2 or area2[k] < MIN_PANEL_AREA_M2:
                which = "draped mesh" if area3[k] < MIN_PANEL_AREA_M2 else "2D pattern"
                raise SampleError(f"panel {pname!r} has zero area on the {which} "
                                  f"({min(area3[k], area2[k]) * 1e4:.3g} cm²)", file=gs.sim_path)
        meta = read_body_meta(folder, body_path)
        warnings = list(gs.warnings)
        if "not found;" in note:
            warnings.append(note)
        spec_path = _spec_path(gs)
        tex = spec_path.with_name(spec_path.name[:-len("specification.json")] + "texture.png")
        return Subject(name, folder, spec_path, list(gs.panel_names), sim_m,
                       np.asarray(gs.faces, np.int64), np.asarray(gs.vertex_panel, np.int64),
                       np.asarray(gs.uv2d, float), body.vertices / 100.0,
                       np.asarray(body.faces, np.int64), body_path, note, meta,
                       body.uv, body.face_uv, warnings, np.asarray(gs.uv, float),
                       np.asarray(gs.uv_scale, float), tex if tex.is_file() else None)
    except GcdtsError as exc:
        if exc.sample is None:
            exc.sample = name
        raise


def _spec_path(gs) -> Path:
    from gcdts.gcd import spec_path_of
    return spec_path_of(gs.folder)


def find_garment_folders(roots) -> list[Path]:
    """Garment folders under ``roots``: a root that holds a ``*_specification.json`` is one,
    otherwise its sub-folders that do (searched 3 levels deep), sorted by name."""
    found: dict[str, Path] = {}
    for root in roots:
        root = Path(root)
        if not root.is_dir():
            raise SampleError("garment folder not found", file=root)
        if any(root.glob("*_specification.json")):
            cands = [root]
        else:
            cands = sorted({p.parent for pat in ("*/*_specification.json", "*/*/*_specification.json",
                                                 "*/*/*/*_specification.json")
                            for p in root.glob(pat)})
        for c in cands:
            if c.name in found and found[c.name].resolve() != c.resolve():
                raise SampleError(f"two garment folders named {c.name!r}: {found[c.name]} and {c} "
                                  "(sample ids must be unique)", file=c)
            found[c.name] = c
    return [found[k] for k in sorted(found)]
