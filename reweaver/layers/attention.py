"""Multi-head attention on fused ``scaled_dot_product_attention``.

``Attention`` (self-attention) keeps DINOv2's parameter names (``qkv``, ``proj``) so official
checkpoints load as they are; optional per-head qk LayerNorm and 2D RoPE are VGGT's.
``CrossAttention`` has separate q / k / v projections and a key padding mask.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from reweaver.layers.rope import RotaryEmbedding2D


class Attention(nn.Module):
    """Self-attention ``[B, N, dim] → [B, N, dim]``; ``pos`` [N, 2] applies 2D RoPE."""

    def __init__(self, dim: int, heads: int, qkv_bias: bool = True, qk_norm: bool = False,
                 rope: RotaryEmbedding2D | None = None):
        super().__init__()
        if dim % heads:
            raise ValueError(f"dim {dim} is not divisible by {heads} heads")
        self.heads = heads
        self.head_dim = dim // heads
        self.qkv = nn.Linear(dim, 3 * dim, bias=qkv_bias)
        self.q_norm = nn.LayerNorm(self.head_dim) if qk_norm else nn.Identity()
        self.k_norm = nn.LayerNorm(self.head_dim) if qk_norm else nn.Identity()
        self.proj = nn.Linear(dim, dim)
        self.rope = rope

    def forward(self, x: torch.Tensor, pos: torch.Tensor | None = None) -> torch.Tensor:
        B, N, C = x.shape
        qkv = self.qkv(x).reshape(B, N, 3, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)
        q, k, v = qkv.unbind(0)                                 # [B, heads, N, head_dim]
        q, k = self.q_norm(q), self.k_norm(k)
        if self.rope is not None and pos is not None:
            q, k = self.rope(q, pos), self.rope(k, pos)
        out = F.scaled_dot_product_attention(q, k, v)
        return self.proj(out.transpose(1, 2).reshape(B, N, C))


class CrossAttention(nn.Module):
    """``query`` [B, Nq, dim] attends to ``key`` [B, Nk, kdim] / ``value`` [B, Nk, kdim].

    ``key_padding_mask`` [B, Nk] bool is True where a key is padding (ignored). A query whose
    keys are all padding gets zeros.
    """

    def __init__(self, dim: int, heads: int, kdim: int | None = None):
        super().__init__()
        if dim % heads:
            raise ValueError(f"dim {dim} is not divisible by {heads} heads")
        kdim = kdim or dim
        self.heads = heads
        self.head_dim = dim // heads
        self.q = nn.Linear(dim, dim)
        self.k = nn.Linear(kdim, dim)
        self.v = nn.Linear(kdim, dim)
        self.proj = nn.Linear(dim, dim)

    def _split(self, x):
        B, N, _ = x.shape
        return x.reshape(B, N, self.heads, self.head_dim).transpose(1, 2)

    def forward(self, query, key, value, key_padding_mask: torch.Tensor | None = None):
        B, Nq, C = query.shape
        q, k, v = self._split(self.q(query)), self._split(self.k(key)), self._split(self.v(value))
        mask = None
        if key_padding_mask is not None:
            # SDPA takes True = attend; rows with no valid key would give NaN, so they attend
            # to everything and are zeroed afterwards.
            valid = ~key_padding_mask
            empty = ~valid.any(dim=1)
            valid = valid | empty[:, None]
            mask = valid[:, None, None, :]
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        out = self.proj(out.transpose(1, 2).reshape(B, Nq, C))
        if key_padding_mask is not None and bool(empty.any()):
            out = out.masked_fill(empty[:, None, None], 0.0)
        return out
