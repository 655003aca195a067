"""Staged sewing (rest shapes morph from the stretched box-mesh triangles to the flat panels) and
the waist hold / floor of the Newton adapter."""

from __future__ import annotations

import numpy as np
import pytest

from gcdts.drape.sewing import RestMorph


def _edge_lengths_of_rest(inv_rest: np.ndarray) -> np.ndarray:
    """[F, 3] edge lengths of the rest triangles whose inverse edge matrices are given."""
    d = np.linalg.inv(inv_rest)                           # columns e1, e2
    e1, e2 = d[:, :, 0], d[:, :, 1]
    return np.stack([np.linalg.norm(e1, axis=1), np.linalg.norm(e2, axis=1),
                     np.linalg.norm(e2 - e1, axis=1)], axis=1)


def _lengths_3d(x, faces):
    a, b, c = x[faces[:, 0]], x[faces[:, 1]], x[faces[:, 2]]
    return np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - a, axis=1),
                     np.linalg.norm(c - b, axis=1)], axis=1)


@pytest.fixture
def strip():
    """Four triangles of a 2D strip; in 3D the first two are stretched 1.5x along u (a seam
    strip pulled across the body), the last two are at their panel shape and rotated."""
    uv = np.array([[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]], float)
    faces = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return uv, faces, q


def test_morph_ends_at_the_panel_shape_and_starts_at_the_box_shape(strip):
    uv, faces, q = strip
    start = np.c_[uv, np.zeros(len(uv))]
    start[:, 0] *= 1.5                                     # everything stretched 1.5x along u
    start = start @ q.T                                    # placed anywhere in 3D
    m = RestMorph(start, faces, uv, faces)
    np.testing.assert_allclose(m.inverse_rest(1.0), np.linalg.inv(m.d_panel), atol=1e-12)
    # at t = 0 every rest edge has its box-mesh (3D) length: no force at the start
    np.testing.assert_allclose(_edge_lengths_of_rest(m.inverse_rest(0.0)),
                               _lengths_3d(start, faces), rtol=1e-9)
    np.testing.assert_allclose(m.stretch, 1.5, rtol=1e-9)
    # in between, the rest u-length goes linearly from 1.5 to 1 (unit panel edges along u)
    mid = _edge_lengths_of_rest(m.inverse_rest(0.5))
    np.testing.assert_allclose(mid[[0, 2], 0], 1.25, rtol=1e-9)   # faces whose e1 is along u
    assert np.all(np.diff([_edge_lengths_of_rest(m.inverse_rest(t)).sum() for t in
                           np.linspace(0, 1, 5)]) < 0)


def test_compressed_triangles_start_at_their_panel_shape(strip):
    """A gathered seam compresses triangles in the box mesh: the stretch is clamped at 1, so no
    rest shape is ever smaller than the panel (the solver's constant system matrix, built from
    the panel shapes, stays an upper bound)."""
    uv, faces, q = strip
    start = np.c_[uv, np.zeros(len(uv))]
    start[:, 0] *= 0.6
    m = RestMorph(start @ q.T, faces, uv, faces)
    np.testing.assert_allclose(m.stretch, 1.0, atol=1e-9)
    for t in (0.0, 0.3, 1.0):
        np.testing.assert_allclose(_edge_lengths_of_rest(m.inverse_rest(t)),
                                   _edge_lengths_of_rest(np.linalg.inv(m.d_panel)), rtol=1e-9)


def test_unchanged_triangles_keep_their_shape_throughout(strip):
    uv, faces, q = strip
    start = (np.c_[uv, np.zeros(len(uv))] @ q.T) + [3.0, -2.0, 1.0]
    m = RestMorph(start, faces, uv, faces)
    for t in (0.0, 0.5, 1.0):
        np.testing.assert_allclose(m.inverse_rest(t), np.linalg.inv(m.d_panel), atol=1e-9)


