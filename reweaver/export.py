"""A reconstructed ``Garment`` → a GarmentCode sewing-pattern specification (JSON dict).

Input: a :class:`reweaver.structures.Garment` (prediction after refinement, or ground truth) in
ReWeaver's frames plus its 3D normalisation (``center`` (3,) metres, ``scale`` metres per
unit-ball unit). Output: a GarmentCode specification (``docs/GCD_FORMAT.md`` §1, cm, degrees,
relative curvature) that :func:`gcdts.pattern.pattern_from_dict` loads and ``check_pattern``
accepts. What each part comes from:

- **Outline.** Panel k in cm is ``edges × scale × 100`` (its normalised frame scaled; centre 0).
  A vertex sits at every joint (the mean of edge k's end and edge k+1's start). Every edge is
  fitted with the simplest of straight (0 parameters) < circle (1) < quadratic Bézier (2) <
  cubic Bézier (4) whose symmetric max deviation (Hausdorff, cm) from the edge's points is
  within ``tolerance`` (default 0.2 cm, about GCD's meshing accuracy); when none is, the best
  one. Deviations are measured on the curve as gcdts itself samples it from the encoding.
- **Placement.** A rigid fit (proper rotation, no scaling) of the panel's 2D edge points (z = 0,
  cm) to the 3D curve points of each edge's curve (world cm: unit ball × scale + center, × 100),
  both resampled to 50 points by arc length, weighted by edge length. Each edge's direction along
  its curve comes from the loop: consecutive edges meet, so their curves share an end (a
  two-state dynamic programme over the loop); the loop's two consistent choices (all directions
  vs all flipped: tied for 2-edge panels) are decided by the fit residual. The panel's plane
  faces the *vector area* of its 3D boundary loop (the mean normal of the draped patch,
  oriented by the loop's traversal), so ``R·[0, 0, sign(area)]`` is that direction; the in-plane
  rotation and the translation are a 2D Procrustes fit of the targets projected on that plane
  (an unconstrained 3D Kabsch fit of a flat panel to a strongly curved one tilted GCD's
  circle-skirt tiers by 90–125° and turned their right side in). Patch points are not fitted
  (they have no 2D correspondence); with ``clearance`` the panel is moved along its outward
  normal until the 98th percentile of its 3D targets (curve and patch points) lies
  ``clearance`` cm behind its plane, so flat panels do not cut through the body they wrapped
  (GarmentCode's own placements sit outside the body).
- **Winding.** Outward normal ``R·[0, 0, sign(area)]`` must face away from the body. A panel is
  turned over by reversing its loop (same shape and placement; mirroring x would flip the fit
  with it and change nothing). Evidence: (a) the normal vs the horizontal direction from the
  garment's vertical axis (through ``center``) to the panel's patch centroid (weight |cos|);
  (b) seams: the patch points near a seam show whether the two panels continue each other (a
  plain seam: default stitch wanted) or lie folded on each other (``right_wrong`` wanted),
  weight ``SEAM_WEIGHT``·|cos| — sleeves and cuffs, nearly parallel to the axis, take their side
  from the bodice through the armhole. Decisions are made strongest evidence first (a maximum
  spanning tree from a "ground" node).
- **Stitches.** Edges grouped by curve: two edges → one stitch (one panel: a dart), the pairing
  from the final edge directions along the curve: opposite → default (t ↔ 1 − t), same →
  ``right_wrong`` (t ↔ t); side a runs along the curve. One edge → no stitch. More → a warning.
  The pairing always matches the 3D geometry; reversing a loop flips the flag of each of its
  stitches (it changes which side of the fabric faces out, not which points meet).

The spec carries a ``reweaver_export`` block (tolerance, per-panel residuals, fit kinds,
reversal and the source edge of every exported edge); GarmentCode and gcdts ignore it.
"""

from __future__ import annotations

import copy
import heapq
import json
import os
from pathlib import Path

import numpy as np

from reweaver.errors import ReweaverError
from reweaver.structures import Garment, Panel

