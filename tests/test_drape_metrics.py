"""Drape quality metrics and gates: exact on synthetic cases, and measured on GCD's own sims."""

from __future__ import annotations

import numpy as np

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
    # 20 cm away: not resting on the body
    far = measure(rest + [0, 20.0, 0], faces, uv, orig, 0, sdf, body_min_y=-10.0)
    assert any("not resting" in m for m in far.failures) and "resting" in far.failure_kinds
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


def test_gcd_own_sims_against_the_gates(gcd_sample_dirs, garmentcode_assets):
    """GCD's sims measured with our gates on the bodies GCD draped them on (docs/draping.md
    records the table; the two dresses' folders hold the _apart mesh of their _straight body,
    reposed here: gcdts.gcd.read_sample_body). Three of the five pass: rand_2CU0AIB2VI has 90% of
    edges within ±10% (GCD's solver leaves the pants' hems stretched), and the gored dress
    rand_0AAY3NQH8J hangs 3.4 cm from its body (its skirt 5.2 cm): GCD's own drape misses our
    resting gate. On the _apart mesh it was 5-7% inside the legs instead."""
    passed, resting = {}, {}
    for d in gcd_sample_dirs:
        s = read_sample(d)
        body, _ = read_sample_body(d, s.measurements, [garmentcode_assets / "bodies"])
        q = measure(s.sim_vertices, s.faces, s.uv2d, s.orig_id, s.n_stitch_vertices,
                    BodySDF(body.vertices, body.faces), float(body.vertices[:, 1].min()))
        assert q.seam_gap_cm == 0.0            # GCD welds its seams
        assert q.inside_fraction < 0.001       # GCD rejects sims that cut into the body
        assert 0.3 < q.median_body_cm < 4.0
        assert 0 <= q.body_crossings <= 35 and 0 <= q.self_crossings <= 300   # GCD's limits
        passed[d.name] = q.ok
        resting[d.name] = q.median_body_cm
    assert passed == {"rand_0AAY3NQH8J": False, "rand_0YN1FIW5GU": True, "rand_2CU0AIB2VI": False,
                      "rand_3MX8P0MTR6": True, "rand_ZQFHURJ27G": True}
    assert resting["rand_0AAY3NQH8J"] > 3.0 > max(v for k, v in resting.items()
                                                   if k != "rand_0AAY3NQH8J")
