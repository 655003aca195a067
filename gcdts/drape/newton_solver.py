"""Cloth draping with Newton's ``SolverStyle3D`` or ``SolverVBD`` (PyPI ``newton``, Apache-2.0) on the CPU.

What Newton does: the cloth itself. The sewn box mesh (stitch vertices merged, GCD's
representation) is the simulated surface and the flat 2D panels are its rest shape
(``add_cloth_mesh(panel_verts=..., panel_indices=...)``), so seams need no sewing springs.

What this adapter adds around it, each measured on real GCD garments (docs/draping.md):

- **body collision** as a projection after every substep (signed distance to the body mesh
  through ``warp.mesh_query_point_sign_normal``, a deep inside verdict checked by the winding number;
  inward normal velocity removed, tangential velocity damped by ``friction``). Newton 1.8's
  particle–mesh soft contacts produced no contacts for a static body mesh here (DRAPING.md's
  probe saw the garment fall through the body). A vertex whose last query put it farther off
  than the kernel acts, by more than it has moved since, is not queried again
  (``_KnownDistance``: the same drape, fewer queries);
- **body smoothing**, as GCD's simulator does: the sim starts on a Laplacian-smoothed (thinner)
  body, so GCD-style seams merged at the mean of their copies do not start inside the body, and
  the body grows back to its real shape over frames ``grow_start``–``grow_end``;
- **staged sewing** (:mod:`gcdts.drape.sewing`): the rest shape of every triangle morphs from
  its box-mesh shape to its panel shape over ``sew_frames``, gravity off, while the body grows,
  so seams close at a set pace around the full-size body instead of within a frame or two;
- **waist attachment** of ``lower_interface`` vertices: moved to the body's waist level while
  the body grows, held at that height, and pulled horizontally toward the body axis while off
  the body (released, the waist of the GCD pants sample slid 27 cm down: the hold stays on);
  from ``attach_floor_from`` the hold is a floor: the waist may ride up (a tall straight
  waistband sized to the waist, placed over the hips) but not slide down;
- **strain limiting** (:mod:`gcdts.drape.strain`) once the seams are closed and the body has
  its shape: edges are held within ±``strain_limit`` of their rest length, so strain the
  contact left in one place (a sleeve stretched at the armhole) spreads to slack cloth beside it;
- damping and an early stop once the garment has settled;
- with ``solver="vbd"``, Newton's vertex block descent solver instead of Style3D, the panels set
  as its triangle rest shapes (``tri_poses``/``tri_areas``) and a floor at the body's feet. Its
  local solves let wide flared panels swing down and fold where Style3D's creep leaves them
  standing off the body, but it converges slowly on a fine mesh (a 1 cm circle skirt stretched
  to 53% of edges within ±10%), so the pipeline runs it on a coarse box mesh
  (:func:`gcdts.drape.pipeline.drape_box_mesh`, ``coarse_spacing``) and settles the full mesh
  with Style3D.

Units inside: metres, seconds, y up (the garment frame / 100).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from gcdts.drape.bodyprep import is_closed_surface, smooth_body

_WP = None
SETTLE_PERCENTILE = 95


def _warp():
    """Import warp/newton lazily (a few seconds; kernels compile once into warp's cache)."""
    global _WP
    if _WP is None:
        from gcdts.drape.warp_setup import quiet_warp
        wp = quiet_warp(with_newton=True)
        _WP = wp
        _define_kernels(wp)
    return _WP


SETTLE_RULES = ("p95", "gcd")
# the fewest frames the late self-collision runs before a static garment ends it
LATE_MIN_FRAMES = 10


def non_static_share(displacement_m: np.ndarray, threshold_cm: float = 0.03) -> float:
    """GarmentCodeData's static test for one frame: the share of vertices whose L1 displacement
    since the previous frame (|dx| + |dy| + |dz|, in cm; ``displacement_m`` [N, 3] in metres)
    exceeds ``threshold_cm``. GCD calls the garment static when this is below
    ``non_static_percent`` / 100 (its dataset config: 0.03 cm and 1.5 at 60 fps)."""
    d = np.abs(np.asarray(displacement_m, np.float64)).sum(axis=1) * 100.0
    return float(np.mean(d > threshold_cm)) if len(d) else 0.0


@dataclass
class NewtonConfig:
    """Simulation settings (SI units). Defaults were chosen by the sweeps in docs/draping.md."""

    device: str = "cpu"               # Warp device: "cpu", "cuda" or "cuda:N" (same code path)
    fps: int = 60
    substeps: int = 5
    iterations: int = 4               # Style3D non-linear iterations per substep
    max_frames: int = 120
    min_frames: int = 70
    density: float = 0.2              # kg/m² (cotton-like)
    stretch_ke: float = 1.0e3         # Style3D tri_aniso_ke (weft, warp)
    shear_ratio: float = 0.1          # shear stiffness = stretch_ke × this
    bend_ke: float = 1.0              # × Style3D's example bending (2e-5, 1e-5, 5e-6)
    thickness: float = 0.004          # m kept between cloth vertices and the body
    friction: float = 0.1             # fraction of tangential velocity removed per contact
    grow_friction: float = 0.1        # the same while the body grows (cloth must slide outward)
    body_friction: float = 0.0        # > 0: Coulomb friction coefficient of the body contact
                                      # (position level, after the body has grown): a step's
                                      # tangential move is undone up to this x the depth the
                                      # contact corrected (cloth at rest sticks instead of creeping)
    damping: float = 0.05             # fraction of velocity removed per substep
    smooth_iterations: int = 200      # Laplacian smoothing of the starting body
    grow_start: int = 0               # frame the body starts growing back
    grow_end: int = 25                # frame it has its real shape (while the seams close)
    attach_pull: float = 0.3          # m/s horizontal pull of the waist toward the body axis
    attach_pull_start: int = 60       # frame the inward pull starts (after growth: a ring pulled
                                      # onto the thin body would be stretched as the body grows)
    attach_drop: float = 0.0          # m the held waist height is lowered over the growth phase
    attach_hold: int = 10_000         # frame until which the waist is also held at its height
    attach_floor_from: int = 40       # from this frame the hold is a floor (the waist may rise)
    attach_release: int = 10_000      # frame the waist attachment is released (never: GCD keeps it)
    relax_frames: int = 0             # final frames with stiffer, better-converged cloth
    relax_stiffness: float = 10.0     # × stretch_ke during the relaxation
    relax_iterations: int = 8
    # "gcd" (default): GarmentCodeData's static-equilibrium rule (non_static_share): settled when
    # fewer than static_percent % of the vertices move more than static_threshold_cm (L1) in a
    # frame at 60 fps; "p95": the 95th-percentile frame-to-frame speed is below settle_speed (the
    # rule before; it let a skirt creeping at ~4 cm/s count as settled)
    settle_speed: float = 0.1
    settle_rule: str = "gcd"
    static_threshold_cm: float = 0.03
    static_percent: float = 1.5
    sew_frames: int = 30              # frames over which the rest shape morphs from the box mesh
                                      # to the panels (staged sewing, gcdts.drape.sewing); 0: off
    sew_gravity: float = 0.0          # gravity scale while sewing
    solver: str = "style3d"           # "style3d" or "vbd" (Newton's vertex block descent)
    vbd_iterations: int = 10          # VBD sweeps per substep
    vbd_bending: str = "own"          # VBD's dihedral bending: "own" (gcdts.drape.vbd_bending:
                                      # the same energy, each vertex's own gradient in closed
                                      # form, ~2.5x faster a substep on the coarse meshes) or
                                      # "newton" (Newton's evaluation)
    self_contact: bool = False        # VBD cloth-cloth contact (Newton's particle self-contact:
                                      # vertex-triangle and edge-edge, within self_contact_radius)
    self_contact_radius: float = 0.002   # m kept between cloth layers
    self_contact_margin: float = 0.004   # m: pairs closer than this are collision candidates
    self_contact_last: int = 0        # Style3D with self_contact: > 0 runs the settle without
                                      # self-collision until it settles (or reaches max_frames),
                                      # then at most this many more frames with it (at least
                                      # LATE_MIN_FRAMES; it ends once static again)
    style3d_contact_radius: float = 0.003  # m: Style3D's cloth contact radius (layers kept 2x apart)
    late_soften_after: int = 0        # > 0: after this many frames of the late self-collision
                                      # its contact and untangling stiffnesses are scaled by
                                      # late_soft_scale: Style3D's untangling force has a fixed
                                      # size while a crossing lasts, so at full strength it keeps
                                      # the garment moving; softened, more garments come
                                      # to rest (docs/draping.md)
    late_soft_scale: float = 0.1
    late_body_contact: float = 0.0    # > 0: the late self-collision's solve also holds the cloth
                                      # off the body (a penalty of this x each vertex's system
                                      # diagonal within late_body_radius of it), so the cloth
                                      # contact and the body contact are solved together instead
                                      # of the cloth contact pushing layers into the body for our
                                      # projection to push back (docs/draping.md); 0: off
    late_body_radius: float = 0.005   # m
    late_broadphase_every: int = 1    # the late self-collision's broad phase (Style3D's BVH
                                      # queries for cloth contact and untangling candidates) runs
                                      # on every this-many-th substep; the substeps between reuse
                                      # its candidate lists (their contact and untangling forces
                                      # are evaluated at the current positions all the same).
                                      # 1: every substep, Newton's own schedule
    late_substeps: int = 0            # > 0: substeps per frame in the late self-collision
                                      # (instead of substeps)
    late_iterations: int = 0          # > 0: Style3D non-linear iterations per substep in the
                                      # late self-collision (instead of iterations)
    late_linear_iterations: int = 0   # > 0: its PCG iterations per non-linear iteration
                                      # (instead of Style3D's 10)
    floor: bool = False               # keep the cloth above the body's lowest point (the floor)
    coarse_spacing: float = 0.0       # cm: > 0 drapes a box mesh at this spacing first, then
                                      # settles the full mesh from it (gcdts.drape.pipeline)
    coarse_frames: int = 0            # > 0: the coarse stage runs at most this many frames (at
                                      # least 80% of them) instead of max_frames / min_frames
    coarse_damping: float = -1.0      # >= 0: the coarse stage's damping instead of damping
    settle_substeps: int = 0          # > 0: substeps per frame of that full-mesh settle (and its
                                      # late self-collision unless late_substeps) instead of
                                      # substeps
    settle_iterations: int = 0        # > 0: Style3D non-linear iterations per substep of that
                                      # settle (instead of iterations)
    settle_frames: int = 200          # at most this many frames of that full-mesh settle
                                      # (Style3D; at least 20, until settled; with the body's
                                      # Coulomb friction most GCD designs measured came to GCD's
                                      # static state after 56-165 frames, docs/draping.md)
    strain_limit: float = 0.05        # strain limiting (gcdts.drape.strain): after every frame
                                      # from strain_from, panel edges are moved back within ±5%
                                      # of their rest length, then the body collision runs; 0: off
    strain_iterations: int = 40       # Jacobi passes per round
    strain_rounds: int = 4            # rounds of (passes, body collision) per frame
    strain_from: int = -1             # first frame limited; -1: the first after sewing and growth
    distance_bound: bool = True       # the body kernels skip the query of a vertex certainly out
                                      # of their reach (_KnownDistance; a closed body only): the
                                      # same drape bit for bit, fewer queries; false queries
                                      # every vertex every time (tools/bench_drape.py bound)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class SimResult:
    positions: np.ndarray     # [n, 3] metres, welded vertex order
    frames: int
    seconds: float
    settled: bool
    final_speed: float        # m/s, 95th percentile of frame-to-frame speed at the end
    non_static: float = float("nan")   # share of vertices that moved > static_threshold_cm in
                                       # the last frame (GCD's static test; settled: < 1.5%)
    history: list | None = None   # per frame: (p50, p95, p99, max) speed m/s, argmax vertex
    velocities: np.ndarray | None = None   # [n, 3] m/s at the end (what a resumed run starts from)


def _define_kernels(wp):
    global _collide_kernel, _attach_kernel, _damp_kernel, _floor_kernel, _body_penalty_kernel

    @wp.func
    def body_point(mesh: wp.uint64, x: wp.vec3, max_dist: float, trust_depth: float):
        # the body point closest to x, the outward direction there and x's signed distance
        # (negative inside); the distance is max_dist when no body point is that close. An
        # inside verdict deeper than trust_depth is checked by the winding number.
        p = x
        n = wp.vec3(0.0, 1.0, 0.0)
        dist = max_dist
        r = wp.mesh_query_point_sign_normal(mesh, x, max_dist)
        if r.result:
            p = wp.mesh_eval_position(mesh, r.face, r.u, r.v)
            d = x - p
            ld = wp.length(d)
            sign = r.sign
            if sign < 0.0 and ld > trust_depth:
                # the angle-weighted normal test sums the normals of every face within a hair of
                # the closest distance, of two body parts too (a point midway between the legs):
                # it has called points 7-10 cm outside "inside". The winding number decides; not
                # for the shallow inside verdicts of cloth resting on the body, the common case
                # (every one checked, the drape took as long again).
                w = wp.mesh_query_point_sign_winding_number(mesh, x, max_dist)
                if w.result:
                    sign = w.sign
            dist = ld * sign
            n = wp.mesh_eval_face_normal(mesh, r.face)
            if sign > 0.0 and ld > 1.0e-7:
                n = d / ld
        return p, n, dist

    @wp.func
    def surely_farther(i: int, x: wp.vec3, bound: float, known_x: wp.array(dtype=wp.vec3),
                       known_d: wp.array(dtype=float), reuse: int):
        # True when x is certainly outside the body and farther from it than bound: the distance
        # known at known_x[i] (-1 when unknown) less the distance moved since, with a margin for
        # float32 rounding: within that ball no body surface is crossed, so the winding number
        # that put known_x[i] outside puts x outside too, and every body point is farther than
        # bound. A kernel that acts only nearer than bound may then skip the query: its query
        # would have found x outside (the normal test's inside verdicts deeper than bound are
        # checked by the winding number), farther than bound, and done nothing.
        # reuse 0 (a body mesh that is not closed: its inside is not a region) never skips.
        if reuse == 0:
            return False
        return known_d[i] - wp.length(x - known_x[i]) > bound + 1.0e-5

    @wp.func
    def known_distance(mesh: wp.uint64, x: wp.vec3, dist: float, bound: float, max_dist: float,
                       reuse: int):
        # what a kernel acting nearer than bound keeps of a query at x that found dist: the
        # distance, when x is outside by the winding number (the normal test's "outside" can
        # be wrong too: where the body's own surfaces cross, at the armpits) and farther off
        # than bound + 1 mm (nearer, the bound would serve for less than a millimetre's
        # motion); else -1, nothing known
        keep = float(-1.0)
        if reuse != 0 and dist > bound + 1.0e-3 and dist < max_dist:
            w = wp.mesh_query_point_sign_winding_number(mesh, x, max_dist)
            if w.result and w.sign > 0.0:
                keep = dist
        return keep

    @wp.func
    def body_point_within(mesh: wp.uint64, i: int, x: wp.vec3, reach: float, max_dist: float,
                          known_x: wp.array(dtype=wp.vec3), known_d: wp.array(dtype=float),
                          reuse: int):
        # body_point for a kernel that acts only nearer than reach: the query skipped for a
        # vertex surely out of reach (then the distance is max_dist, as for nothing found), and
        # what it found kept for the next call
        p = x
        n = wp.vec3(0.0, 1.0, 0.0)
        dist = max_dist
        if not surely_farther(i, x, reach, known_x, known_d, reuse):
            p, n, dist = body_point(mesh, x, max_dist, reach)
            known_x[i] = x
            known_d[i] = known_distance(mesh, x, dist, reach, max_dist, reuse)
        return p, n, dist

    @wp.kernel
    def collide(mesh: wp.uint64, q: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
                thickness: float, friction: float, max_dist: float,
                x_prev: wp.array(dtype=wp.vec3), mu: float,
                known_x: wp.array(dtype=wp.vec3), known_d: wp.array(dtype=float), reuse: int):
        i = wp.tid()
        x = q[i]
        p, n, dist = body_point_within(mesh, i, x, thickness, max_dist, known_x, known_d, reuse)
        if dist < max_dist:
            if dist < thickness:
                xn = p + n * thickness
                vel = v[i]
                vn = wp.dot(vel, n)
                if vn < 0.0:
                    vel = vel - n * vn
                vt = vel - n * wp.dot(vel, n)
                vel = vel - vt * friction
                if mu > 0.0:
                    # Coulomb friction at the position level (a static body): the tangential
                    # move of this step is undone up to mu x the depth the projection corrected
                    # (stick), beyond that shortened by it (slide), and the tangential velocity
                    # in the same proportion
                    mv = xn - x_prev[i]
                    mt = mv - n * wp.dot(mv, n)
                    lt = wp.length(mt)
                    cap = mu * (thickness - dist)
                    vt = vel - n * wp.dot(vel, n)
                    if lt <= cap:
                        xn = xn - mt
                        vel = vel - vt
                    else:
                        xn = xn - mt * (cap / lt)
                        vel = vel - vt * (cap / lt)
                q[i] = xn
                v[i] = vel

    @wp.kernel
    def attach(mesh: wp.uint64, ids: wp.array(dtype=int), height: wp.array(dtype=float),
               axis: wp.vec2, step: float, rest: float, hold: int, q: wp.array(dtype=wp.vec3),
               v: wp.array(dtype=wp.vec3)):
        k = wp.tid()
        i = ids[k]
        x = q[i]
        dx = x[0] - axis[0]
        dz = x[2] - axis[1]
        ln = wp.sqrt(dx * dx + dz * dz)
        s = wp.min(step, 0.5 * ln)
        # pull only while off the body: a waist resting on the body stays put
        r = wp.mesh_query_point_sign_normal(mesh, x, rest)
        if r.result:
            s = 0.0
        y = x[1]
        vel = v[i]
        if hold == 1:
            y = height[k]
            vel = wp.vec3(vel[0], 0.0, vel[2])
        if hold == 2 and y < height[k]:
            # a floor: the waist may ride up (a band stretched over the hips), not slide down
            y = height[k]
            vel = wp.vec3(vel[0], wp.max(vel[1], 0.0), vel[2])
        if ln > 1.0e-9:
            x = wp.vec3(x[0] - dx / ln * s, y, x[2] - dz / ln * s)
        q[i] = x
        v[i] = vel

    @wp.kernel
    def damp(v: wp.array(dtype=wp.vec3), factor: float):
        i = wp.tid()
        v[i] = v[i] * factor

    @wp.kernel
    def floor(q: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), y0: float,
              friction: float):
        i = wp.tid()
        x = q[i]
        if x[1] < y0:
            q[i] = wp.vec3(x[0], y0, x[2])
            vel = v[i]
            v[i] = wp.vec3(vel[0] * (1.0 - friction), wp.max(vel[1], 0.0),
                           vel[2] * (1.0 - friction))

    @wp.kernel
    def body_penalty(mesh: wp.uint64, q: wp.array(dtype=wp.vec3), diag: wp.array(dtype=float),
                     radius: float, stiff: float, forces: wp.array(dtype=wp.vec3),
                     hessian: wp.array(dtype=wp.mat33), known_x: wp.array(dtype=wp.vec3),
                     known_d: wp.array(dtype=float), reuse: int):
        # the body contact as a term of Style3D's solve (late_body_contact): a vertex closer to
        # the body than radius (or inside it) is pushed out along the body's normal by a penalty
        # of stiff x its own system diagonal, the form of Style3D's vertex-triangle contact
        i = wp.tid()
        p, n, dist = body_point_within(mesh, i, q[i], radius, 0.05, known_x, known_d, reuse)
        if dist < wp.min(radius, 0.05):
            k = stiff * diag[i]
            wp.atomic_add(forces, i, n * (k * (radius - dist)))
            wp.atomic_add(hessian, i, wp.outer(n, n) * k)

    _collide_kernel, _attach_kernel, _damp_kernel, _floor_kernel = collide, attach, damp, floor
    _body_penalty_kernel = body_penalty


