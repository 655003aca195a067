"""The paper's metrics (REWEAVER.md §Metrics), per garment and aggregated. numpy + scipy only.

Inputs are two ``structures.Garment``: a prediction (after refinement) and its ground truth, 3D
points in the unit-ball frame, panels in their normalised frames, scales in metres.

Definitions (fixed):

- **Matching**: predicted patches (= panels) are matched to GT patches by Hungarian matching
  (``scipy.optimize.linear_sum_assignment``) on the symmetric mean nearest-neighbour Euclidean
  distance of their 3D point sets, (mean p→g + mean g→p)/2. min(P_pred, P_gt) pairs.
- **Acc_p**: 1 when the predicted panel count equals the GT count (strict), else 0; aggregated
  as the fraction of garments.
- **Acc_e**: over the garments with the right panel count only, the fraction of matched panels
  whose edge count equals the GT's, pooled over all those panels. NaN (``float("nan")``) when
  no garment has the right count (nothing to count).
- **Acc_o** = Acc_p × Acc_e (aggregate; per garment acc_p × its acc_e). When Acc_p = 0 it is 0
  (no garment is right), even though Acc_e is then NaN.
- **CD_e**: per matched panel, the edge points of all its edges (normalised frame, [E·n, 2]),
  each panel's set zero-centred on its own mean, symmetric Euclidean Chamfer
  (mean p→g + mean g→p)/2 (normalised units); pooled over the matched panels of all garments.
- **IoU**: both panels' closed outlines (``Panel.loop()``, shifted by the same mean as for CD_e)
  rasterised on one shared square canvas centred on 0, 1 px = 0.01 normalised units, big
  enough for both; pixel centres filled by the even-odd rule (crossing number along each
  pixel row); IoU of the two pixel sets. Both empty → 1 (identical); pooled as CD_e.
- **CD_p** / **CD_c**: symmetric Euclidean Chamfer/2 between all predicted and all GT 3D patch
  points (resp. curve points) of the garment, unit-ball frame (cKDTree); mean over garments.
- **scale_error**: |s_pred − s_gt| per matched panel (metres); pooled as CD_e.

A Chamfer distance with an empty side is NaN; aggregated means skip NaNs (``np.nanmean``), and
a pooled mean over no panel at all is NaN.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from reweaver.structures import Garment, Panel

PIXEL = 0.01                # IoU raster: normalised units per pixel
KEYS = ("acc_p", "acc_e", "acc_o", "cd_e", "iou", "cd_p", "cd_c", "scale_error")


def chamfer(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Euclidean Chamfer/2 between point sets [A, d] and [B, d]: (mean over a of the
    distance to b's nearest point + the same from b) / 2. NaN when either set is empty."""
    a = np.asarray(a, float).reshape(-1, np.shape(a)[-1])
    b = np.asarray(b, float).reshape(-1, np.shape(b)[-1])
    if len(a) == 0 or len(b) == 0:
        return float("nan")
    return float((cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean()) / 2)