def test_waist_hold_and_floor():
    """The waist attachment: hold 1 pins the ring's height, hold 2 is a floor (a band may ride
    up over a narrower waist, never slide down), hold 0 leaves it free."""
    pytest.importorskip("warp")
    import warp as wp

    from gcdts.drape import newton_solver as ns
    ns._warp()
    # a body far from the ring: nothing is "on the body", and the inward pull is off (step 0)
    bv = np.array([[10, 0, 10], [11, 0, 10], [10, 1, 10], [10, 0, 11]], float)
    bf = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.int32)
    mesh = wp.Mesh(points=wp.array(bv, dtype=wp.vec3), indices=wp.array(bf.ravel(), dtype=int))

    def run(hold):
        q = wp.array(np.array([[0.1, 0.5, 0.0], [0.1, 1.5, 0.0]]), dtype=wp.vec3)
        v = wp.array(np.array([[0.0, -1.0, 0.0], [0.0, -1.0, 0.0]]), dtype=wp.vec3)
        wp.launch(ns._attach_kernel, 2, [mesh.id, wp.array([0, 1], dtype=int),
                                         wp.array([1.0, 1.0], dtype=float), wp.vec2(0.0, 0.0),
                                         0.0, 0.008, hold, q, v])
        return q.numpy()[:, 1], v.numpy()[:, 1]

    y, vy = run(1)
    np.testing.assert_allclose(y, [1.0, 1.0])
    np.testing.assert_allclose(vy, [0.0, 0.0])
    y, vy = run(2)
    np.testing.assert_allclose(y, [1.0, 1.5])          # below: lifted to the floor; above: stays
    np.testing.assert_allclose(vy, [0.0, -1.0])        # no downward speed at the floor
    y, vy = run(0)
    np.testing.assert_allclose(y, [0.5, 1.5])


STRETCH = ("stretch", "only 92.0% of edges within ±10% of rest length (need 95%; p5 0.96, p95 1.13)")
BODY = ("body", "41 cloth edges cross the body (limit 35, GarmentCodeData's filter)")
FELL = ("fell", "garment fell or exploded (p99 distance to body 75 cm, lowest point -3 cm vs "
                "floor 0 cm)")
SELF = ("self", "812 cloth self-intersections (edge-triangle crossings; limit 500)")
UNSETTLED = ("settle", "did not settle in 110 frames (3.2% of the vertices still moved more than "
                       "0.03 cm in the last frame)")


def _fake_drape(pipeline, outcomes):
    """A drape_box_mesh stand-in: attempt k returns outcomes[k] (None: passes, a (kind,
    message) pair: that gate missed, an exception: raised)."""
    from gcdts.drape.metrics import DrapeQuality
    calls = []

    def drape(box, bv, bf, *, config, sdf, waist_level_cm, coarse_cache=None):
        calls.append(config)
        out = outcomes[len(calls) - 1]
        if isinstance(out, Exception):
            raise out
        q = DrapeQuality(0.0, 0.0, 1.0, 1.0, 1.0, 0.4, 1.0, 0.0, 0.0, True)
        if out is not None:
            q.fail(*out)
        return pipeline.DrapeResult(np.full((1, 3), float(len(calls))), q,
                                    {"simulate": 1.0, "measure": 0.5}, {"frames": 70})
    return drape, calls


def test_recipes_are_chosen_by_the_failure_kind_not_the_message(monkeypatch):
    """The fallback reads each missed gate's kind: a reworded message changes nothing, and a
    message that merely mentions another gate's words does not pull in that gate's recipes."""
    from gcdts.drape import pipeline
    from gcdts.drape.metrics import FAILURE_KINDS, DrapeQuality
    for outcomes, tried in [((("stretch", "edges too long"), None), ["coarse-vbd", "limited-vbd"]),
                            ((("body", "only 92.0% of edges within ±10% of rest length"), None),
                             ["coarse-vbd", "contact-vbd"]),
                            ((("fell", "only 92.0% of edges within ±10% of rest length"), None),
                             ["coarse-vbd", "soft-vbd"])]:
        drape, calls = _fake_drape(pipeline, outcomes)
        monkeypatch.setattr(pipeline, "drape_box_mesh", drape)
        r = pipeline.drape_with_recipes(None, None, None, sdf=object())
        assert [a["recipe"] for a in r.solver["attempts"]] == tried
        assert r.solver["attempts"][0]["failure_kinds"] == [outcomes[0][0]]
    assert set(FAILURE_KINDS) == set().union(*pipeline.RECIPE_TARGETS.values())
    with pytest.raises(ValueError, match="unknown drape failure kind 'wobbly'"):
        DrapeQuality(0.0, 0.0, 1.0, 1.0, 1.0, 0.4, 1.0, 0.0, 0.0, True).fail("wobbly", "x")


