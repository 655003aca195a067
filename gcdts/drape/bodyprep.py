"""Body preparation for draping: Laplacian smoothing (the thinner body a drape starts on)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def smooth_body(vertices: np.ndarray, faces: np.ndarray, iterations: int = 200,
                weight: float = 0.5) -> np.ndarray:
    """Uniform-Laplacian smoothing ``iterations`` times (``x ← (1−w)x + w·mean(neighbours)``).

    Shrinks limbs and torso toward their medial axes (200 iterations thin a GCD body's legs to
    ~60% of their width) while keeping the topology, so vertex ``i`` of the result can be
    interpolated back to vertex ``i`` of the body. ``vertices`` [B, 3] any unit → [B, 3].
    """
    if iterations <= 0:
        return np.array(vertices, np.float64)
    n = len(vertices)
    f = np.asarray(faces, np.int64)
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    adj = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
    adj.data[:] = 1.0
    deg = np.asarray(adj.sum(axis=1)).ravel()
    walk = sp.diags(1.0 / np.maximum(deg, 1.0)) @ adj
    x = np.array(vertices, np.float64)
    for _ in range(iterations):
        x = (1.0 - weight) * x + weight * (walk @ x)
    return x


def estimate_waist_level(vertices: np.ndarray, lo: float = 0.55, hi: float = 0.72,
                         step_cm: float = 0.5) -> float:
    """Height (same unit as ``vertices``, y up, feet at the minimum) of the natural waist: the
    narrowest horizontal section of the torso between ``lo`` and ``hi`` of the body height.
    Used when a body has no measurements (GarmentCode's ``_waist_level``); on the 5 GCD sample
    bodies it lies 1.7-4.5 cm above their measured ``_waist_level``. Arms are excluded by keeping
    points within 11% of the height from the torso axis."""
    from scipy.spatial import ConvexHull

    v = np.asarray(vertices, np.float64)
    y0, y1 = float(v[:, 1].min()), float(v[:, 1].max())
    h = y1 - y0
    scale = 100.0 if h < 10 else 1.0            # metres or cm
    band = step_cm / scale
    cx = float(np.median(v[(v[:, 1] > y0 + lo * h) & (v[:, 1] < y0 + hi * h), 0]))
    half = 0.11 * h                              # torso half-width bound (arms lie beyond)
    best, best_y = np.inf, y0 + 0.62 * h
    for y in np.arange(y0 + lo * h, y0 + hi * h, band):
        m = (np.abs(v[:, 1] - y) < band) & (np.abs(v[:, 0] - cx) < half)
        if m.sum() < 8:
            continue
        try:
            per = ConvexHull(v[m][:, [0, 2]]).area
        except Exception:       # noqa: BLE001 - degenerate slice
            continue
        if per < best:
            best, best_y = per, float(y)
    return best_y


def is_closed_surface(faces: np.ndarray) -> bool:
    """True when the triangles ``faces`` [G, 3] form closed, consistently oriented surfaces:
    every directed edge occurs exactly once and its reverse exactly once (no boundary, no
    non-manifold edge, no flipped face). Only then does the body have an inside in which the
    signed distance is continuous (the drape's distance bounds rely on it)."""
    f = np.asarray(faces, np.int64)
    if f.ndim != 2 or f.shape[1] != 3 or not len(f):
        return False
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = int(f.max()) + 1
    fwd = e[:, 0] * n + e[:, 1]
    rev = e[:, 1] * n + e[:, 0]
    uniq, counts = np.unique(fwd, return_counts=True)
    if np.any(counts != 1):
        return False
    return bool(np.all(np.isin(rev, uniq, assume_unique=False)))
