"""Inference refinement (reweaver.refine) on hand-made cases with known answers and on real GCD
panels (built here from ../shared/data; those tests skip without it)."""

from __future__ import annotations

import itertools
import time
from dataclasses import replace

import numpy as np
import pytest

from reweaver.config import RefineConfig
from reweaver.data.reader import targets_from_arrays
from reweaver.refine import (DP_MAX_EDGES, RawPrediction, close_loop, loop_cost, matching_bound,
                             normalise_panel, optimal_loop, orient, prune_loop, refine_panel,
                             select_topology)
from reweaver.structures import garment_from_targets

N = 20          # points per 2D edge in the hand-made panels


# ----------------------------------------------------------------------------- helpers

def polygon_edges(k: int, n: int = N, radius: float = 0.9) -> np.ndarray:
    """The k edges [k, n, 2] of a regular k-gon, in loop order, oriented."""
    ang = 2 * np.pi * np.arange(k + 1) / k
    v = radius * np.stack([np.cos(ang), np.sin(ang)], 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return np.stack([(1 - t) * v[i] + t * v[i + 1] for i in range(k)])


def segment(a, b, n: int = N) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) * np.asarray(a, float) + t * np.asarray(b, float)


def shuffle_flip(edges: np.ndarray, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    perm = rng.permutation(len(edges))
    flip = rng.random(len(edges)) < 0.5
    out = edges[perm].copy()
    out[flip] = out[flip][:, ::-1]
    return out, perm, flip


def brute_force(edges: np.ndarray) -> float:
    """Minimum loop cost over all permutations × all orientations (no symmetry used)."""
    E = len(edges)
    best = np.inf
    flips = np.array(list(itertools.product([False, True], repeat=E)))
    for perm in itertools.permutations(range(E)):
        e = edges[list(perm)]
        s = np.where(flips[..., None], e[None, :, -1], e[None, :, 0])   # [F, E, 2] starts
        t = np.where(flips[..., None], e[None, :, 0], e[None, :, -1])   # ends
        cost = ((t - np.roll(s, -1, axis=1)) ** 2).sum((1, 2))
        best = min(best, cost.min())
    return float(best)


def cyclic_equal(a, b) -> bool:
    """a equals b up to rotation or reversal."""
    a, b = list(a), list(b)
    if len(a) != len(b):
        return False
    for seq in (b, b[::-1]):
        for r in range(len(seq)):
            if seq[r:] + seq[:r] == a:
                return True
    return False


def assert_closed(edges: np.ndarray, tol: float) -> None:
    gaps = np.linalg.norm(edges[:, -1] - np.roll(edges[:, 0], -1, axis=0), axis=-1)
    assert gaps.max() <= tol, gaps


@pytest.fixture(scope="module")
def gcd_panels(gcd_sample_dirs, tmp_path_factory):
    """Every GT panel of the five real samples, annotated here (gcdts annotate in-process)."""
    from gcdts.annotate.batch import Settings, annotate_garments
    out = tmp_path_factory.mktemp("refine") / "ann"
    summary = annotate_garments(gcd_sample_dirs[0].parent, out, Settings())
    assert not summary.failed, summary.failed
    panels = []
    for d in gcd_sample_dirs:
        with np.load(out / "samples" / d.name / "annotation.npz") as z:
            g = garment_from_targets(targets_from_arrays({k: z[k] for k in z.files}))
        panels.extend(g.panels)
    return panels


# ----------------------------------------------------------------------------- 3D topology

def _line(a, b, n=50):
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) * np.asarray(a, float) + t * np.asarray(b, float)


def _raw(curves, curve_scores, adjacency, patch_scores=None) -> RawPrediction:
    adjacency = np.asarray(adjacency, float)
    P = adjacency.shape[0]
    rng = np.random.default_rng(0)
    ps = np.full(P, 0.9) if patch_scores is None else np.asarray(patch_scores, float)
    return RawPrediction(curve_points=np.stack(curves), curve_scores=np.asarray(curve_scores, float),
                         patch_points=rng.normal(size=(P, 16, 3)), patch_scores=ps,
                         adjacency_scores=adjacency)


