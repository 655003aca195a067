"""Newton's ``SolverVBD`` with its dihedral bending evaluated by our own, cheaper kernel.

Why: on the coarse stage's 3 cm box meshes, three quarters of a VBD substep was Newton's
bending (48 ms a substep of ``rand_BNWSZNFQ6F``'s 1,225-vertex coarse mesh, 12 ms with the
bending off; ``tools/bench_drape.py vbd`` times our path against Newton's). Each vertex of a
colour visits the ~12 bending edges it belongs to (as an end or as an opposite vertex) and, for
each, Newton's evaluation builds the angle's derivatives with respect to all four of the edge's
vertices from unit-normal derivative matrices, to use one.

What this evaluates instead, for the vertex at hand only, is the same energy
``E = ½ k L (θ − θ₀)²`` per interior edge (``k`` the edge's bending stiffness, ``L`` its rest
length, θ the signed dihedral angle with Newton's convention: edge vertices ``(o0, o1, a, b)``,
normals ``n0 = (a − o0) × (b − o0)`` and ``n1 = (b − o1) × (a − o1)``, ``sin θ = (n̂0 × n̂1)·ê``,
``cos θ = n̂0·n̂1``), with the closed-form gradient of the dihedral angle (e = b − a):

    ∂θ/∂o0 = −|e| n0/|n0|²            ∂θ/∂o1 = −|e| n1/|n1|²
    ∂θ/∂a  = ((b − o0)·e/|e|) n0/|n0|² + ((b − o1)·e/|e|) n1/|n1|²
    ∂θ/∂b  = ((o0 − a)·e/|e|) n0/|n0|² + ((o1 − a)·e/|e|) n1/|n1|²

(they sum to zero; checked against finite differences and Newton's own evaluation in
``tests/test_drape_vbd_bending.py``), force ``−k L (θ − θ₀) ∂θ/∂x`` and the same Gauss–Newton
Hessian ``k L ∂θ/∂x ∂θ/∂xᵀ`` Newton uses; degenerate edges and triangles (|n| or |e| < 10⁻⁶)
add nothing, as in Newton. The forces go into the solver's per-vertex force / Hessian buffers
before Newton's ``solve_elasticity`` for the colour, which then runs with the bending stiffness
zeroed. Only the cloth-only configuration the coarse stage uses takes this path (no self
contact, no springs, attachments, tetrahedra, rigid bodies, bending damping or contacts);
anything else is Newton's solver unchanged (:func:`make_vbd_solver`).
"""

# (no ``from __future__ import annotations``: Warp reads the kernels' annotations as objects,
# and MeshAdjacencyData is imported where the kernels are defined)

import numpy as np

_KERNEL = None

BENDING_MODES = ("own", "newton")


def _bending_kernel(wp):
    global _KERNEL
    if _KERNEL is not None:
        return _KERNEL
    from newton._src.utils.mesh import (MeshAdjacencyData, get_vertex_adjacent_edge_id_order,
                                        get_vertex_num_adjacent_edges)

    @wp.kernel
    def add_bending(ids: wp.array(dtype=wp.int32), pos: wp.array(dtype=wp.vec3),
                    edges: wp.array2d(dtype=wp.int32), rest_angle: wp.array(dtype=float),
                    rest_length: wp.array(dtype=float), stiffness: wp.array(dtype=float),
                    adjacency: MeshAdjacencyData, forces: wp.array(dtype=wp.vec3),
                    hessians: wp.array(dtype=wp.mat33)):
        i = ids[wp.tid()]
        f = wp.vec3(0.0)
        h = wp.mat33(0.0)
        for j in range(get_vertex_num_adjacent_edges(adjacency, i)):
            e, order = get_vertex_adjacent_edge_id_order(adjacency, i, j)
            k = stiffness[e]
            if k > 0.0 and edges[e, 0] != -1 and edges[e, 1] != -1:
                o0 = pos[edges[e, 0]]
                o1 = pos[edges[e, 1]]
                a = pos[edges[e, 2]]
                b = pos[edges[e, 3]]
                ev = b - a
                n0 = wp.cross(a - o0, b - o0)
                n1 = wp.cross(b - o1, a - o1)
                q0 = wp.dot(n0, n0)
                q1 = wp.dot(n1, n1)
                le = wp.length(ev)
                # Newton's degenerate cases: |n0|, |n1| or |e| below 1e-6
                if q0 >= 1.0e-12 and q1 >= 1.0e-12 and le >= 1.0e-6:
                    inv_le = 1.0 / le
                    # atan2 of sin and cos both scaled by |n0| |n1| / |e|: no normalising
                    theta = wp.atan2(wp.dot(wp.cross(n0, n1), ev), wp.dot(n0, n1) * le)
                    w0 = n0 * (1.0 / q0)
                    w1 = n1 * (1.0 / q1)
                    g = wp.vec3(0.0)
                    if order == 0:
                        g = -le * w0
                    elif order == 1:
                        g = -le * w1
                    elif order == 2:
                        g = (wp.dot(b - o0, ev) * inv_le) * w0 + (wp.dot(b - o1, ev) * inv_le) * w1
                    else:
                        g = (wp.dot(o0 - a, ev) * inv_le) * w0 + (wp.dot(o1 - a, ev) * inv_le) * w1
                    kl = k * rest_length[e]
                    f = f - kl * (theta - rest_angle[e]) * g
                    h = h + kl * wp.outer(g, g)
        forces[i] = forces[i] + f
        hessians[i] = hessians[i] + h

    _KERNEL = add_bending
    return _KERNEL


