"""Prediction heads on decoder tokens: validity, hyper-network geometry, adjacency.

The geometry heads are hyper-networks: each token generates the weights of a small 3-layer MLP
(hidden ``hidden``) that maps a parameter u ∈ [0, 1] (curves, edges) or (u, v) ∈ [0, 1]²
(patches) to a point. All generated MLPs of a batch run at once with ``torch.baddbmm`` over
``[B·Q, points, in]``, the parameter grid shared with ``expand``. The generated MLP is
continuous, so inference may sample any density.

Why generated weights are a learned base plus a token-dependent offset (the offset layer starts
small): a hyper-network whose output *is* the weights starts from random functions of the
token and trains unstably; base + offset starts every query at one shared, well-initialised
MLP. The parameter is encoded with ``fourier`` sin/cos frequencies before the MLP, so the small
generated MLP can bend sharply (necklines, armholes).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from reweaver.layers import MLP


def fourier_features(u: torch.Tensor, n: int) -> torch.Tensor:
    """[..., d] in [0, 1] → [..., d·(1 + 2n)]: u mapped to [−1, 1] plus sin/cos of π·2^k·u."""
    x = 2.0 * u - 1.0
    if n == 0:
        return x
    freqs = math.pi * (2.0 ** torch.arange(n, device=u.device, dtype=u.dtype))
    ang = x[..., None] * freqs                                    # [..., d, n]
    return torch.cat([x, torch.sin(ang).flatten(-2), torch.cos(ang).flatten(-2)], dim=-1)


def curve_grid(n: int, device=None) -> torch.Tensor:
    """[n, 1]: u uniform on [0, 1], both ends included."""
    return torch.linspace(0.0, 1.0, n, device=device)[:, None]


def patch_grid(n: int, device=None) -> torch.Tensor:
    """[n², 2]: (u, v) on an n×n lattice over [0, 1]², row-major in v then u."""
    t = torch.linspace(0.0, 1.0, n, device=device)
    v, u = torch.meshgrid(t, t, indexing="ij")
    return torch.stack([u.reshape(-1), v.reshape(-1)], dim=-1)


class HyperPointHead(nn.Module):
    """``forward(tokens [B, Q, W], params [N, d_in]) → points [B, Q, N, d_out]``."""

    def __init__(self, width: int, d_in: int, d_out: int, hidden: int = 64, fourier: int = 4,
                 code: int = 0):
        super().__init__()
        self.d_in, self.d_out, self.hidden, self.fourier = d_in, d_out, hidden, fourier
        f_in = d_in * (1 + 2 * fourier)
        self.shapes = [(f_in, hidden), (hidden, hidden), (hidden, d_out)]
        self.sizes = [a * b + b for a, b in self.shapes]
        n = sum(self.sizes)
        base = []
        for a, b in self.shapes:
            w = torch.empty(a, b)
            nn.init.kaiming_uniform_(w.T, a=math.sqrt(5))
            base.append(torch.cat([w.reshape(-1), torch.zeros(b)]))
        self.base = nn.Parameter(torch.cat(base))
        # token → code (``code`` wide) → weight offsets: the last layer, code × n, is most of the
        # head's cost, so small presets use a narrow code
        code = code or width
        self.hyper = MLP(width, code, n, layers=2)
        # offsets start at about a third of the base weights' spread: every query starts near the
        # shared MLP yet differs enough from the others for matching to tell them apart
        nn.init.normal_(self.hyper.layers[-1].weight, std=0.25 / math.sqrt(code))
        nn.init.zeros_(self.hyper.layers[-1].bias)

    def forward(self, tokens: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
        B, Q, _ = tokens.shape
        weights = (self.hyper(tokens) + self.base).reshape(B * Q, -1)
        x = fourier_features(params.to(weights.dtype), self.fourier)
        x = x[None].expand(B * Q, -1, -1)                           # [B·Q, N, f_in]
        offset = 0
        for i, ((a, b), size) in enumerate(zip(self.shapes, self.sizes)):
            chunk = weights[:, offset:offset + size]
            offset += size
            W = chunk[:, :a * b].reshape(B * Q, a, b)
            bias = chunk[:, a * b:].reshape(B * Q, 1, b)
            x = torch.baddbmm(bias, x, W)
            if i < len(self.shapes) - 1:
                x = torch.nn.functional.silu(x)
        return x.reshape(B, Q, params.shape[0], self.d_out)


class AdjacencyHead(nn.Module):
    """Patch–curve adjacency logits: ``f_p(T_p) · f_c(T_c) / √W`` → [B, Qp, Qc] (sigmoid →
    probability)."""

    def __init__(self, width: int):
        super().__init__()
        self.f_patch = nn.Linear(width, width)
        self.f_curve = nn.Linear(width, width)
        self.scale = width ** -0.5

    def forward(self, patch_tokens, curve_tokens):
        return torch.einsum("bpw,bcw->bpc", self.f_patch(patch_tokens),
                            self.f_curve(curve_tokens)) * self.scale