def test_thresholds_and_orphans():
    curves = [_line([0, 0, 0], [1, 0, 0]), _line([0, 1, 0], [1, 1, 0]), _line([0, 2, 0], [1, 2, 0]),
              _line([0, 3, 0], [1, 3, 0])]
    adj = [[0.9, 0.2, 0.9, 0.4],        # patch 0
           [0.9, 0.9, 0.9, 0.4],        # patch 1: score 0.6 < ε_p = 0.7, dropped
           [0.1, 0.1, 0.8, 0.3]]
    topo = select_topology(_raw(curves, [0.9, 0.8, 0.4, 0.6], adj, [0.9, 0.6, 0.75]))
    np.testing.assert_array_equal(topo.patches, [0, 2])
    # curve 2 fails ε_c; curve 1 only bounds the dropped patch, curve 3 no patch above ε_adj
    np.testing.assert_array_equal(topo.curves, [0])
    assert sorted(topo.orphans) == [1, 3]
    np.testing.assert_array_equal(topo.adjacency, [[True], [False]])
    assert topo.thresholded == {"curves": 1, "patches": 1}


def test_duplicate_curve_is_merged_into_the_more_confident():
    rng = np.random.default_rng(1)
    a = _line([0, 0, 0], [0.5, 0.2, 0])
    dup = a + rng.normal(0, 0.004, a.shape)           # CD ≈ 0.005 both ways
    other = _line([0, 0.5, 0], [0.5, 0.5, 0.3])
    adj = [[0.9, 0.1, 0.9],
           [0.1, 0.9, 0.1],
           [0.1, 0.1, 0.9]]
    raw = _raw([a, dup, other], [0.8, 0.95, 0.9], adj)
    topo = select_topology(raw)
    np.testing.assert_array_equal(topo.curves, [1, 2])         # the duplicate (0.95) survives
    assert topo.merged == [(0, 1)]
    np.testing.assert_array_equal(topo.adjacency[:, 0], [True, True, False])   # 0's patch moved
    np.testing.assert_array_equal(topo.adjacency[:, 1], [True, False, True])
    off = select_topology(raw, replace(RefineConfig(), duplicate_merge=False))
    np.testing.assert_array_equal(off.curves, [0, 1, 2])
    assert off.merged == []
    # not a duplicate when only one direction is close (a half of the curve)
    half = _line([0, 0, 0], [0.25, 0.1, 0])
    topo = select_topology(_raw([a, half, other], [0.8, 0.95, 0.9], adj))
    assert topo.merged == []


def test_sub_curve_is_removed():
    main = _line([0, 0, 0], [1, 0, 0])
    sub = _line([0.1, 0.003, 0], [0.45, 0.003, 0])      # lies along main: CD(sub→main) = 0.003
    lone = _line([0.1, 0.003, 0], [0.45, 0.003, 0.001])  # same shape, other patches: kept
    far = _line([0, 1, 0], [1, 1, 0])
    adj = [[0.9, 0.9, 0.9, 0.1],
           [0.9, 0.9, 0.1, 0.9],
           [0.1, 0.1, 0.9, 0.9]]
    raw = _raw([main, sub, lone, far], [0.9, 0.9, 0.9, 0.9], adj)
    cfg = replace(RefineConfig(), duplicate_merge=False)   # isolate the step
    topo = select_topology(raw, cfg)
    assert topo.subcurves == [(1, 0)]
    np.testing.assert_array_equal(topo.curves, [0, 2, 3])
    off = select_topology(raw, replace(cfg, subcurve_removal=False))
    np.testing.assert_array_equal(off.curves, [0, 1, 2, 3])
    assert off.subcurves == []
    # too far from the main curve (CD 0.05 > 0.04): kept
    raw.curve_points[1] += [0, 0.047, 0]
    assert select_topology(raw, cfg).subcurves == []


# ----------------------------------------------------------------------------- loop ordering

def test_trivial_loops():
    s = optimal_loop(np.zeros((0, N, 2)))
    assert s.order.shape == (0,) and s.cost == 0.0
    e = segment([0, 0], [3, 4])[None]
    s = optimal_loop(e)
    assert list(s.order) == [0] and s.cost == pytest.approx(25.0)
    two = np.stack([segment([0, 0], [1, 0]), segment([0, 0.1], [1, 0.1])])
    s = optimal_loop(two)
    assert s.cost == pytest.approx(0.02) and list(s.flipped) in ([False, True], [True, False])
    for method in ("dp", "milp"):
        assert optimal_loop(two, method=method).cost == pytest.approx(0.02)


