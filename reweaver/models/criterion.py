"""Set-prediction losses (DETR-style) and the training objective that ties model, matcher and
losses together.

Each named loss is one method; ``SetCriterion.forward`` returns a dict of weighted terms plus
``loss`` (their sum). Every sum is normalised by the batch's ground-truth counts, all-reduced
across processes under DDP: on each of W processes a term is ``local sum · W / global count``,
so DDP's gradient averaging gives exactly the gradient of ``global sum / global count``, the
single-process value on the same global batch.

Terms (REWEAVER.md §Losses):

- ``curve_validity`` / ``patch_validity``: BCE of every query's validity logit, matched queries
  positive; the empty class down-weighted by avg/(Q − avg); normalised by the GT count.
- ``curve_geometry``: w · ordered mean squared distance to the matched GT curve, the better of
  its two directions.
- ``patch_geometry``: w · (GT→pred + λ·pred→GT) / (1 + λ), squared nearest-neighbour distances.
- ``adjacency``: BCE of the adjacency logits over all (matched patch, matched curve) pairs.
- ``edge``: w · flip-invariant ordered MSE of each GT edge against the 2D module's edge for it
  (ground-truth topology: each GT panel's edges, tokens from the queries matched to its curves).
- ``scale``: w · squared error of the panel scale (cm when ``scale_in_cm``).
- ``frame`` (with the frame head): L1 of the unit-ball frame's centre (m) and log scale.
"""

from __future__ import annotations

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import nn

from reweaver.config import LossConfig
from reweaver.models.matcher import HungarianMatcher


def _world() -> int:
    return dist.get_world_size() if dist.is_available() and dist.is_initialized() else 1


def global_counts(counts: dict[str, float], device) -> dict[str, float]:
    """Sum each count over all processes (identity without DDP); at least 1."""
    keys = sorted(counts)
    t = torch.tensor([float(counts[k]) for k in keys], dtype=torch.float64, device=device)
    if _world() > 1:
        dist.all_reduce(t)
    return {k: max(float(v), 1.0) for k, v in zip(keys, t.tolist())}


