"""The paper's metrics (reweaver.metrics): ground truth against itself is perfect, and each defect
built on a real GCD sample moves exactly the metrics it should, by the amount computed here
independently (brute-force distances with scipy's cdist, matplotlib's point-in-polygon)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from matplotlib.path import Path as PolyPath
from scipy.spatial.distance import cdist

from reweaver.data.reader import targets_from_arrays
from reweaver.metrics import KEYS, PIXEL, aggregate, panel_iou, rasterise, score_garment
from reweaver.structures import Garment, Panel, garment_from_targets

PERFECT = {"acc_p": 1.0, "acc_e": 1.0, "acc_o": 1.0, "cd_e": 0.0, "iou": 1.0, "cd_p": 0.0,
           "cd_c": 0.0, "scale_error": 0.0}


@pytest.fixture(scope="module")
def gts(gcd_sample_dirs, tmp_path_factory) -> list[Garment]:
    """The five real samples' ground truths, annotated here (gcdts annotate in-process)."""
    from gcdts.annotate.batch import Settings, annotate_garments
    out = tmp_path_factory.mktemp("metrics") / "ann"
    summary = annotate_garments(gcd_sample_dirs[0].parent, out, Settings())
    assert not summary.failed, summary.failed
    garments = []
    for d in gcd_sample_dirs:
        with np.load(out / "samples" / d.name / "annotation.npz") as z:
            garments.append(garment_from_targets(targets_from_arrays({k: z[k] for k in z.files})))
    return garments


def brute_chamfer(a: np.ndarray, b: np.ndarray) -> float:
    d = cdist(a, b)
    return float((d.min(1).mean() + d.min(0).mean()) / 2)


def expected_cd_e(p: Panel, g: Panel) -> float:
    a, b = p.edges.reshape(-1, 2), g.edges.reshape(-1, 2)
    return brute_chamfer(a - a.mean(0), b - b.mean(0))


def expected_iou(p: Panel, g: Panel) -> float:
    """Pixel-centre IoU with matplotlib's point-in-polygon on the same 0.01 grid."""
    a = p.loop() - p.edges.reshape(-1, 2).mean(0)
    b = g.loop() - g.edges.reshape(-1, 2).mean(0)
    half = math.ceil(np.abs(np.concatenate([a, b])).max() / PIXEL) + 1
    c = (np.arange(2 * half) + 0.5) * PIXEL - half * PIXEL
    xy = np.stack(np.meshgrid(c, c), -1).reshape(-1, 2)
    A, B = PolyPath(a).contains_points(xy), PolyPath(b).contains_points(xy)
    return float((A & B).sum() / (A | B).sum())


def assert_scores(s: dict, **changed) -> None:
    """Every metric is perfect except those given (value, or a callable check)."""
    for k in KEYS:
        want = changed.get(k, PERFECT[k])
        if callable(want):
            assert want(s[k]), (k, s[k])
        elif isinstance(want, float) and math.isnan(want):
            assert math.isnan(s[k]), (k, s[k])
        else:
            assert s[k] == pytest.approx(want, rel=1e-9, abs=1e-12), (k, s[k], want)


def drop_panel(g: Garment, i: int) -> Garment:
    return Garment(curve_points=g.curve_points.copy(), patch_points=np.delete(g.patch_points, i, 0),
                   adjacency=np.delete(g.adjacency, i, 0),
                   panels=[copy.deepcopy(p) for k, p in enumerate(g.panels) if k != i])


# ----------------------------------------------------------------------------- tests

def test_ground_truth_scores_perfectly(gts):
    scores = [score_garment(g, copy.deepcopy(g)) for g in gts]
    for g, s in zip(gts, scores):
        assert {k: s[k] for k in KEYS} == PERFECT                  # exactly, IoU included
        assert s["n_matched"] == s["n_edges_total"] == s["n_edges_correct"] == g.n_patches
        assert s["matches"] == [(k, k) for k in range(g.n_patches)]
    agg = aggregate(scores)
    assert {k: agg[k] for k in KEYS} == PERFECT
    assert agg["n_garments"] == 5 and agg["n_panels_matched"] == sum(g.n_patches for g in gts)


def test_dropped_panel(gts):
    g = gts[1]
    i = 2
    pred = drop_panel(g, i)
    s = score_garment(pred, g)
    # CD_p by hand: predicted points are GT points (0 → GT); the dropped patch's points have
    # their nearest remaining point at some distance, every other GT point at 0.
    rest = pred.patch_points.reshape(-1, 3)
    want = cdist(g.patch_points[i], rest).min(1).sum() / g.patch_points.reshape(-1, 3).shape[0] / 2
    assert want > 0
    assert_scores(s, acc_p=0.0, acc_e=float("nan"), acc_o=0.0, cd_p=want)
    assert s["n_matched"] == g.n_patches - 1 and s["n_edges_total"] == 0
    assert s["matches"] == [(k - (k > i), k) for k in range(g.n_patches) if k != i]
    assert s["panel_cd_e"] == [0.0] * (g.n_patches - 1)
    assert s["panel_iou"] == [1.0] * (g.n_patches - 1)
    # aggregated with the four perfect garments: Acc_e comes from those only
    agg = aggregate([s] + [score_garment(x, x) for x in gts[:1] + gts[2:]])
    assert agg["acc_p"] == pytest.approx(0.8) and agg["acc_e"] == 1.0
    assert agg["acc_o"] == pytest.approx(0.8) and agg["cd_p"] == pytest.approx(want / 5)
    assert agg["cd_e"] == 0.0 and agg["iou"] == 1.0 and agg["cd_c"] == 0.0
    alone = aggregate([s])                                        # no garment has the right count
    assert math.isnan(alone["acc_e"]) and alone["acc_o"] == 0.0 and alone["acc_p"] == 0.0


