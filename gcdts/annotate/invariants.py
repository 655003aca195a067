"""Measured invariants of an annotation (tests and QA assert thresholds on these figures).

All take the ``annotation.npz`` arrays (metres) and return plain arrays, so they work on a
freshly built annotation and on one read back from disk alike.
"""

from __future__ import annotations

import numpy as np

from gcdts.annotate.curves import polyline_length

GATHER_RATIO = 1.02     # stitched 2D edges differing in length by more than 2% = gathered/eased
# 3D length / shorter 2D edge accepted as fabric stretch. GCD's own sims measure 0.68–1.51 on the
# 5 real samples (cuffs stretched ~50%, long skirt seams compressed ~30%).
STRETCH_RANGE = (0.6, 1.6)


def corner_ends(a: dict, e, at_end: bool) -> np.ndarray:
    """3D point [..., 3] of edge(s) ``e``'s start (``at_end`` False) or end corner, read off
    their curves."""
    e = np.asarray(e)
    curve = a["curve_points"][a["edge_curve"][e]]
    last = np.asarray(a["edge_reversed"][e], bool) != at_end
    return np.where(last[..., None], curve[..., -1, :], curve[..., 0, :])


def loop_gaps_2d(a: dict) -> np.ndarray:
    """Per panel: the largest gap between an edge's end and the next edge's start (cyclic), as a
    fraction of the panel size (2 × ``panel_scale``) → [P]."""
    off = a["panel_loop_offsets"]
    loop = a["panel_loop"]
    pts = a["edge_points"].astype(np.float64)
    out = np.zeros(len(off) - 1)
    for k in range(len(out)):
        ids = loop[off[k]:off[k + 1]]
        if len(ids) == 0:
            continue
        ends = pts[ids, -1]
        starts = pts[np.roll(ids, -1), 0]
        size = max(2.0 * float(a["panel_scale"][k]), 1e-12)
        out[k] = np.linalg.norm(ends - starts, axis=1).max() / size
    return out


def corner_gaps_3d(a: dict) -> np.ndarray:
    """Per panel corner (edge e's end meets the next edge's start, all panels): the distance in
    metres between the two curves' endpoints at that corner → [E]."""
    off = np.asarray(a["panel_loop_offsets"])
    loop = np.asarray(a["panel_loop"])
    nxt = np.empty_like(loop)
    for k in range(len(off) - 1):
        nxt[off[k]:off[k + 1]] = np.roll(loop[off[k]:off[k + 1]], -1)
    end = corner_ends(a, loop, True)
    start = corner_ends(a, nxt, False)
    return np.linalg.norm(end.astype(np.float64) - start, axis=-1)


def edge_lengths_2d(a: dict) -> np.ndarray:
    """Polyline length [E] (metres) of each edge's 2D points."""
    return polyline_length(a["edge_points"].astype(np.float64))


def stitch_table(a: dict, spec_lengths: np.ndarray | None = None):
    """Per stitch curve: (curve index [S], 2D length of side a [S], side b [S], 3D length [S]).
    ``spec_lengths`` [E] replaces the measured 2D lengths when given."""
    ce = a["curve_edges"]
    stitched = np.flatnonzero(ce[:, 1] >= 0)
    lengths = edge_lengths_2d(a) if spec_lengths is None else np.asarray(spec_lengths, float)
    l3 = polyline_length(a["curve_points"].astype(np.float64))
    return stitched, lengths[ce[stitched, 0]], lengths[ce[stitched, 1]], l3[stitched]


def curve_stretch(a: dict) -> dict[str, np.ndarray]:
    """3D curve length over the shorter of its 2D edges (the fabric's stretch along the curve).

    Returns {"free": ratios of free-edge curves, "seam": stitched curves whose two 2D edges agree
    within 2%, "gathered": stitched curves whose edges differ by more (the 3D seam follows the
    shorter edge; the longer one is gathered onto it)}.
    """
    ce = a["curve_edges"]
    l2 = edge_lengths_2d(a)
    l3 = polyline_length(a["curve_points"].astype(np.float64))
    free = ce[:, 1] < 0
    la = l2[ce[:, 0]]
    lb = np.where(free, la, l2[np.maximum(ce[:, 1], 0)])
    short = np.minimum(la, lb)
    ratio = l3 / short
    gathered = ~free & (np.maximum(la, lb) / short > GATHER_RATIO)
    return {"free": ratio[free], "seam": ratio[~free & ~gathered], "gathered": ratio[gathered]}
