"""DINOv2 vision transformer with register tokens (ViT-S/14 reg4 in the paper), written here.

Parameter names follow the official ``dinov2_vits14_reg4_pretrain.pth`` (``cls_token``,
``register_tokens``, ``mask_token``, ``pos_embed``, ``patch_embed.proj``, ``blocks.<i>.…``,
``norm``), so that file loads with strict key checking (``load_dinov2``). Random init by default;
weights come only from a local file the user names, never from the network.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from reweaver.config import EncoderConfig
from reweaver.errors import CheckpointError
from reweaver.layers import Block


class PatchEmbed(nn.Module):
    def __init__(self, patch: int, dim: int):
        super().__init__()
        self.proj = nn.Conv2d(3, dim, kernel_size=patch, stride=patch)

    def forward(self, x):                      # [B, 3, H, W] → [B, h·w, dim]
        return self.proj(x).flatten(2).transpose(1, 2)


class DinoV2(nn.Module):
    """``forward(images [B, 3, H, W]) → patch tokens [B, (H/14)·(W/14), dim]`` (final norm)."""

    def __init__(self, cfg: EncoderConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.dim
        self.patch_embed = PatchEmbed(cfg.patch_size, d)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, d))
        self.register_tokens = nn.Parameter(torch.zeros(1, cfg.registers, d))
        self.mask_token = nn.Parameter(torch.zeros(1, d))       # unused; kept for strict loading
        self.pos_embed = nn.Parameter(torch.zeros(1, 1 + cfg.pos_grid ** 2, d))
        self.blocks = nn.ModuleList(Block(d, cfg.heads, cfg.mlp_ratio, cfg.layerscale)
                                    for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(d, eps=1e-6)
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        nn.init.normal_(self.cls_token, std=1e-6)
        nn.init.normal_(self.register_tokens, std=1e-6)
        self.apply(_init_linear)

    def positions(self, h: int, w: int) -> torch.Tensor:
        """The position table resized to an h×w grid: [1, 1 + h·w, dim]."""
        g = self.cfg.pos_grid
        if (h, w) == (g, g):
            return self.pos_embed
        cls, grid = self.pos_embed[:, :1], self.pos_embed[:, 1:]
        grid = grid.reshape(1, g, g, -1).permute(0, 3, 1, 2)
        grid = F.interpolate(grid.float(), size=(h, w), mode="bicubic", align_corners=False,
                             antialias=True).to(cls.dtype)
        return torch.cat([cls, grid.permute(0, 2, 3, 1).reshape(1, h * w, -1)], dim=1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        B, _, H, W = images.shape
        p = self.cfg.patch_size
        if H % p or W % p:
            raise ValueError(f"image size {H}×{W} is not a multiple of the patch size {p}")
        h, w = H // p, W // p
        x = self.patch_embed(images)
        x = torch.cat([self.cls_token.expand(B, -1, -1), x], dim=1) + self.positions(h, w)
        x = torch.cat([x[:, :1], self.register_tokens.expand(B, -1, -1), x[:, 1:]], dim=1)
        for blk in self.blocks:
            x = blk(x)
        return self.norm(x)[:, 1 + self.cfg.registers:]


def _init_linear(m):
    if isinstance(m, nn.Linear):
        nn.init.trunc_normal_(m.weight, std=0.02)
        if m.bias is not None:
            nn.init.zeros_(m.bias)


def load_dinov2(encoder: DinoV2, path: str | Path) -> None:
    """Load a local DINOv2 checkpoint (official key names) strictly: every key of the file must
    be a parameter of the encoder and the other way round, with the same shape. The position
    table is resized when its grid differs (the official one is 37×37, for 518² inputs)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError("no such file", file=path)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:                  # noqa: BLE001 — any unreadable file
        raise CheckpointError(f"not a readable weights file ({type(exc).__name__}: {exc})",
                              file=path) from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError("expected a flat state dict of tensors (official DINOv2 layout)",
                              file=path)
    own = encoder.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    if missing or unexpected:
        raise CheckpointError("keys do not match the encoder: "
                              + (f"missing {', '.join(missing[:8])}{' …' if len(missing) > 8 else ''}; " if missing else "")
                              + (f"unexpected {', '.join(unexpected[:8])}{' …' if len(unexpected) > 8 else ''}" if unexpected else ""),
                              file=path)
    pos = state["pos_embed"]
    if pos.shape != own["pos_embed"].shape and pos.ndim == 3 and pos.shape[2] == own["pos_embed"].shape[2]:
        g = math.isqrt(pos.shape[1] - 1)
        if g * g + 1 == pos.shape[1]:
            grid = pos[:, 1:].reshape(1, g, g, -1).permute(0, 3, 1, 2).float()
            n = encoder.cfg.pos_grid
            grid = F.interpolate(grid, size=(n, n), mode="bicubic", align_corners=False,
                                 antialias=True)
            state = dict(state, pos_embed=torch.cat(
                [pos[:, :1], grid.permute(0, 2, 3, 1).reshape(1, n * n, -1).to(pos.dtype)], 1))
    bad = [f"{k} {tuple(state[k].shape)} ≠ {tuple(v.shape)}" for k, v in own.items()
           if tuple(state[k].shape) != tuple(v.shape)]
    if bad:
        raise CheckpointError("shapes do not match the encoder: " + "; ".join(bad[:6]), file=path)
    encoder.load_state_dict(state, strict=True)
