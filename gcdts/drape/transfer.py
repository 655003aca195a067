"""Carry a drape from one box mesh of a pattern to another (coarse → fine), through the panels.

Two box meshes of the same pattern triangulate the same flat panels at different spacings. A
vertex of the fine mesh has panel-local 2D coordinates; the coarse triangle of the same panel
that contains them (or the nearest one, for boundary points just outside a coarse polygon's
chords) gives barycentric weights, and the weights applied to the coarse triangle's draped 3D
corners give the fine vertex's draped position. A welded (original) vertex with copies on
several panels gets the mean of its copies' positions, so seams stay closed.

Pure numpy/scipy; units of the inputs (cm in the pipeline).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from gcdts.drape.boxmesh import BoxMesh

CANDIDATES = 12      # nearest coarse triangles (by centroid) tried per fine vertex


def _barycentric(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """[..., 3] barycentric coordinates of 2D points ``p`` in triangles (a, b, c)."""
    v0, v1, v2 = b - a, c - a, p - a
    d00 = np.sum(v0 * v0, -1); d01 = np.sum(v0 * v1, -1); d11 = np.sum(v1 * v1, -1)
    d20 = np.sum(v2 * v0, -1); d21 = np.sum(v2 * v1, -1)
    den = d00 * d11 - d01 * d01
    den = np.where(np.abs(den) < 1e-20, 1e-20, den)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return np.stack([1.0 - v - w, v, w], axis=-1)


def locate(points: np.ndarray, tri_points: np.ndarray, triangles: np.ndarray):
    """For 2D ``points`` [M, 2], the containing (else best) triangle of ``triangles`` [T, 3]
    over ``tri_points`` [P, 2]: returns (triangle index [M], barycentric weights [M, 3]); points
    outside every candidate get the least-outside triangle with weights clamped to ≥ 0."""
    a, b, c = (tri_points[triangles[:, i]] for i in range(3))
    k = min(CANDIDATES, len(triangles))
    _, cand = cKDTree((a + b + c) / 3.0).query(points, k=k)
    cand = np.asarray(cand).reshape(len(points), k)
    bary = _barycentric(points[:, None, :], a[cand], b[cand], c[cand])      # [M, k, 3]
    best = np.argmax(bary.min(axis=-1), axis=1)
    rows = np.arange(len(points))
    tri = cand[rows, best]
    w = np.clip(bary[rows, best], 0.0, None)
    w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-12)
    return tri, w


def transfer_positions(coarse: BoxMesh, coarse_ply_positions: np.ndarray,
                       fine: BoxMesh) -> np.ndarray:
    """[n_fine_orig, 3] welded positions of ``fine`` taken from the drape of ``coarse``
    (``coarse_ply_positions`` [N_coarse, 3], PLY order). Both must be box meshes of patterns with
    the same panels (the same pattern at two spacings)."""
    if list(coarse.panel_names) != list(fine.panel_names):
        raise ValueError("coarse and fine box meshes have different panels")
    x = np.asarray(coarse_ply_positions, np.float64)
    out = np.zeros((len(fine.orig_id), 3))
    face_panel = coarse.vertex_panel[coarse.faces[:, 0]]
    for p in range(len(fine.panel_names)):
        fv = np.flatnonzero(fine.vertex_panel == p)
        if not len(fv):
            continue
        cf = coarse.faces[face_panel == p]
        if not len(cf):
            raise ValueError(f"panel {fine.panel_names[p]!r} has no coarse triangles")
        tri, w = locate(fine.uv2d[fv], coarse.uv2d, cf)
        corners = x[cf[tri]]                                   # [M, 3, 3]
        out[fv] = np.einsum("mk,mkc->mc", w, corners)
    n = fine.n_orig
    welded = np.zeros((n, 3))
    np.add.at(welded, fine.orig_id, out)
    welded /= np.bincount(fine.orig_id, minlength=n)[:, None]
    return welded
