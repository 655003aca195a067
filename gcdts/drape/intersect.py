"""Intersections of a draped garment with the body and with itself, counted GarmentCodeData's way.

GCD's acceptance rule (../shared/docs/DRAPING.md) counts, on the final mesh, the cloth edges
that cross the body's surface (body–cloth) and the cloth edges that cross the cloth's own
triangles (self). We count the same things exactly, on the welded garment (the copies of a
stitched vertex made one, so two panels meeting at a seam share their vertices and do not count
as crossing each other):

- ``body_crossings``: cloth edges that cross at least one body triangle;
- ``self_crossings``: (edge, triangle) pairs of the cloth that cross, the edge not being a side
  of or touching a vertex of the triangle (a fold through the cloth counts once per edge of one
  sheet that pierces the other).

An edge crosses a triangle when the segment meets the triangle's interior (Möller–Trumbore
with the segment parameter in [0, 1]); touching and coplanar contacts do not count. Broad phase:
k-d trees over edge midpoints and triangle centroids paired within the largest edge half
length plus the largest triangle radius, then each pair's own bounding balls, so no crossing
pair is missed (``method="numpy"``, pure numpy/scipy). The default, ``method="warp"``, pairs each
edge's box with the triangles' boxes on Warp's BVH (float32 boxes rounded outward, so again no
crossing pair is missed) and runs the same float64 test in a kernel: the same counts (tested on
GCD's sims and on drapes with thousands of crossings) at a fraction of the time. Lengths in any
unit (the tests use cm).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

EPS = 1e-9
TOL = 1e-7      # barycentric / segment-parameter margin: touching does not count


def unique_edges(faces: np.ndarray) -> np.ndarray:
    """Undirected edges of a triangle mesh, each once, as [E, 2] (smaller index first)."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e.sort(axis=1)
    return np.unique(e, axis=0)


def segment_triangle_hits(q0, q1, a, b, c) -> np.ndarray:
    """Row-wise: does segment q0→q1 cross triangle abc's interior? All [N, 3] → bool [N]."""
    d = q1 - q0
    e1 = b - a
    e2 = c - a
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) * np.linalg.norm(d, axis=1)
    ok = np.abs(det) > EPS * np.maximum(scale, 1e-30)      # not parallel / coplanar
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = q0 - a
    u = np.einsum("ij,ij->i", s, p) * inv
    qv = np.cross(s, e1)
    v = np.einsum("ij,ij->i", d, qv) * inv
    t = np.einsum("ij,ij->i", e2, qv) * inv
    tol = TOL
    return ok & (u > tol) & (v > tol) & (u + v < 1.0 - tol) & (t > tol) & (t < 1.0 - tol)


def _candidates(vertices, edges, tri_v, tri_f):
    """(edge index, triangle index) pairs whose bounding balls overlap."""
    cen = tri_v[tri_f].mean(axis=1)
    rad = np.linalg.norm(tri_v[tri_f] - cen[:, None], axis=2).max(axis=1)
    mid = 0.5 * (vertices[edges[:, 0]] + vertices[edges[:, 1]])
    half = 0.5 * np.linalg.norm(vertices[edges[:, 1]] - vertices[edges[:, 0]], axis=1)
    if not len(rad) or not len(half):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    # triangles grouped by size (powers of two of their radius), so a few big ones (a body's
    # soles, a coarse panel) do not widen every query
    mid_tree = cKDTree(mid)
    level = np.floor(np.log2(np.maximum(rad, 1e-12))).astype(np.int64)
    ei, ti = [], []
    for lv in np.unique(level):
        sel = np.flatnonzero(level == lv)
        r = float(half.max() + rad[sel].max()) + 1e-9
        pairs = mid_tree.sparse_distance_matrix(cKDTree(cen[sel]), r, output_type="ndarray")
        ei.append(pairs["i"].astype(np.int64))
        ti.append(sel[pairs["j"].astype(np.int64)])
    ei, ti = np.concatenate(ei), np.concatenate(ti)
    # exact ball test per pair (the query radius used the largest triangle)
    keep = np.linalg.norm(mid[ei] - cen[ti], axis=1) <= half[ei] + rad[ti] + 1e-9
    return ei[keep], ti[keep]