DEFAULT_TOLERANCE_CM = 0.2
DEFAULT_CLEARANCE_CM = 1.0
N_CORR = 50                 # correspondences per edge in the rigid fit
SEAM_WEIGHT = 0.5           # seam evidence vs axis evidence in the winding decision
MAX_JOINT_GAP_CM = 1.0      # loops must close (refined predictions close exactly)
KINDS = ("straight", "circle", "quadratic", "cubic")   # simplest first


# --------------------------------------------------------------------------- small geometry

def _resample(poly: np.ndarray, m: int) -> np.ndarray:
    """Polyline [n, d] → [m, d] points uniform in arc length (endpoints kept)."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 0:
        return np.repeat(poly[:1], m, axis=0)
    s = np.linspace(0.0, cum[-1], m)
    return np.stack([np.interp(s, cum, poly[:, i]) for i in range(poly.shape[1])], axis=1)


def euler_xyz_deg(r: np.ndarray) -> np.ndarray:
    """Rotation matrix → GarmentCode Euler angles [ax, ay, az] (degrees) with R = Rz·Ry·Rx
    (``gcdts.pattern.placement.rotation_matrix``). At gimbal lock (ay = ±90°) az is set to 0."""
    sy = float(np.clip(-r[2, 0], -1.0, 1.0))
    ay = np.arcsin(sy)
    if np.sqrt(r[2, 1] ** 2 + r[2, 2] ** 2) > 1e-9:
        ax, az = np.arctan2(r[2, 1], r[2, 2]), np.arctan2(r[1, 0], r[0, 0])
    else:
        ax, az = np.arctan2(-r[1, 2], r[1, 1]), 0.0
    return np.degrees([ax, ay, az])


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _to_relative(p: np.ndarray, s: np.ndarray, e: np.ndarray) -> list[float]:
    """Absolute control point → GarmentCode relative coords: P = S + c0·e + c1·e⊥."""
    ev = e - s
    l2 = float(ev @ ev)
    d = p - s
    return [float(d @ ev) / l2, float(d @ np.array([-ev[1], ev[0]])) / l2]


# --------------------------------------------------------------------------- edge fitting

def _bernstein(deg: int, t: np.ndarray) -> np.ndarray:
    from math import comb
    return np.stack([comb(deg, i) * t ** i * (1 - t) ** (deg - i) for i in range(deg + 1)], 1)


def _project(ctrl: np.ndarray, pts: np.ndarray, t: np.ndarray | None = None, steps: int = 4):
    """Bézier ``ctrl`` [d + 1, 2], points [n, 2] → parameters [n] of their closest curve points
    (from ``t``, else a 201-sample search, then Newton steps) and those curve points [n, 2]."""
    deg = len(ctrl) - 1
    if t is None:
        grid = np.linspace(0.0, 1.0, 201)
        dense = _bernstein(deg, grid) @ ctrl
        t = grid[np.argmin(np.linalg.norm(pts[:, None] - dense[None], axis=2), axis=1)]
    for _ in range(steps):
        c = _bernstein(deg, t) @ ctrl
        d1 = deg * _bernstein(deg - 1, t) @ np.diff(ctrl, axis=0)
        d2 = (deg * (deg - 1) * _bernstein(deg - 2, t) @ np.diff(ctrl, 2, axis=0)
              if deg > 1 else np.zeros_like(c))
        diff = c - pts
        den = np.sum(d1 * d1, axis=1) + np.sum(diff * d2, axis=1)
        ok = den > 1e-12
        t = np.clip(t - np.where(ok, np.sum(diff * d1, axis=1) / np.where(ok, den, 1.0), 0.0),
                    0.0, 1.0)
    return t, _bernstein(deg, t) @ ctrl


def _fit_bezier(pts: np.ndarray, deg: int, iters: int = 10) -> np.ndarray:
    """Bézier of degree ``deg`` with fixed endpoints pts[0], pts[-1] fitted to the points →
    control points [deg + 1, 2]: least squares with alternating re-parameterisation, then
    Levenberg–Marquardt on the orthogonal distances (the alternation alone
    converges slowly along the curve's tangent: up to 0.1 cm off on GCD's quadratics)."""
    from scipy.optimize import least_squares
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    t = d / d[-1]
    s, e = pts[0], pts[-1]
    for _ in range(iters):
        b = _bernstein(deg, t)
        inner = np.linalg.lstsq(b[:, 1:-1], pts - b[:, :1] * s - b[:, -1:] * e, rcond=None)[0]
        t, _ = _project(np.vstack([s, inner, e]), pts, t, steps=1)
        t[0], t[-1] = 0.0, 1.0
    if 2 * len(pts) >= inner.size:
        def res(x):
            return (_project(np.vstack([s, x.reshape(-1, 2), e]), pts)[1] - pts).ravel()
        inner = least_squares(res, inner.ravel(), method="lm", xtol=1e-10, ftol=1e-12,
                              max_nfev=400).x.reshape(-1, 2)
    return np.vstack([s, inner, e])


def _fit_circle(pts: np.ndarray):
    """Circle through both endpoints fitted to the points → (radius, large_arc, right) or None."""
    s, e = pts[0], pts[-1]
    chord = e - s
    nrm = np.array([-chord[1], chord[0]]) / np.linalg.norm(chord)
    mid = (s + e) / 2.0
    x = pts[1:-1]
    a = 2.0 * (x - s) @ nrm                      # |x−C|² = |S−C|², C = mid + λ·nrm
    b = np.sum(x * x, 1) - s @ s - 2.0 * (x - s) @ mid
    if a @ a < 1e-18:
        return None
    lam = float(a @ b / (a @ a))
    c = mid + lam * nrm
    r = float(np.linalg.norm(s - c))
    if not np.isfinite(r) or r > 1e5 * np.linalg.norm(chord):
        return None
    ang = np.unwrap(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]))
    sweep = ang[-1] - ang[0]
    return [max(r, np.linalg.norm(chord) / 2.0), bool(abs(sweep) > np.pi), bool(sweep > 0)]


def _edge_params(kind: str, pts: np.ndarray):
    s, e = pts[0], pts[-1]
    if kind == "straight":
        return []
    if kind == "circle":
        return _fit_circle(pts)
    ctrl = _fit_bezier(pts, 2 if kind == "quadratic" else 3)
    return [_to_relative(p, s, e) for p in ctrl[1:-1]]


def edge_deviation(kind: str, params, pts: np.ndarray, n: int = 200) -> float:
    """Symmetric max distance (cm) between the points [n, 2] (start pts[0], end pts[-1]) and the
    edge ``kind``/``params`` as gcdts samples it."""
    from gcdts.pattern.curves import KIND_CODE, edge_batch, project_to_polyline
    c1, c2, rad, large, right = np.zeros((1, 2)), np.zeros((1, 2)), [0.0], [False], [False]
    if kind in ("quadratic", "cubic"):
        c1 = np.asarray([params[0]], float)
        c2 = np.asarray([params[-1]], float)
    elif kind == "circle":
        rad, large, right = [params[0]], [params[1]], [params[2]]
    batch = edge_batch(pts[:1], pts[-1:], [KIND_CODE[kind]], c1, c2, np.asarray(rad),
                       np.asarray(large), np.asarray(right))
    curve = batch.sample(n)[0]
    d1, _ = project_to_polyline(pts, curve)
    d2, _ = project_to_polyline(curve, pts)
    return float(max(d1.max(), d2.max()))


# fit_edge's results by (points, tolerance): the fit is deterministic, and a prediction exported
# again without a panel that could not be exported (reweaver.predict.export_dropping_bad_panels)
# refits every kept edge: a smoke-trained model's 3-garment demo spent minutes there
_FIT_CACHE: dict = {}
_FIT_CACHE_MAX = 4096


def fit_edge(pts: np.ndarray, tolerance: float = DEFAULT_TOLERANCE_CM):
    """Points [n, 2] cm (start → end) → (kind, params, deviation cm): the simplest kind within
    ``tolerance``, else the most accurate."""
    pts = np.ascontiguousarray(pts, np.float64)
    key = (pts.shape, pts.tobytes(), float(tolerance))
    hit = _FIT_CACHE.get(key)
    if hit is None:
        if len(_FIT_CACHE) >= _FIT_CACHE_MAX:
            _FIT_CACHE.clear()
        hit = _FIT_CACHE[key] = _fit_edge(pts, tolerance)
    kind, params, dev = hit
    return kind, copy.deepcopy(params), dev


def _fit_edge(pts: np.ndarray, tolerance: float):
    best = None
    for kind in KINDS:
        params = _edge_params(kind, pts)
        if params is None:
            continue
        dev = edge_deviation(kind, params, pts)
        if dev <= tolerance:
            return kind, params, dev
        if best is None or dev < best[2]:
            best = (kind, params, dev)
    return best


# --------------------------------------------------------------------------- placement

def _gap(ends: list, k: int, ok: int, ol: int) -> float:
    """3D distance between edge k's end and edge k+1's start for directions ok, ol (±1 along
    their curves; 0 where an edge has no curve)."""
    a, b = ends[k], ends[(k + 1) % len(ends)]
    if a is None or b is None:
        return 0.0
    return float(np.linalg.norm((a[1] if ok > 0 else a[0]) - (b[0] if ol > 0 else b[1])))


def _loop_cost(ends: list, o) -> float:
    return sum(_gap(ends, k, o[k], o[(k + 1) % len(ends)]) for k in range(len(ends)))


def _orient_by_corners(ends: list):
    """Per edge (start, end) of its 3D curve or None → directions [E] (+1 along the curve, −1
    against) minimising the loop's joint gaps (cyclic two-state Viterbi), and that cost."""
    best = (np.inf, None)
    for o0 in (1, -1):
        paths = {o0: (0.0, [o0])}
        for k in range(1, len(ends)):
            paths = {ol: min(((c + _gap(ends, k - 1, path[-1], ol), path + [ol])
                              for c, path in paths.values()), key=lambda x: x[0])
                     for ol in (1, -1)}
        for c, path in paths.values():
            total = c + _gap(ends, len(ends) - 1, path[-1], o0)
            if total < best[0]:
                best = (total, np.array(path))
    return best[1], best[0]


