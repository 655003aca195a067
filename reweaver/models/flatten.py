"""The 2D module: flattens each patch into its sewing panel.

A panel is a *group*: its patch token and the tokens of the curves its edges lie on (a curve
that bounds the panel twice, a dart, appears twice, told apart by an occurrence embedding).
``layers`` layers of (self-attention among the group's edge tokens with a padding mask →
cross-attention to the patch token → FFN) refine the edge tokens; an edge hyper-network maps
u ∈ [0, 1] to 2D points per edge and a small MLP on the patch token predicts the panel scale.
Edges come out in the panel's normalised frame ([−1, 1]²: centred on the panel's edge-point mean,
divided by the max |coordinate|); the panel in metres is ``normalised × scale``.

Training uses the ground-truth topology (which curves bound which panel, teacher forcing);
inference uses the refined predicted one.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from reweaver.config import FlattenConfig
from reweaver.layers import MLP, CrossAttention, Mlp
from reweaver.models.heads import HyperPointHead, curve_grid


class FlattenLayer(nn.Module):
    def __init__(self, width: int, heads: int, ffn: int):
        super().__init__()
        self.norm1 = nn.LayerNorm(width)
        self.self_attn = CrossAttention(width, heads)
        self.norm2 = nn.LayerNorm(width)
        self.cross = CrossAttention(width, heads)
        self.norm3 = nn.LayerNorm(width)
        self.ffn = Mlp(width, ffn)

    def forward(self, edges, panel, pad):
        """edges [G, K, W], panel [G, 1, W], pad [G, K] (True = padding)."""
        h = self.norm1(edges)
        edges = edges + self.self_attn(h, h, h, key_padding_mask=pad)
        edges = edges + self.cross(self.norm2(edges), panel, panel)
        return edges + self.ffn(self.norm3(edges))


class Flatten2D(nn.Module):
    """``forward(patch_tokens [G, W3], edge_tokens [G, K, W3], occurrence [G, K] long,
    edge_mask [G, K] bool) → {"edge_points" [G, K, n, 2] (normalised), "panel_scale" [G]
    (metres)}``; padded edge slots are zeros."""

    def __init__(self, token_width: int, cfg: FlattenConfig):
        super().__init__()
        self.cfg = cfg
        W = cfg.width
        self.in_patch = nn.Linear(token_width, W)
        self.in_edge = nn.Linear(token_width, W)
        self.occurrence = nn.Embedding(cfg.max_occurrence, W)
        self.layers = nn.ModuleList(FlattenLayer(W, cfg.heads, cfg.ffn) for _ in range(cfg.layers))
        self.norm = nn.LayerNorm(W)
        self.edge_head = HyperPointHead(W, 1, 2, cfg.hyper_hidden, code=cfg.hyper_code)
        self.scale_head = MLP(W, W, 1, layers=2)

    def forward(self, patch_tokens, edge_tokens, occurrence, edge_mask, n_points: int | None = None):
        G, K, _ = edge_tokens.shape
        panel = self.in_patch(patch_tokens)[:, None]                       # [G, 1, W]
        occ = occurrence.clamp(0, self.cfg.max_occurrence - 1)
        edges = self.in_edge(edge_tokens) + self.occurrence(occ)
        pad = ~edge_mask
        for layer in self.layers:
            edges = layer(edges, panel, pad)
        edges = self.norm(edges)
        u = curve_grid(n_points or self.cfg.edge_points, device=edges.device)
        pts = self.edge_head(edges, u) * edge_mask[:, :, None, None]
        scale = F.softplus(self.scale_head(panel[:, 0]))[:, 0] + 1e-4
        return {"edge_points": pts, "panel_scale": scale}