def one_blas_thread():
    """A context in which numpy's BLAS / LAPACK (OpenBLAS) runs on one thread: a drape uses one
    core, and numpy's LAPACK calls on stacks of small matrices (``np.linalg.inv`` / ``det`` of
    every triangle's 2 x 2 rest matrix, here and in Newton's Style3D builder) wake OpenBLAS's
    threads once per matrix. On a machine whose cores are all busy (a batch with a worker per
    core) each wake-up waits for a time slice: inv, det and eigh of the 66,623 rest matrices of
    GCD's gored dress took 291 s with every core busy, 0.36 s on one thread, the same numbers bit
    for bit (``tools/bench_drape.py blas``; docs/draping.md, "Speed")."""
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=1, user_api="blas")


def use_device(name: str):
    """Make Warp's device ``name`` the default for this process's drapes (each worker drapes one
    garment at a time); ValueError naming the devices Warp sees when it has no such device."""
    wp = _warp()
    names = [str(d) for d in wp.get_devices()]
    want = "cuda:0" if name == "cuda" else name
    if want not in names:
        raise ValueError(f"no Warp device {name!r} on this machine (Warp sees: "
                         f"{', '.join(names)}); use --device cpu")
    wp.set_device(want)
    return want


def _build(cfg: NewtonConfig, wp, newton, positions, faces, panel_uv, panel_faces):
    """The Newton model and solver of the sewn mesh, rest shape = the panels."""
    from newton.solvers import SolverStyle3D, SolverVBD, style3d

    builder = newton.ModelBuilder(up_axis=newton.Axis.Y)
    k = cfg.stretch_ke
    b = cfg.bend_ke
    if cfg.solver == "vbd":
        builder.add_cloth_mesh(
            pos=wp.vec3(0.0, 0.0, 0.0), rot=wp.quat_identity(), scale=1.0,
            vel=wp.vec3(0.0, 0.0, 0.0), vertices=[wp.vec3(*v) for v in np.asarray(positions)],
            indices=np.asarray(faces).ravel().tolist(), density=cfg.density, tri_ke=k, tri_ka=k,
            tri_kd=1.0e-5, edge_ke=1.0e-5 * b, edge_kd=0.0, particle_radius=cfg.thickness)
        builder.color()
        model = builder.finalize(device=wp.get_device())
        # rest shape = the flat panels: triangle shapes and areas from the 2D coordinates, and
        # flat dihedral rest angles (the box mesh folds at its seams)
        from gcdts.drape.sewing import edge_matrices_2d
        d = edge_matrices_2d(np.asarray(panel_uv, np.float64), np.asarray(panel_faces))
        model.tri_areas.assign((0.5 * np.abs(np.linalg.det(d))).astype(np.float32))
        model.tri_poses.assign(np.linalg.inv(d).astype(np.float32))
        if getattr(model, "edge_rest_angle", None) is not None:
            model.edge_rest_angle.zero_()
        if not cfg.self_contact:
            from gcdts.drape.vbd_bending import make_vbd_solver
            return model, make_vbd_solver(model, cfg.vbd_iterations, cfg.vbd_bending)
        return model, SolverVBD(model, iterations=cfg.vbd_iterations,
                                particle_enable_self_contact=True,
                                particle_self_contact_radius=cfg.self_contact_radius,
                                particle_self_contact_margin=cfg.self_contact_margin)
    SolverStyle3D.register_custom_attributes(builder)
    style3d.add_cloth_mesh(
        builder, pos=wp.vec3(0.0, 0.0, 0.0), rot=wp.quat_identity(), vel=wp.vec3(0.0, 0.0, 0.0),
        vertices=np.asarray(positions).tolist(), indices=np.asarray(faces).ravel().tolist(),
        panel_verts=np.asarray(panel_uv).tolist(),
        panel_indices=np.asarray(panel_faces).ravel().tolist(),
        density=cfg.density, particle_radius=cfg.thickness,
        tri_aniso_ke=wp.vec3(k, k, k * cfg.shear_ratio),
        edge_aniso_ke=wp.vec3(2.0e-5 * b, 1.0e-5 * b, 5.0e-6 * b))
    model = builder.finalize(device=wp.get_device())
    solver = SolverStyle3D(model, config=SolverStyle3D.Config(iterations=cfg.iterations))
    if not cfg.self_contact:
        solver.collision = None   # cloth self-collision off: 5-10x slower on CPU (docs)
    else:
        solver.collision.radius = cfg.style3d_contact_radius
    return model, solver