_NEWTON_KERNEL = None


def newton_bending_kernel(wp):
    """Newton's own bending evaluation of every vertex, with the same arguments as
    :func:`_bending_kernel` but for ``ids`` (one thread a vertex) and writing (not adding) its
    outputs: what our kernel is compared against (tests, ``tools/bench_drape.py vbd``)."""
    global _NEWTON_KERNEL
    if _NEWTON_KERNEL is not None:
        return _NEWTON_KERNEL
    from newton._src.solvers.vbd.particle_vbd_kernels import (
        evaluate_dihedral_angle_based_bending_force_hessian)
    from newton._src.utils.mesh import (MeshAdjacencyData, get_vertex_adjacent_edge_id_order,
                                        get_vertex_num_adjacent_edges)

    @wp.kernel
    def newton_bending(pos: wp.array(dtype=wp.vec3), edges: wp.array2d(dtype=wp.int32),
                       rest_angle: wp.array(dtype=float), rest_length: wp.array(dtype=float),
                       stiffness: wp.array(dtype=float), adjacency: MeshAdjacencyData,
                       forces: wp.array(dtype=wp.vec3), hessians: wp.array(dtype=wp.mat33)):
        i = wp.tid()
        f = wp.vec3(0.0)
        h = wp.mat33(0.0)
        for j in range(get_vertex_num_adjacent_edges(adjacency, i)):
            e, order = get_vertex_adjacent_edge_id_order(adjacency, i, j)
            if stiffness[e] > 0.0:
                fe, he = evaluate_dihedral_angle_based_bending_force_hessian(
                    e, order, pos, pos, edges, rest_angle, rest_length, stiffness[e], 0.0, 1.0)
                f = f + fe
                h = h + he
        forces[i] = f
        hessians[i] = h

    _NEWTON_KERNEL = newton_bending
    return _NEWTON_KERNEL


def both_bendings(wp, model, solver, positions):
    """Our bending and Newton's evaluated on ``positions`` (m, one row a vertex of ``model``,
    ``solver`` on our path) → ((our forces, our Hessians), (Newton's forces, Newton's
    Hessians)) as numpy arrays: what the tests and ``tools/bench_drape.py vbd`` compare."""
    n = model.particle_count
    pos = wp.array(positions, dtype=wp.vec3)
    common = [pos, model.edge_indices, model.edge_rest_angle, model.edge_rest_length,
              solver._bend_stiffness, solver.particle_adjacency]
    out = []
    for ours in (True, False):
        f, h = wp.zeros(n, dtype=wp.vec3), wp.zeros(n, dtype=wp.mat33)
        if ours:
            wp.launch(_bending_kernel(wp), n,
                      [wp.array(np.arange(n, dtype=np.int32), dtype=wp.int32), *common, f, h])
        else:
            wp.launch(newton_bending_kernel(wp), n, [*common, f, h])
        out.append((f.numpy(), h.numpy()))
    return out[0], out[1]


