"""Hungarian matching of predicted curves / patches to the ground truth, DETR-style.

The cost matrices of the whole batch are computed in one vectorised pass on the model's device;
only the [Q, n_gt] matrix of each sample goes to the CPU for ``scipy.optimize.linear_sum_assignment``.

- Curve cost: ``w_geom · d(P, G) − w_valid · log p_valid`` with ``d`` the ordered mean squared
  distance, minimised over the two directions of G (flip-invariant).
- Patch cost: ``w_geom · (symmetric squared Chamfer) / 2 − w_valid · log p_valid``, on
  ``match_patch_points`` points of each patch (an even subsample of both sets).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment
from torch import nn

from reweaver.config import LossConfig


def ordered_sq_distance(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Mean squared distance between corresponding points, all pairs:
    pred [B, Q, N, d], gt [B, C, N, d] → [B, Q, C]."""
    n = pred.shape[2]
    p2 = (pred ** 2).sum((-1, -2))                       # [B, Q]
    g2 = (gt ** 2).sum((-1, -2))                         # [B, C]
    cross = torch.einsum("bqnd,bcnd->bqc", pred, gt)
    return (p2[:, :, None] + g2[:, None, :] - 2.0 * cross).clamp_min(0.0) / n


def flip_invariant_sq_distance(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """``min(d(P, G), d(P, reversed G))`` for all pairs → [B, Q, C]."""
    return torch.minimum(ordered_sq_distance(pred, gt),
                         ordered_sq_distance(pred, gt.flip(2)))


def chamfer_sq(pred: torch.Tensor, gt: torch.Tensor, chunk: int = 16) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean squared nearest-neighbour distances, all pairs of sets: pred [B, Q, N, 3], gt
    [B, C, M, 3] → (pred→gt [B, Q, C], gt→pred [B, Q, C]). One ``cdist`` (matrix-product form)
    per chunk of queries against all of a sample's GT points; chunked to bound memory
    (B·chunk·N·C·M floats at a time)."""
    B, Q, N, _ = pred.shape
    C, M = gt.shape[1], gt.shape[2]
    g = gt.reshape(B, C * M, 3)
    out_pg, out_gp = [], []
    for s in range(0, Q, chunk):
        p = pred[:, s:s + chunk]
        q = p.shape[1]
        d = torch.cdist(p.reshape(B, q * N, 3), g).pow(2).reshape(B, q, N, C, M)
        out_pg.append(d.min(dim=4).values.mean(dim=2))
        out_gp.append(d.min(dim=2).values.mean(dim=3))
    return torch.cat(out_pg, 1), torch.cat(out_gp, 1)


def subsample(points: torch.Tensor, n: int) -> torch.Tensor:
    """An even subsample of ``n`` of the points along dim 2 (all when n ≥ their number)."""
    m = points.shape[2]
    if n >= m:
        return points
    idx = torch.linspace(0, m - 1, n, device=points.device).round().long()
    return points[:, :, idx]


class HungarianMatcher(nn.Module):
    """``forward(outputs, targets) → {"curves": [(pred_idx, gt_idx)] * B, "patches": ...}``,
    index tensors (int64, CPU) sorted by gt index; every ground-truth item is matched (queries
    ≥ ground truth is required)."""

    def __init__(self, cfg: LossConfig):
        super().__init__()
        self.cfg = cfg

    @torch.no_grad()
    def cost_matrices(self, outputs: dict, targets: dict) -> dict[str, torch.Tensor]:
        """Batched costs [B, Q, n_gt_max] for curves and patches (padded columns are junk)."""
        c = self.cfg
        curve_nll = -F.logsigmoid(outputs["curve_logits"].float())          # [B, Qc]
        patch_nll = -F.logsigmoid(outputs["patch_logits"].float())
        d_curve = flip_invariant_sq_distance(outputs["curve_points"].float(),
                                             targets["curve_points"].float())
        pp = subsample(outputs["patch_points"].float(), c.match_patch_points)
        gp = subsample(targets["patch_points"].float(), c.match_patch_points)
        counts = targets["patch_mask"].sum(1)
        if counts.numel() > 1 and counts.max() * counts.numel() > 2 * counts.sum():
            # Padding would more than double the work (one many-panel garment in the batch):
            # each sample against its own GT count instead; the same costs, padded after.
            d_patch = pp.new_full((pp.shape[0], pp.shape[1], gp.shape[1]), 1e6)
            for b, n in enumerate(counts.tolist()):
                if n:
                    pg, gpd = chamfer_sq(pp[b:b + 1], gp[b:b + 1, :int(n)])
                    d_patch[b, :, :int(n)] = ((pg + gpd) / 2.0)[0]
        else:
            pg, gpd = chamfer_sq(pp, gp)
            d_patch = (pg + gpd) / 2.0
        return {"curves": c.match_geometry * d_curve + c.match_validity * curve_nll[:, :, None],
                "patches": c.match_geometry * d_patch + c.match_validity * patch_nll[:, :, None]}

    @torch.no_grad()
    def forward(self, outputs: dict, targets: dict) -> dict[str, list[tuple[torch.Tensor, torch.Tensor]]]:
        costs = self.cost_matrices(outputs, targets)
        result = {}
        for kind, mask_key in (("curves", "curve_mask"), ("patches", "patch_mask")):
            # non-finite predictions still get a matching, so the loss (NaN) is what reports
            # them, with the step and the samples (train.py)
            cost = torch.nan_to_num(costs[kind].cpu(), nan=1e12, posinf=1e12, neginf=-1e12)
            counts = targets[mask_key].sum(1).tolist()
            pairs = []
            for b, n in enumerate(counts):
                if n > cost.shape[1]:
                    raise ValueError(f"{n} ground-truth {kind} but only {cost.shape[1]} queries")
                rows, cols = linear_sum_assignment(cost[b, :, :int(n)].numpy())
                order = np.argsort(cols)
                pairs.append((torch.as_tensor(rows[order], dtype=torch.int64),
                              torch.as_tensor(cols[order], dtype=torch.int64)))
            result[kind] = pairs
        return result