class _KnownDistance:
    """Per cloth vertex, a point and the body's signed distance there, from the last body query
    (``known_d`` -1: none). The body kernels skip the query of a vertex that is certainly farther
    from the body than they act (``surely_farther``), which changes nothing they compute: on a
    draped garment most vertices hang centimetres off the body and move a fraction of a
    millimetre per query. Only for a closed body mesh (``reuse``); ``reset`` whenever the body
    moves (its growth)."""

    def __init__(self, wp, n: int, closed: bool):
        self.x = wp.zeros(n, dtype=wp.vec3)
        self.d = wp.full(n, -1.0, dtype=float)
        self.reuse = 1 if closed else 0

    def reset(self):
        self.d.fill_(-1.0)

    def args(self) -> list:
        return [self.x, self.d, self.reuse]


def _add_body_penalty(wp, collision, mesh, radius: float, stiff: float, known: _KnownDistance):
    """Make Style3D's cloth ``collision`` add the body contact (``_body_penalty_kernel`` on the
    warp ``mesh``) to the forces and contact Hessian it accumulates in every iteration."""
    accumulate = type(collision).accumulate_contact_force

    def with_body(dt, it, state_in, state_out, contacts, forces, q_prev, stiffness=None):
        accumulate(collision, dt, it, state_in, state_out, contacts, forces, q_prev, stiffness)
        wp.launch(_body_penalty_kernel, len(state_in.particle_q),
                  [mesh.id, state_in.particle_q, stiffness, radius, stiff, forces,
                   collision.contact_hessian_diagonal(), *known.args()])

    collision.accumulate_contact_force = with_body