def own_bending_applies(model, solver) -> str:
    """Why ``solver`` (a plain ``SolverVBD`` of ``model``) cannot take our bending path, or ''."""
    props = model.edge_bending_properties
    if model.edge_count == 0 or props is None:
        return "no bending edges"
    if float(props.numpy()[:, 1].max(initial=0.0)) > 0.0:
        return "bending damping"
    if solver.particle_enable_self_contact:
        return "self contact"
    if getattr(solver, "use_particle_tile_solve", False):
        return "tiled solve"
    for name in ("spring_count", "tet_count", "body_count", "attachment_particle_body_count"):
        if int(getattr(model, name, 0) or 0) > 0:
            return name
    return ""


def make_vbd_solver(model, iterations: int, bending: str = "own", **kwargs):
    """A ``SolverVBD`` for ``model``; ``bending="own"`` evaluates the dihedral bending with
    :func:`_bending_kernel` where the configuration allows it (:func:`own_bending_applies`),
    ``"newton"`` keeps Newton's evaluation."""
    import warp as wp
    from newton.solvers import SolverVBD

    if bending not in BENDING_MODES:
        raise ValueError(f"unknown vbd_bending {bending!r} (known: {', '.join(BENDING_MODES)})")

    class OwnBendingVBD(SolverVBD):
        """``SolverVBD`` whose particle iteration adds our bending before each colour's solve."""

        def _solve_particle_iteration(self, state_in, state_out, contacts, dt):
            if self._add_bending is None:
                return super()._solve_particle_iteration(state_in, state_out, contacts, dt)
            if contacts is not None:
                raise RuntimeError("OwnBendingVBD: body contacts are not supported on this path")
            # the launches of one iteration, packed once per (state array, dt): a substep
            # swaps two states, so two sets; re-packing 20-odd arguments per launch was ~a
            # fifth of a coarse substep
            key = (state_in.particle_q.ptr, float(dt))
            cmds = self._recorded.get(key)
            if cmds is None:
                cmds = self._recorded[key] = self._record(state_in, dt)
            self.particle_forces.zero_()
            self.particle_hessians.zero_()
            for bend, solve, apply in cmds:
                bend.launch()
                solve.launch()
                # Newton's _penetration_free_truncation without contacts or self contact:
                # every factor 1, no bound on the displacement; positions = start + displacement
                self.truncation_ts.fill_(1.0)
                apply.launch()
            wp.copy(state_out.particle_q, state_in.particle_q)

        def _record(self, state_in, dt):
            from newton._src.solvers.vbd.particle_vbd_kernels import (apply_truncation_ts,
                                                                      solve_elasticity)
            m = self.model
            cmds = []
            for group in m.particle_color_groups:
                bend = wp.launch(
                    self._add_bending, dim=group.size,
                    inputs=[group, state_in.particle_q, m.edge_indices, m.edge_rest_angle,
                            m.edge_rest_length, self._bend_stiffness, self.particle_adjacency,
                            self.particle_forces, self.particle_hessians],
                    device=self.device, record_cmd=True)
                solve = wp.launch(
                    solve_elasticity, dim=group.size,
                    inputs=[dt, group, self.particle_q_prev, state_in.particle_q,
                            m.particle_mass, self.inertia, m.particle_flags, m.tri_indices,
                            m.tri_poses, m.tri_materials, m.tri_areas, m.edge_indices,
                            m.edge_rest_angle, m.edge_rest_length, self._no_bending,
                            m.tet_indices, m.tet_poses, m.tet_materials,
                            self.particle_adjacency, self.particle_forces, self.particle_hessians],
                    outputs=[self.particle_displacements], device=self.device, record_cmd=True)
                apply = wp.launch(
                    apply_truncation_ts, dim=m.particle_count,
                    inputs=[self.pos_prev_collision_detection, self.particle_displacements,
                            self.truncation_ts, float("inf")],
                    outputs=[self.particle_displacements, state_in.particle_q],
                    device=self.device, record_cmd=True)
                cmds.append((bend, solve, apply))
            return cmds

    solver = OwnBendingVBD(model, iterations=iterations, **kwargs)
    solver._add_bending = None
    solver._recorded = {}
    solver.bending_path = "newton"
    if bending == "newton" or own_bending_applies(model, solver):
        return solver
    props = model.edge_bending_properties.numpy()
    solver._bend_stiffness = wp.array(props[:, 0].copy(), dtype=float, device=model.device)
    props[:, 0] = 0.0
    solver._no_bending = wp.array(props, dtype=float, device=model.device)
    solver._add_bending = _bending_kernel(wp)
    solver.bending_path = "own"
    return solver
