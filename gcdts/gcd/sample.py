"""A GarmentCodeData sample folder ``rand_<ID>/`` read exactly (GCD_FORMAT §2).

What a :class:`GcdSample` gives (PLY vertex indices unless said otherwise):

- ``orig_id`` [N]: PLY vertex → original vertex = segmentation line (the duplication map, §2.3);
- ``vertex_panel`` [N]: index into ``panel_names`` (= the spec's ``panel_order``);
- ``uv2d`` [N, 2]: exact 2D panel coordinates in cm (§2.4), stitch copies included;
- ``edge_chains()``: for every (panel, edge) the PLY vertices along the edge, start corner to end
  corner, in order; ``stitch_of_edge`` maps stitched edges to their stitch index.

``_orig_lens.pickle`` is never opened (it is a pickle; nothing here needs it).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from gcdts.errors import GcdtsError, SampleError
from gcdts.io import read_ply
from gcdts.pattern import Pattern, load_pattern, pattern_edges, to_local
from gcdts.pattern.curves import panel_areas

UV_RESIDUAL_CM = 1e-3      # non-stitch vertices: UV-recovered vs R^T(v - t) coordinates
CORNER_TOL_CM = 0.5        # a spec vertex must have a mesh boundary vertex this close
_STITCH_TAG = re.compile(r"^stitch_(\d+)$")


def spec_path_of(folder: str | os.PathLike) -> Path:
    """The ``*_specification.json`` of a sample folder (``<folder name>_specification.json``
    first, else the only one present)."""
    folder = Path(folder)
    own = folder / f"{folder.name}_specification.json"
    if own.is_file():
        return own
    specs = sorted(folder.glob("*_specification.json"))
    if len(specs) == 1:
        return specs[0]
    if not specs:
        raise SampleError("no *_specification.json in this folder", file=folder)
    raise SampleError(f"{len(specs)} specification files and none named after the folder",
                      file=folder)


def read_segmentation(path: Path, n_stitches: int, panel_names: list[str]):
    """→ (n_stitch_vertices S, tags: list of stitch-index tuples for lines < S,
    panel index per line (−1 for stitch lines))."""
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise SampleError(f"cannot read: {exc.strerror}", file=path) from exc
    if not lines:
        raise SampleError("empty segmentation file", file=path)
    index = {name: i for i, name in enumerate(panel_names)}
    tags: list[tuple[int, ...]] = []
    panel = np.full(len(lines), -1, np.int64)
    s_count = 0
    for i, line in enumerate(lines):
        line = line.strip()
        if line.startswith("stitch_"):
            if s_count != i:
                raise SampleError("stitch vertex after panel vertices (stitch vertices must come "
                                  "first)", file=path, location=f"line {i + 1}")
            ks = []
            for tag in line.split(","):
                m = _STITCH_TAG.match(tag.strip())
                if not m or int(m.group(1)) >= n_stitches:
                    raise SampleError(f"unknown stitch tag {tag!r} (spec has {n_stitches} stitches)",
                                      file=path, location=f"line {i + 1}")
                ks.append(int(m.group(1)))
            tags.append(tuple(ks))
            s_count += 1
        else:
            if line not in index:
                raise SampleError(f"segmentation names unknown panel {line!r}", file=path,
                                  location=f"line {i + 1}")
            panel[i] = index[line]
    return s_count, tags, panel


@dataclass
class EdgeChain:
    """Mesh vertices along one panel edge, start corner → end corner."""

    panel: str
    edge: int
    vertices: np.ndarray    # PLY vertex indices (copies on this panel's island)
    stitch: int | None      # stitch index, None for a free edge


@dataclass
class GcdSample:
    folder: Path
    name: str
    pattern: Pattern
    box_vertices: np.ndarray     # [N, 3] cm
    faces: np.ndarray            # [F, 3]
    uv: np.ndarray               # [N, 2] as stored
    orig_id: np.ndarray          # [N]
    n_stitch_vertices: int
    stitch_tags: list            # per original stitch vertex: tuple of stitch indices
    vertex_panel: np.ndarray     # [N] index into panel_names
    uv2d: np.ndarray             # [N, 2] cm, panel-local
    uv_scale: np.ndarray         # [2] divisors recovered (cm per UV unit)
    uv_residual: float           # max |recovered − R^T(v−t)| over non-stitch vertices, cm
    sim_path: Path | None
    measurements_path: Path | None
    warnings: list[str] = field(default_factory=list)

    @property
    def panel_names(self) -> list[str]:
        return self.pattern.panel_order

    @cached_property
    def sim_vertices(self) -> np.ndarray:
        """[N, 3] cm, same indexing as the box mesh."""
        if self.sim_path is None:
            raise SampleError("no _sim.ply (garment not draped)", file=self.folder, sample=self.name)
        sim = read_ply(self.sim_path)
        if len(sim.vertices) != len(self.box_vertices) or not np.array_equal(sim.faces, self.faces):
            raise SampleError(f"sim mesh ({len(sim.vertices)} vertices) does not match the box mesh "
                              f"({len(self.box_vertices)})", file=self.sim_path, sample=self.name)
        return sim.vertices

    @cached_property
    def measurements(self) -> dict:
        if self.measurements_path is None:
            return {}
        from gcdts.gcd.body import read_measurements
        return read_measurements(self.measurements_path)

    def is_stitch_vertex(self, ply_index) -> np.ndarray:
        return self.orig_id[ply_index] < self.n_stitch_vertices

    @cached_property
    def stitch_of_edge(self) -> dict[tuple[str, int], int]:
        return self.pattern.edge_stitch()

    def edge_chains(self) -> dict[tuple[str, int], EdgeChain]:
        return self._chains

    @cached_property
    def _chains(self) -> dict[tuple[str, int], EdgeChain]:
        return _edge_chains(self)


def _components(n: int, faces: np.ndarray) -> tuple[int, np.ndarray]:
    i = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    j = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    graph = coo_matrix((np.ones(len(i), np.int8), (i, j)), shape=(n, n))
    return connected_components(graph, directed=False)


def read_sample(folder: str | os.PathLike) -> GcdSample:
    """Read a GCD sample folder (or one we wrote in the same format). Raises
    :class:`SampleError`/:class:`PatternError`/:class:`MeshError` naming file and sample."""
    folder = Path(folder)
    name = folder.name
    try:
        return _read_sample(folder, name)
    except GcdtsError as exc:
        if exc.sample is None:
            exc.sample = name
        raise


def _read_sample(folder: Path, name: str) -> GcdSample:
    if not folder.is_dir():
        raise SampleError("not a directory", file=folder)
    spec = spec_path_of(folder)
    stem = spec.name[: -len("_specification.json")]
    pattern = load_pattern(spec)
    box_path = folder / f"{stem}_boxmesh.ply"
    seg_path = folder / f"{stem}_sim_segmentation.txt"
    for p in (box_path, seg_path):
        if not p.is_file():
            raise SampleError(f"missing {p.name}", file=folder)
    box = read_ply(box_path)
    if box.uv is None:
        raise SampleError("box mesh has no s, t (UV) vertex properties", file=box_path)
    s_count, tags, seg_panel = read_segmentation(seg_path, len(pattern.stitches), pattern.panel_order)
    v = box.vertices
    n = len(v)
    same = np.all(v[1:] == v[:-1], axis=1)
    orig_id = np.concatenate([[0], np.cumsum(~same)])
    if orig_id[-1] + 1 != len(seg_panel):
        raise SampleError(f"PLY has {orig_id[-1] + 1} distinct vertices ({n} with UV copies) but the "
                          f"segmentation has {len(seg_panel)} lines ({seg_path.name})", file=box_path)
    n_comp, comp = _components(n, box.faces)
    # Each connected component is one panel's UV island; name it by its non-stitch vertices.
    vpanel_seg = seg_panel[orig_id]
    comp_panel = np.full(n_comp, -1, np.int64)
    ns = vpanel_seg >= 0
    for c in range(n_comp):
        ids = np.unique(vpanel_seg[(comp == c) & ns])
        if len(ids) != 1:
            which = ("no non-stitch vertex" if len(ids) == 0 else
                     "vertices of panels " + ", ".join(pattern.panel_order[i] for i in ids))
            raise SampleError(f"mesh component {c} has {which}", file=box_path)
        comp_panel[c] = ids[0]
    if len(np.unique(comp_panel)) != n_comp:
        dup = [pattern.panel_order[p] for p in np.unique(comp_panel) if np.sum(comp_panel == p) > 1]
        raise SampleError(f"panel {dup[0]!r} is split into several mesh components", file=box_path)
    missing = set(range(len(pattern.panel_order))) - set(comp_panel.tolist())
    if missing:
        raise SampleError(f"panel {pattern.panel_order[min(missing)]!r} has no mesh vertices",
                          file=box_path)
    vertex_panel = comp_panel[comp]
    uv2d, scale, residual = _recover_2d(pattern, v, box.uv, vertex_panel, ns, box_path)
    sim_path = folder / f"{stem}_sim.ply"
    meas = folder / f"{stem}_body_measurements.yaml"
    return GcdSample(folder, name, pattern, v, box.faces, box.uv, orig_id, s_count, tags,
                     vertex_panel, uv2d, scale, residual,
                     sim_path if sim_path.is_file() else None,
                     meas if meas.is_file() else None, list(pattern.warnings))


def _recover_2d(pattern: Pattern, v, uv, vertex_panel, non_stitch, path):
    """GCD_FORMAT §2.4: exact panel-local xy of non-stitch vertices from the placement, then a
    shared per-axis UV scale and a per-island offset (least squares) for every vertex."""
    names = pattern.panel_order
    local = np.zeros((len(v), 2))
    sums_uv = np.zeros(2); sums_cross = np.zeros(2)
    per_panel = []
    for p, name in enumerate(names):
        idx = np.flatnonzero((vertex_panel == p) & non_stitch)
        loc3 = to_local(pattern.panels[name], v[idx])
        off_plane = float(np.max(np.abs(loc3[:, 2]))) if len(idx) else 0.0
        if off_plane > 1e-3:
            raise SampleError(f"panel {name!r}: box-mesh vertices lie {off_plane:.3g} cm off the "
                              "panel plane given by the spec's translation/rotation", file=path)
        local[idx] = loc3[:, :2]
        cu = uv[idx] - uv[idx].mean(axis=0)
        cl = loc3[:, :2] - loc3[:, :2].mean(axis=0)
        sums_uv += np.sum(cu * cu, axis=0)
        sums_cross += np.sum(cu * cl, axis=0)
        per_panel.append(idx)
    if np.any(sums_uv <= 0):
        raise SampleError("UVs are degenerate (all equal along an axis)", file=path)
    scale = sums_cross / sums_uv
    uv2d = np.empty((len(v), 2))
    residual = 0.0
    for p, idx in enumerate(per_panel):
        off = np.mean(local[idx] - uv[idx] * scale, axis=0)
        allidx = np.flatnonzero(vertex_panel == p)
        uv2d[allidx] = uv[allidx] * scale + off
        residual = max(residual, float(np.max(np.abs(uv2d[idx] - local[idx]))))
    if residual > UV_RESIDUAL_CM:
        raise SampleError(f"UVs do not match the spec's panel placement (residual {residual:.3g} cm)",
                          file=path)
    return uv2d, scale, residual


def _boundary_next(faces: np.ndarray, n: int, path) -> np.ndarray:
    """``nxt[v]`` = the boundary vertex after ``v`` following the face winding (−1 if ``v`` is
    interior). Boundary edges are the edges used by one face only."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.minimum(e[:, 0], e[:, 1]) * np.int64(n) + np.maximum(e[:, 0], e[:, 1])
    order = np.argsort(key, kind="stable")
    k = key[order]
    single = np.ones(len(k), bool)
    dup = k[1:] == k[:-1]
    single[1:] &= ~dup
    single[:-1] &= ~dup
    bnd = e[order[single]]
    nxt = np.full(n, -1, np.int64)
    if len(np.unique(bnd[:, 0])) != len(bnd):
        v = np.flatnonzero(np.bincount(bnd[:, 0], minlength=n) > 1)[0]
        raise SampleError(f"non-manifold mesh boundary at PLY vertex {v}", file=path)
    nxt[bnd[:, 0]] = bnd[:, 1]
    return nxt