def _hits(vertices, edges, tri_v, tri_f, exclude_shared: bool):
    ei, ti = _candidates(vertices, edges, tri_v, tri_f)
    if exclude_shared:
        f = tri_f[ti]
        shared = np.zeros(len(ei), bool)
        for k in range(2):
            shared |= (f == edges[ei, k][:, None]).any(axis=1)
        ei, ti = ei[~shared], ti[~shared]
    parts = []
    for s in range(0, len(ei), 200000):
        e, t = ei[s:s + 200000], ti[s:s + 200000]
        f = tri_f[t]
        parts.append(segment_triangle_hits(vertices[edges[e, 0]], vertices[edges[e, 1]],
                                           tri_v[f[:, 0]], tri_v[f[:, 1]], tri_v[f[:, 2]]))
    hit = np.concatenate(parts) if parts else np.zeros(0, bool)
    return ei[hit], ti[hit]


def body_crossings(vertices: np.ndarray, faces: np.ndarray, body_vertices: np.ndarray,
                   body_faces: np.ndarray, *, method: str = "warp") -> int:
    """Cloth edges (of the welded garment ``vertices``/``faces``) that cross the body surface.
    ``method``: "warp" (a BVH of the triangles, the default) or "numpy" (k-d tree pairs): the
    same count."""
    v = np.asarray(vertices, np.float64)
    e = unique_edges(np.asarray(faces, np.int64))
    bv, bf = np.asarray(body_vertices, np.float64), np.asarray(body_faces, np.int64)
    if _method(method) == "warp":
        return int(np.count_nonzero(_edge_hit_counts_warp(v, e, bv, bf, exclude_shared=False)))
    ei, _ = _hits(v, e, bv, bf, exclude_shared=False)
    return int(len(np.unique(ei)))