def test_optimal_loop_equals_brute_force_on_small_cases():
    rng = np.random.default_rng(3)
    for trial in range(24):
        E = 2 + trial % 5                                  # 2..6
        edges = rng.uniform(-1, 1, (E, 4, 2))
        want = brute_force(edges)
        for method in ("auto", "dp", "milp"):
            got = optimal_loop(edges, method=method)
            assert sorted(got.order) == list(range(E))
            assert got.cost == pytest.approx(loop_cost(edges, got.order, got.flipped), abs=1e-12)
            assert got.cost == pytest.approx(want, rel=1e-9, abs=1e-12), (trial, method)
            assert matching_bound(edges) <= want + 1e-12


def test_branch_and_cut_equals_held_karp_beyond_brute_force():
    rng = np.random.default_rng(4)
    for trial in range(12):
        E = 7 + trial % 4                                  # 7..10
        if trial % 2:
            edges = rng.uniform(-1, 1, (E, 4, 2))          # unstructured: fractional LPs
        else:
            edges, _, _ = shuffle_flip(polygon_edges(E, 4) + rng.normal(0, 0.05, (E, 4, 2)), rng)
        dp = optimal_loop(edges, method="dp")
        bc = optimal_loop(edges, method="milp")
        assert bc.cost == pytest.approx(dp.cost, rel=1e-9, abs=1e-12), trial


def test_real_gcd_panels_are_reordered_to_a_closed_loop(gcd_panels):
    rng = np.random.default_rng(5)
    sizes = set()
    for panel in gcd_panels:
        edges, perm, flip = shuffle_flip(panel.edges, rng)
        sol = optimal_loop(edges)
        assert sol.cost < 1e-10
        assert_closed(orient(edges, sol.order, sol.flipped), 1e-6)
        # the loop found is the GT loop, up to where it starts and its direction
        assert cyclic_equal(perm[sol.order].tolist(), list(range(panel.n_edges)))
        sizes.add(panel.n_edges)
    assert min(sizes) <= DP_MAX_EDGES < max(sizes)           # both methods were exercised


def test_20_gon_is_solved_exactly_and_fast():
    rng = np.random.default_rng(6)
    truth = polygon_edges(20) + rng.normal(0, 2e-3, (20, N, 2))
    edges, perm, _ = shuffle_flip(truth, rng)
    optimal_loop(polygon_edges(12))                          # warm up scipy/HiGHS
    t0 = time.perf_counter()
    sol = optimal_loop(edges)
    dt = time.perf_counter() - t0
    print(f"optimal_loop, 20-gon: {dt * 1e3:.1f} ms")
    assert dt < 2.0
    assert cyclic_equal(perm[sol.order].tolist(), list(range(20)))
    # the true loop's own cost is an upper bound; the optimum can only be lower or equal
    assert sol.cost <= loop_cost(truth, np.arange(20), np.zeros(20, bool)) + 1e-15


def test_prune_removes_spurious_edges_and_keeps_correct_loops():
    square = polygon_edges(4)
    spur = segment([0.1, 0.1], [0.3, -0.2])[None]
    kept, sol = prune_loop(np.concatenate([square, spur]))
    np.testing.assert_array_equal(kept, [0, 1, 2, 3])
    assert sol.cost < 1e-20 and sorted(sol.order) == [0, 1, 2, 3]
    kept, sol = prune_loop(square)                          # a correct loop is left intact
    np.testing.assert_array_equal(kept, [0, 1, 2, 3])
    rng = np.random.default_rng(7)
    hexagon = polygon_edges(6) + rng.normal(0, 3e-3, (6, N, 2))
    edges = np.concatenate([hexagon[:3], segment([-0.5, 0.4], [0.2, 0.5])[None], hexagon[3:]])
    edges, perm, _ = shuffle_flip(edges, rng)
    kept, _ = prune_loop(edges)
    assert sorted(perm[kept].tolist()) == [0, 1, 2, 4, 5, 6]   # original index 3 was spurious
    kept, _ = prune_loop(hexagon)
    assert len(kept) == 6
    tri = polygon_edges(3)                                   # never below MIN_LOOP_EDGES = 2
    assert len(prune_loop(tri)[0]) == 3
    assert len(prune_loop(tri[:2])[0]) == 2


