"""VBD's dihedral bending on our own kernel (gcdts.drape.vbd_bending): the closed-form angle
gradient against finite differences, the per-vertex force and Hessian against Newton's own
evaluation on a GCD pattern's coarse mesh, the solver steps as Newton's does, and the paths a
configuration takes."""


from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gcdts.drape.boxmesh import build_box_mesh
from gcdts.drape.newton_solver import NewtonConfig, _build, _warp
from gcdts.drape.pipeline import RECIPES, rest_coordinates
from gcdts.drape.vbd_bending import _bending_kernel, both_bendings, make_vbd_solver
from gcdts.pattern import load_pattern

SPECS = Path(__file__).resolve().parents[2] / "shared" / "data" / "gcd" / "specs"
DESIGN = "rand_BNWSZNFQ6F"


def _theta(x0, x1, x2, x3):
    """Newton's signed dihedral angle of the edge (x2, x3) between (x0, x2, x3) and (x1, x3, x2)."""
    n0, n1, e = np.cross(x2 - x0, x3 - x0), np.cross(x3 - x1, x2 - x1), x3 - x2
    m0, m1 = n0 / np.linalg.norm(n0), n1 / np.linalg.norm(n1)
    return np.arctan2(np.dot(np.cross(m0, m1), e / np.linalg.norm(e)), np.dot(m0, m1))


@pytest.fixture(scope="module")
def coarse_model():
    wp = _warp()
    import newton
    pat = load_pattern(SPECS / DESIGN / f"{DESIGN}_specification.json")
    coarse = build_box_mesh(pat, 3.0, own_vertex=False)

    def build(**over):
        cfg = replace(NewtonConfig(), **RECIPES["coarse-vbd"], **over)
        return _build(cfg, wp, newton, coarse.welded_vertices / 100.0, coarse.welded_faces,
                      rest_coordinates(coarse) / 100.0, coarse.faces)
    return wp, coarse, build


def _one_hinge(wp, x, stiffness=2.0, rest_angle=0.3, order_vertex=None):
    """Our kernel's (force, Hessian) on each vertex of one hinge (edge rows (o0, o1, a, b))."""
    import newton  # noqa: F401  (MeshAdjacencyData)
    from newton._src.utils.mesh import MeshAdjacencyData
    adj = MeshAdjacencyData()
    # each vertex is adjacent to edge 0 with its own order (0..3)
    adj.v_adj_edges = wp.array(np.array([0, 0, 0, 1, 0, 2, 0, 3], np.int32), dtype=wp.int32)
    adj.v_adj_edges_offsets = wp.array(np.array([0, 2, 4, 6, 8], np.int32), dtype=wp.int32)
    f = wp.zeros(4, dtype=wp.vec3)
    h = wp.zeros(4, dtype=wp.mat33)
    wp.launch(_bending_kernel(wp), dim=4, inputs=[
        wp.array(np.arange(4, dtype=np.int32), dtype=wp.int32), wp.array(x, dtype=wp.vec3),
        wp.array(np.array([[0, 1, 2, 3]], np.int32), dtype=wp.int32),
        wp.array([rest_angle], dtype=float), wp.array([1.5], dtype=float),
        wp.array([stiffness], dtype=float), adj, f, h])
    return f.numpy().astype(np.float64), h.numpy().astype(np.float64)


def test_force_is_minus_the_energy_gradient_by_finite_differences():
    wp = _warp()
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(size=(4, 3))
        k, L, t0 = 2.0, 1.5, 0.3
        force, hess = _one_hinge(wp, x, k, t0)
        energy = lambda y: 0.5 * k * L * (_theta(*y) - t0) ** 2  # noqa: E731
        grad = np.zeros((4, 3))
        for i in range(4):
            for j in range(3):
                up, dn = x.copy(), x.copy()
                up[i, j] += 1e-6
                dn[i, j] -= 1e-6
                grad[i, j] = (energy(up) - energy(dn)) / 2e-6
        np.testing.assert_allclose(force, -grad, rtol=2e-3, atol=2e-4 * np.abs(grad).max())
        # the Gauss-Newton Hessian k L g gᵀ: symmetric, positive semi-definite, rank one
        for i in range(4):
            np.testing.assert_allclose(hess[i], hess[i].T, atol=1e-5 * np.abs(hess[i]).max())
            assert np.linalg.eigvalsh(hess[i]).min() > -1e-5 * np.abs(hess[i]).max()
        # forces balance (the energy is translation invariant)
        np.testing.assert_allclose(force.sum(0), 0.0, atol=1e-4 * np.abs(force).max())


