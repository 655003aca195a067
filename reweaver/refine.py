"""Inference refinement (REWEAVER.md §Inference refinement): network output → clean topology and
closed 2D panels. numpy + scipy only; every step can be switched off through ``RefineConfig``
(for the paper's ablation).

3D topology (``select_topology``), all in the unit-ball frame:

1. thresholds: a patch query is kept when its score > ``patch_threshold`` (ε_p), a curve query
   when its score > ``curve_threshold`` (ε_c); patch i bounds curve j when
   adjacency_score > ``adjacency_threshold`` (ε_adj);
2. duplicate curve merge (``duplicate_merge``): curves a, b with CD(a→b) and CD(b→a) both below
   ``duplicate_cd`` are one curve: the more confident survives and ORs the other's adjacency
   column into its own. CD(A→B) is the mean over A's points of the distance to B's nearest point;
3. sub-curve removal (``subcurve_removal``): two kept curves with identical (non-empty)
   adjacency columns and CD(sub→main) < ``subcurve_cd``: the *sub* curve is the one of the pair
   whose directed CD to the other is the smaller (it lies along the other; on a tie, the shorter
   polyline) and is dropped;
4. a curve that bounds no kept patch (after 2–3) is dropped: it can be no panel's edge.

2D panels (``refine_panel``, normalised frame): ``prune_loop`` (loop pruning) over the exact
``optimal_loop`` (edge order + orientation), then ``close_loop`` (geometry refinement).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, linear_sum_assignment, linprog, milp
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from reweaver.config import RefineConfig
from reweaver.structures import Panel

DP_MAX_EDGES = 10           # Held–Karp up to here; branch-and-cut above (faster from ~11 edges)
MIN_LOOP_EDGES = 2          # prune_loop never leaves fewer edges (two curves can close a panel)


# ----------------------------------------------------------------------------- 3D topology


@dataclass
class RawPrediction:
    """One garment straight from the network (unit-ball frame; scores are probabilities)."""
    curve_points: np.ndarray        # [Qc, n, 3]
    curve_scores: np.ndarray        # [Qc]
    patch_points: np.ndarray        # [Qp, N, 3]
    patch_scores: np.ndarray        # [Qp]
    adjacency_scores: np.ndarray    # [Qp, Qc]


@dataclass
class Topology:
    """What ``select_topology`` kept, as query indices, and what each step removed."""
    curves: np.ndarray              # [C] int: kept curve queries
    patches: np.ndarray             # [P] int: kept patch queries
    adjacency: np.ndarray           # [P, C] bool (rows: ``patches``, columns: ``curves``)
    merged: list[tuple[int, int]] = field(default_factory=list)     # (dropped, survivor)
    subcurves: list[tuple[int, int]] = field(default_factory=list)  # (sub, main)
    orphans: list[int] = field(default_factory=list)                # curves bounding no patch
    thresholded: dict = field(default_factory=dict)  # {"curves": n dropped, "patches": n dropped}


def directed_cd(curves: np.ndarray) -> np.ndarray:
    """[C, n, 3] → [C, C]: D[a, b] = mean over a's points of the distance to b's nearest point."""
    C = curves.shape[0]
    D = np.zeros((C, C))
    flat = curves.reshape(-1, curves.shape[-1])
    for a in range(C):                    # one row at a time: [n, C·n] distances, no C²n² array
        d = np.linalg.norm(curves[a][:, None, :] - flat[None], axis=-1)
        D[a] = d.reshape(len(curves[a]), C, -1).min(-1).mean(0)
    return D


def select_topology(raw: RawPrediction, cfg: RefineConfig = RefineConfig()) -> Topology:
    """Thresholds, then duplicate merge and sub-curve removal (module docstring)."""
    cs, ps = np.asarray(raw.curve_scores, float), np.asarray(raw.patch_scores, float)
    curves = np.flatnonzero(cs > cfg.curve_threshold)
    patches = np.flatnonzero(ps > cfg.patch_threshold)
    adj = np.asarray(raw.adjacency_scores, float)[np.ix_(patches, curves)] > cfg.adjacency_threshold
    topo = Topology(curves, patches, adj, thresholded={"curves": len(cs) - len(curves),
                                                       "patches": len(ps) - len(patches)})
    pts = np.asarray(raw.curve_points, float)[curves]
    D = directed_cd(pts) if (cfg.duplicate_merge or cfg.subcurve_removal) and len(curves) else None
    alive = np.ones(len(curves), bool)

    if cfg.duplicate_merge and len(curves) > 1:
        # Most confident first: a survivor absorbs every still-alive duplicate of itself.
        for a in np.argsort(-cs[curves], kind="stable"):
            if not alive[a]:
                continue
            dup = alive & (D[a] < cfg.duplicate_cd) & (D[:, a] < cfg.duplicate_cd)
            dup[a] = False
            for b in np.flatnonzero(dup):
                adj[:, a] |= adj[:, b]
                alive[b] = False
                topo.merged.append((int(curves[b]), int(curves[a])))

    if cfg.subcurve_removal and len(curves) > 1:
        length = np.linalg.norm(np.diff(pts, axis=1), axis=-1).sum(1)
        pairs = []
        for a, b in combinations(np.flatnonzero(alive), 2):
            if not adj[:, a].any() or not np.array_equal(adj[:, a], adj[:, b]):
                continue
            # sub = the one lying along the other: smaller directed CD, then the shorter.
            sub, main = (a, b) if (D[a, b], length[a]) <= (D[b, a], length[b]) else (b, a)
            if D[sub, main] < cfg.subcurve_cd:
                pairs.append((D[sub, main], sub, main))
        for _, sub, main in sorted(pairs):          # the clearest sub-curves first
            if alive[sub] and alive[main]:
                alive[sub] = False
                topo.subcurves.append((int(curves[sub]), int(curves[main])))

    orphan = alive & ~adj.any(0)
    topo.orphans = [int(c) for c in curves[orphan]]
    alive &= ~orphan
    topo.curves, topo.adjacency = curves[alive], adj[:, alive]
    return topo


# ----------------------------------------------------------------------------- loop ordering


@dataclass
class LoopSolution:
    order: np.ndarray               # [E] int: edge indices in loop order (starts with edge 0)
    flipped: np.ndarray             # [E] bool: edge order[k] is traversed reversed
    cost: float                     # Σ ‖end_k − start_{k+1}‖² (cyclic), normalised units²


def loop_cost(edges: np.ndarray, order, flipped) -> float:
    """The cyclic loop cost of ``edges`` [E, n, 2] taken in ``order`` with ``flipped``."""
    e = orient(edges, order, flipped)
    if len(e) == 0:
        return 0.0
    return float(np.sum((e[:, -1] - np.roll(e[:, 0], -1, axis=0)) ** 2))


def orient(edges: np.ndarray, order, flipped) -> np.ndarray:
    """``edges`` [E, n, 2] reordered by ``order``, the ``flipped`` ones reversed."""
    e = np.asarray(edges, float)[np.asarray(order, int)].copy()
    f = np.asarray(flipped, bool)
    e[f] = e[f][:, ::-1]
    return e


def _held_karp(edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact DP over subsets. Edge 0 is fixed first and unflipped (reversing a whole loop keeps
    its cost). dp[S, j]: cheapest path from edge 0 through exactly the edges of S ⊆ {1..E−1},
    ending at oriented node j. Time O(2^(E−1)·(2E)²), memory O(2^(E−1)·2E)."""
    E = edges.shape[0]
    n = E - 1
    # oriented node 2k+o: edge k+1 unflipped (o = 0) or flipped (o = 1)
    start = np.stack([edges[1:, 0], edges[1:, -1]], 1).reshape(-1, 2)
    end = np.stack([edges[1:, -1], edges[1:, 0]], 1).reshape(-1, 2)
    C = ((end[:, None] - start[None]) ** 2).sum(-1)             # [2n, 2n] node j → node i
    c0 = ((edges[0, -1] - start) ** 2).sum(-1)                  # edge 0's end → node
    cend = ((end - edges[0, 0]) ** 2).sum(-1)                   # node → edge 0's start
    dp = np.full((1 << n, 2 * n), np.inf)
    par = np.full((1 << n, 2 * n), -1, np.int16)
    for k in range(n):
        dp[1 << k, 2 * k:2 * k + 2] = c0[2 * k:2 * k + 2]
    masks = np.arange(1 << n)
    size = np.zeros(1 << n, int)
    for k in range(n):
        size += (masks >> k) & 1
    for t in range(2, n + 1):
        layer = masks[size == t]
        for l in range(n):
            rows = layer[((layer >> l) & 1) == 1]
            # nodes outside S\{l} hold inf in dp, so they can never be the predecessor
            cand = dp[rows ^ (1 << l)][:, :, None] + C[None, :, 2 * l:2 * l + 2]
            arg = cand.argmin(1)
            dp[rows, 2 * l:2 * l + 2] = np.take_along_axis(cand, arg[:, None, :], 1)[:, 0]
            par[rows, 2 * l:2 * l + 2] = arg
    full = (1 << n) - 1
    j = int(np.argmin(dp[full] + cend))
    seq, S = [], full
    while S:
        seq.append(j)
        pj = int(par[S, j])
        S ^= 1 << (j // 2)
        j = pj
    seq.reverse()
    order = np.array([0] + [1 + j // 2 for j in seq])
    flipped = np.array([False] + [j % 2 == 1 for j in seq])
    return order, flipped


@dataclass
class _Cuts:
    """Cuts found by branch-and-cut, kept to seed related solves (prune_loop): ``subtours``
    are edge masks S (x(δ(S)) ≥ 2), ``blossoms`` endpoint masks U of odd size (at most
    (|U| − 1)/2 joints inside U). Any such set is a valid cut for any instance."""
    subtours: list = field(default_factory=list)
    blossoms: list = field(default_factory=list)


def _branch_and_cut(edges: np.ndarray, cuts: _Cuts | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Exact loop by branch-and-cut (HiGHS LP/MILP through scipy).

    The loop cost is a sum over the E joints, each pairing two endpoints of different edges with
    cost ‖p − q‖². So a loop is a perfect matching of the 2E endpoints that, with the edges
    themselves, forms one cycle: a symmetric TSP on the endpoints with every edge forced into
    the tour (no orientation symmetry left: a loop and its reverse are the same matching).
    Binary x_pq per pair of endpoints of different edges (2E(E−1) variables), Σ_q x_pq = 1 per
    endpoint, plus cuts added lazily:

    - subtour cuts x(δ(S)) ≥ 2 for an edge set S (a single loop leaves S and comes back):
      from each cycle of an integral solution with several cycles, and, for a fractional LP
      optimum, by exact separation (Stoer–Wagner minimum cut, O(E³));
    - blossom cuts x(E(U)) ≤ (|U| − 1)/2 for an odd set U of endpoints (Edmonds' matching
      inequalities), from the odd components of a fractional LP optimum's support (its
      half-integral odd cycles).

    The LP is re-solved until its optimum is integral and one cycle: it is then the exact
    optimum. Only when a fractional optimum violates no cut found that way does a full MILP
    (branch and bound, zero gap) run, its integral answer being checked for subtours the same
    way. Costs are scaled so the largest pair costs 1e6: HiGHS' absolute tolerances (≤ 1e-6)
    then stand for ≤ 1e-12 of the largest cost.
    """
    E = edges.shape[0]
    # endpoint 2k: edge k's start, 2k + 1: its end
    P = np.concatenate([edges[:, :1], edges[:, -1:]], 1).reshape(-1, 2)
    pe = np.arange(2 * E) // 2
    i, j = np.triu_indices(2 * E, 1)
    keep = pe[i] != pe[j]
    i, j = i[keep], j[keep]
    ei, ej = pe[i], pe[j]
    cost = ((P[i] - P[j]) ** 2).sum(-1)
    cost = cost * (1e6 / max(cost.max(), 1e-300))
    V = len(i)
    cols = np.arange(V)
    degree = csr_matrix((np.ones(2 * V), (np.concatenate([i, j]), np.concatenate([cols, cols]))),
                        shape=(2 * E, V))
    cuts = _Cuts() if cuts is None else cuts
    while True:
        rows, rhs = [], []                               # as A_ub x ≤ b_ub
        sub = [m for m in cuts.subtours if 0 < m.sum() < E]
        if sub:
            K = np.unique(np.array(sub), axis=0)        # restricted pools repeat themselves
            rows.append(-(K[:, ei] != K[:, ej]).astype(float))
            rhs.append(np.full(len(K), -2.0))
        blo = [m for m in cuts.blossoms if m.sum() >= 3 and m.sum() % 2 == 1]
        if blo:
            K = np.unique(np.array(blo), axis=0)
            rows.append((K[:, i] & K[:, j]).astype(float))
            rhs.append((K.sum(1) - 1) / 2.0)
        A_ub = csr_matrix(np.concatenate(rows)) if rows else None
        b_ub = np.concatenate(rhs) if rows else None
        lp = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=degree, b_eq=np.ones(2 * E),
                     bounds=(0.0, 1.0), method="highs-ds")
        if lp.x is None:
            raise RuntimeError(f"optimal_loop: HiGHS LP failed ({lp.message})")
        x = lp.x
        if np.abs(x - np.round(x)).max() > 1e-6:
            # (a cut already held is never re-added, so the loop always makes progress)
            held = {m.tobytes() for m in cuts.subtours + cuts.blossoms}
            new_sub = [m for m in _violated_subtours(E, ei, ej, x) if m.tobytes() not in held]
            new_blo = [m for m in _violated_blossoms(E, i, j, x) if m.tobytes() not in held]
            if new_sub or new_blo:
                cuts.subtours.extend(new_sub)
                cuts.blossoms.extend(new_blo)
                continue
            cons = [LinearConstraint(degree, 1.0, 1.0)]
            if A_ub is not None:
                cons.append(LinearConstraint(A_ub, -np.inf, b_ub))
            res = milp(cost, integrality=np.ones(V), bounds=Bounds(0.0, 1.0), constraints=cons,
                       options={"mip_rel_gap": 0.0})
            if res.x is None:
                raise RuntimeError(f"optimal_loop: HiGHS MILP failed ({res.message})")
            x = res.x
        x = x > 0.5
        mate = np.empty(2 * E, int)
        mate[i[x]] = j[x]
        mate[j[x]] = i[x]
        cycles = _cycles(E, mate)
        if len(cycles) == 1:
            return cycles[0]
        for order, _ in cycles:
            m = np.zeros(E, bool)
            m[order] = True
            cuts.subtours.append(m)


def _cycles(E: int, mate: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The loops (order, flipped) formed by the edges and a perfect matching of endpoints."""
    seen = np.zeros(E, bool)
    out = []
    for s in range(E):
        if seen[s]:
            continue
        order, flipped, p = [], [], 2 * s               # enter edge s at its start
        while not seen[p // 2]:
            seen[p // 2] = True
            order.append(p // 2)
            flipped.append(p % 2 == 1)                  # entered at its end: traversed reversed
            p = mate[p ^ 1]                             # leave by the other end, cross the joint
        out.append((np.array(order), np.array(flipped, bool)))
    return out


def _violated_subtours(E: int, ei: np.ndarray, ej: np.ndarray, x: np.ndarray) -> list[np.ndarray]:
    """Exact subtour separation for x: Stoer–Wagner minimum cut over the edges (weight between
    two edges = Σ x over their endpoint pairs), O(E³). Every cut-of-the-phase lighter than 2 is
    a violated cut, returned as an edge mask."""
    W = np.zeros((E, E))
    np.add.at(W, (ei, ej), x)
    W = W + W.T
    members = np.eye(E, dtype=bool)
    active = list(range(E))
    found = []
    while len(active) > 1:
        # One phase: grow a set by the most tightly connected vertex; the last vertex added,
        # cut from all the others, is a minimum s–t cut.
        order = [active[0]]
        conn = W[active[0]].copy()
        rest = np.zeros(E, bool)
        rest[active[1:]] = True
        while rest.any():
            nxt = int(np.flatnonzero(rest)[np.argmax(conn[rest])])
            rest[nxt] = False
            order.append(nxt)
            conn += W[nxt]
        s, t = order[-2], order[-1]
        if W[t, [v for v in active if v != t]].sum() < 2.0 - 1e-6:
            found.append(members[t].copy())
        members[s] |= members[t]                        # merge t into s
        W[s] += W[t]
        W[:, s] += W[:, t]
        W[s, s] = 0.0
        active.remove(t)
    return found


def _violated_blossoms(E: int, i: np.ndarray, j: np.ndarray, x: np.ndarray) -> list[np.ndarray]:
    """Odd components U of the fractional support (endpoints joined by 0 < x < 1) whose inside
    holds more than (|U| − 1)/2 joints: violated blossom cuts, as endpoint masks."""
    frac = (x > 1e-6) & (x < 1 - 1e-6)
    if not frac.any():
        return []
    n, lab = connected_components(csr_matrix((np.ones(int(frac.sum())), (i[frac], j[frac])),
                                             shape=(2 * E, 2 * E)), directed=False)
    found = []
    for c in range(n):
        U = lab == c
        k = int(U.sum())
        if k >= 3 and k % 2 == 1 and x[U[i] & U[j]].sum() > (k - 1) / 2 + 1e-6:
            found.append(U)
    return found


def optimal_loop(edges: np.ndarray, method: str = "auto", _cuts: _Cuts | None = None
                 ) -> LoopSolution:
    """The exact minimum-cost cyclic order and orientation of a panel's edges [E, n, 2].

    Cost Σ_k ‖end_k − start_{k+1}‖² (cyclic, after flips): an asymmetric TSP over the edges in
    which each edge is entered at one end and left at the other (it generalises the ATSP, so it
    is NP-hard). Both methods are exact:

    - ``"dp"`` (default for E ≤ DP_MAX_EDGES): Held–Karp dynamic programming over subsets, edge
      0 fixed first and unflipped; time O(2^(E−1)·4E²), memory O(2^(E−1)·2E), numpy-vectorised
      per subset size;
    - ``"milp"`` (default above): branch-and-cut on the endpoint-matching formulation (see
      ``_branch_and_cut``): LP relaxation with lazily added subtour cuts, branch and bound
      (HiGHS MILP, zero gap) only when the LP optimum is fractional. Exponential in the worst
      case; on panel-like instances the LP is integral after a few cut rounds: a 20-edge
      panel takes ~10 ms, 40 edges ~45 ms (2 shared CPU cores).

    E = 0 → empty, cost 0; E = 1 → the edge closing on itself, cost ‖end − start‖². The returned
    order starts with edge 0 (unflipped); ties between optimal loops are broken arbitrarily.
    """
    edges = np.asarray(edges, float)
    E = edges.shape[0]
    if E <= 1:
        order, flipped = np.arange(E), np.zeros(E, bool)
    elif method == "dp" or (method == "auto" and E <= DP_MAX_EDGES):
        order, flipped = _held_karp(edges)
    elif method in ("milp", "auto"):
        order, flipped = _branch_and_cut(edges, _cuts)   # read from edge 0's start: unflipped
    else:
        raise ValueError(f"optimal_loop: unknown method {method!r} (auto, dp, milp)")
    return LoopSolution(order, flipped, loop_cost(edges, order, flipped))


def matching_bound(edges: np.ndarray) -> float:
    """A lower bound on ``optimal_loop(edges).cost`` (E ≥ 2) in O(E³): a loop pairs the 2E
    endpoints into E joints (a perfect matching, pairs of different edges), so its cost is at
    least half the optimal assignment p → σ(p) ≠ p on the endpoints (σ = the matching is one
    assignment, of twice the loop cost)."""
    E = edges.shape[0]
    if E < 2:
        return 0.0
    P = np.concatenate([edges[:, :1], edges[:, -1:]], 1).reshape(-1, 2)
    C = ((P[:, None] - P[None]) ** 2).sum(-1)
    pe = np.arange(2 * E) // 2
    big = 1e6 * (C.max() + 1.0)                 # forbidden (same edge): never chosen
    C[pe[:, None] == pe[None, :]] = big
    r, c = linear_sum_assignment(C)
    return float(C[r, c].sum() / 2)


def prune_loop(edges: np.ndarray, tol: float = RefineConfig.loop_tolerance,
               min_edges: int = MIN_LOOP_EDGES) -> tuple[np.ndarray, LoopSolution]:
    """2D loop pruning: while more than ``min_edges`` edges remain, find the single-edge removal
    with the lowest exact optimal loop cost and drop that edge if its cost is below the current
    optimum − ``tol`` (the largest reduction first); stop when no removal helps.

    Returns the kept edge indices (sorted, into ``edges``) and their optimal loop, whose
    ``order`` indexes ``edges`` too. The minimum is exact but not every removal is solved: the
    candidates are visited by increasing ``matching_bound`` and the round stops once a bound
    reaches the best cost found (no candidate left can beat it). Cuts found by one solve seed
    the next (they stay valid on sub-instances). ``min_edges`` defaults to 2: two curves can
    bound a panel, one cannot.
    """
    edges = np.asarray(edges, float)
    E = edges.shape[0]
    # Cuts are kept in the original indexing (edges; endpoints 2k, 2k+1) and restricted to
    # each sub-instance: a removal instance is solved from the cuts of the ones before it.
    sub_pool: list[np.ndarray] = []
    blo_pool: list[np.ndarray] = []

    def solve(ids: np.ndarray) -> LoopSolution:
        ends = np.stack([2 * ids, 2 * ids + 1], 1).reshape(-1)
        cuts = _Cuts([m[ids] for m in sub_pool], [m[ends] for m in blo_pool])
        n_sub, n_blo = len(cuts.subtours), len(cuts.blossoms)
        sol = optimal_loop(edges[ids], _cuts=cuts)
        for m in cuts.subtours[n_sub:]:
            full = np.zeros(E, bool)
            full[ids[m]] = True
            sub_pool.append(full)
        for m in cuts.blossoms[n_blo:]:
            full = np.zeros(2 * E, bool)
            full[ends[m]] = True
            blo_pool.append(full)
        return LoopSolution(ids[sol.order], sol.flipped, sol.cost)

    ids = np.arange(E)
    best = solve(ids)
    while len(ids) > min_edges:
        # Best-first over the candidate removals by a cheap lower bound on their optimum: once
        # the next bound reaches the best cost found (or the current cost − tol), no remaining
        # removal can do better, so the result is the exact argmin without solving them all.
        subs = [np.delete(ids, k) for k in range(len(ids))]
        # (shrunk by a few ulps so float rounding never skips a candidate whose bound is tight)
        bounds = np.array([matching_bound(edges[s]) for s in subs]) * (1 - 1e-12)
        cand, limit = None, best.cost - tol
        for k in np.argsort(bounds, kind="stable"):
            if bounds[k] >= limit:
                break
            sol = solve(subs[k])
            if sol.cost < limit:
                cand, limit = (subs[k], sol), sol.cost
        if cand is None:
            break
        ids, best = cand
    return ids, best


# ----------------------------------------------------------------------------- geometry


def close_loop(edges: np.ndarray, bad_edge_ratio: float = RefineConfig.bad_edge_ratio,
               scale_clamp: tuple = RefineConfig.scale_clamp) -> np.ndarray:
    """Close a loop of ordered, oriented edges [E, n, 2] (normalised frame) → [E, n, 2].

    1. Bad edges (E ≥ 3): gap₁ = ‖start_k − end_{k−1}‖, gap₂ = ‖end_k − start_{k+1}‖, ℓ = the
       edge's arc length (polyline length: unlike the chord it does not vanish on a strongly
       curved edge). (gap₁ + gap₂) > bad_edge_ratio·ℓ → the edge becomes the straight segment
       end_{k−1} → start_{k+1}, resampled to n points. All ratios and joints are taken from the
       input, so two adjacent bad edges are both replaced from the original neighbours.
    2. Every edge gets the 2D similarity z ↦ a·z + b (complex a: rotation + uniform scale) that
       sends its start to v_{k−1} and its end to v_k, v_j = (end_j + start_{j+1})/2. When |a|
       falls outside ``scale_clamp`` it is clamped, the rotation kept, and b set by least squares
       on the two endpoints (b = ((v_{k−1} + v_k) − a(start + end))/2): the closest landing with
       that scale. An edge with (near) coincident endpoints cannot be mapped that way: it is
       only translated (a = 1, same least squares).
    3. Such an edge (clamped or degenerate) still misses its joints by r₀ at the start and r₁
       at the end; the residual is spread along the edge, point i moving by (1 − wᵢ)·r₀ + wᵢ·r₁
       with wᵢ its arc-length fraction, so it lands on both joints with its shape bent as little
       as a linear ramp allows. Every endpoint is then set to its joint exactly, so consecutive
       edges share their joint bit for bit and every loop closes: a sewing pattern needs closed
       panels. E < 2 is returned unchanged.
    """
    e = np.array(edges, dtype=float)
    E, n = e.shape[:2]
    if E < 2:
        return e
    prev_end = np.roll(e[:, -1], 1, axis=0)
    next_start = np.roll(e[:, 0], -1, axis=0)
    if E >= 3:
        gaps = (np.linalg.norm(e[:, 0] - prev_end, axis=-1)
                + np.linalg.norm(e[:, -1] - next_start, axis=-1))
        length = np.linalg.norm(np.diff(e, axis=1), axis=-1).sum(1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        for k in np.flatnonzero(gaps > bad_edge_ratio * length):
            e[k] = (1 - t) * prev_end[k] + t * next_start[k]
    v = (e[:, -1] + np.roll(e[:, 0], -1, axis=0)) / 2            # v[k]: joint of k and k+1
    q0 = _c(np.roll(v, 1, axis=0))
    q1 = _c(v)
    z = _c(e)                                                    # [E, n] complex
    p0, p1 = z[:, 0], z[:, -1]
    d = p1 - p0
    ok = np.abs(d) > 1e-12
    a = np.ones(E, complex)
    a[ok] = (q1[ok] - q0[ok]) / d[ok]
    s = np.abs(a)
    lo, hi = float(scale_clamp[0]), float(scale_clamp[1])
    s_cl = np.clip(s, lo, hi)
    exact = ok & (s_cl == s)
    a = np.where(s > 0, a / np.where(s > 0, s, 1.0) * s_cl, s_cl)
    a[~ok] = 1.0
    b = np.where(exact, q0 - a * p0, ((q0 + q1) - a * (p0 + p1)) / 2)
    z = a[:, None] * z + b[:, None]
    loose = np.flatnonzero(~exact)
    if loose.size:
        seg = np.abs(np.diff(z[loose], axis=1))                  # [L, n-1]
        cum = np.concatenate([np.zeros((len(loose), 1)), np.cumsum(seg, axis=1)], axis=1)
        tot = cum[:, -1:]
        w = np.where(tot > 1e-12, cum / np.where(tot > 1e-12, tot, 1.0),
                     np.linspace(0.0, 1.0, n)[None])
        r0 = q0[loose] - z[loose, 0]
        r1 = q1[loose] - z[loose, -1]
        z[loose] += (1 - w) * r0[:, None] + w * r1[:, None]
    out = np.stack([z.real, z.imag], -1)
    out[:, 0] = np.stack([q0.real, q0.imag], -1)
    out[:, -1] = np.stack([q1.real, q1.imag], -1)
    return out


def _c(p: np.ndarray) -> np.ndarray:
    return p[..., 0] + 1j * p[..., 1]


def normalise_panel(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Points [..., 2] → (normalised points, centre [2], factor): centred on the mean of all
    points, divided by the max |coordinate| (factor; 1 for a degenerate panel)."""
    p = np.asarray(points, float)
    flat = p.reshape(-1, 2)
    if len(flat) == 0:
        return p.copy(), np.zeros(2), 1.0
    c = flat.mean(0)
    f = float(np.abs(flat - c).max())
    f = f if f > 0 else 1.0
    return (p - c) / f, c, f


def refine_panel(edges: np.ndarray, curves: np.ndarray, scale: float,
                 cfg: RefineConfig = RefineConfig()) -> Panel:
    """One predicted panel: edges [E, n, 2] (normalised frame, any order/orientation), the curve
    index of each [E], its scale (metres) → a ``Panel`` in loop order, oriented.

    Loop pruning (``cfg.loop_pruning``, panels of at most ``cfg.prune_max_edges`` edges; else
    all edges kept), exact ordering/orientation, loop
    closing (``cfg.geometry``), then re-normalisation: centred on the mean of its edge points and
    divided by the max |coordinate| m, the scale multiplied by m, so the panel in metres
    (normalised × scale, up to the translation) is what the steps produced.
    """
    edges = np.asarray(edges, float)
    curves = np.asarray(curves, np.int64)
    if cfg.loop_pruning and len(edges) <= cfg.prune_max_edges:
        _, sol = prune_loop(edges, cfg.loop_tolerance)
    else:
        sol = optimal_loop(edges)
    e = orient(edges, sol.order, sol.flipped)
    if cfg.geometry:
        e = close_loop(e, cfg.bad_edge_ratio, cfg.scale_clamp)
    e, _, f = normalise_panel(e)
    return Panel(edges=e, curves=curves[sol.order], scale=float(scale) * f)


__all__ = ["RawPrediction", "Topology", "LoopSolution", "select_topology", "directed_cd",
           "optimal_loop", "loop_cost", "orient", "prune_loop", "close_loop", "normalise_panel",
           "refine_panel", "DP_MAX_EDGES", "MIN_LOOP_EDGES"]
