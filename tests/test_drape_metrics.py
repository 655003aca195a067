"""Drape quality metrics and gates: exact on synthetic cases, and measured on GCD's own sims."""

from __future__ import annotations

import numpy as np
import trimesh

from gcdts.drape import metrics
from gcdts.drape.metrics import BodySDF, chamfer, measure
from gcdts.gcd import read_sample
from gcdts.gcd.body import read_sample_body


def _icosphere(radius=10.0, subdiv=3):
    t = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    v = list(v / np.linalg.norm(v, axis=1, keepdims=True))
    for _ in range(subdiv):
        mids, nf = {}, []
        def mid(a, b):
            k = (min(a, b), max(a, b))
            if k not in mids:
                m = v[a] + v[b]
                v.append(m / np.linalg.norm(m))
                mids[k] = len(v) - 1
            return mids[k]
        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        f = np.array(nf)
    return np.array(v) * radius, f


def test_signed_distance_to_a_sphere():
    v, f = _icosphere(10.0, 3)
    sdf = BodySDF(v, f)
    rng = np.random.default_rng(np.random.PCG64(0))
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = rng.uniform(2.0, 18.0, 500)
    got = sdf(d * r[:, None])
    # the polyhedron lies inside the sphere by at most the sagitta of its edges (~0.1 cm here)
    assert np.all(np.abs(got - (r - 10.0)) < 0.15)
    clear = np.abs(r - 10.0) > 0.2
    assert np.array_equal(np.sign(got[clear]), np.sign(r[clear] - 10.0))



def _box(center, size=10.0, transform=None):
    """A closed 12-triangle cube (cm), outward faces (trimesh), moved by ``transform`` if given."""
    m = trimesh.creation.box(extents=(size, size, size))
    m.apply_translation(center)
    if transform is not None:
        m.apply_transform(transform)
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_sign_is_right_between_two_body_parts_and_where_they_cross():
    """Two parts about as far from a point: the faces nearest it on both sides each say outside.
    (Warp's normal sign sums the two parts' normals there and can read inside: the drape's
    projection checks such verdicts by the winding number, docs/draping.md.)"""
    a, fa = _box((-10.0, 0.0, 0.0))
    b, fb = _box((10.0, 0.0, 0.0))
    v, f = np.concatenate([a, b]), np.concatenate([fa, fb + len(a)])
    sdf = BodySDF(v, f)
    mid = np.array([[0.0, 0.0, 0.0], [0.0, 4.9, 4.9], [0.0, 5.0, 5.0], [0.0, -3.0, 2.0]])
    assert np.allclose(sdf(mid), 5.0)              # exactly as far from both boxes: outside
    assert np.allclose(sdf(np.array([[-10.0, 0, 0], [10.0, 1.0, 2.0]])), [-5.0, -3.0])
    # as far from one part's corner (one side) as from the other's face (the opposite side): with
    # the parts' normals summed and the sum taken against the direction to the nearest point (the
    # normal test's way) the point reads inside
    u = np.ones(3) / np.sqrt(3.0)
    b, fb = _box(5.0 * u + 5.0)                      # its corner (0,0,0)-side at 5 u
    turn = trimesh.geometry.align_vectors([1.0, 0.0, 0.0], u)   # a's +x face turned to face u
    turn[:3, 3] = -10.0 * u                                     # ... and 5 behind 0
    a, fa = _box(np.zeros(3), transform=turn)
    sdf = BodySDF(np.concatenate([b, a]), np.concatenate([fb, fa + len(b)]))
    assert np.allclose(sdf(np.zeros((1, 3))), 5.0)
    # two boxes through each other (an arm pressed into the torso): inside either is inside
    a, fa = _box((-3.0, 0.0, 0.0))
    b, fb = _box((3.0, 0.0, 0.0))
    sdf = BodySDF(np.concatenate([a, b]), np.concatenate([fa, fb + len(a)]))
    got = sdf(np.array([[0.0, 0, 0], [1.5, 0, 0], [-7.0, 0, 0], [7.0, 1.0, 0], [0.0, 6.0, 0]]))
    assert np.all(got[:4] < 0) and got[4] > 0
    assert np.allclose(got, [-2.0, -0.5, -1.0, -1.0, 1.0])