def test_recipes_fall_back_to_the_ones_that_target_the_missed_gates(monkeypatch):
    """drape_with_recipes: the first recipe always; a later one only when a gate it targets was
    missed by the first drape (limited-vbd and staged for stretch / settling, soft-vbd and snap
    for body crossings and falls, contact-vbd for self-intersections and body crossings, hang-vbd for falls); the first drape that
    passes is kept, else the first one; every attempt is recorded."""
    from gcdts.drape import pipeline

    order = list(pipeline.DEFAULT_RECIPES)
    assert order == ["coarse-vbd", "contact-vbd", "contact-plain-vbd", "contact-fine-vbd",
                     "limited-vbd", "staged", "soft-vbd", "snap"]
    cv, lv, sv, hv, ct = "coarse-vbd", "limited-vbd", "soft-vbd", "hang-vbd", "contact-vbd"
    cp, cf = "contact-plain-vbd", "contact-fine-vbd"
    for outcomes, fallback, tried, kept, recipe in [
            ((None,), True, [cv], 1.0, cv),
            ((STRETCH, None), True, [cv, lv], 2.0, lv),
            ((STRETCH, STRETCH, None), True, [cv, lv, "staged"], 3.0, "staged"),
            ((STRETCH, STRETCH, STRETCH), True, [cv, lv, "staged"], 1.0, cv),
            # body crossings: contact-vbd (its solve holds the cloth off the body) first
            ((BODY, None), True, [cv, ct], 2.0, ct),
            ((BODY, BODY, None), True, [cv, ct, sv], 3.0, sv),
            ((BODY, BODY, BODY, None), True, [cv, ct, sv, "snap"], 4.0, "snap"),
            # the first drape's misses choose: body crossings a fallback made do not add the
            # recipes for them
            ((UNSETTLED, BODY, BODY, None), True, [cv, lv, "staged"], 1.0, cv),
            ((SELF, BODY, None), True, [cv, ct, cp], 3.0, cp),
            ((SELF, None), True, [cv, ct], 2.0, ct),
            ((SELF, SELF, None), True, [cv, ct, cp], 3.0, cp),
            ((SELF, SELF, SELF, None), True, [cv, ct, cp, cf], 4.0, cf),
            ((SELF, SELF, SELF, SELF), True, [cv, ct, cp, cf], 1.0, cv),   # nothing else targets self
            ((STRETCH,), False, [cv], 1.0, cv)]:
        drape, calls = _fake_drape(pipeline, outcomes)
        monkeypatch.setattr(pipeline, "drape_box_mesh", drape)
        r = pipeline.drape_with_recipes(None, None, None, overrides={"friction": 0.05,
                                                                    "sew_frames": 7},
                                        fallback=fallback, sdf=object())
        assert [a["recipe"] for a in r.solver["attempts"]] == tried
        assert all(a["self_crossings"] == -1 and a["median_body_cm"] == 0.4
                   for a in r.solver["attempts"])          # each attempt's figures recorded
        assert len(calls) == len(tried) and r.vertices[0, 0] == kept
        assert r.solver["recipe"] == recipe
        assert r.seconds["simulate"] == len(tried) * 1.0
        # user overrides reach every recipe; a recipe's own fields win
        assert all(c.friction == 0.05 for c in calls)
        by = dict(zip(tried, calls))
        assert by["coarse-vbd"].solver == "vbd" and by["coarse-vbd"].coarse_spacing == 3.0
        assert by["coarse-vbd"].floor and by["coarse-vbd"].sew_frames == 7
        assert by["coarse-vbd"].strain_limit == 0.0
        assert lv not in by or (by[lv].solver == "vbd" and by[lv].strain_limit == 0.05
                                and by[lv].coarse_spacing == 3.0)
        assert "staged" not in by or (by["staged"].solver == "style3d"
                                      and by["staged"].sew_frames == 7)
        assert "snap" not in by or by["snap"].sew_frames == 0
        assert ct not in by or (by[ct].solver == "vbd" and by[ct].self_contact
                                and by[ct].coarse_spacing == 3.0 and by[ct].strain_limit == 0.0)
        assert all(c.self_contact == (name in (ct, cp, cf)) for name, c in by.items())
        assert ct not in by or by[ct].late_body_contact == 0.5
        assert cp not in by or (by[cp].late_body_contact == 0.0 and by[cp].self_contact_last == 200)
        # contact-fine-vbd: contact-vbd's late phase at Newton's schedule (5 substeps, a broad
        # phase each), the rest of contact-vbd as it is
        assert cf not in by or ((by[cf].late_substeps, by[cf].late_broadphase_every) == (5, 1)
                                and by[cf].late_body_contact == 0.5
                                and by[cf].settle_substeps == 2)
        assert "soft-vbd" not in by or (by["soft-vbd"].solver == "vbd"
                                        and by["soft-vbd"].coarse_spacing == 2.0
                                        and by["soft-vbd"].bend_ke == 0.1)

    # hang-vbd, when added (`--recipes ...,hang-vbd`), runs after the other fallbacks for a
    # fall, never for stretch alone
    for outcomes, tried, kept in [((FELL,) * 3 + (None,), [cv, sv, "snap", hv], 4.0),
                                  ((FELL,) * 4, [cv, sv, "snap", hv], 1.0),
                                  ((STRETCH,) * 3, [cv, lv, "staged"], 1.0)]:
        drape, calls = _fake_drape(pipeline, outcomes)
        monkeypatch.setattr(pipeline, "drape_box_mesh", drape)
        r = pipeline.drape_with_recipes(None, None, None, recipes=order + [hv], sdf=object())
        assert [a["recipe"] for a in r.solver["attempts"]] == tried and r.vertices[0, 0] == kept
        if hv in tried:
            c = calls[-1]
            assert (c.solver, c.coarse_spacing, c.bend_ke, c.coarse_frames, c.coarse_damping,
                    c.strain_limit) == ("vbd", 2.0, 0.1, 300, 0.01, 0.05)

    # contact-vbd is the fallback for self-intersections (and body crossings), tried second: a self failure
    # that first shows after a stretch failure's fallback does not go back to it
    for outcomes, tried, kept in [((SELF, None), [cv, ct], 2.0),
                                  ((STRETCH, SELF, SELF), [cv, lv, "staged"], 1.0),
                                  ((SELF, SELF, SELF, SELF), [cv, ct, cp, cf], 1.0)]:
        drape, calls = _fake_drape(pipeline, outcomes)
        monkeypatch.setattr(pipeline, "drape_box_mesh", drape)
        r = pipeline.drape_with_recipes(None, None, None, sdf=object())
        assert [a["recipe"] for a in r.solver["attempts"]] == tried and r.vertices[0, 0] == kept
        if ct in tried:
            c = calls[tried.index(ct)]
            assert c.self_contact and (c.solver, c.coarse_spacing, c.strain_limit,
                                       c.self_contact_last, c.style3d_contact_radius,
                                       c.late_soften_after, c.late_body_contact,
                                       c.late_body_radius) == ("vbd", 3.0, 0.0, 200, 0.0015, 60,
                                                               0.5, 0.005)
            assert (c.settle_substeps, c.late_substeps, c.late_broadphase_every) == (2, 2, 2)

    # a chosen order, as `--recipes snap,coarse-vbd` gives it (coarse-vbd targets every gate)
    drape, calls = _fake_drape(pipeline, (STRETCH, None))
    monkeypatch.setattr(pipeline, "drape_box_mesh", drape)
    r = pipeline.drape_with_recipes(None, None, None, recipes="snap,coarse-vbd", sdf=object())
    assert [c.solver for c in calls] == ["style3d", "vbd"] and r.solver["recipe"] == "coarse-vbd"
    with pytest.raises(ValueError, match="unknown drape recipe.*vbd2"):
        pipeline.check_recipes("staged,vbd2")