def test_prune_20_gon_with_two_spurious_edges():
    rng = np.random.default_rng(8)
    edges = np.concatenate([polygon_edges(20) + rng.normal(0, 2e-3, (20, N, 2)),
                            segment([-0.3, 0.2], [0.1, 0.4])[None],
                            segment([0.2, -0.5], [0.5, -0.1])[None]])
    edges, perm, _ = shuffle_flip(edges, rng)
    optimal_loop(polygon_edges(12))
    t0 = time.perf_counter()
    kept, sol = prune_loop(edges)
    dt = time.perf_counter() - t0
    print(f"prune_loop, 20-gon + 2 spurious: {dt:.2f} s")
    assert sorted(perm[kept].tolist()) == list(range(20))
    assert cyclic_equal(perm[sol.order].tolist(), list(range(20)))
    assert dt < 10.0


# ----------------------------------------------------------------------------- geometry

def test_close_loop_closes_gaps_exactly():
    rng = np.random.default_rng(9)
    for k in (2, 3, 5, 9):
        edges = polygon_edges(k) + rng.normal(0, 0.01, (k, 1, 2))   # every edge shifted a bit
        out = close_loop(edges)
        assert out.shape == edges.shape
        assert_closed(out, 1e-9)
        assert np.array_equal(out[:, -1], np.roll(out[:, 0], -1, axis=0))    # bit for bit
        # each edge moved by a similarity only: its shape is unchanged up to scale
        for a, b in zip(edges, out):
            za, zb = a[:, 0] + 1j * a[:, 1], b[:, 0] + 1j * b[:, 1]
            ratio = (zb[1:-1] - zb[0]) / (za[1:-1] - za[0])
            assert np.allclose(ratio, ratio[0], atol=1e-9)
    np.testing.assert_array_equal(close_loop(polygon_edges(6)[:1]), polygon_edges(6)[:1])


def test_close_loop_replaces_a_bad_edge_by_a_straight_segment():
    edges = polygon_edges(6)
    bad = edges.copy()
    bad[2] = edges[2] * 0.05 + [0.8, 0.8]                  # short and far: huge gap ratio
    out = close_loop(bad)
    assert_closed(out, 1e-12)
    a, b = edges[1, -1], edges[3, 0]                       # the neighbours' joints
    np.testing.assert_allclose(out[2], segment(a, b), atol=1e-12)
    np.testing.assert_allclose(np.delete(out, 2, 0), np.delete(edges, 2, 0), atol=1e-12)
    kept = close_loop(bad, bad_edge_ratio=1e9)             # ratio above any gap: not replaced
    assert np.abs(kept[2] - out[2]).max() > 0.1


def test_close_loop_clamps_the_scale():
    edges = polygon_edges(4)
    small = edges.copy()
    mid = edges[1].mean(0)
    small[1] = mid + (edges[1] - mid) * 0.1                 # needs ×10 to reach its joints
    out = close_loop(small, bad_edge_ratio=1e9, scale_clamp=(0.5, 2.0))
    # every joint closes bit for bit, the clamped edge's too
    assert np.array_equal(out[:, -1], np.roll(out[:, 0], -1, axis=0))
    v0, v1 = (small[0, -1] + small[1, 0]) / 2, (small[1, -1] + small[2, 0]) / 2
    np.testing.assert_allclose(out[1, 0], v0, atol=1e-15)
    np.testing.assert_allclose(out[1, -1], v1, atol=1e-15)
    # the clamped edge: scaled ×2 (the clamp) about its centre, centred between its joints,
    # then the remaining end residuals spread linearly along its arc length
    placed = (small[1] - (small[1, 0] + small[1, -1]) / 2) * 2.0 + (v0 + v1) / 2
    w = np.linspace(0.0, 1.0, small.shape[1])[:, None]     # a straight edge: arc = chord
    expect = placed + (1 - w) * (v0 - placed[0]) + w * (v1 - placed[-1])
    np.testing.assert_allclose(out[1], expect, atol=1e-12)
    # a bent edge keeps its bend through the ramp: its interior is not a straight segment
    bent = small.copy()
    t_ = np.linspace(0, 1, small.shape[1])[:, None]
    bent[1] = small[1] + 0.01 * np.sin(np.pi * t_) * [[1.0, 0.0]]
    ob = close_loop(bent, bad_edge_ratio=1e9, scale_clamp=(0.5, 2.0))
    assert np.array_equal(ob[:, -1], np.roll(ob[:, 0], -1, axis=0))
    chord = segment(ob[1, 0], ob[1, -1])
    assert np.abs(ob[1] - chord).max() > 0.005


# ----------------------------------------------------------------------------- refine_panel

