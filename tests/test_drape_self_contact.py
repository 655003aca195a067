"""Cloth self-collision in the settle's last frames (NewtonConfig.self_contact_last): two sheets of
one garment cut through each other are pulled apart, which the settle without it leaves crossed."""

from __future__ import annotations

import numpy as np

from gcdts.drape.intersect import self_crossings
from gcdts.drape.newton_solver import NewtonConfig, simulate


def _grid(n, spacing, origin, ax0, ax1):
    i, j = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    uv = np.stack([i.ravel(), j.ravel()], axis=1) * spacing
    pos = np.asarray(origin, float) + uv[:, :1] * np.asarray(ax0, float) + \
        uv[:, 1:] * np.asarray(ax1, float)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return pos, uv, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def _crossed_sheets():
    """A horizontal 10 cm sheet and a vertical one through its middle (metres), far above a small
    body: positions, panel coordinates, faces, body vertices, body faces."""
    a, uva, fa = _grid(11, 0.01, (-0.05, 0.40, -0.05), (1, 0, 0), (0, 0, 1))
    b, uvb, fb = _grid(11, 0.01, (-0.05, 0.355, 0.003), (1, 0, 0), (0, 1, 0))
    pos, uv = np.concatenate([a, b]), np.concatenate([uva, uvb + [0.0, 0.2]])
    faces = np.concatenate([fa, fb + len(a)])
    body = np.array([[0, -2, 0], [0.1, -2, 0], [0, -2, 0.1], [0, -1.9, 0]], float)
    body_faces = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    return pos, uv, faces, body, body_faces


def test_late_self_collision_untangles_two_sheets_cut_through_each_other():
    pos, uv, faces, body, body_faces = _crossed_sheets()
    assert self_crossings(pos, faces) >= 10
    common = dict(max_frames=3, min_frames=3, sew_frames=0, grow_end=0, smooth_iterations=0,
                  strain_limit=0.0)
    plain = simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int),
                     NewtonConfig(**common))
    assert plain.frames == 3 and self_crossings(plain.positions, faces) >= 10
    late = simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int),
                    NewtonConfig(**common, self_contact=True, self_contact_last=10))
    # the sheets fall freely (never settled): the cap, then 10 frames with self-collision
    assert late.frames == 13 and not late.settled
    assert self_crossings(late.positions, faces) == 0


def test_late_self_collision_softens_after_its_first_frames(monkeypatch):
    """late_soften_after: Style3D's untangling pushes with a fixed force while a crossing lasts
    and kept whole garments moving (docs/draping.md); after that many late frames the contact and
    untangling stiffnesses are scaled by late_soft_scale, the sheets still come apart."""
    from newton._src.solvers.style3d.collision.collision import Collision

    seen = []
    original = Collision.accumulate_contact_force

    def spy(self, *args, **kw):
        seen.append((self.stiff_vf, self.stiff_ee, self.stiff_ef))
        return original(self, *args, **kw)

    monkeypatch.setattr(Collision, "accumulate_contact_force", spy)
    pos, uv, faces, body, body_faces = _crossed_sheets()
    cfg = NewtonConfig(max_frames=3, min_frames=3, sew_frames=0, grow_end=0,
                       smooth_iterations=0, strain_limit=0.0, self_contact=True,
                       self_contact_last=10, late_soften_after=6, late_soft_scale=0.1)
    late = simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int), cfg)
    assert late.frames == 13
    per_frame = cfg.substeps * cfg.iterations
    assert len(seen) == 10 * per_frame
    full, soft = seen[:6 * per_frame], seen[6 * per_frame:]
    assert set(full) == {(0.5, 0.1, 1.0)}                 # Style3D's own stiffnesses
    assert len(set(soft)) == 1 and np.allclose(soft[0], (0.05, 0.01, 0.1))
    assert self_crossings(late.positions, faces) == 0


def test_late_broad_phase_every_few_substeps_and_fewer_late_substeps(monkeypatch):
    """late_broadphase_every / late_substeps: the late self-collision's broad phase (Style3D's
    candidate queries) runs on every k-th substep only, the substeps between reuse its candidate
    lists; late_substeps sets the late frames' substeps. The sheets still come apart."""
    from newton._src.solvers.style3d.collision.collision import Collision

    queries, solves = [], []
    begin, accumulate = Collision.frame_begin, Collision.accumulate_contact_force

    def spy_begin(self, q, qd, dt):
        queries.append(dt)
        return begin(self, q, qd, dt)

    def spy_accumulate(self, dt, *args, **kw):
        solves.append(dt)
        return accumulate(self, dt, *args, **kw)

    monkeypatch.setattr(Collision, "frame_begin", spy_begin)
    monkeypatch.setattr(Collision, "accumulate_contact_force", spy_accumulate)
    pos, uv, faces, body, body_faces = _crossed_sheets()
    common = dict(max_frames=3, min_frames=3, sew_frames=0, grow_end=0, smooth_iterations=0,
                  strain_limit=0.0, self_contact=True, self_contact_last=10)
    every = simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int),
                     NewtonConfig(**common))
    cfg = NewtonConfig(**common)
    assert len(queries) == 10 * cfg.substeps                # Newton's schedule: every substep
    assert self_crossings(every.positions, faces) == 0
    queries.clear(), solves.clear()
    cfg = NewtonConfig(**common, late_broadphase_every=3, late_substeps=4)
    late = simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int), cfg)
    assert late.frames == 13
    # substeps 0 and 3 of each late frame query; every substep solves, at the late dt
    assert len(queries) == 10 * 2 and len(solves) == 10 * 4 * cfg.iterations
    assert np.allclose(solves, 1.0 / cfg.fps / 4)
    assert self_crossings(late.positions, faces) == 0
    assert not np.array_equal(late.positions, every.positions)