def _boundary_loop(nxt: np.ndarray, island: np.ndarray, path, panel: str) -> np.ndarray:
    """The single boundary loop of a disc-like island (``island``: its vertex ids)."""
    members = island[nxt[island] >= 0]
    if len(members) == 0:
        raise SampleError(f"panel {panel!r}: mesh island has no boundary", file=path)
    start = int(members[0])
    loop = [start]
    cur = int(nxt[start])
    limit = len(members)
    while cur != start:
        if cur < 0:
            raise SampleError(f"panel {panel!r}: open mesh boundary", file=path)
        loop.append(cur)
        if len(loop) > limit:
            raise SampleError(f"panel {panel!r}: mesh boundary does not close", file=path)
        cur = int(nxt[cur])
    if len(loop) != limit:
        raise SampleError(f"panel {panel!r}: mesh island has several boundary loops (holes)",
                          file=path)
    return np.asarray(loop)


def _edge_chains(sample: GcdSample) -> dict[tuple[str, int], EdgeChain]:
    pattern = sample.pattern
    box_path = sample.folder
    stitch_of = sample.stitch_of_edge
    batch, rows = pattern_edges(pattern)
    areas = panel_areas(batch, rows)
    chains: dict[tuple[str, int], EdgeChain] = {}
    nxt = _boundary_next(sample.faces, len(sample.vertex_panel), box_path)
    by_panel = np.argsort(sample.vertex_panel, kind="stable")
    bounds = np.searchsorted(sample.vertex_panel[by_panel], np.arange(len(sample.panel_names) + 1))
    for p, name in enumerate(sample.panel_names):
        panel = pattern.panels[name]
        loop = _boundary_loop(nxt, by_panel[bounds[p]:bounds[p + 1]], box_path, name)
        xy = sample.uv2d[loop]
        x, y = xy[:, 0], xy[:, 1]
        loop_area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        if (loop_area > 0) != (areas[name] > 0):
            loop = loop[::-1]
            xy = xy[::-1]
        corners = {}
        for vi in sorted({e.start for e in panel.edges}):
            d = np.linalg.norm(xy - panel.vertices[vi], axis=1)
            j = int(np.argmin(d))
            if d[j] > CORNER_TOL_CM:
                raise SampleError(f"panel {name!r}: no mesh vertex at spec vertex {vi} "
                                  f"(nearest {d[j]:.3g} cm away)", file=box_path)
            corners[vi] = j
        m = len(loop)
        for k, edge in enumerate(panel.edges):
            j0, j1 = corners[edge.start], corners[edge.end]
            span = (j1 - j0) % m
            if span == 0:
                span = m if len(panel.edges) == 1 else 0
            if span == 0:
                raise SampleError(f"panel {name!r} edge {k}: start and end corners coincide on the mesh",
                                  file=box_path)
            chain = loop[(j0 + np.arange(span + 1)) % m]
            chains[(name, k)] = EdgeChain(name, k, chain, stitch_of.get((name, k)))
    return chains


def mesh_edge_chains(pattern: Pattern, faces: np.ndarray, vertex_panel: np.ndarray,
                     uv2d_cm: np.ndarray, file=None) -> dict[tuple[str, int], EdgeChain]:
    """:meth:`GcdSample.edge_chains` for any mesh in GCD's layout (one island per panel) given
    its ``faces`` [F, 3], per-vertex panel index ``vertex_panel`` [N] (into ``panel_order``) and
    exact 2D panel coordinates ``uv2d_cm`` [N, 2] in cm, e.g. a rendered ``garment.ply``."""
    from types import SimpleNamespace
    view = SimpleNamespace(pattern=pattern, folder=file, stitch_of_edge=pattern.edge_stitch(),
                           panel_names=pattern.panel_order, vertex_panel=np.asarray(vertex_panel),
                           faces=np.asarray(faces), uv2d=np.asarray(uv2d_cm, float))
    return _edge_chains(view)