def patch_distances(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """[Pp, N, 3], [Pg, M, 3] → [Pp, Pg]: (mean p→g + mean g→p)/2 nearest-neighbour distance
    of each pair of patches. One tree per patch, queried with all points of the other side."""
    Pp, Pg = len(pred), len(gt)
    D = np.zeros((Pp, Pg))
    if Pp == 0 or Pg == 0:
        return D
    pf, gf = pred.reshape(-1, 3), gt.reshape(-1, 3)
    for g in range(Pg):                                    # pred points → GT patch g
        D[:, g] += cKDTree(gt[g]).query(pf)[0].reshape(Pp, -1).mean(1)
    for p in range(Pp):                                    # GT points → pred patch p
        D[p, :] += cKDTree(pred[p]).query(gf)[0].reshape(Pg, -1).mean(1)
    return D / 2


def match_patches(pred: Garment, gt: Garment) -> list[tuple[int, int]]:
    """Hungarian matching of predicted to GT patches, as (pred, gt) pairs sorted by GT index."""
    D = patch_distances(np.asarray(pred.patch_points, float), np.asarray(gt.patch_points, float))
    if D.size == 0:
        return []
    r, c = linear_sum_assignment(D)
    return sorted(((int(p), int(g)) for p, g in zip(r, c)), key=lambda t: t[1])


def _centre(panel: Panel) -> np.ndarray:
    pts = np.asarray(panel.edges, float).reshape(-1, 2)
    return pts.mean(0) if len(pts) else np.zeros(2)


def panel_cd(pred: Panel, gt: Panel) -> float:
    """CD_e of one matched pair: all edge points, each set zero-centred, Chamfer/2."""
    a = np.asarray(pred.edges, float).reshape(-1, 2)
    b = np.asarray(gt.edges, float).reshape(-1, 2)
    if len(a) == 0 or len(b) == 0:
        return float("nan")
    return chamfer(a - a.mean(0), b - b.mean(0))


def rasterise(loop: np.ndarray, x0: float, size: int, pixel: float = PIXEL) -> np.ndarray:
    """Even-odd fill of the closed polygon ``loop`` [M, 2] on a size² grid whose pixel (r, c)
    has its centre at (x0 + (c + ½)·pixel, x0 + (r + ½)·pixel) → bool [size, size].

    Per pixel row: the x of every polygon segment crossing the row's centre line (half-open
    rule on y, so a vertex on the line counts once); a pixel centre is inside when an odd number
    of crossings lies to its left. O(size·M) for the crossings, O(size²) for the fill."""
    loop = np.asarray(loop, float)
    out = np.zeros((size, size), bool)
    if len(loop) < 3:
        return out
    p, q = loop, np.roll(loop, -1, axis=0)
    y = x0 + (np.arange(size) + 0.5) * pixel                              # row centres
    cross = (p[None, :, 1] > y[:, None]) != (q[None, :, 1] > y[:, None])  # [size, M]
    r, s = np.nonzero(cross)
    t = (y[r] - p[s, 1]) / (q[s, 1] - p[s, 1])
    xc = p[s, 0] + t * (q[s, 0] - p[s, 0])
    # first pixel whose centre lies right of the crossing: it and all after it see one more
    col = np.clip(np.ceil((xc - x0) / pixel - 0.5), 0, size).astype(np.int64)
    counts = np.bincount(r * (size + 1) + col, minlength=size * (size + 1)).reshape(size, size + 1)
    return (np.cumsum(counts[:, :size], axis=1) % 2) == 1


def panel_iou(pred: Panel, gt: Panel, pixel: float = PIXEL) -> float:
    """IoU of one matched pair on a shared canvas (module docstring)."""
    a = pred.loop() - _centre(pred) if pred.n_edges else np.zeros((0, 2))
    b = gt.loop() - _centre(gt) if gt.n_edges else np.zeros((0, 2))
    both = np.concatenate([a, b])
    reach = float(np.abs(both).max()) if len(both) else 0.0
    half = int(np.ceil(reach / pixel)) + 1                  # one spare pixel on each side
    x0 = -half * pixel
    A = rasterise(a, x0, 2 * half, pixel)
    B = rasterise(b, x0, 2 * half, pixel)
    union = int((A | B).sum())
    return 1.0 if union == 0 else float((A & B).sum() / union)


def score_garment(pred: Garment, gt: Garment) -> dict:
    """All metrics of one garment (module docstring), plus counts and per-panel values (lists
    in GT order of the matched panels) that ``aggregate`` pools."""
    matches = match_patches(pred, gt)
    count_ok = pred.n_patches == gt.n_patches
    cd_e, iou, scale, edges_ok = [], [], [], []
    for p, g in matches:
        P, G = pred.panels[p], gt.panels[g]
        cd_e.append(panel_cd(P, G))
        iou.append(panel_iou(P, G))
        scale.append(abs(float(P.scale) - float(G.scale)))
        edges_ok.append(P.n_edges == G.n_edges)
    n_total = len(matches) if count_ok else 0
    n_correct = int(sum(edges_ok)) if count_ok else 0
    acc_e = n_correct / n_total if n_total else float("nan")
    acc_p = 1.0 if count_ok else 0.0

    def mean(v):
        return float(np.mean(v)) if len(v) else float("nan")

    return {"acc_p": acc_p, "acc_e": acc_e, "acc_o": acc_p * acc_e if count_ok else 0.0,
            "cd_e": mean(cd_e), "iou": mean(iou), "scale_error": mean(scale),
            "cd_p": chamfer(np.asarray(pred.patch_points).reshape(-1, 3),
                            np.asarray(gt.patch_points).reshape(-1, 3)),
            "cd_c": chamfer(np.asarray(pred.curve_points).reshape(-1, 3),
                            np.asarray(gt.curve_points).reshape(-1, 3)),
            "n_panels_pred": pred.n_patches, "n_panels_gt": gt.n_patches,
            "n_matched": len(matches), "n_edges_correct": n_correct, "n_edges_total": n_total,
            "matches": matches, "panel_cd_e": cd_e, "panel_iou": iou,
            "panel_scale_error": scale, "panel_edges_ok": edges_ok}


def aggregate(scores: list[dict]) -> dict:
    """Dataset-level metrics from ``score_garment`` outputs: acc_p over garments; acc_e pooled
    over the panels of garments with the right count; acc_o = acc_p × acc_e (0 when acc_p = 0);
    cd_e, iou, scale_error pooled over all matched panels; cd_p, cd_c means over garments."""
    n = len(scores)
    acc_p = float(np.mean([s["acc_p"] for s in scores])) if n else float("nan")
    total = sum(s["n_edges_total"] for s in scores)
    acc_e = sum(s["n_edges_correct"] for s in scores) / total if total else float("nan")
    acc_o = 0.0 if acc_p == 0 else acc_p * acc_e

    def pooled(key):
        v = np.array([x for s in scores for x in s[key]], float)
        v = v[~np.isnan(v)]
        return float(v.mean()) if len(v) else float("nan")

    def over_garments(key):
        v = np.array([s[key] for s in scores], float)
        v = v[~np.isnan(v)]
        return float(v.mean()) if len(v) else float("nan")

    return {"acc_p": acc_p, "acc_e": float(acc_e), "acc_o": float(acc_o),
            "cd_e": pooled("panel_cd_e"), "iou": pooled("panel_iou"),
            "scale_error": pooled("panel_scale_error"),
            "cd_p": over_garments("cd_p"), "cd_c": over_garments("cd_c"),
            "n_garments": n, "n_count_correct": int(sum(s["acc_p"] == 1.0 for s in scores)),
            "n_panels_matched": int(sum(s["n_matched"] for s in scores)),
            "n_panels_edge": int(total)}


__all__ = ["KEYS", "PIXEL", "aggregate", "chamfer", "match_patches", "panel_cd", "panel_iou",
           "patch_distances", "rasterise", "score_garment"]
