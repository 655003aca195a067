"""MLPs: the transformer feed-forward (``Mlp``, DINOv2's ``fc1``/``fc2`` names) and a plain
n-layer ``MLP`` for heads."""

from __future__ import annotations

from torch import nn


class Mlp(nn.Module):
    """Feed-forward block ``[..., dim] → [..., dim]`` with a GELU hidden layer."""

    def __init__(self, dim: int, hidden: int, out: int | None = None):
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, out or dim)

    def forward(self, x):
        return self.fc2(self.act(self.fc1(x)))


class MLP(nn.Module):
    """``layers`` linear layers ``in → hidden → … → out`` with ReLU between them."""

    def __init__(self, dim_in: int, hidden: int, dim_out: int, layers: int = 3):
        super().__init__()
        dims = [dim_in] + [hidden] * (layers - 1) + [dim_out]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))

    def forward(self, x):
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < len(self.layers) - 1:
                x = nn.functional.relu(x)
        return x
