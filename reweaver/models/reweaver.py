"""ReWeaver: four views of a dressed body → 3D curves, 3D patches, their adjacency, 2D panels.

``ReWeaver.forward(images)`` runs encoder → aggregator → bi-path decoder → heads and returns::

    curve_logits      [B, Qc]            validity logit per curve query (sigmoid → probability)
    curve_points      [B, Qc, n_c, 3]    points along each curve (unit-ball frame), u uniform
    patch_logits      [B, Qp]
    patch_points      [B, Qp, g·g, 3]    patch sampled on a g×g (u, v) grid
    adjacency_logits  [B, Qp, Qc]
    curve_tokens      [B, Qc, W]         decoder tokens, inputs of the 2D module
    patch_tokens      [B, Qp, W]
    frame             [B, 4]             (with decoder.frame_head) the unit-ball frame in the
                                         world: centre (metres) and log(scale / metres)

``ReWeaver.flatten(...)`` is the 2D module (``Flatten2D``), run on groups chosen from the
ground-truth topology in training and from the refined prediction at inference.
"""

from __future__ import annotations

import torch
from torch import nn

from reweaver.config import ModelConfig
from reweaver.models.aggregator import Aggregator
from reweaver.models.decoder import BiPathDecoder
from reweaver.models.encoder import DinoV2
from reweaver.models.flatten import Flatten2D
from reweaver.models.heads import AdjacencyHead, HyperPointHead, curve_grid, patch_grid
from reweaver.layers import MLP


class ReWeaver(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        e, d = cfg.encoder, cfg.decoder
        self.encoder = DinoV2(e)
        self.aggregator = Aggregator(e.dim, cfg.aggregator)
        mem = 2 * e.dim
        # Our views come in a fixed order (front, back, left, right): a learned per-view
        # embedding on the decoder's memory tells them apart (the aggregator itself, as in
        # VGGT, distinguishes only view 0 from the others).
        self.view_embed = nn.Parameter(torch.zeros(cfg.views, 1, mem))
        self.memory_norm = nn.LayerNorm(mem)
        self.memory_proj = nn.Linear(mem, d.width) if mem != d.width else nn.Identity()
        self.decoder = BiPathDecoder(d)
        self.curve_valid = MLP(d.width, d.width, 1, d.head_layers)
        self.patch_valid = MLP(d.width, d.width, 1, d.head_layers)
        self.curve_head = HyperPointHead(d.width, 1, 3, d.hyper_hidden, code=d.hyper_code)
        self.patch_head = HyperPointHead(d.width, 2, 3, d.hyper_hidden, code=d.hyper_code)
        self.adjacency = AdjacencyHead(d.width)
        self.flatten_2d = Flatten2D(d.width, cfg.flatten)
        self.frame_head = MLP(d.width, d.width, 4, layers=2) if d.frame_head else None

    # Parameter groups: the paper's three learning rates and its parameter split (encoder =
    # DINOv2 + aggregator; 3D = decoder and its heads; 2D = the flattening module).
    GROUP_OF = {"encoder": "encoder", "aggregator": "encoder", "view_embed": "encoder",
                "flatten_2d": "2d"}

    def parameter_groups(self) -> dict[str, list[tuple[str, nn.Parameter]]]:
        out: dict[str, list] = {"encoder": [], "3d": [], "2d": []}
        for name, p in self.named_parameters():
            out[self.GROUP_OF.get(name.split(".")[0], "3d")].append((name, p))
        return out

    def memory(self, images: torch.Tensor) -> torch.Tensor:
        """images [B, S, 3, H, W] (normalised) → decoder memory [B, S·T, W]."""
        B, S, _, H, W = images.shape
        if S != self.cfg.views:
            raise ValueError(f"the model takes {self.cfg.views} views, got {S}")
        p = self.cfg.encoder.patch_size
        patches = self.encoder(images.flatten(0, 1))
        patches = patches.reshape(B, S, patches.shape[1], patches.shape[2])
        tokens = self.aggregator(patches, (H // p, W // p)) + self.view_embed[None]
        return self.memory_proj(self.memory_norm(tokens.flatten(1, 2)))

    def forward(self, images: torch.Tensor, curve_points: int | None = None,
                patch_grid_n: int | None = None) -> dict[str, torch.Tensor]:
        d = self.cfg.decoder
        memory = self.memory(images)
        curves, patches = self.decoder(memory)
        u_c = curve_grid(curve_points or d.curve_points, device=images.device)
        u_p = patch_grid(patch_grid_n or d.patch_grid, device=images.device)
        out = {"curve_logits": self.curve_valid(curves)[..., 0],
                "curve_points": self.curve_head(curves, u_c),
                "patch_logits": self.patch_valid(patches)[..., 0],
                "patch_points": self.patch_head(patches, u_p),
                "adjacency_logits": self.adjacency(patches, curves),
                "curve_tokens": curves, "patch_tokens": patches}
        if self.frame_head is not None:
            out["frame"] = self.frame_head(memory.mean(dim=1))
        return out

    def flatten(self, patch_tokens, edge_tokens, occurrence, edge_mask, n_points=None):
        return self.flatten_2d(patch_tokens, edge_tokens, occurrence, edge_mask, n_points)


def build_model(cfg: ModelConfig) -> ReWeaver:
    return ReWeaver(cfg)


def count_parameters(model: ReWeaver) -> dict[str, int]:
    """Parameters per module group and in total."""
    groups = {k: sum(p.numel() for _, p in v) for k, v in model.parameter_groups().items()}
    groups["total"] = sum(p.numel() for p in model.parameters())
    return groups