def self_crossings(vertices: np.ndarray, faces: np.ndarray, *, method: str = "warp") -> int:
    """(edge, triangle) pairs of the welded garment that cross, neither touching the other.
    ``method``: as :func:`body_crossings`."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    if _method(method) == "warp":
        return int(_edge_hit_counts_warp(v, unique_edges(f), v, f, exclude_shared=True).sum())
    ei, _ = _hits(v, unique_edges(f), v, f, exclude_shared=True)
    return int(len(ei))


def _method(method: str) -> str:
    if method not in ("warp", "numpy"):
        raise ValueError(f"unknown crossing-count method {method!r} (warp or numpy)")
    return method


def weld(vertices: np.ndarray, faces: np.ndarray, orig_id: np.ndarray):
    """PLY-order arrays (UV copies of a vertex share an ``orig_id``) → the welded mesh: one
    vertex per original id (its first copy's position), faces re-indexed, degenerate faces
    (two corners welded together) dropped."""
    orig_id = np.asarray(orig_id, np.int64)
    n = int(orig_id.max()) + 1
    first = np.full(n, -1, np.int64)
    first[orig_id[::-1]] = np.arange(len(orig_id))[::-1]
    present = first >= 0
    remap = np.cumsum(present) - 1
    v = np.asarray(vertices, np.float64)[first[present]]
    f = remap[orig_id[np.asarray(faces, np.int64)]]
    good = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])
    return v, f[good]


# --- the same count on Warp's BVH (the default; on the 99 drapes of a 100-design run 0.35x the
# k-d tree pairs' seconds per garment, median, and 0.22x in all: docs/benchmarks.md) ---------
_KERNEL = None


def _warp_kernel():
    """The edge-triangle crossing kernel (compiled once into Warp's kernel cache)."""
    global _KERNEL
    if _KERNEL is None:
        from gcdts.drape.warp_setup import quiet_warp
        wp = quiet_warp()

        @wp.kernel
        def edge_hits(bvh: wp.uint64, ev: wp.array(dtype=wp.vec3d), edges: wp.array(dtype=wp.vec2i),
                      tv: wp.array(dtype=wp.vec3d), tf: wp.array(dtype=wp.vec3i),
                      lo: wp.array(dtype=wp.vec3), hi: wp.array(dtype=wp.vec3),
                      exclude_shared: int, eps: wp.float64, tol: wp.float64,
                      count: wp.array(dtype=int)):
            # how many triangles the segment of edge i crosses: segment_triangle_hits, in float64,
            # for every triangle whose (outward-rounded float32) box meets the edge's box
            i = wp.tid()
            e = edges[i]
            q0 = ev[e[0]]
            q1 = ev[e[1]]
            d = q1 - q0
            one = wp.float64(1.0)
            n = int(0)
            query = wp.bvh_query_aabb(bvh, lo[i], hi[i])
            t_id = int(0)
            while wp.bvh_query_next(query, t_id):
                f = tf[t_id]
                if exclude_shared != 0:
                    if f[0] == e[0] or f[1] == e[0] or f[2] == e[0]:
                        continue
                    if f[0] == e[1] or f[1] == e[1] or f[2] == e[1]:
                        continue
                a = tv[f[0]]
                e1 = tv[f[1]] - a
                e2 = tv[f[2]] - a
                p = wp.cross(d, e2)
                det = wp.dot(e1, p)
                scale = wp.length(e1) * wp.length(e2) * wp.length(d)
                if not (wp.abs(det) > eps * wp.max(scale, wp.float64(1e-30))):
                    continue
                inv = one / det
                s = q0 - a
                u = wp.dot(s, p) * inv
                qv = wp.cross(s, e1)
                v = wp.dot(d, qv) * inv
                t = wp.dot(e2, qv) * inv
                if u > tol and v > tol and u + v < one - tol and t > tol and t < one - tol:
                    n += 1
            count[i] = n

        _KERNEL = (wp, edge_hits)
    return _KERNEL


def _boxes32(lo: np.ndarray, hi: np.ndarray):
    """float64 boxes → float32 boxes that contain them (rounded outward, then a hair wider)."""
    pad = 1e-6 * max(1.0, float(np.abs(np.concatenate([lo, hi])).max(initial=0.0)))
    lo32 = np.nextafter((lo - pad).astype(np.float32), np.float32(-np.inf))
    hi32 = np.nextafter((hi + pad).astype(np.float32), np.float32(np.inf))
    return lo32, hi32


def _edge_hit_counts_warp(vertices, edges, tri_v, tri_f, exclude_shared: bool) -> np.ndarray:
    """Per edge, the triangles its segment crosses (as ``_hits``, on a BVH of the triangles)."""
    if not len(edges) or not len(tri_f):
        return np.zeros(len(edges), np.int64)
    wp, kernel = _warp_kernel()
    device = "cpu"
    tri = tri_v[tri_f]
    t_lo, t_hi = _boxes32(tri.min(axis=1), tri.max(axis=1))
    seg = vertices[edges]
    e_lo, e_hi = _boxes32(seg.min(axis=1), seg.max(axis=1))
    bvh = wp.Bvh(wp.array(t_lo, dtype=wp.vec3, device=device),
                 wp.array(t_hi, dtype=wp.vec3, device=device))
    count = wp.zeros(len(edges), dtype=int, device=device)
    wp.launch(kernel, len(edges), [
        bvh.id, wp.array(vertices, dtype=wp.vec3d, device=device),
        wp.array(edges.astype(np.int32), dtype=wp.vec2i, device=device),
        wp.array(tri_v, dtype=wp.vec3d, device=device),
        wp.array(tri_f.astype(np.int32), dtype=wp.vec3i, device=device),
        wp.array(e_lo, dtype=wp.vec3, device=device), wp.array(e_hi, dtype=wp.vec3, device=device),
        1 if exclude_shared else 0, wp.float64(EPS), wp.float64(TOL), count], device=device)
    return count.numpy().astype(np.int64)
