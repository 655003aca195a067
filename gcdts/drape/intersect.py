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
pair is missed. Pure numpy/scipy, lengths in
any unit (the tests use cm).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

EPS = 1e-9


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
    tol = 1e-7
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
                   body_faces: np.ndarray) -> int:
    """Cloth edges (of the welded garment ``vertices``/``faces``) that cross the body surface."""
    v = np.asarray(vertices, np.float64)
    e = unique_edges(np.asarray(faces, np.int64))
    ei, _ = _hits(v, e, np.asarray(body_vertices, np.float64), np.asarray(body_faces, np.int64),
                  exclude_shared=False)
    return int(len(np.unique(ei)))


def self_crossings(vertices: np.ndarray, faces: np.ndarray) -> int:
    """(edge, triangle) pairs of the welded garment that cross, neither touching the other."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    ei, _ = _hits(v, unique_edges(f), v, f, exclude_shared=True)
    return int(len(ei))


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