def _fit_facing(src2: np.ndarray, dst3: np.ndarray, w: np.ndarray, normal: np.ndarray):
    """Rigid fit ``dst ≈ R·[x, y, 0] + t`` with the panel's +z fixed to ``normal`` (unit): the
    in-plane rotation is a 2D Procrustes fit to the targets projected on the plane
    → (R [3, 3], t [3], weighted rms of the full 3D residual)."""
    w = w / w.sum()
    f1 = np.cross(normal, np.eye(3)[int(np.argmin(np.abs(normal)))])
    f1 /= np.linalg.norm(f1)
    f2 = np.cross(normal, f1)
    cs, cd = w @ src2, w @ dst3
    p = src2 - cs
    q = (dst3 - cd) @ np.stack([f1, f2], axis=1)
    th = np.arctan2(w @ (q[:, 1] * p[:, 0] - q[:, 0] * p[:, 1]), w @ np.sum(q * p, axis=1))
    c, s = np.cos(th), np.sin(th)
    r = np.stack([f1, f2, normal], axis=1) @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    t = cd - r[:, :2] @ cs
    res = np.linalg.norm(src2 @ r[:, :2].T + t - dst3, axis=1)
    return r, t, float(np.sqrt(w @ res ** 2))


def _vector_area(loop: np.ndarray) -> np.ndarray:
    """½ Σ xᵢ × xᵢ₊₁ of a closed 3D polyline [n, 3]: the integral of the normal over any surface
    it bounds, oriented by the traversal (right-hand rule)."""
    x = loop - loop.mean(axis=0)
    return 0.5 * np.cross(x, np.roll(x, -1, axis=0)).sum(axis=0)


