"""What annotation reads: a draped garment mesh linked to its sewing pattern, in metres.

Two sources give the same :class:`Garment`:

- a GCD-format folder (``read_sample``: ``_sim.ply`` for 3D, exact 2D from the box mesh UVs);
- a rendered dataset sample (``garment.ply`` in metres with per-vertex ``panel``, ``u``, ``v``
  and ``specification.json``), so the annotation describes exactly the geometry that was rendered.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcdts.annotate.errors import AnnotationError
from gcdts.errors import GcdtsError
from gcdts.pattern import Pattern, load_pattern

CM = 0.01          # metres per cm


@dataclass
class Garment:
    """A draped garment (metres, world frame y up) and its pattern.

    ``vertices`` [N, 3] draped positions; ``faces`` [F, 3]; ``vertex_panel`` [N] index into
    ``pattern.panel_order``; ``uv2d`` [N, 2] exact panel-local 2D coordinates; ``chains`` maps
    (panel name, edge index) → mesh vertex indices along that edge, start corner → end corner.
    ``box_vertices`` [N, 3] (the undraped box mesh) when known. ``files`` names the input files
    (name → path) whose content defines the annotation.
    """

    name: str
    pattern: Pattern
    vertices: np.ndarray
    faces: np.ndarray
    vertex_panel: np.ndarray
    uv2d: np.ndarray
    chains: dict[tuple[str, int], np.ndarray]
    source: dict = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)
    box_vertices: np.ndarray | None = None

    def check(self) -> None:
        """Fail early, naming what is wrong, on inputs that would give a broken annotation."""
        where = self.files.get("mesh")
        bad = ~np.isfinite(self.vertices).all(axis=1)
        if bad.any():
            raise AnnotationError(f"{int(bad.sum())} draped vertices have NaN or infinite "
                                  f"coordinates (first: vertex {int(np.flatnonzero(bad)[0])})",
                                  file=where, sample=self.name)
        if not np.isfinite(self.uv2d).all():
            raise AnnotationError("2D panel coordinates contain NaN or infinity", file=where,
                                  sample=self.name)
        n_p = len(self.pattern.panel_order)
        vp = self.vertex_panel
        if len(vp) and (vp.min() < 0 or vp.max() >= n_p):
            raise AnnotationError(f"vertex panel index out of range 0..{n_p - 1}", file=where,
                                  sample=self.name)
        for key in ((name, k) for name in self.pattern.panel_order
                    for k in range(len(self.pattern.panels[name].edges))):
            chain = self.chains.get(key)
            if chain is None or len(chain) < 2:
                raise AnnotationError(f"panel {key[0]!r} edge {key[1]}: no mesh vertices along "
                                      "this edge", file=where, sample=self.name)


def from_gcd_sample(sample) -> Garment:
    """A :class:`~gcdts.gcd.GcdSample` (cm) → :class:`Garment` (metres). Needs ``_sim.ply``."""
    verts = sample.sim_vertices * CM
    chains = {key: np.asarray(c.vertices) for key, c in sample.edge_chains().items()}
    files = {"specification": Path(sample.pattern.source),
             "boxmesh": sample.folder / f"{sample.pattern.name}_boxmesh.ply",
             "segmentation": sample.folder / f"{sample.pattern.name}_sim_segmentation.txt",
             "mesh": sample.sim_path}
    g = Garment(sample.name, sample.pattern, verts, sample.faces, sample.vertex_panel,
                sample.uv2d * CM, chains, {"kind": "gcd", "folder": str(sample.folder)}, files,
                sample.box_vertices * CM)
    g.check()
    return g


def read_gcd_folder(folder: str | os.PathLike) -> Garment:
    """A GCD-format folder; its box mesh must match its spec (``gcdts validate``'s check at a
    coarser tolerance: boundary on the spec curves, stitch t-pairing), else the annotation
    would be wrong."""
    from gcdts.gcd import read_sample
    from gcdts.gcd.check import GUARD_SPACING_CM, GUARD_TOL_CM, require_consistent
    sample = read_sample(folder)
    require_consistent(sample, GUARD_SPACING_CM, GUARD_TOL_CM)
    return from_gcd_sample(sample)


def read_rendered_sample(folder: str | os.PathLike) -> Garment:
    """A rendered sample folder (``garment.ply`` + ``specification.json``) → :class:`Garment`."""
    from gcdts.gcd.sample import mesh_edge_chains
    from gcdts.io import read_ply
    folder = Path(folder)
    name = folder.name
    mesh_path = folder / "garment.ply"
    spec_path = folder / "specification.json"
    for p in (mesh_path, spec_path):
        if not p.is_file():
            raise AnnotationError(f"missing {p.name} (not a rendered sample?)", file=folder,
                                  sample=name)
    try:
        pattern = load_pattern(spec_path)
        mesh = read_ply(mesh_path)
        missing = [k for k in ("panel", "u", "v") if k not in mesh.vertex_data]
        if missing:
            raise AnnotationError(f"garment.ply lacks per-vertex {', '.join(missing)} (the 2D "
                                  "pattern link)", file=mesh_path)
        panel = np.asarray(mesh.vertex_data["panel"]).astype(np.int64)
        uv = np.stack([mesh.vertex_data["u"], mesh.vertex_data["v"]], axis=1).astype(np.float64)
        if not np.isfinite(uv).all() or not np.isfinite(mesh.vertices).all():
            raise AnnotationError("garment.ply has NaN or infinite values", file=mesh_path)
        n_p = len(pattern.panel_order)
        if len(panel) and (panel.min() < 0 or panel.max() >= n_p):
            raise AnnotationError(f"garment.ply panel index out of range 0..{n_p - 1}",
                                  file=mesh_path)
        chains = mesh_edge_chains(pattern, mesh.faces, panel, uv / CM, file=mesh_path)
        # Relative to the dataset (never the absolute path): the same sample gives the same
        # annotation.json bytes wherever its dataset lives (shards merged, datasets moved).
        source = {"kind": "rendered", "folder": f"samples/{name}"}
        scene = folder / "scene.json"
        if scene.is_file():
            try:
                garment_src = json.loads(scene.read_text()).get("garment", {}).get("source")
            except (json.JSONDecodeError, AttributeError):
                garment_src = None
            if garment_src is not None:
                source["garment_source"] = garment_src
        g = Garment(name, pattern, mesh.vertices, mesh.faces, panel, uv,
                    {key: np.asarray(c.vertices) for key, c in chains.items()}, source,
                    {"specification": spec_path, "mesh": mesh_path})
        g.check()
        return g
    except GcdtsError as exc:
        if exc.sample is None:
            exc.sample = name
        raise