def test_a_wrong_gradient_sign_is_caught():
    """The defect the finite-difference test exists for: an end vertex's gradient with its
    sign flipped (the first form of the derivation had both) gives the wrong force."""
    rng = np.random.default_rng(4)
    x = rng.normal(size=(4, 3))
    x0, x1, x2, x3 = x
    n0, n1, e = np.cross(x2 - x0, x3 - x0), np.cross(x3 - x1, x2 - x1), x3 - x2
    le = np.linalg.norm(e)
    w0, w1 = n0 / n0.dot(n0), n1 / n1.dot(n1)
    ours = np.dot(x3 - x0, e) / le * w0 + np.dot(x3 - x1, e) / le * w1
    fd = np.zeros(3)
    for j in range(3):
        up, dn = x.copy(), x.copy()
        up[2, j] += 1e-6
        dn[2, j] -= 1e-6
        fd[j] = (_theta(*up) - _theta(*dn)) / 2e-6
    np.testing.assert_allclose(ours, fd, rtol=1e-4, atol=1e-6)
    assert np.abs(-ours - fd).max() > 0.1 * np.abs(fd).max()


def test_matches_newtons_bending_on_a_gcd_coarse_mesh(coarse_model):
    wp, coarse, build = coarse_model
    model, solver = build()
    assert solver.bending_path == "own"
    n = model.particle_count
    # crumple the mesh so that every hinge bends (the rest shape is flat: θ₀ = 0)
    rng = np.random.default_rng(1)
    pos = coarse.welded_vertices / 100.0 + rng.normal(scale=0.01, size=(n, 3))
    (fo, ho), (fn, hn) = both_bendings(wp, model, solver, pos)
    assert np.abs(fn).max() > 0
    assert np.abs(fo - fn).max() <= 1e-5 * np.abs(fn).max()
    assert np.abs(ho - hn).max() <= 1e-5 * np.abs(hn).max()
    # Newton's solve on our path sees no bending stiffness of its own (no double counting)
    assert float(np.abs(solver._no_bending.numpy()[:, 0]).max()) == 0.0
    assert float(solver._bend_stiffness.numpy().max()) > 0.0


def test_steps_as_newtons_solver(coarse_model):
    """A few substeps of the coarse mesh falling: the same positions to float precision."""
    wp, coarse, build = coarse_model
    res = {}
    for mode in ("own", "newton"):
        model, solver = build(vbd_bending=mode)
        assert solver.bending_path == mode
        model.set_gravity((0.0, -9.81, 0.0))
        s0, s1, control = model.state(), model.state(), model.control()
        for _ in range(6):
            s0.clear_forces()
            solver.step(s0, s1, control, None, 1.0 / 300.0)
            s0, s1 = s1, s0
        res[mode] = s0.particle_q.numpy()
    start = coarse.welded_vertices / 100.0
    moved = np.linalg.norm(res["newton"] - start, axis=1).max()
    assert moved > 1e-3
    assert np.linalg.norm(res["own"] - res["newton"], axis=1).max() < 1e-4 * max(moved, 1.0)


def test_configurations_outside_the_path_keep_newtons_solver(coarse_model):
    wp, coarse, build = coarse_model
    _, solver = build(self_contact=True)
    assert getattr(solver, "bending_path", "newton") == "newton"
    model, solver = build()
    assert solver.bending_path == "own"
    assert make_vbd_solver(model, 2, "newton").bending_path == "newton"
    with pytest.raises(ValueError, match="vbd_bending"):
        make_vbd_solver(model, 2, "fast")