def _flat_patch():
    """A 10 × 10 grid (1 cm) as a one-panel 'garment': PLY arrays without stitches."""
    x, y = np.meshgrid(np.arange(11.0), np.arange(11.0))
    uv = np.stack([x.ravel(), y.ravel()], axis=1)
    idx = np.arange(121).reshape(11, 11)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return uv, faces


def test_gates_pass_and_fail_for_the_right_reasons():
    v, f = _icosphere(10.0, 3)
    sdf = BodySDF(v, f)
    uv, faces = _flat_patch()
    orig = np.arange(len(uv))
    # resting 1 cm above the sphere's top, unstretched: passes
    rest = np.stack([uv[:, 0] - 5, np.full(len(uv), 11.0), uv[:, 1] - 5], axis=1)
    ok = measure(rest, faces, uv, orig, 0, sdf, body_min_y=-10.0)
    assert ok.ok, ok.failures
    # pushed 3 cm down into the sphere: the vertices inside the body are counted
    inside = measure(rest - [0, 3.0, 0], faces, uv, orig, 0, sdf, body_min_y=-10.0)
    assert inside.inside_fraction > 0.1 and any("inside the body" in m for m in inside.failures)
    assert "inside" in inside.failure_kinds
    # stretched by 20% in x: the stretch gate fails
    st = rest.copy(); st[:, 0] *= 1.2
    stretched = measure(st, faces, uv, orig, 0, sdf, -10.0)
    assert any("rest length" in m for m in stretched.failures) and "stretch" in stretched.failure_kinds
    # 20 cm away: the distance to the body is recorded, not a gate (GCD's own gored dress rests
    # 3.49 cm from its body)
    far = measure(rest + [0, 20.0, 0], faces, uv, orig, 0, sdf, body_min_y=-10.0)
    assert far.ok, far.failures
    assert far.median_body_cm > ok.median_body_cm + 19.0
    # fallen through the floor
    fell = measure(rest - [0, 40.0, 0], faces, uv, orig, 0, sdf, body_min_y=-10.0)
    assert any("fell or exploded" in m for m in fell.failures) and "fell" in fell.failure_kinds
    # non-finite
    bad = rest.copy(); bad[3] = np.nan
    blown = measure(bad, faces, uv, orig, 0, sdf, -10.0)
    assert not blown.ok and blown.failure_kinds == ["blew up"]
    # one kind per message, in the same order
    for q in (inside, stretched, far, fell, blown):
        assert len(q.failure_kinds) == len(q.failures)


def test_seam_gap_is_the_spread_of_stitch_copies():
    v, f = _icosphere(10.0, 2)
    sdf = BodySDF(v, f)
    uv, faces = _flat_patch()
    pos = np.stack([uv[:, 0] - 5, np.full(len(uv), 11.0), uv[:, 1] - 5], axis=1)
    # declare vertex 0 and 1 copies of one stitch vertex (ids 0, 0), others follow
    orig = np.concatenate([[0, 0], np.arange(1, len(uv) - 1)])
    q = measure(pos, faces, uv, orig, 1, sdf, -10.0)
    assert abs(q.seam_gap_cm - 1.0) < 1e-9
    assert any("seam gap" in m for m in q.failures) and "seam" in q.failure_kinds


def test_chamfer_of_shifted_clouds():
    rng = np.random.default_rng(np.random.PCG64(1))
    a = rng.uniform(0, 100, (2000, 3))
    assert chamfer(a, a) == 0.0
    assert 0.4 < chamfer(a, a + [0.5, 0, 0]) <= 0.5 + 1e-9


