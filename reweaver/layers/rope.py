"""2D rotary position embedding (RoPE) for image tokens.

Half of each head's channels rotate with the token's row, the other half with its column, at
geometric frequencies ``frequency^(-2i/d)`` (VGGT uses frequency 100). Tokens without an image
position (camera / register tokens) carry position (0, 0), i.e. no rotation; patch positions
start at 1.
"""

from __future__ import annotations

import torch
from torch import nn


def grid_positions(h: int, w: int, n_special: int = 0, device=None) -> torch.Tensor:
    """[n_special + h·w, 2] integer (row, col) positions: zeros for the special tokens, then
    the patch grid row-major with positions starting at 1."""
    ys, xs = torch.meshgrid(torch.arange(1, h + 1, device=device),
                            torch.arange(1, w + 1, device=device), indexing="ij")
    grid = torch.stack([ys.reshape(-1), xs.reshape(-1)], dim=-1)
    special = torch.zeros(n_special, 2, dtype=grid.dtype, device=device)
    return torch.cat([special, grid], dim=0)


class RotaryEmbedding2D(nn.Module):
    """Rotates q or k ``[B, heads, N, head_dim]`` by positions ``[N, 2]`` (row, col)."""

    def __init__(self, head_dim: int, frequency: float = 100.0):
        super().__init__()
        if head_dim % 4:
            raise ValueError(f"2D RoPE needs a head dimension divisible by 4 (got {head_dim})")
        half = head_dim // 2
        inv = 1.0 / (frequency ** (torch.arange(0, half, 2, dtype=torch.float64) / half))
        self.register_buffer("inv_freq", inv.float(), persistent=False)

    def _rotate(self, x: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        # x [..., N, half]; pos [N]
        angles = pos.to(self.inv_freq.dtype)[:, None] * self.inv_freq[None, :]     # [N, half/2]
        cos = torch.cos(angles).repeat_interleave(2, dim=-1).to(x.dtype)
        sin = torch.sin(angles).repeat_interleave(2, dim=-1).to(x.dtype)
        x1, x2 = x[..., 0::2], x[..., 1::2]
        rotated = torch.stack([-x2, x1], dim=-1).flatten(-2)
        return x * cos + rotated * sin

    def forward(self, x: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        half = x.shape[-1] // 2
        return torch.cat([self._rotate(x[..., :half], pos[:, 0]),
                          self._rotate(x[..., half:], pos[:, 1])], dim=-1)