def _place_panel(pts2: list, curves3: list, area_sign: float):
    """Rigid placement of one panel: ``pts2`` its edges [n_k, 2] cm, ``curves3`` each edge's 3D
    curve [m, 3] world cm or None → (R, t, rms cm, directions [E] ±1 along the curves).

    The panel faces the vector area of its 3D boundary loop (its draped patch's mean normal,
    oriented by the loop), so ``R·[0, 0, sign(area)]`` is that direction; for a degenerate 3D
    loop (zero vector area), the normal of the targets' best plane."""
    ends = [None if c is None else (c[0], c[-1]) for c in curves3]
    o_dp, cost = _orient_by_corners(ends)
    have = [k for k, c in enumerate(curves3) if c is not None]
    src = np.concatenate([_resample(pts2[k], N_CORR) for k in have])
    w = np.concatenate([np.full(N_CORR, max(np.linalg.norm(np.diff(pts2[k], axis=0), axis=1).sum(),
                                            1e-6) / N_CORR) for k in have])
    best = None
    for o in (o_dp, -o_dp):
        dirs = [_resample(curves3[k] if o[k] > 0 else curves3[k][::-1], N_CORR) for k in have]
        dst = np.concatenate(dirs)
        va = _vector_area(np.concatenate([d[:-1] for d in dirs]))
        if np.linalg.norm(va) < 1e-6 * max(1.0, float(np.sum(w))) ** 2:   # degenerate 3D loop
            va = np.linalg.svd(dst - dst.mean(axis=0))[2][2]                # its plane's normal
        r, t, rms = _fit_facing(src, dst, w, area_sign * va / np.linalg.norm(va))
        corner = cost if o is o_dp else _loop_cost(ends, o)
        score = corner / len(pts2) + rms
        if best is None or score < best[0]:
            best = (score, r, t, rms, o)
    return best[1], best[2], best[3], best[4]


