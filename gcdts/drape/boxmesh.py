"""The box mesh of a pattern, built GCD's way (GCD_FORMAT §2.1–2.4).

- every edge is sampled uniformly in arc length at ~``spacing`` cm; the two edges of a stitch use
  the same number of segments (the larger of the two counts), paired ``t ↔ 1 − t`` (``t ↔ t``
  with ``right_wrong``);
- each panel is triangulated flat (:mod:`gcdts.drape.triangulate`), placed in 3D by its
  translation and rotation (``R·[x, y, 0] + t``), faces wound like the panel's outward normal;
- stitched boundary vertices are merged into one original vertex at the mean of their copies;
- original vertex order: stitch vertices first, in order of first appearance while iterating the
  stitches (each stitch along its second side, start → end: the order found in every real GCD
  sample), then each panel's non-stitch vertices, panel by panel in ``panel_order``;
- the PLY layout repeats an original vertex once per panel island it belongs to (consecutive
  copies, GCD_FORMAT §2.3), with UVs = panel-local xy packed into [0, 1]² by one shared scale.

:class:`BoxMesh` holds the same arrays :class:`gcdts.gcd.GcdSample` reads back, so a box mesh
from a GCD sample (:func:`box_mesh_from_sample`) and one we build are used the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gcdts.errors import PatternError
from gcdts.pattern import Pattern, pattern_edges, rotation_matrix
from gcdts.pattern.curves import panel_areas
from gcdts.drape.triangulate import triangulate_panel

MAX_SPLIT_ROUNDS = 8
UV_MARGIN_CM = 3.0


@dataclass
class BoxMesh:
    """A stitched, un-draped garment mesh in GCD's PLY layout (N PLY vertices, n original).

    ``vertices`` [N, 3] cm world; ``faces`` [F, 3] PLY indices; ``uv`` [N, 2] in [0, 1];
    ``uv2d`` [N, 2] cm panel-local; ``orig_id`` [N] → original vertex (segmentation line);
    ``vertex_panel`` [N] index into ``panel_names``; ``n_stitch_vertices`` S;
    ``stitch_tags`` per original vertex < S, the sorted stitch indices it lies on.
    """

    pattern: Pattern
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    uv2d: np.ndarray
    orig_id: np.ndarray
    vertex_panel: np.ndarray
    n_stitch_vertices: int
    stitch_tags: list
    edge_vertices: dict = field(default_factory=dict)   # (panel, edge) → PLY indices start→end

    @property
    def panel_names(self) -> list[str]:
        return self.pattern.panel_order

    @property
    def n_orig(self) -> int:
        return int(self.orig_id[-1]) + 1

    @property
    def first_copy(self) -> np.ndarray:
        """[n] the first PLY index of each original vertex."""
        first = np.empty(self.n_orig, np.int64)
        first[self.orig_id[::-1]] = np.arange(len(self.orig_id))[::-1]
        return first

    @property
    def welded_vertices(self) -> np.ndarray:
        """[n, 3] cm, one position per original vertex."""
        return self.vertices[self.first_copy]

    @property
    def welded_faces(self) -> np.ndarray:
        """[F, 3] faces over original vertices (the sewn garment surface)."""
        return self.orig_id[self.faces]

    def segmentation_lines(self) -> list[str]:
        """Lines of ``_sim_segmentation.txt``: stitch tags, then panel names."""
        lines = [",".join(f"stitch_{k}" for k in tags) for tags in self.stitch_tags]
        names = self.panel_names
        first = self.first_copy
        for o in range(self.n_stitch_vertices, self.n_orig):
            lines.append(names[self.vertex_panel[first[o]]])
        return lines

    def labelled_vertices(self, label: str) -> np.ndarray:
        """Original vertex ids on edges carrying ``label`` (e.g. ``lower_interface``)."""
        ids = set()
        for (pname, k), ply in self.edge_vertices.items():
            if self.pattern.panels[pname].edges[k].label == label:
                ids.update(self.orig_id[ply].tolist())
        return np.array(sorted(ids), np.int64)


def box_mesh_from_sample(sample) -> BoxMesh:
    """Wrap a :class:`gcdts.gcd.GcdSample` (GCD's own box mesh) as a :class:`BoxMesh`."""
    chains = {key: ch.vertices for key, ch in sample.edge_chains().items()}
    return BoxMesh(sample.pattern, sample.box_vertices, sample.faces, sample.uv, sample.uv2d,
                   sample.orig_id, sample.vertex_panel, sample.n_stitch_vertices,
                   [tuple(t) for t in sample.stitch_tags], chains)


class _UnionFind:
    def __init__(self, n: int):
        self.parent = np.arange(n)

    def find(self, a: int) -> int:
        p = self.parent
        root = a
        while p[root] != root:
            root = p[root]
        while p[a] != root:
            p[a], a = root, p[a]
        return root

    def union(self, a: int, b: int) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[max(ra, rb)] = min(ra, rb)


def _edge_fractions(pattern: Pattern, lengths: dict, spacing: float) -> dict:
    """Arc-length fractions [n+1] per (panel, edge); stitched edges share one count."""
    count = {key: max(1, int(round(length / spacing))) for key, length in lengths.items()}
    for st in pattern.stitches:
        ka, kb = (st.a.panel, st.a.edge), (st.b.panel, st.b.edge)
        n = max(count[ka], count[kb])
        count[ka] = count[kb] = n
    return {key: np.linspace(0.0, 1.0, n + 1) for key, n in count.items()}


def build_box_mesh(pattern: Pattern, spacing: float = 1.0, own_vertex: bool = True) -> BoxMesh:
    """Triangulate and sew ``pattern`` at ~``spacing`` cm (GCD uses ~1 cm). Raises
    :class:`PatternError` when a panel cannot be triangulated. ``own_vertex``: a panel sewn
    along every edge gets an interior point even when it is too narrow for the lattice (a
    cuff sewn to a sleeve and a cuff skirt, ``rand_YBV26UQUBL``), so every panel has a
    non-stitch vertex, which GCD's format names its UV island by (``gcdts.gcd`` reads such a box
    mesh back); False (the pipeline's coarse drape meshes, never written): none added."""
    batch, rows = pattern_edges(pattern)
    row_of = {r: i for i, r in enumerate(rows)}
    areas = panel_areas(batch, rows)
    lengths = {r: float(batch.lengths[i]) for i, r in enumerate(rows)}
    fracs = _edge_fractions(pattern, lengths, spacing)
    partner = {}
    for st in pattern.stitches:
        ka, kb = (st.a.panel, st.a.edge), (st.b.panel, st.b.edge)
        partner[ka] = (kb, st.right_wrong)
        partner[kb] = (ka, st.right_wrong)

    meshes = {}
    for _ in range(MAX_SPLIT_ROUNDS):
        meshes, splits = {}, []
        for name in pattern.panel_order:
            panel = pattern.panels[name]
            keys = [(name, k) for k in range(len(panel.edges))]
            pts = []
            owner = []       # per boundary point: (edge key, index along the edge)
            for key in keys:
                s = fracs[key]
                p = batch.subset([row_of[key]]).evaluate(s[None])[0]
                p[0], p[-1] = batch.start[row_of[key]], batch.end[row_of[key]]
                pts.append(p[:-1])
                owner += [(key, i) for i in range(len(s) - 1)]
            boundary = np.concatenate(pts)
            sewn_all_round = own_vertex and all(key in partner for key in keys)
            pm = triangulate_panel(boundary, spacing, min_interior=1 if sewn_all_round else 0)
            meshes[name] = (pm, owner, keys)
            for i in pm.missing:
                splits.append(owner[i])
        if not splits:
            break
        # Split each missing segment at its middle, on both sides of its seam.
        for key, i in set(splits):
            s = fracs[key]
            mid = 0.5 * (s[i] + s[i + 1])
            fracs[key] = np.insert(s, i + 1, mid)
            if key in partner:
                other, rw = partner[key]
                fracs[other] = np.sort(np.append(fracs[other], mid if rw else 1.0 - mid))
    else:
        name = next(n for n, (pm, _, _) in meshes.items() if len(pm.missing))
        raise PatternError(f"panel {name!r}: triangulation does not recover the outline after "
                           f"{MAX_SPLIT_ROUNDS} refinement rounds (self-intersecting outline?)",
                           file=pattern.source, location=f"panels.{name}")

    # Global ids of per-panel vertices: boundary points first (they may merge), then interiors.
    offsets, total = {}, 0
    for name in pattern.panel_order:
        offsets[name] = total
        total += len(meshes[name][0].points)
    uf = _UnionFind(total)
    edge_local = {}     # (panel, edge) → local boundary indices start→end (corner included)
    for name in pattern.panel_order:
        pm, owner, keys = meshes[name]
        nb = len(owner)
        start = 0
        for key in keys:
            n = len(fracs[key]) - 1
            edge_local[key] = (start + np.arange(n + 1)) % nb
            start += n
    for st in pattern.stitches:
        ka, kb = (st.a.panel, st.a.edge), (st.b.panel, st.b.edge)
        la = edge_local[ka] + offsets[ka[0]]
        lb = edge_local[kb] + offsets[kb[0]]
        if not st.right_wrong:
            lb = lb[::-1]
        for a, b in zip(la.tolist(), lb.tolist()):
            uf.union(a, b)
    root = np.array([uf.find(i) for i in range(total)])

    # Original ids: stitch vertices in order of first appearance along each stitch's side b.
    orig_of_root = {}
    for st in pattern.stitches:
        kb = (st.b.panel, st.b.edge)
        for g in (edge_local[kb] + offsets[kb[0]]).tolist():
            r = root[g]
            if r not in orig_of_root:
                orig_of_root[r] = len(orig_of_root)
    n_stitch = len(orig_of_root)
    tags = [set() for _ in range(n_stitch)]
    for k, st in enumerate(pattern.stitches):
        for side in st.sides:
            key = (side.panel, side.edge)
            for g in (edge_local[key] + offsets[side.panel]).tolist():
                tags[orig_of_root[root[g]]].add(k)
    for name in pattern.panel_order:
        base = offsets[name]
        for g in range(base, base + len(meshes[name][0].points)):
            r = root[g]
            if r not in orig_of_root:
                orig_of_root[r] = len(orig_of_root)
    orig = np.array([orig_of_root[root[g]] for g in range(total)])

    # 3D placement and per-panel 2D coordinates.
    pos = np.zeros((total, 3))
    local = np.zeros((total, 2))
    gpanel = np.zeros(total, np.int64)
    faces_g = []
    for p, name in enumerate(pattern.panel_order):
        panel = pattern.panels[name]
        pm = meshes[name][0]
        r = rotation_matrix(panel.rotation)
        sl = slice(offsets[name], offsets[name] + len(pm.points))
        local[sl] = pm.points
        pos[sl] = pm.points[:, :1] * r[:, 0] + pm.points[:, 1:2] * r[:, 1] + panel.translation
        gpanel[sl] = p
        tri = pm.triangles
        # triangulate_panel winds triangles like the loop; the outward normal is R·[0,0,sign(A)],
        # so a CCW panel keeps CCW triangles and a CW panel keeps CW ones: nothing to flip.
        if (areas[name] > 0) != (_tri_sign(pm.points, tri) > 0):
            tri = tri[:, [0, 2, 1]]
        faces_g.append(tri + offsets[name])
    faces_g = np.concatenate(faces_g)
    n_orig = int(orig.max()) + 1
    welded = np.zeros((n_orig, 3))
    np.add.at(welded, orig, pos)
    counts = np.bincount(orig, minlength=n_orig)
    welded /= counts[:, None]

    # PLY layout: one copy per (original vertex, panel); copies ordered by panel order.
    key = orig * (len(pattern.panel_order) + 1) + gpanel
    uniq, ply_of_g = np.unique(key, return_inverse=True)
    ply_of_g = ply_of_g.ravel()
    n_ply = len(uniq)
    ply_orig = uniq // (len(pattern.panel_order) + 1)
    ply_panel = uniq % (len(pattern.panel_order) + 1)
    faces = ply_of_g[faces_g]
    # A self-stitched dart joins two boundary points of one panel: one PLY vertex would carry two
    # 2D positions. GCD keeps one copy per UV, so split such points into their own copies.
    clash = np.zeros(n_ply, bool)
    seen_local = np.full((n_ply, 2), np.nan)
    extra_rows = []
    for g in range(total):
        v = ply_of_g[g]
        if np.isnan(seen_local[v, 0]):
            seen_local[v] = local[g]
        elif np.any(np.abs(seen_local[v] - local[g]) > 1e-9):
            clash[v] = True
            extra_rows.append(g)
    ply_local = seen_local          # the 2D position of the first point of each PLY vertex
    if extra_rows:
        ply_orig, ply_panel, ply_local, faces, ply_of_g = _split_dart_copies(
            extra_rows, ply_orig, ply_panel, ply_local, faces, faces_g, ply_of_g, local)
    vertices = welded[ply_orig]
    uv = _pack_uv(ply_local, ply_panel, len(pattern.panel_order))
    edge_vertices = {k: ply_of_g[v + offsets[k[0]]] for k, v in edge_local.items()}
    return BoxMesh(pattern, vertices, faces, uv, ply_local, ply_orig, ply_panel, n_stitch,
                   [tuple(sorted(t)) for t in tags], edge_vertices)


def _tri_sign(points: np.ndarray, tri: np.ndarray) -> float:
    p = points[tri]
    cross = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
             - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    return float(np.sum(cross))


def _split_dart_copies(extra_rows, ply_orig, ply_panel, ply_local, faces, faces_g, ply_of_g, local):
    """Give per-panel points that share a PLY vertex but not a 2D position their own copy,
    inserted right after the copy they clash with (copies stay consecutive)."""
    extra_rows = sorted(extra_rows, key=lambda g: ply_of_g[g])
    n = len(ply_orig)
    insert_after = np.array([ply_of_g[g] for g in extra_rows])
    # new index of old vertex i = i + number of inserted vertices placed before it
    shift = np.searchsorted(insert_after, np.arange(n), side="left")
    new_old = np.arange(n) + shift
    new_extra = insert_after + np.arange(1, len(extra_rows) + 1)
    m = n + len(extra_rows)
    o2 = np.empty(m, ply_orig.dtype); p2 = np.empty(m, ply_panel.dtype); l2 = np.empty((m, 2))
    o2[new_old], p2[new_old], l2[new_old] = ply_orig, ply_panel, ply_local
    o2[new_extra] = ply_orig[insert_after]
    p2[new_extra] = ply_panel[insert_after]
    l2[new_extra] = local[extra_rows]
    g_to_new = new_old[ply_of_g].copy()
    for g, v in zip(extra_rows, new_extra):
        g_to_new[g] = v
    return o2, p2, l2, g_to_new[faces_g], g_to_new


def _pack_uv(local: np.ndarray, panel: np.ndarray, n_panels: int) -> np.ndarray:
    """Shelf-pack the panels' 2D boxes (cm) and scale them all by one factor into [0, 1]²."""
    lo = np.array([local[panel == p].min(axis=0) for p in range(n_panels)])
    hi = np.array([local[panel == p].max(axis=0) for p in range(n_panels)])
    size = hi - lo + UV_MARGIN_CM
    width = max(float(np.sqrt(np.sum(size[:, 0] * size[:, 1])) * 1.2), float(size[:, 0].max()))
    order = np.argsort(-size[:, 1], kind="stable")
    origin = np.zeros((n_panels, 2))
    x = y = shelf = 0.0
    for p in order:
        if x + size[p, 0] > width and x > 0:
            x, y, shelf = 0.0, y + shelf, 0.0
        origin[p] = (x, y)
        x += size[p, 0]
        shelf = max(shelf, size[p, 1])
    extent = max(width, y + shelf)
    shift = origin - lo + UV_MARGIN_CM / 2.0
    return (local + shift[panel]) / extent