class _Broadphase:
    """Make Style3D's cloth ``collision`` run its broad phase (``frame_begin``: BVH refit and
    candidate queries, ~60% of a late substep's collision cost on the CPU) only when ``due`` is
    set; otherwise its candidate lists from the last run are kept."""

    def __init__(self, collision):
        self.due = True
        begin = type(collision).frame_begin

        def frame_begin(q, qd, dt):
            if self.due:
                begin(collision, q, qd, dt)

        collision.frame_begin = frame_begin


def simulate(positions: np.ndarray, faces: np.ndarray, panel_uv: np.ndarray,
             panel_faces: np.ndarray, body_vertices: np.ndarray, body_faces: np.ndarray,
             attach: np.ndarray, config: NewtonConfig | None = None,
             waist_height: float | None = None,
             progress=None, history: list | None = None,
             resume: SimResult | None = None) -> SimResult:
    """Drape a sewn mesh on a body.

    ``positions`` [n, 3] m initial (welded) vertices; ``faces`` [F, 3] into them;
    ``panel_uv`` [N, 2] m rest coordinates (every panel counter-clockwise) and ``panel_faces``
    [F, 3] into them (face f of both lists is the same triangle); ``body_vertices`` [B, 3] m,
    ``body_faces`` [G, 3]; ``attach`` [A] welded ids held at the waist (may be empty);
    ``waist_height`` (m): the body's waist level the attached ring is moved to (its median
    height; the ring keeps its shape) while the body grows, as GCD's drapes end near it.

    ``resume``: the result of a run with the same arguments and config except that its cloth
    self-collision was off (the settle before a late self-collision, ``self_contact_last``, is
    that run frame for frame): this run starts its late self-collision from that result's end
    (positions, velocities, frame) instead of simulating the settle again. The step depends on
    nothing but the state (Style3D keeps no solver state between steps; the body is at full
    size), so the result is the one the whole run gives, bit for bit on the CPU (tested).
    """
    cfg = config or NewtonConfig()
    wp = _warp()
    use_device(cfg.device)
    import newton
    from newton.solvers import SolverStyle3D

    t_start = time.perf_counter()
    n = len(positions)
    body_vertices = np.asarray(body_vertices, np.float64)
    body_start = smooth_body(body_vertices, body_faces, cfg.smooth_iterations)

    if cfg.solver not in ("style3d", "vbd"):
        raise ValueError(f"unknown cloth solver {cfg.solver!r} (style3d or vbd)")
    model, solver = _build(cfg, wp, newton, positions, faces, panel_uv, panel_faces)
    state0, state1 = model.state(), model.state()
    control = model.control()
    # Style3D's cloth self-collision reads a (here empty) particle soft-contact buffer: the body
    # is handled by our projection, not by Newton's collision pipeline
    contacts = (newton.Contacts(0, 0) if cfg.self_contact and cfg.solver == "style3d" else None)
    # Style3D's self-collision can run last (self_contact_last): the settle runs without it,
    # then its last frames untangle the layers that passed through each other
    late_collision, late_start = None, None      # late_start: the frame before it switched on
    if contacts is not None and cfg.self_contact_last > 0:
        late_collision, solver.collision = solver.collision, None
    if resume is not None and (late_collision is None or resume.velocities is None
                               or resume.frames > cfg.max_frames or cfg.grow_end >= resume.frames
                               or cfg.sew_frames >= resume.frames or cfg.relax_frames > 0):
        raise ValueError("resume: only a late self-collision (self_contact_last) resumes, from a "
                         "run with velocities that ended after sewing and growth, within max_frames")

    body_faces_i = wp.array(np.asarray(body_faces, np.int32).ravel(), dtype=int)
    mesh = wp.Mesh(points=wp.array(body_start, dtype=wp.vec3), indices=body_faces_i,
                   support_winding_number=True)
    known = _KnownDistance(wp, n, cfg.distance_bound and is_closed_surface(body_faces))
    if late_collision is not None and cfg.late_body_contact > 0:
        _add_body_penalty(wp, late_collision, mesh, cfg.late_body_radius, cfg.late_body_contact,
                          known)
    broad = (_Broadphase(late_collision)
             if late_collision is not None and cfg.late_broadphase_every > 1 else None)

    # Start outside the (smoothed) body.
    q = wp.array(positions, dtype=wp.vec3)
    v = wp.zeros(n, dtype=wp.vec3)
    wp.launch(_collide_kernel, n, [mesh.id, q, v, cfg.thickness, 0.0, 0.05, q, 0.0,
                                   *known.args()])
    state0.particle_q.assign(q)
    morph = None
    if cfg.sew_frames > 0:
        from gcdts.drape.sewing import RestMorph
        morph = RestMorph(q.numpy().astype(np.float64), np.asarray(faces), np.asarray(panel_uv),
                          np.asarray(panel_faces))
        model.tri_poses.assign(morph.inverse_rest(0.0).astype(np.float32))
        model.set_gravity((0.0, -9.81 * cfg.sew_gravity, 0.0))

    attach = np.asarray(attach, np.int64)
    if len(attach):
        ids = wp.array(attach.astype(np.int32), dtype=int)
        heights = wp.array(positions[attach, 1].astype(np.float32), dtype=float)
        band = np.abs(body_vertices[:, 1] - np.median(positions[attach, 1])) < 0.05
        cxz = np.median(body_vertices[band][:, [0, 2]], axis=0) if band.any() else np.zeros(2)
        axis = wp.vec2(float(cxz[0]), float(cxz[1]))

    limiter = None
    if cfg.strain_limit > 0:
        # not while the rest shapes morph (staged sewing) or the body grows: it would fight both
        from gcdts.drape.strain import StrainLimiter
        limiter = StrainLimiter(faces, panel_uv, panel_faces, cfg.strain_limit,
                                pinned=attach if len(attach) else None)
        strain_from = (cfg.strain_from if cfg.strain_from >= 0
                       else max(cfg.sew_frames, cfg.grow_end) + 1)

    floor_y = float(body_vertices[:, 1].min()) + cfg.thickness

    # positions at the start of each substep, for the Coulomb friction of the body contact
    x_prev = wp.zeros(n, dtype=wp.vec3)

    def contact(state, friction, mu=0.0):
        """Body collision (and the floor) on the cloth's positions and velocities; ``mu`` > 0
        adds Coulomb friction against the motion since ``x_prev``."""
        wp.launch(_collide_kernel, n, [mesh.id, state.particle_q, state.particle_qd,
                                       cfg.thickness, friction, 0.1, x_prev, mu, *known.args()])
        if cfg.floor:
            wp.launch(_floor_kernel, n, [state.particle_q, state.particle_qd, floor_y, 0.5])
    if cfg.settle_rule not in SETTLE_RULES:
        raise ValueError(f"unknown settle_rule {cfg.settle_rule!r} (known: {', '.join(SETTLE_RULES)})")
    settled = still = False
    speed = moving = float("inf")
    frame = 0
    prev = state0.particle_q.numpy().copy()
    # the final stiff relaxation is a Style3D setting (stiffness and iterations of that solver)
    relax_from = (cfg.max_frames - cfg.relax_frames + 1
                  if cfg.relax_frames > 0 and cfg.solver == "style3d" else None)
    last_frame = cfg.max_frames + (cfg.self_contact_last if late_collision is not None else 0)
    first_frame = 1
    if resume is not None:
        # the settle without self-collision ended at resume.frames (static, or at its cap):
        # go on from there as the whole run would
        state0.particle_q.assign(wp.array(resume.positions, dtype=wp.vec3))
        state0.particle_qd.assign(wp.array(resume.velocities, dtype=wp.vec3))
        prev = state0.particle_q.numpy().copy()
        late_start = resume.frames
        first_frame = late_start + 1
        mesh.points.assign(wp.array(body_vertices, dtype=wp.vec3))
        mesh.refit()
        known.reset()
    for frame in range(first_frame, last_frame + 1):
        if late_collision is not None and late_start is None and frame > cfg.max_frames:
            late_start = frame - 1                             # the cap reached while moving
        if late_start is not None and solver.collision is None:
            solver.collision = late_collision
            solver.collision.rebuild_bvh(state0.particle_q)
            if cfg.late_iterations > 0:
                solver.config.iterations = cfg.late_iterations
            if cfg.late_linear_iterations > 0:
                solver.config.linear_iterations = cfg.late_linear_iterations
        if late_start is not None and 0 < cfg.late_soften_after == frame - late_start - 1:
            c = solver.collision
            c.stiff_vf, c.stiff_ee, c.stiff_ef = (c.stiff_vf * cfg.late_soft_scale,
                                                  c.stiff_ee * cfg.late_soft_scale,
                                                  c.stiff_ef * cfg.late_soft_scale)
        if frame == relax_from:
            # Relax residual strain in place: stiffer stretch, more non-linear iterations.
            ke = model.style3d.tri_aniso_ke.numpy() * cfg.relax_stiffness
            model.style3d.tri_aniso_ke.assign(wp.array(ke, dtype=wp.vec3))
            solver = SolverStyle3D(model, config=SolverStyle3D.Config(
                iterations=cfg.relax_iterations))
            solver.collision = None
        if morph is not None and frame <= cfg.sew_frames:
            model.tri_poses.assign(morph.inverse_rest(frame / cfg.sew_frames).astype(np.float32))
        elif morph is not None and frame == cfg.sew_frames + 1:
            model.set_gravity((0.0, -9.81, 0.0))
        g = np.clip((frame - cfg.grow_start) / max(1, cfg.grow_end - cfg.grow_start), 0.0, 1.0)
        if len(attach) and g <= 1.0 and (cfg.attach_drop or waist_height is not None):
            shift = -cfg.attach_drop
            if waist_height is not None:
                shift += waist_height - float(np.median(positions[attach, 1]))
            heights.assign(wp.array((positions[attach, 1] + shift * g).astype(np.float32),
                                    dtype=float))
        if g < 1.0 or frame == cfg.grow_end + 1:
            mesh.points.assign(wp.array(body_start * (1.0 - g) + body_vertices * g, dtype=wp.vec3))
            mesh.refit()
            known.reset()
        mu = cfg.body_friction if frame > cfg.grow_end else 0.0
        substeps = (cfg.late_substeps if late_start is not None and cfg.late_substeps > 0
                    else cfg.substeps)
        dt = 1.0 / cfg.fps / substeps
        for sub in range(substeps):
            if broad is not None:
                broad.due = sub % cfg.late_broadphase_every == 0
            if mu > 0:
                wp.copy(x_prev, state0.particle_q)
            state0.clear_forces()
            solver.step(state0, state1, control, contacts, dt)
            state0, state1 = state1, state0
            if len(attach) and frame <= cfg.attach_release:
                wp.launch(_attach_kernel, len(attach), [mesh.id, ids, heights, axis,
                                                        cfg.attach_pull * dt * (frame >= cfg.attach_pull_start),
                                                        2.0 * cfg.thickness,
                                                        (0 if frame > cfg.attach_hold else
                                                         2 if frame >= cfg.attach_floor_from else 1),
                                                        state0.particle_q, state0.particle_qd])
            contact(state0, cfg.grow_friction if frame <= cfg.grow_end else cfg.friction, mu)
            if cfg.damping > 0:
                wp.launch(_damp_kernel, n, [state0.particle_qd, 1.0 - cfg.damping])
        if limiter is not None and frame >= strain_from:
            for _ in range(cfg.strain_rounds):
                limiter.project_warp(state0.particle_q, cfg.strain_iterations)
                contact(state0, cfg.friction)
        if progress is not None:
            progress(frame)
        # Speed from the frame-to-frame displacement: the solver's velocities include the
        # contact pushes the projection undoes, which never die out on a garment resting on a body.
        cur = state0.particle_q.numpy().copy()
        disp = cur - prev
        sp = np.linalg.norm(disp, axis=1) * cfg.fps
        prev = cur
        if history is not None:
            history.append((float(np.median(sp)), float(np.percentile(sp, 95)),
                            float(np.percentile(sp, 99)), float(sp.max()), int(np.argmax(sp))))
        speed = float(np.percentile(sp, SETTLE_PERCENTILE))
        moving = non_static_share(disp, cfg.static_threshold_cm)
        if cfg.settle_rule == "gcd":
            still = moving < cfg.static_percent / 100.0
        else:
            still = speed < cfg.settle_speed
        if late_collision is not None:
            if late_start is None:
                if frame >= cfg.min_frames and still:
                    late_start = frame                         # static: now with collision
            elif frame >= late_start + cfg.self_contact_last or (
                    still and frame >= late_start + LATE_MIN_FRAMES):
                # static again with the collision on (GCD's rule), or its frames are spent
                settled = still
                break
            continue
        if frame >= cfg.min_frames and still and relax_from is None:
            settled = True
            break
    if relax_from is not None:
        # a relaxation runs to max_frames: settled is judged on its last frame
        settled = still
    return SimResult(state0.particle_q.numpy().astype(np.float64), frame,
                     time.perf_counter() - t_start, settled, speed, history=history,
                     non_static=moving,
                     velocities=state0.particle_qd.numpy().astype(np.float64))