def _seam_side(patch: np.ndarray, curve: np.ndarray, k: int = 20) -> np.ndarray | None:
    """Unit direction from a 3D curve into the patch next to it (tangent removed), or None."""
    if len(patch) == 0:
        return None
    d = np.linalg.norm(patch[:, None] - curve[None], axis=2)
    near = np.argsort(d.min(axis=1))[:k]
    j = np.clip(d[near].argmin(axis=1), 1, len(curve) - 2)
    tan = curve[j + 1] - curve[j - 1]
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-12)
    off = patch[near] - curve[j]
    off -= np.sum(off * tan, axis=1, keepdims=True) * tan
    v = off.mean(axis=0)
    nv = np.linalg.norm(v)
    return v / nv if nv > 1e-12 else None


def _decide_flips(normals, centres, seams) -> np.ndarray:
    """Which panels to turn over (reverse the loop). ``normals`` [P, 3] current outward normals,
    ``centres`` [P, 3] unit-ball panel centres, ``seams`` (p, q, o_p, o_q, cos): two-panel seams
    with the edges' directions along the curve and the cosine between the panels' sides (< 0:
    they continue each other, > 0: folded). Strongest evidence first (Prim from a ground node)."""
    n_p = len(normals)
    radial = centres.copy()
    radial[:, 1] = 0.0
    ln = np.linalg.norm(radial, axis=1)
    u = np.where(ln > 1e-9, np.sum(normals * radial, 1) / np.maximum(ln, 1e-9), 0.0)
    heap = [(-abs(float(u[p])), p, bool(u[p] < 0)) for p in range(n_p)]
    heapq.heapify(heap)
    nbrs: dict[int, list] = {p: [] for p in range(n_p)}
    for p, q, op, oq, c in seams:
        nbrs[p].append((q, op, oq, c))
        nbrs[q].append((p, oq, op, c))
    flip = np.full(n_p, -1)
    while heap:
        _, p, f = heapq.heappop(heap)
        if flip[p] >= 0:
            continue
        flip[p] = int(f)
        for q, op, oq, c in nbrs[p]:
            if flip[q] < 0:
                dir_p = op * (-1 if f else 1)
                want_q = -dir_p if c < 0 else dir_p      # plain seam: opposite; fold: same
                heapq.heappush(heap, (-SEAM_WEIGHT * abs(c), q, bool(oq != want_q)))
    return flip.astype(bool)


# --------------------------------------------------------------------------- export

