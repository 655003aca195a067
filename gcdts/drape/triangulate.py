"""Triangulating one flat panel at a target edge length (cm), with permissive-licence tools only.

Method (a conforming Delaunay triangulation, our own code on top of scipy's Qhull, BSD):

1. the caller gives the closed boundary polyline (points on the spec curves at ~``spacing``);
2. interior points on a hexagonal lattice of pitch ``spacing``, kept only when inside the outline
   and at least ``clearance·spacing`` from it (so no interior point encroaches on a boundary
   segment's diametral circle: every boundary segment is then a Gabriel edge, hence Delaunay);
3. ``scipy.spatial.Delaunay`` of boundary + interior points; triangles outside the outline are
   dropped (centroid test, exact once every boundary segment is a triangulation edge);
4. boundary segments still missing (only near sharp concave corners or narrow necks, where other
   *boundary* points encroach) are returned to the caller, which splits them on both sides of
   their seam and calls again. Shewchuk's ``triangle``, gmsh and CGAL are not used (not
   permissive).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay, cKDTree


@dataclass
class PanelMesh:
    """``points`` [N, 2] cm (the first B are the boundary, in loop order), ``triangles`` [T, 3]
    wound like the boundary loop (same sign of area), ``missing`` [M] indices i of boundary
    segments (i, i+1 mod B) that are not triangulation edges (empty on success)."""

    points: np.ndarray
    triangles: np.ndarray
    missing: np.ndarray


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd test of ``points`` [N, 2] against a closed polygon [B, 2] → bool [N]."""
    inside = np.zeros(len(points), bool)
    x, y = points[:, 0], points[:, 1]
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    chunk = max(1, 4_000_000 // max(len(a), 1))
    for i0 in range(0, len(points), chunk):
        px, py = x[i0:i0 + chunk, None], y[i0:i0 + chunk, None]
        cond = (a[None, :, 1] > py) != (b[None, :, 1] > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xi = a[None, :, 0] + (py - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
                b[None, :, 1] - a[None, :, 1])
        inside[i0:i0 + chunk] = (np.sum(cond & (px < xi), axis=1) % 2) == 1
    return inside


def segment_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Distance of ``points`` [N, 2] to the closed polyline ``polygon`` [B, 2] → [N]."""
    a = polygon
    d = np.roll(polygon, -1, axis=0) - a
    l2 = np.maximum(np.sum(d * d, axis=1), 1e-300)
    out = np.full(len(points), np.inf)
    chunk = max(1, 2_000_000 // max(len(a), 1))
    for i0 in range(0, len(points), chunk):
        p = points[i0:i0 + chunk]
        w = np.clip(np.einsum("nbk,bk->nb", p[:, None] - a[None], d) / l2, 0.0, 1.0)
        q = a[None] + w[..., None] * d[None]
        out[i0:i0 + chunk] = np.min(np.linalg.norm(p[:, None] - q, axis=-1), axis=1)
    return out


def hex_lattice(lo: np.ndarray, hi: np.ndarray, spacing: float) -> np.ndarray:
    """Points of a hexagonal lattice of pitch ``spacing`` covering the box [lo, hi] → [N, 2]."""
    dy = spacing * np.sqrt(3.0) / 2.0
    ys = np.arange(lo[1], hi[1] + dy, dy)
    xs = np.arange(lo[0] - spacing, hi[0] + spacing, spacing)
    gx, gy = np.meshgrid(xs, ys)
    gx = gx + (np.arange(len(ys)) % 2)[:, None] * (spacing / 2.0)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def triangulate_panel(boundary: np.ndarray, spacing: float = 1.0,
                      clearance: float = 0.6, min_interior: int = 0) -> PanelMesh:
    """Triangulate the polygon ``boundary`` [B, 2] (closed loop, no repeated last point) with
    interior points ~``spacing`` cm apart. See the module docstring. ``min_interior`` 1: a
    panel too narrow for any lattice point gets one interior point all the same, the point of a
    finer lattice farthest from the outline (a box mesh panel whose every edge is sewn needs a
    vertex of its own: GCD's format names a panel's UV island by its non-stitch vertices)."""
    boundary = np.asarray(boundary, float)
    nb = len(boundary)
    lo, hi = boundary.min(axis=0), boundary.max(axis=0)
    # Offset the lattice by a fraction of the pitch so lattice rows never run exactly along
    # axis-aligned straight edges (cocircular ties slow Qhull down and make slivers).
    lattice = hex_lattice(lo + 0.31 * spacing, hi, spacing)
    keep = points_in_polygon(lattice, boundary)
    lattice = lattice[keep]
    if len(lattice):
        lattice = lattice[segment_distance(lattice, boundary) >= clearance * spacing]
    if len(lattice) < min_interior:
        fine = hex_lattice(lo, hi, spacing / 8.0)
        fine = fine[points_in_polygon(fine, boundary)]
        if len(fine):
            lattice = fine[[int(np.argmax(segment_distance(fine, boundary)))]]
    pts = np.concatenate([boundary, lattice]) if len(lattice) else boundary.copy()
    tri = Delaunay(pts).simplices.astype(np.int64)
    cent = pts[tri].mean(axis=1)
    tri = tri[points_in_polygon(cent, boundary)]
    # Wind every triangle like the boundary loop.
    area_loop = _signed_area(boundary)
    p = pts[tri]
    cross = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
             - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    flip = (cross > 0) != (area_loop > 0)
    tri[flip] = tri[flip][:, [0, 2, 1]]
    tri = tri[np.abs(cross) > 1e-12 * spacing * spacing]
    # Which boundary segments are triangulation edges?
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    e = e[(e[:, 0] < nb) & (e[:, 1] < nb)]
    have = set(map(tuple, np.sort(e, axis=1).tolist()))
    seg = np.stack([np.arange(nb), (np.arange(nb) + 1) % nb], axis=1)
    missing = np.array([i for i, (a, b) in enumerate(seg) if (min(a, b), max(a, b)) not in have], int)
    return PanelMesh(pts, tri, missing)


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def nearest_spacing(points: np.ndarray) -> float:
    """Median nearest-neighbour distance of a point set (for reports)."""
    if len(points) < 2:
        return 0.0
    d, _ = cKDTree(points).query(points, k=2)
    return float(np.median(d[:, 1]))