def _noisy_square_with_spur(rng):
    edges = polygon_edges(4) + rng.normal(0, 0.01, (4, 1, 2))
    edges = np.concatenate([edges, segment([0.0, 0.1], [0.2, 0.3])[None]])
    edges, perm, _ = shuffle_flip(edges, rng)
    return edges, perm


def test_refine_panel_and_its_switches():
    rng = np.random.default_rng(10)
    edges, perm = _noisy_square_with_spur(rng)
    curves = perm + 100                                     # curve id = 100 + original index
    cfg = RefineConfig()
    panel = refine_panel(edges, curves, 0.4, cfg)
    assert panel.n_edges == 4 and 104 not in panel.curves
    assert cyclic_equal((panel.curves - 100).tolist(), [0, 1, 2, 3])
    assert np.array_equal(panel.edges[:, -1], np.roll(panel.edges[:, 0], -1, axis=0))
    pts = panel.edges.reshape(-1, 2)
    assert np.abs(pts.mean(0)).max() < 1e-12 and np.abs(pts).max() == pytest.approx(1.0)
    # metric size kept: the square's side is 0.9·√2 normalised × 0.4 m before re-normalising
    side = np.linalg.norm(panel.edges[0, -1] - panel.edges[0, 0]) * panel.scale
    assert side == pytest.approx(0.9 * np.sqrt(2) * 0.4, rel=0.05)

    no_prune = refine_panel(edges, curves, 0.4, replace(cfg, loop_pruning=False))
    assert no_prune.n_edges == 5 and 104 in no_prune.curves
    # a panel with more candidate edges than prune_max_edges is ordered, not pruned
    too_many = refine_panel(edges, curves, 0.4, replace(cfg, prune_max_edges=4))
    assert too_many.n_edges == 5 and 104 in too_many.curves
    assert refine_panel(edges, curves, 0.4, replace(cfg, prune_max_edges=5)).n_edges == 4
    no_geom = refine_panel(edges, curves, 0.4, replace(cfg, geometry=False))
    gaps = np.linalg.norm(no_geom.edges[:, -1] - np.roll(no_geom.edges[:, 0], -1, axis=0), axis=-1)
    assert no_geom.n_edges == 4 and gaps.max() > 1e-3     # loops left open


def test_every_switch_turns_its_step_off():
    rng = np.random.default_rng(11)
    edges, perm = _noisy_square_with_spur(rng)
    off = RefineConfig(duplicate_merge=False, subcurve_removal=False, loop_pruning=False,
                       geometry=False)
    panel = refine_panel(edges, perm, 1.0, off)
    assert panel.n_edges == 5
    sol = optimal_loop(edges)
    e, _, f = normalise_panel(orient(edges, sol.order, sol.flipped))
    np.testing.assert_allclose(panel.edges, e, atol=1e-12)     # ordering only
    assert panel.scale == pytest.approx(f)
    a = _line([0, 0, 0], [1, 0, 0])
    sub = _line([0, 0.002, 0], [0.4, 0.002, 0])
    raw = _raw([a, a + 0.001, sub], [0.9, 0.8, 0.7], np.full((2, 3), 0.9))
    topo = select_topology(raw, off)
    np.testing.assert_array_equal(topo.curves, [0, 1, 2])
    assert topo.merged == [] and topo.subcurves == []
    on = select_topology(raw)
    assert on.merged == [(1, 0)] and on.subcurves == [(2, 0)]
    np.testing.assert_array_equal(on.curves, [0])


def test_prune_loop_equals_naive_pruning():
    """The bound-guided search picks the same removals as solving every candidate."""
    def naive(edges, tol=1e-9):
        ids = np.arange(len(edges))
        cost = optimal_loop(edges).cost
        while len(ids) > 2:
            costs = [optimal_loop(edges[np.delete(ids, k)]).cost for k in range(len(ids))]
            k = int(np.argmin(costs))
            if costs[k] >= cost - tol:
                break
            ids, cost = np.delete(ids, k), costs[k]
        return ids, cost
    rng = np.random.default_rng(12)
    for trial in range(10):
        E = 4 + trial % 5
        edges = rng.uniform(-1, 1, (E, 4, 2))
        if trial % 2:                                       # a loop plus spurious edges
            edges[:4] = polygon_edges(4, 4) + rng.normal(0, 0.02, (4, 4, 2))
        kept, sol = prune_loop(edges)
        want_ids, want_cost = naive(edges)
        np.testing.assert_array_equal(kept, want_ids)
        assert sol.cost == pytest.approx(want_cost, rel=1e-9, abs=1e-15)