def _read_panel(k: int, panel: Panel, where: str, n_curves: int):
    """A Garment panel → (edges [n_k, 2] cm, curve per edge (−1: none), max joint gap cm,
    sign of the loop's area), after the checks that name the panel."""
    pts2 = [np.asarray(e, float) * panel.scale * 100.0 for e in panel.edges]
    if len(pts2) < 2:
        raise ReweaverError(f"{where}: a panel needs at least 2 edges, has {len(pts2)}")
    if not all(np.all(np.isfinite(p)) and len(p) >= 2 for p in pts2) or \
            not np.isfinite(panel.scale) or panel.scale <= 0:
        raise ReweaverError(f"{where}: non-finite points, edges of < 2 points or a bad scale")
    gaps = [float(np.linalg.norm(pts2[i][-1] - pts2[(i + 1) % len(pts2)][0]))
            for i in range(len(pts2))]
    if max(gaps) > MAX_JOINT_GAP_CM:
        raise ReweaverError(f"{where}: edge loop does not close (gap {max(gaps):.3g} cm after "
                            f"edge {int(np.argmax(gaps))})")
    curve_of = [int(c) if 0 <= int(c) < n_curves else -1 for c in panel.curves]
    if all(c < 0 for c in curve_of):
        raise ReweaverError(f"{where}: no edge lies on a 3D curve; cannot place the panel")
    sign = float(np.sign(_signed_area(np.concatenate([p[:-1] for p in pts2])))) or 1.0
    return pts2, curve_of, max(gaps), sign


def _outline_json(pts2: list, where: str, tolerance: float):
    """Vertices at the joints and fitted edges → (vertices [E, 2], edge dicts, kinds, devs)."""
    n_e = len(pts2)
    verts = np.array([(pts2[i - 1][-1] + pts2[i][0]) / 2.0 for i in range(n_e)])
    edges, kinds, devs = [], [], []
    for i in range(n_e):
        s, e = verts[i], verts[(i + 1) % n_e]
        if np.linalg.norm(e - s) < 1e-4:
            raise ReweaverError(f"{where}: edge {i} starts and ends at the same point "
                                "(zero-length chord)")
        kind, params, dev = fit_edge(np.vstack([s, pts2[i][1:-1], e]), tolerance)
        edge: dict = {"endpoints": [i, (i + 1) % n_e]}
        if kind == "circle":
            edge["curvature"] = {"type": kind, "params": [float(params[0]), bool(params[1]),
                                                          bool(params[2])]}
        elif kind != "straight":
            edge["curvature"] = {"type": kind, "params": [[float(a), float(b)] for a, b in params]}
        edges.append(edge)
        kinds.append(kind)
        devs.append(dev)
    return verts, edges, kinds, devs


