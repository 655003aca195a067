"""Building blocks shared by every model part: attention (self/cross, 2D RoPE), MLP, block."""

from reweaver.layers.attention import Attention, CrossAttention
from reweaver.layers.block import Block, LayerScale
from reweaver.layers.mlp import MLP, Mlp
from reweaver.layers.rope import RotaryEmbedding2D, grid_positions

__all__ = ["Attention", "Block", "CrossAttention", "LayerScale", "MLP", "Mlp",
           "RotaryEmbedding2D", "grid_positions"]