def test_late_iterations_set_the_late_phases_nonlinear_iterations(monkeypatch):
    """late_iterations / late_linear_iterations: Style3D's non-linear (and PCG) iterations per
    substep once the late self-collision is on; the frames before keep ``iterations``."""
    from newton._src.solvers.style3d.collision.collision import Collision
    from newton.solvers import SolverStyle3D

    solves, iters = [], []
    accumulate, step = Collision.accumulate_contact_force, SolverStyle3D.step

    def spy_accumulate(self, dt, *args, **kw):
        solves.append(dt)
        return accumulate(self, dt, *args, **kw)

    def spy_step(self, *args, **kw):
        iters.append((self.config.iterations, self.config.linear_iterations))
        return step(self, *args, **kw)

    monkeypatch.setattr(Collision, "accumulate_contact_force", spy_accumulate)
    monkeypatch.setattr(SolverStyle3D, "step", spy_step)
    pos, uv, faces, body, body_faces = _crossed_sheets()
    cfg = NewtonConfig(max_frames=3, min_frames=3, sew_frames=0, grow_end=0, smooth_iterations=0,
                       strain_limit=0.0, self_contact=True, self_contact_last=10,
                       late_iterations=2, late_linear_iterations=6)
    late = simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int), cfg)
    assert late.frames == 13
    assert len(solves) == 10 * cfg.substeps * 2             # 2 non-linear iterations a substep
    linear = SolverStyle3D.Config().linear_iterations
    assert iters[:3 * cfg.substeps] == [(cfg.iterations, linear)] * (3 * cfg.substeps)
    assert set(iters[3 * cfg.substeps:]) == {(2, 6)}
    assert self_crossings(late.positions, faces) == 0


def test_late_self_collision_resumed_from_the_settle_is_the_whole_run():
    """simulate(resume=...): the settle before the late self-collision is the run without
    self-collision frame for frame, so contact-vbd goes on from coarse-vbd's end instead of
    simulating that settle again; the result is the whole run's, bit for bit."""
    pos, uv, faces, body, body_faces = _crossed_sheets()
    common = dict(max_frames=4, min_frames=3, sew_frames=0, grow_end=0, smooth_iterations=0,
                  strain_limit=0.0, body_friction=0.5)
    late = dict(self_contact=True, self_contact_last=8, late_soften_after=3)
    plain = simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int),
                     NewtonConfig(**common))
    assert plain.frames == 4 and plain.velocities.shape == pos.shape
    whole = simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int),
                     NewtonConfig(**common, **late))
    resumed = simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int),
                       NewtonConfig(**common, **late), resume=plain)
    assert whole.frames == resumed.frames == 12
    assert np.array_equal(whole.positions, resumed.positions)
    assert np.array_equal(whole.velocities, resumed.velocities)
    assert whole.non_static == resumed.non_static and whole.settled == resumed.settled
    # the collision did work after the resume: the crossings the plain run kept are gone
    assert self_crossings(plain.positions, faces) >= 10 and self_crossings(resumed.positions, faces) == 0
    # a run that has no late phase cannot resume
    import pytest
    with pytest.raises(ValueError, match="resume"):
        simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int),
                 NewtonConfig(**common), resume=plain)


def test_late_body_contact_pushes_cloth_out_of_the_body_inside_the_solve():
    """late_body_contact: Style3D's collision also accumulates the body contact, a penalty of
    stiff x the vertex's system diagonal along the body normal within late_body_radius, with its
    Hessian; a vertex farther off is left alone, one inside is pushed out."""
    import warp as wp

    from gcdts.drape import newton_solver as ns

    ns._warp()
    # the body: a closed box 1 m wide, top face at y = 0
    body = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-1.0, 0.0) for z in (-0.5, 0.5)])
    import trimesh
    hull = trimesh.convex.convex_hull(body)
    mesh = wp.Mesh(points=wp.array(hull.vertices, dtype=wp.vec3),
                   indices=wp.array(hull.faces.astype(np.int32).ravel(), dtype=int))

    class Fake:
        def __init__(self, n):
            self.hess = wp.zeros(n, dtype=wp.mat33)
            self.calls = 0

        def accumulate_contact_force(self, dt, it, state_in, state_out, contacts, forces, q_prev,
                                     stiffness=None):
            self.calls += 1

        def contact_hessian_diagonal(self):
            return self.hess

    q = np.array([[0.0, 0.002, 0.0],      # 2 mm above the top: within the 5 mm radius
                  [0.1, 0.02, 0.1],       # 2 cm above: untouched
                  [0.2, -0.003, 0.0]])    # 3 mm inside
    fake = Fake(len(q))
    known = ns._KnownDistance(wp, len(q), True)
    ns._add_body_penalty(wp, fake, mesh, 0.005, 0.5, known)

    class St:
        particle_q = wp.array(q, dtype=wp.vec3)

    forces = wp.zeros(len(q), dtype=wp.vec3)
    diag = wp.array(np.array([100.0, 100.0, 200.0]), dtype=float)
    fake.accumulate_contact_force(0.01, 0, St, St, None, forces, St.particle_q, diag)
    f, h = forces.numpy(), fake.hess.numpy()
    assert fake.calls == 1                                 # Style3D's own contact still runs
    assert np.allclose(f[0], [0.0, 0.5 * 100 * 0.003, 0.0], atol=1e-6)
    assert np.allclose(f[1], 0.0) and np.allclose(h[1], 0.0)
    assert np.allclose(f[2], [0.0, 0.5 * 200 * 0.008, 0.0], atol=1e-5)
    assert np.allclose(h[0], np.diag([0.0, 50.0, 0.0]), atol=1e-4)
