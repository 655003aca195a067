"""The pre-LN transformer block used by the encoder and the aggregator (DINOv2 names:
``norm1``, ``attn``, ``ls1``, ``norm2``, ``mlp``, ``ls2``)."""

from __future__ import annotations

import torch
from torch import nn

from reweaver.layers.attention import Attention
from reweaver.layers.mlp import Mlp
from reweaver.layers.rope import RotaryEmbedding2D


class LayerScale(nn.Module):
    def __init__(self, dim: int, init: float):
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), float(init)))

    def forward(self, x):
        return x * self.gamma


class Block(nn.Module):
    """``x + ls1(attn(norm1(x))); x + ls2(mlp(norm2(x)))`` on ``[B, N, dim]``."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float = 4.0, layerscale: float = 1e-5,
                 qk_norm: bool = False, rope: RotaryEmbedding2D | None = None, eps: float = 1e-6):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=eps)
        self.attn = Attention(dim, heads, qkv_bias=True, qk_norm=qk_norm, rope=rope)
        self.ls1 = LayerScale(dim, layerscale)
        self.norm2 = nn.LayerNorm(dim, eps=eps)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.ls2 = LayerScale(dim, layerscale)

    def forward(self, x: torch.Tensor, pos: torch.Tensor | None = None) -> torch.Tensor:
        x = x + self.ls1(self.attn(self.norm1(x), pos))
        return x + self.ls2(self.mlp(self.norm2(x)))
