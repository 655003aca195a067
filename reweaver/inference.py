"""From network outputs to a refined garment: thresholds and topology refinement, the 2D module
on the refined topology, loop pruning and geometry refinement.

``raw_predictions(outputs)`` turns a batch of network outputs into per-garment numpy
``RawPrediction``s; ``reconstruct(model, outputs, b, cfg)`` makes sample b's ``Garment``: the
topology comes from ``refine.select_topology`` (thresholds, duplicate merge, sub-curve removal,
each switchable), every kept patch is grouped with the kept curves adjacent to it and flattened
by the model's 2D module, and each panel is refined by ``refine.refine_panel`` (loop pruning,
ordering, gap closing).
"""

from __future__ import annotations

import numpy as np
import torch

from reweaver.config import RefineConfig
from reweaver.refine import RawPrediction, Topology, refine_panel, select_topology
from reweaver.structures import Garment, Panel


def raw_prediction(outputs: dict, b: int) -> RawPrediction:
    """Sample b of a batch of network outputs as numpy probabilities and points."""
    def np_(x):
        return x[b].detach().float().cpu().numpy()
    return RawPrediction(curve_points=np_(outputs["curve_points"]).astype(np.float64),
                         curve_scores=1.0 / (1.0 + np.exp(-np_(outputs["curve_logits"]))),
                         patch_points=np_(outputs["patch_points"]).astype(np.float64),
                         patch_scores=1.0 / (1.0 + np.exp(-np_(outputs["patch_logits"]))),
                         adjacency_scores=1.0 / (1.0 + np.exp(-np_(outputs["adjacency_logits"]))))


@torch.no_grad()
def flatten_topology(model, outputs: dict, b: int, topo: Topology, n_points: int = 50,
                     raw: RawPrediction | None = None):
    """Run the 2D module on sample b's refined topology: for each kept patch, the kept curves
    adjacent to it (at most the 2D module's ``max_edges``: the most confident adjacencies, so
    a poorly trained model cannot hand loop pruning a hundred edges). Returns per patch (edges
    [E, n, 2] normalised, curve positions [E] into ``topo.curves``, scale in metres)."""
    P = len(topo.patches)
    cap = model.cfg.flatten.max_edges
    groups = []
    for i in range(P):
        g = np.nonzero(topo.adjacency[i])[0]
        if len(g) > cap and raw is not None:
            score = raw.adjacency_scores[topo.patches[i], np.asarray(topo.curves)[g]]
            g = np.sort(g[np.argsort(-score, kind="stable")[:cap]])
        groups.append(g[:cap])
    K = max([len(g) for g in groups] + [1])
    dev = outputs["curve_tokens"].device
    edge_q = torch.zeros(P, K, dtype=torch.long, device=dev)
    mask = torch.zeros(P, K, dtype=torch.bool, device=dev)
    for i, g in enumerate(groups):
        if len(g):
            edge_q[i, :len(g)] = torch.as_tensor(np.asarray(topo.curves)[g], device=dev)
            mask[i, :len(g)] = True
    if P == 0:
        return []
    patch_tok = outputs["patch_tokens"][b, torch.as_tensor(np.asarray(topo.patches), device=dev)]
    edge_tok = outputs["curve_tokens"][b][edge_q]
    occ = torch.zeros_like(edge_q)
    out = model.flatten(patch_tok, edge_tok, occ, mask, n_points)
    pts = out["edge_points"].float().cpu().numpy().astype(np.float64)
    scale = out["panel_scale"].float().cpu().numpy()
    return [(pts[i, :len(g)], g, float(scale[i])) for i, g in enumerate(groups)]


def reconstruct(model, outputs: dict, b: int, cfg: RefineConfig) -> Garment:
    """Sample b's refined garment (unit-ball frame, normalised panels; see structures)."""
    raw = raw_prediction(outputs, b)
    topo = select_topology(raw, cfg)
    panels: list[Panel] = []
    for edges, curve_pos, scale in flatten_topology(model, outputs, b, topo, raw=raw):
        if len(curve_pos) == 0:
            panels.append(Panel(np.zeros((0, edges.shape[1] if edges.ndim == 3 else 50, 2)),
                                np.zeros(0, np.int64), scale))
            continue
        panels.append(refine_panel(edges, np.asarray(curve_pos, np.int64), scale, cfg))
    curves = np.asarray(topo.curves, np.int64)
    patches = np.asarray(topo.patches, np.int64)
    return Garment(curve_points=raw.curve_points[curves], patch_points=raw.patch_points[patches],
                   adjacency=np.asarray(topo.adjacency, bool), panels=panels,
                   curve_scores=raw.curve_scores[curves], patch_scores=raw.patch_scores[patches],
                   meta={"topology": topo})
