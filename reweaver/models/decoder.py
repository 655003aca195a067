"""Bi-path transformer decoder (ComplexGen-style): curve queries and patch queries, each path
with its own weights, exchanging information every layer.

Per layer and path (pre-norm; the decoder state starts at zero as in the paper, or at a learned
content embedding per query (``start="learned"``); the learned query embedding ``qpos`` is added
where queries and keys are formed):

1. self-attention, q = k = norm(x) + qpos, v = norm(x);
2. from one shared LayerNorm output ``y``, two parallel branches whose outputs are added:
   cross-attention to the *other* path (keys = other's normed state + the other path's
   primitive-type embedding + other's qpos; values = other's normed state) and cross-attention
   to the image memory;
3. feed-forward.

Both paths read the other's state as it was at the start of the layer, so the update is
symmetric.
"""

from __future__ import annotations

import torch
from torch import nn

from reweaver.config import DecoderConfig
from reweaver.layers import CrossAttention, Mlp


class PathLayer(nn.Module):
    def __init__(self, width: int, heads: int, ffn: int):
        super().__init__()
        self.norm1 = nn.LayerNorm(width)
        self.self_attn = CrossAttention(width, heads)
        self.norm2 = nn.LayerNorm(width)
        self.norm_other = nn.LayerNorm(width)
        self.cross_other = CrossAttention(width, heads)
        self.cross_image = CrossAttention(width, heads)
        self.norm3 = nn.LayerNorm(width)
        self.ffn = Mlp(width, ffn)

    def forward(self, x, qpos, other, other_key_extra, memory):
        """x [B, Q, W]; qpos [1, Q, W]; other [B, Q', W]; other_key_extra [1, Q', W]
        (type embedding + the other's qpos); memory [B, M, W] → [B, Q, W]."""
        h = self.norm1(x)
        x = x + self.self_attn(h + qpos, h + qpos, h)
        y = self.norm2(x)
        o = self.norm_other(other)
        x = x + self.cross_other(y + qpos, o + other_key_extra, o) \
              + self.cross_image(y + qpos, memory, memory)
        return x + self.ffn(self.norm3(x))


class BiPathDecoder(nn.Module):
    """``forward(memory [B, M, W]) → (curve tokens [B, Qc, W], patch tokens [B, Qp, W])``."""

    def __init__(self, cfg: DecoderConfig):
        super().__init__()
        self.cfg = cfg
        W = cfg.width
        self.curve_query = nn.Parameter(torch.randn(cfg.curve_queries, W) * 0.02)
        self.patch_query = nn.Parameter(torch.randn(cfg.patch_queries, W) * 0.02)
        self.type_embed = nn.Parameter(torch.randn(2, W) * 0.02)     # 0 curve, 1 patch
        if cfg.start not in ("zero", "learned"):
            raise ValueError(f"decoder.start must be 'zero' or 'learned', not {cfg.start!r}")
        if cfg.start == "learned":
            self.curve_content = nn.Parameter(torch.randn(cfg.curve_queries, W))
            self.patch_content = nn.Parameter(torch.randn(cfg.patch_queries, W))
        self.curve_layers = nn.ModuleList(PathLayer(W, cfg.heads, cfg.ffn) for _ in range(cfg.layers))
        self.patch_layers = nn.ModuleList(PathLayer(W, cfg.heads, cfg.ffn) for _ in range(cfg.layers))
        self.curve_norm = nn.LayerNorm(W)
        self.patch_norm = nn.LayerNorm(W)

    def forward(self, memory: torch.Tensor):
        B = memory.shape[0]
        cq, pq = self.curve_query[None], self.patch_query[None]
        if self.cfg.start == "learned":
            curves = self.curve_content[None].expand(B, -1, -1).to(memory.dtype)
            patches = self.patch_content[None].expand(B, -1, -1).to(memory.dtype)
        else:
            curves = memory.new_zeros(B, cq.shape[1], cq.shape[2])
            patches = memory.new_zeros(B, pq.shape[1], pq.shape[2])
        curve_keys = cq + self.type_embed[0]
        patch_keys = pq + self.type_embed[1]
        for cl, pl in zip(self.curve_layers, self.patch_layers):
            curves, patches = (cl(curves, cq, patches, patch_keys, memory),
                               pl(patches, pq, curves, curve_keys, memory))
        return self.curve_norm(curves), self.patch_norm(patches)