def paired_flip_sq(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Per pair: min over the two directions of gt of the mean squared distance.
    pred, gt [N, n, d] → [N]."""
    fwd = ((pred - gt) ** 2).sum(-1).mean(-1)
    rev = ((pred - gt.flip(1)) ** 2).sum(-1).mean(-1)
    return torch.minimum(fwd, rev)


def build_groups(targets: dict, indices: dict) -> dict[str, torch.Tensor]:
    """The 2D module's inputs under ground-truth topology, with query indices from the matching.

    Returns, for the G = Σ_b P_b ground-truth panels of the batch: ``batch`` [G], ``patch_query``
    [G], ``edge_query`` [G, K] (the curve query of each edge's curve), ``edge_id`` [G, K] (the
    edge's index in the sample), ``occurrence`` [G, K], ``mask`` [G, K] bool, ``panel`` [G] (the
    panel index in its sample)."""
    panel_edges = targets["panel_edges"].cpu()            # [B, Pm, K], −1 padding
    occurrence = targets["panel_edge_occurrence"].cpu()
    edge_curve = targets["edge_curve"].cpu()              # [B, Em]
    counts = targets["patch_mask"].sum(1).tolist()
    rows = {"batch": [], "panel": [], "patch_query": [], "edge_query": [], "edge_id": [],
            "occurrence": [], "mask": []}
    for b, n in enumerate(counts):
        n = int(n)
        if n == 0:
            continue
        pq_rows, _ = indices["patches"][b]                # sorted by GT index
        cq_rows, _ = indices["curves"][b]
        pe = panel_edges[b, :n]                            # [n, K]
        mask = pe >= 0
        safe = pe.clamp_min(0)
        curves = edge_curve[b][safe]                      # [n, K]
        rows["batch"].append(torch.full((n,), b, dtype=torch.int64))
        rows["panel"].append(torch.arange(n))
        rows["patch_query"].append(pq_rows[:n])
        rows["edge_query"].append(torch.where(mask, cq_rows[curves.clamp_min(0)], 0))
        rows["edge_id"].append(safe)
        rows["occurrence"].append(occurrence[b, :n])
        rows["mask"].append(mask)
    device = targets["patch_mask"].device
    return {k: torch.cat(v).to(device) for k, v in rows.items()}


class SetCriterion(nn.Module):
    def __init__(self, cfg: LossConfig, curve_queries: int, patch_queries: int):
        super().__init__()
        self.cfg = cfg
        self.curve_queries = curve_queries
        self.patch_queries = patch_queries

    def _empty_weight(self, avg: float, q: int) -> float:
        return float(avg / max(q - avg, 1e-6)) if avg > 0 else 1.0

    def _validity(self, logits, pairs, avg, normaliser):
        target = torch.zeros_like(logits, dtype=torch.float32)
        for b, (rows, _) in enumerate(pairs):
            target[b, rows.to(logits.device)] = 1.0
        w_empty = self._empty_weight(avg, logits.shape[1])
        weight = torch.where(target > 0, 1.0, w_empty)
        loss = F.binary_cross_entropy_with_logits(logits.float(), target, weight=weight,
                                                  reduction="sum")
        return loss / normaliser

    def loss_curves(self, outputs, targets, indices, norm):
        c = self.cfg
        b_idx, q_idx, g_idx = _flat(indices["curves"], outputs["curve_points"].device)
        pred = outputs["curve_points"][b_idx, q_idx].float()
        gt = targets["curve_points"][b_idx, g_idx].float()
        geom = paired_flip_sq(pred, gt).sum() / norm["curves"]
        valid = self._validity(outputs["curve_logits"], indices["curves"], c.avg_curves,
                               norm["curves"])
        return {"curve_geometry": c.curve_geometry * geom, "curve_validity": c.curve_validity * valid}

    def loss_patches(self, outputs, targets, indices, norm):
        c = self.cfg
        b_idx, q_idx, g_idx = _flat(indices["patches"], outputs["patch_points"].device)
        pred = outputs["patch_points"][b_idx, q_idx].float()                # [n, N, 3]
        gt = targets["patch_points"][b_idx, g_idx].float()                  # [n, M, 3]
        pg, gp = _paired_chamfer(pred, gt)
        geom = ((gp + c.patch_pred_to_gt * pg) / (1.0 + c.patch_pred_to_gt)).sum() / norm["patches"]
        valid = self._validity(outputs["patch_logits"], indices["patches"], c.avg_patches,
                               norm["patches"])
        return {"patch_geometry": c.patch_geometry * geom, "patch_validity": c.patch_validity * valid}

    def loss_adjacency(self, outputs, targets, indices, norm):
        logits = outputs["adjacency_logits"]
        total = logits.new_zeros((), dtype=torch.float32)
        pos_weight = torch.tensor(self.cfg.adjacency_pos_weight, device=logits.device)
        for b, ((prow, _), (crow, _)) in enumerate(zip(indices["patches"], indices["curves"])):
            P, C = len(prow), len(crow)
            if P == 0 or C == 0:
                continue
            lg = logits[b][prow.to(logits.device)][:, crow.to(logits.device)].float()
            gt = targets["adjacency"][b, :P, :C].float()
            total = total + F.binary_cross_entropy_with_logits(lg, gt, pos_weight=pos_weight,
                                                               reduction="sum")
        return {"adjacency": self.cfg.adjacency * total / norm["pairs"]}

    def loss_flatten(self, out2d, groups, targets, norm):
        c = self.cfg
        mask = groups["mask"]
        b = groups["batch"][:, None].expand_as(mask)
        gt_edges = targets["edge_points"][b[mask], groups["edge_id"][mask]].float()
        pred_edges = out2d["edge_points"][mask].float()
        edge = paired_flip_sq(pred_edges, gt_edges).sum() / norm["edges"]
        gt_scale = targets["panel_scale"][groups["batch"], groups["panel"]].float()
        pred_scale = out2d["panel_scale"].float()
        if c.scale_in_cm:
            gt_scale, pred_scale = gt_scale * 100.0, pred_scale * 100.0
        scale = ((pred_scale - gt_scale) ** 2).sum() / norm["patches"]
        return {"edge": c.edge * edge, "scale": c.scale * scale}

    def loss_frame(self, outputs, targets, norm):
        if "frame" not in outputs:
            return {}
        f = outputs["frame"].float()
        center = targets["norm_center"].float()
        log_scale = torch.log(targets["norm_scale"].float().clamp_min(1e-6))
        err = (f[:, :3] - center).abs().sum(-1) + (f[:, 3] - log_scale).abs()
        return {"frame": self.cfg.frame * err.sum() / norm["samples"]}

    def normalisers(self, targets) -> dict[str, float]:
        """GT counts of the batch; in training under DDP summed over the processes (and divided
        by their number, see the module docstring). In eval mode each process keeps its own
        (validation batches may differ in number between processes: no collective here)."""
        P = targets["patch_mask"].sum(1).float()
        C = targets["curve_mask"].sum(1).float()
        counts = {"curves": float(C.sum()), "patches": float(P.sum()),
                  "pairs": float((P * C).sum()), "edges": float(targets["edge_mask"].sum()),
                  "samples": float(P.shape[0])}
        if not self.training:
            return {k: max(v, 1.0) for k, v in counts.items()}
        g = global_counts(counts, targets["patch_mask"].device)
        w = _world()
        return {k: v / w for k, v in g.items()}

    def forward(self, outputs, targets, indices, out2d, groups) -> dict[str, torch.Tensor]:
        norm = self.normalisers(targets)
        terms = {}
        terms.update(self.loss_curves(outputs, targets, indices, norm))
        terms.update(self.loss_patches(outputs, targets, indices, norm))
        terms.update(self.loss_adjacency(outputs, targets, indices, norm))
        terms.update(self.loss_flatten(out2d, groups, targets, norm))
        terms.update(self.loss_frame(outputs, targets, norm))
        terms["loss"] = sum(terms.values())
        return terms


def _flat(pairs, device):
    b = torch.cat([torch.full((len(r),), i, dtype=torch.int64) for i, (r, _) in enumerate(pairs)])
    q = torch.cat([r for r, _ in pairs])
    g = torch.cat([c for _, c in pairs])
    return b.to(device), q.to(device), g.to(device)


def _paired_chamfer(pred: torch.Tensor, gt: torch.Tensor, chunk: int = 64):
    """Matched pairs: pred [n, N, 3], gt [n, M, 3] → (pred→gt [n], gt→pred [n]) mean squared
    nearest-neighbour distances."""
    pg, gp = [], []
    for s in range(0, pred.shape[0], chunk):
        d = torch.cdist(pred[s:s + chunk], gt[s:s + chunk]) ** 2       # [n, N, M]
        pg.append(d.min(2).values.mean(1))
        gp.append(d.min(1).values.mean(1))
    if not pg:
        z = pred.new_zeros(0)
        return z, z
    return torch.cat(pg), torch.cat(gp)


class TrainingObjective(nn.Module):
    """Model + matcher + losses as one module (what DDP wraps):
    ``forward(images, targets) → (terms dict, outputs)``."""

    def __init__(self, model: nn.Module, cfg: LossConfig):
        super().__init__()
        self.model = model
        self.matcher = HungarianMatcher(cfg)
        d = model.cfg.decoder
        self.criterion = SetCriterion(cfg, d.curve_queries, d.patch_queries)

    def forward(self, images, targets):
        outputs = self.model(images)
        indices = self.matcher(outputs, targets)
        groups = build_groups(targets, indices)
        b, q = groups["batch"], groups["patch_query"]
        patch_tok = outputs["patch_tokens"][b, q]
        edge_tok = outputs["curve_tokens"][b[:, None].expand_as(groups["edge_query"]),
                                           groups["edge_query"]]
        out2d = self.model.flatten(patch_tok, edge_tok, groups["occurrence"], groups["mask"])
        terms = self.criterion(outputs, targets, indices, out2d, groups)
        return terms, outputs
