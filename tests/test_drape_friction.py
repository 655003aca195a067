"""Coulomb friction of the body contact (NewtonConfig.body_friction): cloth resting on a slope
flatter than its friction angle stays where it lies; with the velocity-proportional friction
alone it creeps down (the creep that kept GCD skirts from GCD's static state)."""

from __future__ import annotations

import numpy as np

from gcdts.drape.newton_solver import NewtonConfig, non_static_share, simulate
from tests.test_drape_self_contact import _grid


def _slope(angle_deg):
    """A 1 m x 0.1 m x 1 m slab (closed, outward faces) whose top face is the plane through the
    origin tilted by ``angle_deg`` about z (downhill: -x)."""
    x, y, z = np.meshgrid([-0.5, 0.5], [-0.1, 0.0], [-0.5, 0.5], indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), z.ravel()], 1)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    th = np.radians(angle_deg)
    rot = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    return v @ rot.T, faces, rot


def _drape_on_slope(mu, frames=60):
    body, body_faces, rot = _slope(20.0)
    pos, uv, faces = _grid(11, 0.01, (-0.05, 0.0045, -0.05), (1, 0, 0), (0, 0, 1))
    pos = pos @ rot.T
    cfg = NewtonConfig(max_frames=frames, min_frames=frames, sew_frames=0, grow_end=0,
                       smooth_iterations=0, strain_limit=0.0, attach_pull=0.0, body_friction=mu)
    res = simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int), cfg)
    return pos, res


def test_the_slab_normals_point_out():
    body, body_faces, _ = _slope(0.0)
    e = np.cross(body[body_faces[:, 1]] - body[body_faces[:, 0]],
                 body[body_faces[:, 2]] - body[body_faces[:, 0]])
    centre = body[body_faces].mean(axis=1) - body.mean(axis=0)
    assert (np.einsum("ij,ij->i", e, centre) > 0).all()


def test_coulomb_friction_holds_cloth_on_a_slope_that_it_slides_down_without():
    start, slid = _drape_on_slope(0.0)
    _, held = _drape_on_slope(0.5)          # tan 20° = 0.36 < 0.5: inside the friction cone
    moved_slid = np.linalg.norm(slid.positions.mean(0) - start.mean(0))
    moved_held = np.linalg.norm(held.positions.mean(0) - start.mean(0))
    assert moved_slid > 0.02                # measured 3.5 cm down the slope in one second
    assert moved_held < 0.005               # 0.6 mm: it settles onto the slope, then stays
    # and the held sheet is static by GCD's rule, the sliding one is not
    assert held.non_static < 0.015 < slid.non_static


def test_friction_does_not_hold_cloth_on_a_slope_steeper_than_its_angle():
    # tan 45° = 1 > 0.5: it slides, more slowly (measured 2.0 cm in 0.5 s, 3.6 cm without
    # friction; the position-level rule holds somewhat steeper than atan 0.5 = 27°: 30° held)
    body, body_faces, rot = _slope(45.0)
    pos, uv, faces = _grid(11, 0.01, (-0.05, 0.0045, -0.05), (1, 0, 0), (0, 0, 1))
    pos = pos @ rot.T
    cfg = NewtonConfig(max_frames=30, min_frames=30, sew_frames=0, grow_end=0,
                       smooth_iterations=0, strain_limit=0.0, body_friction=0.5)
    res = simulate(pos, faces, uv, faces, body, body_faces, np.zeros(0, int), cfg)
    assert np.linalg.norm(res.positions.mean(0) - pos.mean(0)) > 0.01
    assert non_static_share(res.positions - pos) > 0.5