def garment_to_spec(garment: Garment, *, center, scale: float, name: str = "garment",
                    tolerance: float = DEFAULT_TOLERANCE_CM,
                    clearance: float | None = DEFAULT_CLEARANCE_CM,
                    panel_names: list[str] | None = None,
                    edge_labels: dict | None = None) -> dict:
    """Export ``garment`` (unit-ball 3D frame given by ``center`` (3,) m and ``scale`` m) as a
    GarmentCode specification dict (cm, degrees).

    ``tolerance``: max edge-fit deviation (cm) before a more complex curve kind is tried;
    ``clearance``: cm the panels are pushed out beyond their 3D targets (None: keep the rigid
    fit's translation); ``panel_names``: default ``garment.meta["panel_names"]``, else
    ``panel_<k>``; ``edge_labels``: optional {(panel k, edge i of the Garment): label}, e.g. a
    ground truth's ``lower_interface`` (the waist ring gcdts drape attaches; none by default,
    a prediction has no labels). Raises :class:`ReweaverError` naming the panel for unusable
    input (< 2 edges, non-finite points, loops that do not close, zero-length edges, zero
    area)."""
    center = np.asarray(center, float).reshape(3)
    scale = float(np.asarray(scale, float).reshape(-1)[0])
    n_p = len(garment.panels)
    if n_p == 0:
        raise ReweaverError(f"{name}: the garment has no panels to export")
    names = list(panel_names or garment.meta.get("panel_names") or
                 [f"panel_{k}" for k in range(n_p)])
    if len(names) != n_p or len(set(names)) != n_p:
        raise ReweaverError(f"need {n_p} distinct panel names, got {names}")
    curves_cm = (np.asarray(garment.curve_points, float) * scale + center) * 100.0
    patches_cm = (np.asarray(garment.patch_points, float) * scale + center) * 100.0
    loops, fits = [], []
    for k, panel in enumerate(garment.panels):
        pts2, curve_of, gap, sign = _read_panel(k, panel, f"panel {k} ({names[k]})",
                                                len(curves_cm))
        r, t, rms, o = _place_panel(pts2, [None if c < 0 else curves_cm[c] for c in curve_of],
                                    sign)
        loops.append((pts2, curve_of))
        fits.append(dict(r=r, t=t, rms=rms, dirs=o, normal=r[:, 2] * sign, gap=gap))
    # edges by curve: seams between two panels give winding evidence, then the stitches
    by_curve: dict[int, list] = {}
    for k, (_, curve_of) in enumerate(loops):
        for i, c in enumerate(curve_of):
            if c >= 0:
                by_curve.setdefault(c, []).append((k, i))
    warnings, seams = [], []
    for c, members in sorted(by_curve.items()):
        if len(members) > 2:
            warnings.append(f"curve {c} is on {len(members)} edges {members}: not stitched")
        elif len(members) == 2 and members[0][0] != members[1][0]:
            (p, i), (q, j) = members
            sp = _seam_side(patches_cm[p], curves_cm[c])
            sq = _seam_side(patches_cm[q], curves_cm[c])
            if sp is not None and sq is not None:
                seams.append((p, q, int(fits[p]["dirs"][i]), int(fits[q]["dirs"][j]),
                              float(sp @ sq)))
    centres = np.array([  # unit ball: the garment's vertical axis is x = z = 0
        np.mean(pp, axis=0) if len(pp) else
        np.concatenate([garment.curve_points[c] for c in loops[k][1] if c >= 0]).mean(axis=0)
        for k, pp in enumerate(np.asarray(garment.patch_points, float))])
    flips = _decide_flips(np.array([f["normal"] for f in fits]), centres, seams)
    panels_json, info, new_index, final_dir = {}, [], {}, {}
    for k, (pts2, curve_of) in enumerate(loops):
        f = fits[k]
        src = list(range(len(pts2)))[::-1] if flips[k] else list(range(len(pts2)))
        if flips[k]:                    # same outline run backwards: edge i = old edge E−1−i
            pts2 = [pts2[i][::-1] for i in src]
        verts, edges, kinds, devs = _outline_json(pts2, f"panel {k} ({names[k]})", tolerance)
        warnings += [f"panel {k} ({names[k]}) edge {i}: best fit ({kinds[i]}) deviates "
                     f"{d:.3g} cm > tolerance" for i, d in enumerate(devs) if d > tolerance]
        for new, old in enumerate(src):
            if edge_labels and edge_labels.get((k, old)):
                edges[new]["label"] = str(edge_labels[(k, old)])
            new_index[(k, old)] = new
            final_dir[(k, new)] = -int(f["dirs"][old]) if flips[k] else int(f["dirs"][old])
        normal, t = f["normal"] * (-1.0 if flips[k] else 1.0), f["t"]
        if clearance is not None:
            targets = np.concatenate([curves_cm[c] for c in curve_of if c >= 0] + [patches_cm[k]])
            front = float(np.percentile(targets @ normal - normal @ t, 98))
            t = t + normal * max(0.0, front + clearance)
        panels_json[names[k]] = {"translation": [float(x) for x in t],
                                 "rotation": [float(x) for x in euler_xyz_deg(f["r"])],
                                 "vertices": [[float(x), float(y)] for x, y in verts],
                                 "edges": edges}
        info.append({"name": names[k], "reversed": bool(flips[k]), "source_edges": src,
                     "fit_rms_cm": round(f["rms"], 4), "joint_gap_cm": round(f["gap"], 6),
                     "max_edge_dev_cm": round(max(devs), 5),
                     "edge_dev_cm": [round(d, 5) for d in devs], "kinds": kinds})
    stitches = []
    for c, members in sorted(by_curve.items()):
        if len(members) != 2:
            continue
        sides = [(k, new_index[(k, i)]) for k, i in members]
        dirs = [final_dir[x] for x in sides]
        if dirs[1] > dirs[0]:           # side a runs along the curve
            sides = sides[::-1]
        stitches.append([{"panel": names[k], "edge": int(i)} for k, i in sides]
                        + (["right_wrong"] if dirs[0] == dirs[1] else []))
    spec = {"pattern": {"panels": panels_json, "stitches": stitches, "panel_order": names},
            "parameters": {}, "parameter_order": [],
            "properties": {"curvature_coords": "relative", "normalize_panel_translation": False,
                           "normalized_edge_loops": True, "units_in_meter": 100},
            "reweaver_export": {"name": name, "tolerance_cm": tolerance, "clearance_cm": clearance,
                                "panels": info, "warnings": warnings}}
    _check_loadable(spec, name)
    return spec


