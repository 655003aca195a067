"""The ReWeaver network: shapes and masks of every output, the presets' sizes, the matcher
against brute force, and the losses on perfect and perturbed predictions."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from reweaver.config import preset
from reweaver.models.criterion import SetCriterion, TrainingObjective, build_groups, paired_flip_sq
from reweaver.models.matcher import HungarianMatcher
from reweaver.models.reweaver import build_model, count_parameters


@pytest.fixture(scope="module")
def tiny():
    torch.manual_seed(0)
    cfg = preset("tiny")
    return cfg, build_model(cfg.model).eval()


def test_every_output_has_its_documented_shape(tiny):
    cfg, model = tiny
    d = cfg.model.decoder
    s = cfg.model.encoder.image_size
    with torch.no_grad():
        out = model(torch.randn(2, 4, 3, s, s))
    W = d.width
    assert out["curve_logits"].shape == (2, d.curve_queries)
    assert out["curve_points"].shape == (2, d.curve_queries, d.curve_points, 3)
    assert out["patch_logits"].shape == (2, d.patch_queries)
    assert out["patch_points"].shape == (2, d.patch_queries, d.patch_grid ** 2, 3)
    assert out["adjacency_logits"].shape == (2, d.patch_queries, d.curve_queries)
    assert out["curve_tokens"].shape == (2, d.curve_queries, W)
    assert out["patch_tokens"].shape == (2, d.patch_queries, W)
    assert all(torch.isfinite(v).all() for v in out.values())
    # the hyper-network heads are continuous: any density on request
    with torch.no_grad():
        dense = model(torch.randn(1, 4, 3, s, s), curve_points=200, patch_grid_n=30)
    assert dense["curve_points"].shape[2] == 200 and dense["patch_points"].shape[2] == 900
    # queries differ from each other from the start (matching needs that)
    assert out["curve_points"][0].std(0).mean() > 1e-3


def test_views_must_match_the_config(tiny):
    cfg, model = tiny
    s = cfg.model.encoder.image_size
    with pytest.raises(ValueError, match="4 views"):
        model(torch.randn(1, 3, 3, s, s))
    with pytest.raises(ValueError, match="multiple of the patch size"):
        model(torch.randn(1, 4, 3, s + 3, s + 3))


def test_flatten_padding_is_masked(tiny):
    cfg, model = tiny
    W = cfg.model.decoder.width
    torch.manual_seed(1)
    patch = torch.randn(3, W)
    edges = torch.randn(3, 6, W)
    mask = torch.tensor([[1, 1, 1, 0, 0, 0], [1, 1, 1, 1, 1, 1], [1, 1, 0, 0, 0, 0]], dtype=torch.bool)
    occ = torch.zeros(3, 6, dtype=torch.long)
    with torch.no_grad():
        a = model.flatten(patch, edges, occ, mask)
        garbage = edges.clone()
        garbage[~mask] = 1e3 * torch.randn(int((~mask).sum()), W)
        b = model.flatten(patch, garbage, occ, mask)
    assert a["edge_points"].shape == (3, 6, cfg.model.flatten.edge_points, 2)
    assert a["panel_scale"].shape == (3,) and (a["panel_scale"] > 0).all()
    assert (a["edge_points"][~mask] == 0).all()
    # padded slots do not leak into the real edges
    assert torch.allclose(a["edge_points"][mask], b["edge_points"][mask], atol=1e-5)


def test_paper_preset_has_the_papers_parameter_split():
    with torch.device("meta"):
        model = build_model(preset("paper").model)
    n = count_parameters(model)
    paper = {"encoder": 65e6, "3d": 263e6, "2d": 120e6, "total": 447e6}
    for k, ref in paper.items():
        assert abs(n[k] - ref) / ref < 0.05, (k, n[k])
    # DINOv2 ViT-S/14 itself is ~22M of the encoder
    vit = sum(p.numel() for p in model.encoder.parameters())
    assert 21e6 < vit < 23e6


@pytest.mark.slow
def test_paper_preset_runs_one_forward_backward():
    torch.manual_seed(0)
    cfg = preset("paper")
    model = build_model(cfg.model)
    s = cfg.model.encoder.image_size
    out = model(torch.randn(1, 4, 3, s, s))
    loss = sum(v.float().mean() for k, v in out.items() if "tokens" not in k)
    loss.backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)


# ----------------------------------------------------------------------------- matcher

def _random_case(rng, B=2, Q=5, C=3, P=3, n=6, N=9):
    out = {"curve_logits": torch.tensor(rng.normal(size=(B, Q)), dtype=torch.float32),
           "curve_points": torch.tensor(rng.normal(size=(B, Q, n, 3)), dtype=torch.float32),
           "patch_logits": torch.tensor(rng.normal(size=(B, Q)), dtype=torch.float32),
           "patch_points": torch.tensor(rng.normal(size=(B, Q, N, 3)), dtype=torch.float32)}
    tgt = {"curve_points": torch.tensor(rng.normal(size=(B, C, n, 3)), dtype=torch.float32),
           "curve_mask": torch.ones(B, C, dtype=torch.bool),
           "patch_points": torch.tensor(rng.normal(size=(B, P, N, 3)), dtype=torch.float32),
           "patch_mask": torch.ones(B, P, dtype=torch.bool)}
    if B > 1:
        tgt["curve_mask"][1, -1] = False      # sample 1 has one curve fewer (padding)
    return out, tgt


def _curve_cost(p, g, logit, w):
    d = min(np.mean(np.sum((p - g) ** 2, -1)), np.mean(np.sum((p - g[::-1]) ** 2, -1)))
    return w * d - np.log(1.0 / (1.0 + np.exp(-logit)))


def _patch_cost(p, g, logit, w):
    d = np.sum((p[:, None] - g[None]) ** 2, -1)
    return w * (d.min(1).mean() + d.min(0).mean()) / 2.0 - np.log(1.0 / (1.0 + np.exp(-logit)))


def _brute(costfn, pred, gt, logits, w):
    Q, G = len(pred), len(gt)
    best = None
    for perm in itertools.permutations(range(Q), G):
        c = sum(costfn(pred[q], gt[g], logits[q], w) for g, q in enumerate(perm))
        if best is None or c < best[0] - 1e-9:
            best = (c, perm)
    return best


@pytest.mark.parametrize("seed", range(4))
def test_matcher_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    out, tgt = _random_case(rng)
    cfg = preset("tiny").loss
    cfg.match_patch_points = 1000          # use every point, as the brute force does
    m = HungarianMatcher(cfg)(out, tgt)
    w = cfg.match_geometry
    for kind, costfn, pk, lk, mk in (("curves", _curve_cost, "curve_points", "curve_logits", "curve_mask"),
                                     ("patches", _patch_cost, "patch_points", "patch_logits", "patch_mask")):
        for b, (rows, cols) in enumerate(m[kind]):
            n = int(tgt[mk][b].sum())
            pred = out[pk][b].double().numpy()
            gt = tgt[pk][b, :n].double().numpy()
            logits = out[lk][b].double().numpy()
            best_cost, best_perm = _brute(costfn, pred, gt, logits, w)
            assert cols.tolist() == list(range(n))
            got = sum(costfn(pred[q], gt[g], logits[q], w) for g, q in zip(cols.tolist(), rows.tolist()))
            assert got == pytest.approx(best_cost, rel=1e-5, abs=1e-5)


def test_matcher_is_invariant_to_permuting_the_targets():
    rng = np.random.default_rng(7)
    out, tgt = _random_case(rng, B=1, Q=8, C=5, P=4)
    cfg = preset("tiny").loss
    base = HungarianMatcher(cfg)(out, tgt)
    perm = torch.tensor([3, 0, 4, 1, 2])
    tgt2 = dict(tgt, curve_points=tgt["curve_points"][:, perm])
    got = HungarianMatcher(cfg)(out, tgt2)
    rows, _ = base["curves"][0]
    rows2, _ = got["curves"][0]
    # GT item perm[i] now sits at index i: it keeps the query it had
    assert rows2.tolist() == rows[perm].tolist()
    # and the curve cost is flip-invariant
    tgt3 = dict(tgt, curve_points=tgt["curve_points"].flip(2))
    assert HungarianMatcher(cfg)(out, tgt3)["curves"][0][0].tolist() == rows.tolist()


# ----------------------------------------------------------------------------- losses

def _toy_targets(rng, B=2, C=4, P=3, n=50, N=40):
    """Targets with a consistent topology: panel k has edges on curves k, k+1 (mod C)."""
    edges_per = 2
    E = P * edges_per
    t = {"curve_points": torch.tensor(rng.uniform(-1, 1, (B, C, n, 3)), dtype=torch.float32),
         "curve_mask": torch.ones(B, C, dtype=torch.bool),
         "patch_points": torch.tensor(rng.uniform(-1, 1, (B, P, N, 3)), dtype=torch.float32),
         "patch_mask": torch.ones(B, P, dtype=torch.bool),
         "adjacency": torch.zeros(B, P, C),
         "edge_points": torch.tensor(rng.uniform(-1, 1, (B, E, n, 2)), dtype=torch.float32),
         "edge_mask": torch.ones(B, E, dtype=torch.bool),
         "edge_curve": torch.zeros(B, E, dtype=torch.long),
         "panel_edges": torch.zeros(B, P, edges_per, dtype=torch.long),
         "panel_edge_occurrence": torch.zeros(B, P, edges_per, dtype=torch.long),
         "panel_scale": torch.tensor(rng.uniform(0.2, 0.6, (B, P)), dtype=torch.float32)}
    for b in range(B):
        for k in range(P):
            for s in range(edges_per):
                e = k * edges_per + s
                j = (k + s) % C
                t["edge_curve"][b, e] = j
                t["panel_edges"][b, k, s] = e
                t["adjacency"][b, k, j] = 1.0
    return t


def _perfect_outputs(t, Q=10, big=40.0):
    B, C = t["curve_mask"].shape
    P = t["patch_mask"].shape[1]
    out = {"curve_points": torch.zeros(B, Q, t["curve_points"].shape[2], 3),
           "curve_logits": torch.full((B, Q), -big),
           "patch_points": torch.zeros(B, Q, t["patch_points"].shape[2], 3),
           "patch_logits": torch.full((B, Q), -big),
           "adjacency_logits": torch.full((B, Q, Q), -big)}
    # GT item i sits at query 2i (so matching has to find it)
    for b in range(B):
        for j in range(C):
            out["curve_points"][b, 2 * j] = t["curve_points"][b, j].flip(0) if j % 2 else t["curve_points"][b, j]
            out["curve_logits"][b, 2 * j] = big
        for k in range(P):
            out["patch_points"][b, 2 * k] = t["patch_points"][b, k]
            out["patch_logits"][b, 2 * k] = big
            for j in range(C):
                out["adjacency_logits"][b, 2 * k, 2 * j] = big if t["adjacency"][b, k, j] else -big
    return out


def test_loss_is_zero_for_a_perfect_prediction_and_grows_with_errors():
    rng = np.random.default_rng(0)
    t = _toy_targets(rng)
    cfg = preset("tiny").loss
    cfg.match_patch_points = 1000
    cfg.avg_curves, cfg.avg_patches = 4.0, 3.0
    out = _perfect_outputs(t)
    idx = HungarianMatcher(cfg)(out, t)
    assert idx["curves"][0][0].tolist() == [0, 2, 4, 6][:4]
    groups = build_groups(t, idx)
    mask = groups["mask"]
    b = groups["batch"][:, None].expand_as(mask)
    edges = torch.zeros(*mask.shape, t["edge_points"].shape[2], 2)
    gt = t["edge_points"][b, groups["edge_id"]]
    edges[mask] = gt[mask].flip(1)                      # reversed edges: the loss is flip-invariant
    out2d = {"edge_points": edges, "panel_scale": t["panel_scale"][groups["batch"], groups["panel"]]}
    crit = SetCriterion(cfg, 10, 10)
    terms = crit(out, t, idx, out2d, groups)
    for k, v in terms.items():
        # (float32 squared distances through matrix products: ~1e-8 per point, ×300)
        assert float(v) < 5e-5, (k, float(v))
    # each perturbation raises exactly its own term
    worse = dict(out2d, panel_scale=out2d["panel_scale"] * 1.1)
    t2 = crit(out, t, idx, worse, groups)
    assert t2["scale"] > 1e-4 and t2["edge"] < 1e-6
    out_shift = dict(out, curve_points=out["curve_points"] + 0.1)
    t3 = crit(out_shift, t, idx, out2d, groups)
    # 300 · mean squared distance of a 0.1 shift in 3 coordinates = 300 · 0.03
    assert float(t3["curve_geometry"]) == pytest.approx(300 * 0.03, rel=1e-4)
    assert float(t3["edge"]) < 1e-6


def test_flip_invariant_distance():
    a = torch.randn(5, 50, 2)
    assert torch.allclose(paired_flip_sq(a, a.flip(1)), torch.zeros(5), atol=1e-7)
    assert (paired_flip_sq(a, a + 1) > 0.99).all()


def test_gradients_are_finite_on_real_targets(tiny_dataset):
    from reweaver.data.dataset import GarmentDataset, collate
    cfg = preset("tiny")
    ds = GarmentDataset.open(tiny_dataset, "all", cfg)
    batch = collate([ds[i] for i in range(3)])
    torch.manual_seed(0)
    obj = TrainingObjective(build_model(cfg.model), cfg.loss)
    terms, _ = obj(batch["images"], batch)
    assert set(terms) == {"loss", "curve_geometry", "curve_validity", "patch_geometry",
                          "patch_validity", "adjacency", "edge", "scale", "frame"}
    terms["loss"].backward()
    grads = [p.grad for p in obj.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads if g is not None)
    # every part of the network gets a gradient (the 2D module through the matched tokens)
    for name in ("encoder", "aggregator", "decoder", "curve_head", "patch_head", "flatten_2d",
                 "adjacency", "curve_valid", "patch_valid", "frame_head"):
        sub = getattr(obj.model, name)
        assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in sub.parameters()), name


def test_matcher_costs_are_the_same_with_and_without_padding_work():
    # one sample with many panels makes the matcher cost each sample on its own; the costs
    # must equal the padded batch computation
    rng = np.random.default_rng(3)
    out, tgt = _random_case(rng, B=3, Q=6, C=3, P=5)
    tgt["patch_mask"][1:, 1:] = False           # counts 5, 1, 1: padding would triple the work
    cfg = preset("tiny").loss
    m = HungarianMatcher(cfg)
    ragged = m.cost_matrices(out, tgt)["patches"]
    dense = m.cost_matrices(out, dict(tgt, patch_mask=torch.ones_like(tgt["patch_mask"])))["patches"]
    for b, n in enumerate(tgt["patch_mask"].sum(1).tolist()):
        assert torch.allclose(ragged[b, :, :n], dense[b, :, :n], atol=1e-5)