def test_a_recipe_that_raises_is_recorded_and_the_next_one_runs(monkeypatch):
    from gcdts.drape import pipeline
    err = pipeline.DrapeError("cloth solver failed: panel 'cuff' cannot be triangulated",
                              sample="x")
    # both 3 cm recipes cannot triangulate; staged (the full mesh) runs next
    drape, calls = _fake_drape(pipeline, (err, err, None))
    monkeypatch.setattr(pipeline, "drape_box_mesh", drape)
    r = pipeline.drape_with_recipes(None, None, None, sdf=object())
    assert r.solver["recipe"] == "staged" and r.vertices[0, 0] == 3.0
    first, second = r.solver["attempts"][:2]
    assert first["recipe"] == "coarse-vbd" and first["error"] and "triangulated" in first["failures"][0]
    assert second["recipe"] == "limited-vbd" and second["error"]
    drape, calls = _fake_drape(pipeline, (err, err, err))
    monkeypatch.setattr(pipeline, "drape_box_mesh", drape)
    with pytest.raises(pipeline.DrapeError, match="triangulated"):
        pipeline.drape_with_recipes(None, None, None, sdf=object())


def _settle_inputs(d):
    """The first GCD sample's 1 cm box mesh, its body, the panels' rest coordinates (m) and the
    waist ring: what _coarse_then_fine takes."""
    from gcdts.drape import pipeline
    from gcdts.drape.boxmesh import build_box_mesh
    from gcdts.gcd import read_sample
    from gcdts.gcd.body import read_body

    box = build_box_mesh(read_sample(d).pattern, 1.0)
    body = read_body(next(d.glob("*.obj")))
    return (box, body, pipeline.rest_coordinates(box) / 100.0,
            box.labelled_vertices("lower_interface"))


