"""Quality of a drape, measured on every result, and the gates a kept sample must pass.

All distances in cm (the garment frame). Inputs are PLY-order arrays (UV copies included) of the
draped garment, its faces and exact 2D panel coordinates, plus the body mesh in the same frame.
Pure numpy/scipy: the signed distance to the body is exact point–triangle distance over the
faces around the nearest body vertices, signed by the closest face's normal.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from gcdts.drape.intersect import body_crossings, self_crossings, unique_edges, weld

# Gates. GCD's own sims of the 5 reference samples pass every one of them on the bodies GCD
# draped them on (tests/test_drape_gates.py; figures in docs/draping.md "Acceptance").
MAX_SEAM_GAP_CM = 0.5
MAX_INSIDE_FRACTION = 0.01
STRETCH_TOL = 0.10
# Edges within ±10% of rest: GCD's own sims reach 90.0% (pants rand_2CU0AIB2VI, tighter than
# its body) to 99.6%; 85% passes them with a margin and still fails the drapes that stretch
# visibly (snap's pants at 77-86%, a tapered skirt pulled over the thighs).
MIN_STRETCH_OK = 0.85
MAX_P99_BODY_CM = 60.0          # beyond: exploded / flung away
INSIDE_TOL_CM = 0.05            # deeper than this counts as inside
# GarmentCodeData's intersection filter (gcdts.drape.intersect counts them its way): its dataset
# configs reject above 35 (or 30) body and 500 (or 300) self intersections. GCD's own sims of the
# 5 samples: body 0-10, self 0-166. We take GCD's looser pair: 35 and 500.
MAX_BODY_CROSSINGS = 35
MAX_SELF_CROSSINGS = 500
# The median distance to the body is a recorded figure, not a gate: GCD's own gored dress rests
# 3.49 cm from its body, and the old 3 cm gate kept a crumpled drape of it over a faithful one.

# The kind of each missed gate, recorded beside its message: drape recipes are chosen by kind
# (gcdts.drape.pipeline.RECIPE_TARGETS), never by the wording of a message.
FAILURE_KINDS = ("blew up", "seam", "inside", "stretch", "body", "self", "fell", "settle", "other")


@dataclass
class DrapeQuality:
    seam_gap_cm: float              # max distance between copies of one stitch vertex
    inside_fraction: float          # garment vertices inside the body
    stretch_ok_fraction: float      # edges within ±10% of their rest (2D) length
    stretch_p5: float
    stretch_p95: float
    median_body_cm: float           # median unsigned vertex–body distance (recorded, no gate)
    p99_body_cm: float
    min_y_cm: float                 # lowest garment point (the floor is y = body min)
    body_min_y_cm: float
    finite: bool
    # GCD's intersection counts of the welded garment (gcdts.drape.intersect): cloth edges
    # crossing the body, cloth (edge, triangle) pairs crossing; gated at MAX_*_CROSSINGS
    body_crossings: int = -1
    self_crossings: int = -1
    failures: list[str] = field(default_factory=list)        # one message per missed gate
    failure_kinds: list[str] = field(default_factory=list)   # its kind (FAILURE_KINDS), same order

    @property
    def ok(self) -> bool:
        return not self.failures

    def fail(self, kind: str, message: str) -> None:
        """Record a missed gate of ``kind`` (one of :data:`FAILURE_KINDS`)."""
        if kind not in FAILURE_KINDS:
            raise ValueError(f"unknown drape failure kind {kind!r} (known: {', '.join(FAILURE_KINDS)})")
        self.failures.append(message)
        self.failure_kinds.append(kind)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["ok"] = self.ok
        return {k: (round(v, 5) if isinstance(v, float) else v) for k, v in d.items()}


def _closest_on_triangles(p, a, b, c):
    """Closest points on triangles (a, b, c) [M, 3] to points p [M, 3] (Ericson's regions)."""
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("ij,ij->i", ab, ap); d2 = np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3 = np.einsum("ij,ij->i", ab, bp); d4 = np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5 = np.einsum("ij,ij->i", ab, cp); d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    denom = np.where(np.abs(denom) < 1e-30, 1e-30, denom)
    v = vb / denom
    w = vc / denom
    out = a + ab * v[:, None] + ac * w[:, None]
    # edge / vertex regions, later assignments take precedence in the right order
    with np.errstate(divide="ignore", invalid="ignore"):
        m = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
        t = np.clip((d4 - d3) / ((d4 - d3) + (d5 - d6)), 0, 1)
        out[m] = (b + (c - b) * t[:, None])[m]
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t = np.clip(d2 / (d2 - d6), 0, 1)
        out[m] = (a + ac * t[:, None])[m]
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t = np.clip(d1 / (d1 - d3), 0, 1)
        out[m] = (a + ab * t[:, None])[m]
    out[(d6 >= 0) & (d5 <= d6)] = c[(d6 >= 0) & (d5 <= d6)]
    out[(d3 >= 0) & (d4 <= d3)] = b[(d3 >= 0) & (d4 <= d3)]
    out[(d1 <= 0) & (d2 <= 0)] = a[(d1 <= 0) & (d2 <= 0)]
    return out


class BodySDF:
    """Signed distance (cm, < 0 inside) from points to a closed body mesh."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, k: int = 6):
        self.v = np.asarray(vertices, np.float64)
        self.f = np.asarray(faces, np.int64)
        self.k = k
        self.tree = cKDTree(self.v)
        n = np.cross(self.v[self.f[:, 1]] - self.v[self.f[:, 0]], self.v[self.f[:, 2]] - self.v[self.f[:, 0]])
        self.fn = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        # faces around each vertex, padded with -1
        order = np.argsort(self.f.ravel(), kind="stable")
        vert = self.f.ravel()[order]
        counts = np.bincount(vert, minlength=len(self.v))
        width = int(counts.max())
        self.vf = np.full((len(self.v), width), -1, np.int64)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        col = np.arange(len(vert)) - starts[vert]
        self.vf[vert, col] = order // 3

    def __call__(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, np.float64)
        out = np.empty(len(points))
        for i0 in range(0, len(points), 20000):
            out[i0:i0 + 20000] = self._chunk(points[i0:i0 + 20000])
        return out

    def _chunk(self, p):
        _, nn = self.tree.query(p, k=self.k)
        cand = self.vf[nn].reshape(len(p), -1)                   # [P, k*width]
        valid = cand >= 0
        cf = np.where(valid, cand, 0)
        rows = np.repeat(np.arange(len(p)), cand.shape[1])
        fa = self.f[cf.ravel()]
        q = _closest_on_triangles(p[rows], self.v[fa[:, 0]], self.v[fa[:, 1]], self.v[fa[:, 2]])
        d = np.linalg.norm(p[rows] - q, axis=1).reshape(len(p), -1)
        d[~valid] = np.inf
        j = np.argmin(d, axis=1)
        best = d[np.arange(len(p)), j]
        # Sign from all candidate faces within a hair of the minimum (edge/vertex closest points).
        near = d <= best[:, None] + 1e-6
        diff = (p[rows] - q).reshape(len(p), -1, 3)
        dots = np.einsum("pkc,pkc->pk", diff, self.fn[cf])
        nsum = np.where(near, dots, 0.0).sum(axis=1)
        return np.where(nsum < 0, -best, best)


def measure(vertices: np.ndarray, faces: np.ndarray, uv2d: np.ndarray, orig_id: np.ndarray,
            n_stitch: int, body: BodySDF, body_min_y: float) -> DrapeQuality:
    """Measure a drape (PLY-order ``vertices`` [N, 3] cm) and apply the gates."""
    vertices = np.asarray(vertices, np.float64)
    finite = bool(np.all(np.isfinite(vertices)))
    if not finite:
        q = DrapeQuality(np.inf, 1.0, 0.0, 0.0, np.inf, np.inf, np.inf, -np.inf, body_min_y, False)
        q.fail("blew up", "non-finite vertex positions (simulation blew up)")
        return q
    # Seam gap: spread of the copies of every original stitch vertex.
    st = orig_id < n_stitch
    gap = 0.0
    if st.any():
        ids = orig_id[st]
        pos = vertices[st]
        mean = np.zeros((n_stitch, 3))
        np.add.at(mean, ids, pos)
        mean /= np.maximum(np.bincount(ids, minlength=n_stitch), 1)[:, None]
        gap = float(2.0 * np.max(np.linalg.norm(pos - mean[ids], axis=1)))
    welded, welded_faces = weld(vertices, faces, orig_id)
    sd = body(welded)
    inside = float(np.mean(sd < -INSIDE_TOL_CM))
    e = unique_edges(faces)
    rest = np.linalg.norm(uv2d[e[:, 0]] - uv2d[e[:, 1]], axis=1)
    cur = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
    ratio = cur / np.maximum(rest, 1e-9)
    ok = float(np.mean(np.abs(ratio - 1.0) <= STRETCH_TOL))
    ad = np.abs(sd)
    q = DrapeQuality(gap, inside, ok, float(np.percentile(ratio, 5)), float(np.percentile(ratio, 95)),
                     float(np.median(ad)), float(np.percentile(ad, 99)), float(welded[:, 1].min()),
                     float(body_min_y), True, body_crossings(welded, welded_faces, body.v, body.f),
                     self_crossings(welded, welded_faces))
    if gap >= MAX_SEAM_GAP_CM:
        q.fail("seam", f"seam gap {gap:.2f} cm >= {MAX_SEAM_GAP_CM} cm")
    if inside >= MAX_INSIDE_FRACTION:
        q.fail("inside", f"{100 * inside:.2f}% of vertices inside the body (limit "
                          f"{100 * MAX_INSIDE_FRACTION:.0f}%)")
    if ok < MIN_STRETCH_OK:
        q.fail("stretch", f"only {100 * ok:.1f}% of edges within ±{100 * STRETCH_TOL:.0f}% of rest "
                          f"length (need {100 * MIN_STRETCH_OK:.0f}%; p5 {q.stretch_p5:.2f}, "
                          f"p95 {q.stretch_p95:.2f})")
    if q.body_crossings > MAX_BODY_CROSSINGS:
        q.fail("body", f"{q.body_crossings} cloth edges cross the body (limit "
                       f"{MAX_BODY_CROSSINGS}, GarmentCodeData's filter)")
    if q.self_crossings > MAX_SELF_CROSSINGS:
        q.fail("self", f"{q.self_crossings} cloth self-intersections (edge-triangle crossings; "
                       f"limit {MAX_SELF_CROSSINGS}, GarmentCodeData's filter)")
    if q.p99_body_cm >= MAX_P99_BODY_CM or q.min_y_cm < body_min_y - 1.0:
        q.fail("fell", f"garment fell or exploded (p99 distance to body {q.p99_body_cm:.0f} cm, "
                          f"lowest point {q.min_y_cm:.0f} cm vs floor {body_min_y:.0f} cm)")
    return q


def chamfer(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Chamfer distance: mean of the two mean nearest-neighbour distances (units of
    the input) between point sets ``a`` [N, 3] and ``b`` [M, 3]."""
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return float(0.5 * (da.mean() + db.mean()))


def fidelity(draped: np.ndarray, reference: np.ndarray) -> dict:
    """Distances (cm) of a drape to a reference drape with the same vertex order."""
    per = np.linalg.norm(draped - reference, axis=1)
    return {"chamfer_cm": chamfer(draped, reference), "median_vertex_cm": float(np.median(per)),
            "p90_vertex_cm": float(np.percentile(per, 90))}