def test_extra_edge_in_one_panel(gts):
    g = gts[0]
    j = 9                                                         # a 13-edge panel
    pred = copy.deepcopy(g)
    p = pred.panels[j]
    n = p.edges.shape[1]
    t = np.linspace(0, 1, n)[:, None]
    spur = (1 - t) * p.edges[0, 0] + t * (p.edges[0, 0] * 0.5)    # a segment into the panel
    pred.panels[j] = Panel(np.concatenate([p.edges, spur[None]]), np.append(p.curves, -1), p.scale)
    s = score_garment(pred, g)
    P = g.n_patches
    want = expected_cd_e(pred.panels[j], g.panels[j])
    assert want > 0
    iou_j = s["panel_iou"][j]
    assert_scores(s, acc_e=(P - 1) / P, acc_o=(P - 1) / P, cd_e=want / P,
                  iou=(P - 1 + iou_j) / P)
    assert s["panel_cd_e"][j] == pytest.approx(want, rel=1e-9)
    assert s["panel_cd_e"][:j] + s["panel_cd_e"][j + 1:] == [0.0] * (P - 1)
    assert s["panel_iou"][:j] + s["panel_iou"][j + 1:] == [1.0] * (P - 1)
    assert s["n_edges_correct"] == P - 1 and s["n_edges_total"] == P
    assert s["panel_edges_ok"] == [k != j for k in range(P)]


def test_shifted_edge(gts):
    g = gts[2]
    j, k = 1, 3
    pred = copy.deepcopy(g)
    pred.panels[j].edges[k] += [0.05, -0.03]
    s = score_garment(pred, g)
    P = g.n_patches
    want_cd = expected_cd_e(pred.panels[j], g.panels[j])
    want_iou = expected_iou(pred.panels[j], g.panels[j])
    assert want_cd > 0 and want_iou < 1
    iou_j = s["panel_iou"][j]
    assert iou_j < 1 and iou_j == pytest.approx(want_iou, abs=5e-3)   # two rasterisers agree
    assert_scores(s, cd_e=want_cd / P, iou=(P - 1 + iou_j) / P)
    assert s["panel_cd_e"][j] == pytest.approx(want_cd, rel=1e-9)
    assert [v for m, v in enumerate(s["panel_cd_e"]) if m != j] == [0.0] * (P - 1)
    assert [v for m, v in enumerate(s["panel_iou"]) if m != j] == [1.0] * (P - 1)


def test_scaled_panel(gts):
    g = gts[3]
    j = 4
    pred = copy.deepcopy(g)
    pred.panels[j].scale = g.panels[j].scale * 1.25
    s = score_garment(pred, g)
    want = abs(pred.panels[j].scale - g.panels[j].scale) / g.n_patches
    assert_scores(s, scale_error=want)
    agg = aggregate([s, score_garment(g, g)])
    assert agg["scale_error"] == pytest.approx(want * g.n_patches / (2 * g.n_patches))


def test_permuted_panels_score_the_same(gts):
    rng = np.random.default_rng(0)
    for g in gts:
        perm = rng.permutation(g.n_patches)
        pred = Garment(curve_points=g.curve_points, patch_points=g.patch_points[perm],
                       adjacency=g.adjacency[perm],
                       panels=[copy.deepcopy(g.panels[k]) for k in perm])
        s = score_garment(pred, g)
        assert {k: s[k] for k in KEYS} == PERFECT
        assert s["matches"] == sorted(((int(np.flatnonzero(perm == k)[0]), int(k))
                                       for k in range(g.n_patches)), key=lambda m: m[1])
    # and a defect travels with its panel
    g = gts[4]
    pred = copy.deepcopy(g)
    pred.panels[0].scale += 0.1
    perm = rng.permutation(g.n_patches)
    moved = Garment(pred.curve_points, pred.patch_points[perm], pred.adjacency[perm],
                    [pred.panels[k] for k in perm])
    a, b = score_garment(pred, g), score_garment(moved, g)
    assert {k: a[k] for k in KEYS} == {k: b[k] for k in KEYS}
    assert a["panel_scale_error"] == b["panel_scale_error"]


def test_rasteriser_on_known_shapes():
    def rect(w, h, n=11):
        v = np.array([[0, 0], [w, 0], [w, h], [0, h], [0, 0]], float)
        t = np.linspace(0, 1, n)[:, None]
        return Panel(np.stack([(1 - t) * v[i] + t * v[i + 1] for i in range(4)]), np.arange(4), 1.0)
    sq = rect(1, 1)
    assert rasterise(sq.loop() - 0.5, -0.6, 120).sum() == 100 * 100        # 1 unit² = 10⁴ px
    assert panel_iou(rect(0.5, 0.5), sq) == pytest.approx(0.25)             # both zero-centred
    assert panel_iou(rect(1, 0.5), rect(0.5, 1)) == pytest.approx(1 / 3)
    empty = Panel(np.zeros((0, 11, 2)), np.zeros(0, int), 1.0)
    assert panel_iou(empty, sq) == 0.0 and panel_iou(empty, empty) == 1.0
    # even-odd fill: a loop run twice around covers nothing; a figure-eight fills both lobes
    assert rasterise(np.concatenate([sq.loop(), sq.loop()]) - 0.5, -0.6, 120).sum() == 0
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    eight = np.stack([np.sin(t), np.sin(t) * np.cos(t)], 1)
    got = rasterise(eight, -1.1, 220)
    c = (np.arange(220) + 0.5) * 0.01 - 1.1
    xy = np.stack(np.meshgrid(c, c), -1).reshape(-1, 2)
    ref = PolyPath(eight).contains_points(xy).reshape(220, 220)
    assert (got != ref).mean() < 0.01
