"""How fast does a cloth sheet fall in Newton's Style3D? (the solver's response to slow, large motion)

    python tools/probe_sheet.py

A 40 × 40 cm sheet (1 cm Delaunay mesh, jittered interior points), pinned along one edge and
released horizontally at y = 1 m, with the drape adapter's cloth settings. Prints the height of
its free edge every 10 frames (60 fps) for variants of the solver settings: hanging, the edge is
at 0.60 m; in free fall it would get there in about 0.35 s (21 frames). Drapes of wide panels
(circle skirts, tiers, hoods) inherit whatever this probe shows (docs/draping.md). The last row
is Newton's VBD solver on the same sheet, for comparison (the drape uses it on a 3 cm
mesh in the coarse-vbd recipe).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

VARIANTS = [
    ("drape defaults (stretch 1000 N/m, 5 substeps × 4 iterations, damping 0.05)", {}),
    ("no damping", {"damping": 0.0}),
    ("16 non-linear iterations", {"iterations": 16}),
    ("50 PCG iterations", {"linear_iterations": 50}),
    ("20 substeps × 1 iteration", {"substeps": 20, "iterations": 1, "damping": 0.0125}),
    ("stretch 100 N/m", {"stretch_ke": 100.0}),
]


def sheet(size=0.4, h=0.01):
    """[N, 2] jittered grid points of a size × size sheet and its Delaunay triangles (ccw)."""
    from scipy.spatial import Delaunay

    n = int(round(size / h)) + 1
    g = np.linspace(0.0, size, n)
    uv = np.array([(x, y) for y in g for x in g])
    inner = (uv > 1e-9).all(axis=1) & (uv < size - 1e-9).all(axis=1)
    uv[inner] += np.random.default_rng(0).uniform(-0.3 * h, 0.3 * h, (int(inner.sum()), 2))
    tri = Delaunay(uv).simplices
    p = uv[tri]
    det = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
           - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    tri[det < 0] = tri[det < 0][:, [0, 2, 1]]
    return uv, tri


def _run(model, solver, uv, size, substeps, frames, damping, wp, damp_kernel):
    s0, s1, ctl = model.state(), model.state(), model.control()
    dt = 1.0 / 60 / substeps
    free = np.flatnonzero(uv[:, 1] > size - 1e-9)
    heights = []
    for f in range(1, frames + 1):
        for _ in range(substeps):
            s0.clear_forces()
            solver.step(s0, s1, ctl, None, dt)
            s0, s1 = s1, s0
            if damping:
                wp.launch(damp_kernel, len(uv), [s0.particle_qd, 1.0 - damping])
        if f % 10 == 0:
            heights.append(float(np.mean(s0.particle_q.numpy()[free, 1])))
    return heights


def fall(stretch_ke=1.0e3, iterations=4, linear_iterations=10, substeps=5, damping=0.05,
         frames=60, size=0.4, h=0.01, density=0.2, shear_ratio=0.1):
    """Style3D, as the drape adapter sets it up."""
    from gcdts.drape import newton_solver as ns
    wp = ns._warp()
    import newton
    from newton.solvers import SolverStyle3D, style3d

    uv, tri = sheet(size, h)
    pos = np.c_[uv[:, 0], np.ones(len(uv)), uv[:, 1]]          # horizontal, extends along +z
    b = newton.ModelBuilder(up_axis=newton.Axis.Y)
    SolverStyle3D.register_custom_attributes(b)
    k = stretch_ke
    style3d.add_cloth_mesh(b, pos=wp.vec3(0.0, 0.0, 0.0), rot=wp.quat_identity(),
                           vel=wp.vec3(0.0, 0.0, 0.0), vertices=pos.tolist(),
                           indices=tri.ravel().tolist(), panel_verts=uv.tolist(),
                           panel_indices=tri.ravel().tolist(), density=density,
                           particle_radius=0.004, tri_aniso_ke=wp.vec3(k, k, k * shear_ratio),
                           edge_aniso_ke=wp.vec3(2.0e-5, 1.0e-5, 5.0e-6))
    for i in np.flatnonzero(uv[:, 1] < 1e-9):
        b.particle_mass[i] = 0.0                                # pinned edge
    model = b.finalize(device="cpu")
    solver = SolverStyle3D(model, config=SolverStyle3D.Config(
        iterations=iterations, linear_iterations=linear_iterations))
    solver.collision = None
    return _run(model, solver, uv, size, substeps, frames, damping, wp, ns._damp_kernel)


def fall_vbd(stretch_ke=1.0e3, iterations=10, substeps=5, frames=60, size=0.4, h=0.01,
             density=0.2):
    """Newton's vertex block descent solver on the same sheet (rest shape = the flat start)."""
    from gcdts.drape import newton_solver as ns
    wp = ns._warp()
    import newton
    from newton.solvers import SolverVBD

    uv, tri = sheet(size, h)
    pos = np.c_[uv[:, 0], np.ones(len(uv)), uv[:, 1]]
    b = newton.ModelBuilder(up_axis=newton.Axis.Y)
    b.add_cloth_mesh(pos=wp.vec3(0.0, 0.0, 0.0), rot=wp.quat_identity(), scale=1.0,
                     vel=wp.vec3(0.0, 0.0, 0.0), vertices=[wp.vec3(*v) for v in pos],
                     indices=tri.ravel().tolist(), density=density, tri_ke=stretch_ke,
                     tri_ka=stretch_ke, tri_kd=1.0e-5, edge_ke=1.0e-5, edge_kd=0.0,
                     particle_radius=0.004)
    for i in np.flatnonzero(uv[:, 1] < 1e-9):
        b.particle_mass[i] = 0.0
    b.color()
    model = b.finalize(device="cpu")
    solver = SolverVBD(model, iterations=iterations)
    return _run(model, solver, uv, size, substeps, frames, 0.0, wp, ns._damp_kernel)


def main() -> int:
    print("| variant | free-edge height (m) at frames 10, 20, …, 60 (hanging: 0.60) | seconds |")
    print("|---|---|---|")
    for name, kw in VARIANTS + [("VBD (vertex block descent), 10 iterations, no damping", None)]:
        t0 = time.perf_counter()
        hs = fall(**kw) if kw is not None else fall_vbd()
        print(f"| {name} | {' '.join(f'{h:.3f}' for h in hs)} | {time.perf_counter() - t0:.1f} |",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
