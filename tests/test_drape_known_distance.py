"""The body kernels' distance bound (newton_solver._KnownDistance, ``surely_farther``): a vertex
whose last body query showed it farther off than the kernel acts, by more than it has moved
since, is not queried again. It must change nothing: the same drape bit for bit as with a query
of every vertex every time, and a vertex that came close must be queried."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from gcdts.drape import newton_solver as ns
from gcdts.drape.bodyprep import is_closed_surface
from gcdts.drape.newton_solver import NewtonConfig, simulate


def test_closed_surface_test_finds_holes_and_flipped_faces():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    assert is_closed_surface(sphere.faces)
    assert not is_closed_surface(sphere.faces[1:])                      # a hole
    flipped = sphere.faces.copy()
    flipped[0] = flipped[0, ::-1]
    assert not is_closed_surface(flipped)                               # one face turned over
    assert not is_closed_surface(np.concatenate([sphere.faces, sphere.faces[:1]]))  # doubled
    assert not is_closed_surface(np.zeros((0, 3), int))


def _box_mesh(wp):
    # a closed box 1 m wide, its top face at y = 0
    hull = trimesh.convex.convex_hull(np.array(
        [[x, y, z] for x in (-0.5, 0.5) for y in (-1.0, 0.0) for z in (-0.5, 0.5)]))
    return wp.Mesh(points=wp.array(hull.vertices, dtype=wp.vec3),
                   indices=wp.array(hull.faces.astype(np.int32).ravel(), dtype=int))


def test_collide_skips_only_vertices_certainly_out_of_reach():
    wp = ns._warp()
    mesh = _box_mesh(wp)
    # 1: known 5 cm off at this very point -> skipped (its fake record stays);
    # 2: known 2 cm off at a point 1.8 cm away, now 2 mm above -> queried and projected;
    # 3: 3 mm inside, nothing known -> projected
    q = wp.array(np.array([[0.0, 0.05, 0.0], [0.1, 0.002, 0.1], [0.2, -0.003, 0.0]]),
                 dtype=wp.vec3)
    v = wp.zeros(3, dtype=wp.vec3)
    known = ns._KnownDistance(wp, 3, True)
    known.x.assign(np.array([[0.0, 0.05, 0.0], [0.1, 0.02, 0.1], [0.0, 0.0, 0.0]]))
    known.d.assign(np.array([0.5, 0.02, -1.0]))
    wp.launch(ns._collide_kernel, 3, [mesh.id, q, v, 0.004, 0.0, 0.1, q, 0.0, *known.args()])
    out, d = q.numpy(), known.d.numpy()
    assert d[0] == pytest.approx(0.5)                      # not queried
    assert out[1, 1] == pytest.approx(0.004, abs=1e-6)     # came within reach: pushed out
    assert out[2, 1] == pytest.approx(0.004, abs=1e-6)
    # within reach (+ 1 mm) or inside, nothing is kept: the next call queries them again
    assert d[1] == -1.0 and d[2] == -1.0
    # an open body mesh never skips: vertex 0 is queried (its record replaced; none kept)
    known.d.assign(np.array([0.5, -1.0, -1.0]))
    known.reuse = 0
    wp.launch(ns._collide_kernel, 3, [mesh.id, q, v, 0.004, 0.0, 0.1, q, 0.0, *known.args()])
    assert known.d.numpy()[0] == -1.0


def _sheet(n=13, spacing=0.02, height=0.45):
    i, j = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    uv = np.stack([i.ravel(), j.ravel()], axis=1) * spacing
    pos = np.stack([uv[:, 0] - uv[:, 0].mean(), np.full(len(uv), height),
                    uv[:, 1] - uv[:, 1].mean()], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return pos, uv, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


@pytest.mark.parametrize("late", [False, True])
def test_the_bound_changes_no_drape(monkeypatch, late):
    """A sheet dropped on a sphere that grows back from its smoothed shape (the known distances
    must be forgotten while the body moves), with the late self-collision and its body contact
    or without: bit for bit the drape of a run that queries every vertex every time."""
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.2)
    body = np.asarray(sphere.vertices) + [0.0, 0.2, 0.0]
    pos, uv, faces = _sheet()
    cfg = NewtonConfig(max_frames=30, min_frames=30, sew_frames=0, grow_start=0, grow_end=12,
                       smooth_iterations=20, strain_limit=0.0, body_friction=0.5,
                       self_contact=late, self_contact_last=6 if late else 0,
                       late_body_contact=0.5 if late else 0.0)

    def run():
        return simulate(pos, faces, uv, faces, body, sphere.faces, np.zeros(0, int), cfg)

    fast = run()
    monkeypatch.setattr(ns, "is_closed_surface", lambda faces: False)
    every = run()
    assert fast.frames == every.frames
    assert np.array_equal(fast.positions, every.positions)
    assert np.array_equal(fast.velocities, every.velocities)
    # the sheet does lie on the sphere (the body kernels acted) and hangs off it (they skipped)
    r = np.linalg.norm(fast.positions - [0.0, 0.2, 0.0], axis=1)
    assert r.min() < 0.2 + 0.006 and r.max() > 0.2 + 0.02


def test_a_point_between_two_body_parts_is_not_taken_for_inside():
    """Warp's angle-weighted normal sign sums the normals of all faces at (almost) the closest
    distance, also of two body parts: midway between two facing boxes the normals cancel and the
    point reads "inside" (seen in a GCD drape: a vertex 7.8 cm off the body read 9.7 cm inside and
    would have been thrown onto the body). The winding number decides an inside verdict."""
    wp = ns._warp()
    boxes = [trimesh.creation.box(bounds=[[x0, 0.0, -0.1], [x0 + 0.2, 0.2, 0.1]])
             for x0 in (-0.25, 0.05)]
    both = trimesh.util.concatenate(boxes)
    mesh = wp.Mesh(points=wp.array(np.asarray(both.vertices), dtype=wp.vec3),
                   indices=wp.array(np.asarray(both.faces, np.int32).ravel(), dtype=int),
                   support_winding_number=True)

    @wp.kernel
    def normal_sign(mesh: wp.uint64, x: wp.array(dtype=wp.vec3), out: wp.array(dtype=float)):
        i = wp.tid()
        r = wp.mesh_query_point_sign_normal(mesh, x[i], 1.0)
        out[i] = r.sign

    pts = np.array([[0.0, 0.07, 0.013],       # midway, 5 cm from both boxes
                    [0.1, 0.07, 0.013],       # inside the right box
                    [0.15, 0.07, 0.15]])      # 5 cm in front of the right box
    x = wp.array(pts, dtype=wp.vec3)
    sign = wp.zeros(3, dtype=float)
    wp.launch(normal_sign, 3, [mesh.id, x, sign])
    assert sign.numpy()[0] == -1.0            # the defect the winding number guards against
    v = wp.zeros(3, dtype=wp.vec3)
    known = ns._KnownDistance(wp, 3, True)
    wp.launch(ns._collide_kernel, 3, [mesh.id, x, v, 0.004, 0.0, 0.1, x, 0.0, *known.args()])
    out, d = x.numpy(), known.d.numpy()
    assert np.array_equal(out[0], pts[0].astype(np.float32)) and d[0] == pytest.approx(0.05)
    assert out[1, 0] == pytest.approx(0.05 - 0.004, abs=1e-6)        # pushed out of the box
    assert d[1] == -1.0 and d[2] == pytest.approx(0.05, abs=1e-6)


def test_nothing_is_kept_where_the_bodys_own_surfaces_cross():
    """Where body parts interpenetrate (an arm into the torso at the armpit) the normal test's
    "outside" can be wrong: a point inside one part but outside the other's surface beside it.
    Kept as a bound, that verdict would skip a query that, a few millimetres on, finds the point
    inside (seen on a GCD design at the armpit); only a winding-number "outside" is kept."""
    wp = ns._warp()
    a = trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [0.2, 0.2, 0.2]])
    b = trimesh.creation.box(bounds=[[0.15, 0.09, 0.0], [0.35, 0.2, 0.2]])   # through a's side
    both = trimesh.util.concatenate([a, b])
    mesh = wp.Mesh(points=wp.array(np.asarray(both.vertices), dtype=wp.vec3),
                   indices=wp.array(np.asarray(both.faces, np.int32).ravel(), dtype=int),
                   support_winding_number=True)
    # inside b, 9 mm outside a's side face (the closest surface: the normal test says outside)
    p1 = np.array([[0.209, 0.1015, 0.1]])
    q = wp.array(p1, dtype=wp.vec3)
    v = wp.zeros(1, dtype=wp.vec3)
    known = ns._KnownDistance(wp, 1, True)
    wp.launch(ns._collide_kernel, 1, [mesh.id, q, v, 0.004, 0.0, 0.1, q, 0.0, *known.args()])
    assert np.array_equal(q.numpy(), p1.astype(np.float32))       # 9 mm "outside": left alone
    assert known.d.numpy()[0] == -1.0                               # but not kept as a bound
    # 3.8 mm on (less than 9 - 4 mm), b's bottom face is the closest: inside, pushed out
    p2 = np.array([[0.2125, 0.0995, 0.1]])
    q.assign(p2)
    wp.launch(ns._collide_kernel, 1, [mesh.id, q, v, 0.004, 0.0, 0.1, q, 0.0, *known.args()])
    assert q.numpy()[0, 1] == pytest.approx(0.09 - 0.004, abs=1e-6)