def _check_loadable(spec: dict, name: str) -> None:
    """The spec loads with gcdts and ``check_pattern`` finds no error (e.g. a zero-area panel)."""
    from gcdts.errors import PatternError
    from gcdts.pattern import pattern_from_dict
    from gcdts.pattern.validate import CROSSING_MESSAGE, check_pattern
    try:
        pattern = pattern_from_dict(spec, name=name)
    except PatternError as exc:
        raise ReweaverError(f"exported spec does not load: {exc}") from exc
    # a crossing outline is only a warning for GCD's own specs; a new pattern must not have one
    errors = [i for i in check_pattern(pattern)
              if i.severity == "error" or i.message.startswith(CROSSING_MESSAGE)]
    if errors:
        raise ReweaverError(f"degenerate exported panel: {errors[0].location}: {errors[0].message}")


def write_spec(path: str | os.PathLike, spec: dict) -> Path:
    """Write ``spec`` as JSON atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(spec, indent=2))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


# --------------------------------------------------------------------------- oracle round trip

def garment_from_spec(spec: dict, reference: Garment, n: int = 50) -> Garment:
    """The 2D panels of an exported ``spec`` re-derived exactly with gcdts (``n`` points uniform
    in arc length per edge, metres, normalised as the annotation does: centre = mean of all edge
    points, scale = max |coord − centre|), curves from ``reference`` via the export's source
    edges; 3D points and adjacency copied from ``reference``."""
    from gcdts.pattern import pattern_from_dict
    from gcdts.pattern.curves import panel_edges
    pattern = pattern_from_dict(spec)
    panels = []
    for k, info in enumerate(spec["reweaver_export"]["panels"]):
        pts = panel_edges(pattern.panels[info["name"]]).sample(n) / 100.0
        c = pts.reshape(-1, 2).mean(axis=0)
        s = float(np.abs(pts - c).max())
        curves = np.asarray(reference.panels[k].curves)[info["source_edges"]]
        panels.append(Panel(edges=(pts - c) / s, curves=curves.astype(np.int64), scale=s))
    return Garment(curve_points=reference.curve_points.copy(),
                   patch_points=reference.patch_points.copy(),
                   adjacency=reference.adjacency.copy(), panels=panels,
                   meta={**reference.meta, "panel_names": list(pattern.panel_order)})


def oracle_roundtrip(source, norm_center=None, norm_scale=None, *, name: str = "oracle",
                     tolerance: float = DEFAULT_TOLERANCE_CM, panel_names=None, **kw):
    """Ground truth → spec → gcdts → Garment, to score what the export loses.

    ``source``: annotation arrays (``annotation.npz`` contents; ``norm_center``/``norm_scale``
    default to theirs) or a ground-truth :class:`Garment` (then both are required).
    Returns (spec dict, re-derived Garment)."""
    if isinstance(source, Garment):
        gt = source
        if norm_center is None or norm_scale is None:
            raise ReweaverError("oracle_roundtrip of a Garment needs norm_center and norm_scale")
    else:
        from reweaver.data.reader import targets_from_arrays
        from reweaver.structures import garment_from_targets
        gt = garment_from_targets(targets_from_arrays(source))
        norm_center = source["norm_center"] if norm_center is None else norm_center
        norm_scale = source["norm_scale"] if norm_scale is None else norm_scale
    scale = float(np.asarray(norm_scale).reshape(-1)[0])
    spec = garment_to_spec(gt, center=norm_center, scale=scale, name=name, tolerance=tolerance,
                           panel_names=panel_names, **kw)
    return spec, garment_from_spec(spec, gt)