def test_attempts_share_an_identical_coarse_stage(monkeypatch, gcd_sample_dirs):
    """coarse-vbd and limited-vbd differ only in the full-mesh settle: with a shared cache the
    second attempt takes the first one's coarse drape instead of simulating it again; another
    coarse spacing simulates its own."""
    from gcdts.drape import newton_solver, pipeline

    calls = []

    def simulate(positions, faces, panel_uv, panel_faces, bv, bf, attach, config, **kw):
        calls.append((len(positions), config.strain_limit))
        return newton_solver.SimResult(np.asarray(positions, float), 3, 0.0, True, 0.0)

    monkeypatch.setattr(newton_solver, "simulate", simulate)
    box, body, rest, attach = _settle_inputs(gcd_sample_dirs[0])
    cache: dict = {}
    infos = []
    for recipe in ("coarse-vbd", "limited-vbd"):
        cfg = newton_solver.NewtonConfig(**pipeline.RECIPES[recipe])
        _, info = pipeline._coarse_then_fine(box, rest, attach, body.vertices, body.faces, cfg,
                                             None, cache)
        infos.append(info)
    coarse_n = infos[0]["n_vertices"]
    # coarse (limit off), settle (off), settle (on): the coarse stage ran once
    assert calls == [(coarse_n, 0.0), (box.n_orig, 0.0), (box.n_orig, 0.05)]
    assert [i["reused"] for i in infos] == [False, True]
    cfg = newton_solver.NewtonConfig(**pipeline.RECIPES["soft-vbd"])
    _, info = pipeline._coarse_then_fine(box, rest, attach, body.vertices, body.faces, cfg,
                                         None, cache)
    assert not info["reused"] and info["n_vertices"] > coarse_n and len(calls) == 5
    soft_n = info["n_vertices"]
    # hang-vbd: soft-vbd's mesh, but its coarse stage runs longer and less damped, so it is
    # simulated again, with those settings; the full-mesh settle keeps the recipe's own
    seen = []

    def simulate2(positions, faces, panel_uv, panel_faces, bv, bf, attach, config, **kw):
        seen.append(config)
        return newton_solver.SimResult(np.asarray(positions, float), 3, 0.0, True, 0.0)

    monkeypatch.setattr(newton_solver, "simulate", simulate2)
    cfg = newton_solver.NewtonConfig(**pipeline.RECIPES["hang-vbd"])
    _, info = pipeline._coarse_then_fine(box, rest, attach, body.vertices, body.faces, cfg,
                                         None, cache)
    coarse, settle = seen
    assert not info["reused"] and info["n_vertices"] == soft_n
    assert (coarse.max_frames, coarse.min_frames, coarse.damping) == (300, 240, 0.01)
    assert coarse.strain_limit == 0.0 and coarse.solver == "vbd"
    assert settle.solver == "style3d" and settle.damping == cfg.damping == 0.05
    assert settle.max_frames == 200 and settle.strain_limit == 0.05
    # the settle at 2 substeps a frame (settle_substeps), the coarse VBD stage at the default 5
    assert settle.substeps == 2 and coarse.substeps == 5 and coarse.settle_substeps == 0
    # the settle's Style3D iterations (settle_iterations), none of the coarse stage's business
    assert settle.iterations == (cfg.settle_iterations or cfg.iterations)
    assert coarse.settle_iterations == 0
    # Coulomb friction against the body in the settle only (the coarse stage keeps its tuned
    # contact), and no inward waist pull there (it disturbed nearly static garments)
    assert settle.body_friction == 0.5 and coarse.body_friction == 0.0
    assert settle.attach_pull == 0.0 and coarse.attach_pull == cfg.attach_pull > 0