def test_gcd_own_sims_pass_every_gate_on_their_true_bodies(gcd_sample_dirs, garmentcode_assets):
    """Calibration: GCD's own sims of the 5 samples pass every gate on the bodies GCD draped them
    on (the two dresses' folders hold the _apart mesh of their _straight body, reposed here:
    gcdts.gcd.read_sample_body). The two that the earlier gates rejected are the limiting cases:
    rand_2CU0AIB2VI has 90.0% of its edges within ±10% (the stretch gate is 85%), and the gored
    dress rand_0AAY3NQH8J rests 3.49 cm from its body (the dropped 3 cm resting gate rejected
    it) with 10 body and 20 self crossings; rand_2CU0AIB2VI has 166 self crossings (limit 500)."""
    got = {}
    for d in gcd_sample_dirs:
        s = read_sample(d)
        body, _ = read_sample_body(d, s.measurements, [garmentcode_assets / "bodies"])
        q = measure(s.sim_vertices, s.faces, s.uv2d, s.orig_id, s.n_stitch_vertices,
                    BodySDF(body.vertices, body.faces), float(body.vertices[:, 1].min()))
        assert q.ok, (d.name, q.failures)
        assert q.seam_gap_cm == 0.0            # GCD welds its seams
        assert q.inside_fraction < 0.001       # GCD rejects sims that cut into the body
        got[d.name] = q
    assert len(got) == 5
    gored, tight = got["rand_0AAY3NQH8J"], got["rand_2CU0AIB2VI"]
    assert gored.median_body_cm > 3.0 and gored.body_crossings == 10 and gored.self_crossings == 20
    assert metrics.MIN_STRETCH_OK < tight.stretch_ok_fraction < 0.90
    assert tight.self_crossings == 166
    assert max(q.body_crossings for q in got.values()) <= metrics.MAX_BODY_CROSSINGS
    assert max(q.self_crossings for q in got.values()) <= metrics.MAX_SELF_CROSSINGS


def _grid(n, spacing, origin, ax0, ax1):
    """An n × n vertex grid (``spacing`` cm) spanned by unit axes ``ax0``, ``ax1`` from ``origin``:
    (positions [n², 3], its 2D rest coordinates [n², 2], faces)."""
    i, j = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    uv = np.stack([i.ravel(), j.ravel()], axis=1) * spacing
    pos = np.asarray(origin, float) + uv[:, :1] * np.asarray(ax0, float) + uv[:, 1:] * np.asarray(ax1, float)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return pos, uv, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def test_body_intersection_gate_catches_cloth_cutting_through_the_body():
    """A sheet through the middle of a 10 cm sphere: ~100 edges cross the body (GCD's filter
    rejects above 35); the same sheet beside the sphere crosses nothing and passes."""
    v, f = _icosphere(10.0, 3)
    sdf = BodySDF(v, f)
    pos, uv, faces = _grid(31, 1.0, (-15.0, 5.0, -15.0), (1, 0, 0), (0, 0, 1))
    orig = np.arange(len(uv))
    cut = measure(pos, faces, uv, orig, 0, sdf, body_min_y=-10.0)
    assert cut.body_crossings > metrics.MAX_BODY_CROSSINGS
    assert "body" in cut.failure_kinds
    assert any("cross the body" in m for m in cut.failures)
    beside = measure(pos + [0, 20.0, 0], faces, uv, orig, 0, sdf, body_min_y=-10.0)
    assert beside.body_crossings == 0 and "body" not in beside.failure_kinds


def test_self_intersection_gate_catches_cloth_passing_through_itself(monkeypatch):
    """Two sheets of one garment passing through each other (far from the body): their
    crossings are counted and, above the limit, fail the drape as "self"; the same two sheets
    apart pass. The limit is lowered to the count the geometry gives (GCD's 500 needs a whole
    garment's worth of interpenetration)."""
    v, f = _icosphere(10.0, 2)
    sdf = BodySDF(v, f)
    a, uva, fa = _grid(11, 1.0, (-5.0, 40.0, -5.0), (1, 0, 0), (0, 0, 1))
    b, uvb, fb = _grid(11, 1.0, (-5.0, 35.5, 0.3), (1, 0, 0), (0, 1, 0))

    def garment(offset):
        pos = np.concatenate([a, b + offset])
        uv = np.concatenate([uva, uvb + [0.0, 20.0]])
        faces = np.concatenate([fa, fb + len(a)])
        return pos, uv, faces, np.arange(len(pos))

    pos, uv, faces, orig = garment([0.0, 0.0, 0.0])
    crossed = measure(pos, faces, uv, orig, 0, sdf, body_min_y=-10.0)
    assert crossed.self_crossings >= 10 and crossed.ok      # under GCD's 500
    monkeypatch.setattr(metrics, "MAX_SELF_CROSSINGS", crossed.self_crossings - 1)
    again = measure(pos, faces, uv, orig, 0, sdf, body_min_y=-10.0)
    assert again.failure_kinds == ["self"] and "self-intersections" in again.failures[0]
    pos, uv, faces, orig = garment([0.0, 0.0, 20.0])             # the second sheet moved away
    apart = measure(pos, faces, uv, orig, 0, sdf, body_min_y=-10.0)
    assert apart.self_crossings == 0 and apart.ok
