"""Plain-numpy garment structures shared by refinement, metrics, export and evaluation.

One ``Garment`` holds a prediction (after refinement) or a ground truth in ReWeaver's frames:

- ``curve_points`` [C, n, 3] and ``patch_points`` [P, N, 3] in the unit-ball frame
  (``(X − norm_center) / norm_scale``);
- ``adjacency`` [P, C] bool: curve j bounds patch i;
- ``panels``: one ``Panel`` per patch (same order): its edges in loop order, each oriented along
  the loop (edge k ends where edge k+1 starts), in the panel's normalised frame (centred on the
  mean of its edge points, divided by its max |coordinate|: [−1, 1]²), the curve each edge lies
  on, and the panel's scale in metres (panel in metres = normalised × scale).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Panel:
    edges: np.ndarray                      # [E, n, 2] normalised frame, loop order, oriented
    curves: np.ndarray                     # [E] int: curve index of each edge (−1: none)
    scale: float                           # metres

    @property
    def n_edges(self) -> int:
        return int(self.edges.shape[0])

    def loop(self) -> np.ndarray:
        """The closed outline [E·(n−1), 2]: edges chained, each edge's last point dropped (it is
        the next edge's first)."""
        if self.n_edges == 0:
            return np.zeros((0, 2))
        return np.concatenate([e[:-1] for e in self.edges], axis=0)


@dataclass
class Garment:
    curve_points: np.ndarray               # [C, n, 3]
    patch_points: np.ndarray               # [P, N, 3]
    adjacency: np.ndarray                  # [P, C] bool
    panels: list[Panel]                    # len P
    curve_scores: np.ndarray | None = None  # [C] validity probabilities (predictions)
    patch_scores: np.ndarray | None = None  # [P]
    meta: dict = field(default_factory=dict)

    @property
    def n_patches(self) -> int:
        return int(self.patch_points.shape[0])

    @property
    def n_curves(self) -> int:
        return int(self.curve_points.shape[0])


def garment_from_targets(t: dict) -> Garment:
    """The ground truth of one sample from ``reweaver.data.reader.targets_from_arrays`` output:
    edges in each panel's loop order, oriented start → end as the spec runs them (so consecutive
    edges meet)."""
    panels = []
    pe = np.asarray(t["panel_edges"])
    for k in range(pe.shape[0]):
        ids = pe[k][pe[k] >= 0]
        panels.append(Panel(edges=np.asarray(t["edge_points"])[ids].astype(np.float64),
                            curves=np.asarray(t["edge_curve"])[ids].astype(np.int64),
                            scale=float(np.asarray(t["panel_scale"])[k])))
    return Garment(curve_points=np.asarray(t["curve_points"], np.float64),
                   patch_points=np.asarray(t["patch_points"], np.float64),
                   adjacency=np.asarray(t["adjacency"]) > 0.5, panels=panels)