def test_contact_vbd_resumes_coarse_vbds_settle(monkeypatch, gcd_sample_dirs):
    """contact-vbd's settle before its late self-collision is coarse-vbd's: with a shared cache it
    starts from coarse-vbd's settled state (simulate's resume) instead of simulating that settle
    again; limited-vbd (another settle) and a cache-less contact-vbd simulate their own."""
    from gcdts.drape import newton_solver, pipeline

    calls = []

    def simulate(positions, faces, panel_uv, panel_faces, bv, bf, attach, config, **kw):
        calls.append((config.self_contact, kw.get("resume")))
        p = np.asarray(positions, float)
        return newton_solver.SimResult(p + 0.01 * len(calls), 40, 0.0, True, 0.0,
                                       velocities=np.zeros_like(p))

    monkeypatch.setattr(newton_solver, "simulate", simulate)
    box, body, rest, attach = _settle_inputs(gcd_sample_dirs[0])

    def run(recipe, cache):
        cfg = newton_solver.NewtonConfig(**pipeline.RECIPES[recipe])
        return pipeline._coarse_then_fine(box, rest, attach, body.vertices, body.faces, cfg,
                                          None, cache)

    cache: dict = {}
    settle, info = run("coarse-vbd", cache)
    assert not info["settle_resumed"] and settle.frames == 80     # coarse 40 + settle 40
    _, info = run("contact-vbd", cache)
    assert info["settle_resumed"] and info["reused"]
    prior = calls[-1][1]
    # resumed from coarse-vbd's settle itself (its own frames, not the coarse ones added)
    assert calls[-1][0] and prior is not None and prior.frames == 40
    assert np.array_equal(prior.positions, settle.positions)
    # contact-plain-vbd after it: coarse-vbd's settle again, not contact-vbd's end
    _, info = run("contact-plain-vbd", cache)
    assert info["settle_resumed"] and calls[-1][1] is prior
    _, info = run("contact-fine-vbd", cache)       # its late phase's own substeps: resumed too
    assert info["settle_resumed"] and calls[-1][1] is prior
    _, info = run("limited-vbd", cache)
    assert not info["settle_resumed"] and calls[-1][1] is None
    _, info = run("contact-vbd", None)
    assert not info["settle_resumed"] and calls[-1][1] is None


def test_the_coarse_stage_records_the_crossings_its_carried_drape_starts_with(monkeypatch,
                                                                            gcd_sample_dirs):
    """_coarse_then_fine records the self crossings of the coarse drape carried to the full mesh
    (start_self_crossings), counted once per coarse stage: none for a coarse drape that is the
    box mesh as laid out, many when the coarse drape's front is pushed through its back."""
    from gcdts.drape import newton_solver, pipeline
    from gcdts.drape.intersect import self_crossings
    from gcdts.drape.transfer import transfer_positions

    fold = {"on": False}
    coarse_out = {}

    def simulate(positions, faces, panel_uv, panel_faces, bv, bf, attach, config, **kw):
        p = np.asarray(positions, float).copy()
        if config.solver == "vbd":                      # the coarse stage
            if fold["on"]:
                z = np.median(p[:, 2])
                front = p[:, 2] > z
                p[front, 2] = z - 3.0 * (p[front, 2] - z)   # the front pushed through the back
            coarse_out["p"] = p
        return newton_solver.SimResult(p, 3, 0.0, True, 0.0, velocities=np.zeros_like(p))

    monkeypatch.setattr(newton_solver, "simulate", simulate)
    box, body, rest, attach = _settle_inputs(gcd_sample_dirs[0])
    cfg = newton_solver.NewtonConfig(**pipeline.RECIPES["coarse-vbd"])
    counts = []
    for on in (False, True):
        fold["on"] = on
        cache: dict = {}
        _, info = pipeline._coarse_then_fine(box, rest, attach, body.vertices, body.faces, cfg,
                                             None, cache)
        coarse = next(v[0] for k, v in cache.items() if k[0] != "settle" and k[0] != "start")
        start = transfer_positions(coarse, coarse_out["p"][coarse.orig_id], box)
        assert info["start_self_crossings"] == self_crossings(start * 100.0, box.welded_faces)
        counts.append(info["start_self_crossings"])
        # a second recipe on the same coarse stage takes the count from the cache
        _, again = pipeline._coarse_then_fine(
            box, rest, attach, body.vertices, body.faces,
            newton_solver.NewtonConfig(**pipeline.RECIPES["contact-vbd"]), None, cache)
        assert again["reused"] and again["start_self_crossings"] == counts[-1]
    assert counts[0] < counts[1] and counts[1] > 50, counts
