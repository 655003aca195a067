"""VGGT-style alternating-attention aggregator over the views of one sample.

Each view's patch tokens get one camera token and ``registers`` register tokens (one learned set
for view 0, another shared by every other view), then ``depth`` pairs of blocks run: frame
attention (within each view) then global attention (across all views), with 2D RoPE on q/k,
qk-norm and LayerScale. The output concatenates the last frame block's and the last global
block's tokens: ``[B, S, T, 2·dim]`` with ``T = 1 + registers + h·w``.
"""

from __future__ import annotations

import torch
from torch import nn

from reweaver.config import AggregatorConfig
from reweaver.layers import Block, RotaryEmbedding2D, grid_positions


class Aggregator(nn.Module):
    def __init__(self, dim: int, cfg: AggregatorConfig):
        super().__init__()
        self.cfg = cfg
        self.n_special = 1 + cfg.registers
        self.camera_token = nn.Parameter(torch.randn(1, 2, 1, dim) * 1e-6)
        self.register_token = nn.Parameter(torch.randn(1, 2, cfg.registers, dim) * 1e-6)
        self.rope = RotaryEmbedding2D(dim // cfg.heads, cfg.rope_frequency)

        def block():
            return Block(dim, cfg.heads, cfg.mlp_ratio, cfg.layerscale, qk_norm=cfg.qk_norm,
                         rope=self.rope)
        self.frame_blocks = nn.ModuleList(block() for _ in range(cfg.depth))
        self.global_blocks = nn.ModuleList(block() for _ in range(cfg.depth))

    def _special(self, token: torch.Tensor, B: int, S: int) -> torch.Tensor:
        # [1, 2, n, C] → [B, S, n, C]: the first set for view 0, the second for the others
        first = token[:, :1].expand(B, 1, -1, -1)
        rest = token[:, 1:].expand(B, S - 1, -1, -1)
        return torch.cat([first, rest], dim=1)

    def forward(self, patches: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
        """``patches`` [B, S, h·w, dim] → tokens [B, S, T, 2·dim]."""
        B, S, N, C = patches.shape
        x = torch.cat([self._special(self.camera_token, B, S),
                       self._special(self.register_token, B, S), patches], dim=2)
        T = x.shape[2]
        pos_frame = grid_positions(*grid, self.n_special, device=x.device)       # [T, 2]
        pos_global = pos_frame.repeat(S, 1)                                      # [S·T, 2]
        frame_out = global_out = x
        for fb, gb in zip(self.frame_blocks, self.global_blocks):
            x = fb(x.reshape(B * S, T, C), pos_frame).reshape(B, S, T, C)
            frame_out = x
            x = gb(x.reshape(B, S * T, C), pos_global).reshape(B, S, T, C)
            global_out = x
        return torch.cat([frame_out, global_out], dim=-1)
