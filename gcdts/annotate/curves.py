"""3D curves: the draped mesh vertices along each seam or free edge, resampled uniformly."""

from __future__ import annotations

import numpy as np

from gcdts.annotate.errors import AnnotationError
from gcdts.annotate.topology import Topology


def resample_polyline(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points [n, D] uniform in arc length along a polyline [L, D] (ends kept exactly).

    Raises ``ValueError`` when the polyline has zero length.
    """
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    if not total > 0:
        raise ValueError("zero-length polyline")
    s = np.linspace(0.0, total, n)
    out = np.stack([np.interp(s, cum, points[:, d]) for d in range(points.shape[1])], axis=1)
    out[0], out[-1] = points[0], points[-1]
    return out


def polyline_length(points: np.ndarray) -> np.ndarray:
    """Length of polylines [..., L, D] → [...]."""
    return np.linalg.norm(np.diff(points, axis=-2), axis=-1).sum(axis=-1)


def curve_points(garment, topo: Topology, n: int = 50):
    """Resampled 3D curves [C, n, 3] (metres, float64) and, per stitch curve, the largest distance
    between its two sides' resampled polylines (0 when the sides share their mesh vertices, as
    GCD's do) → (points, seam_gap [C] with 0 for free curves)."""
    out = np.empty((topo.n_curves, n, 3))
    gap = np.zeros(topo.n_curves)
    for j, (ea, eb) in enumerate(topo.curve_edges):
        key = topo.edge_keys[ea]
        chain = garment.chains[key]
        try:
            out[j] = resample_polyline(garment.vertices[chain], n)
        except ValueError:
            raise AnnotationError(f"curve {j} (panel {key[0]!r} edge {key[1]}) has zero length "
                                  "in 3D: its mesh vertices coincide", file=garment.files.get("mesh"),
                                  sample=garment.name) from None
        if eb >= 0:
            key_b = topo.edge_keys[eb]
            other = garment.vertices[garment.chains[key_b]]
            if topo.edge_reversed[eb]:
                other = other[::-1]
            try:
                gap[j] = float(np.max(np.linalg.norm(resample_polyline(other, n) - out[j], axis=1)))
            except ValueError:
                # side a has length but side b's mesh vertices coincide: no seam to compare
                # (an infinite gap would only fail later, as a JSON error without a name)
                raise AnnotationError(f"stitch {int(topo.curve_stitch[j])} (curve {j}): side b, "
                                      f"panel {key_b[0]!r} edge {key_b[1]}, has zero length in 3D "
                                      f"while side a (panel {key[0]!r} edge {key[1]}) does not",
                                      file=garment.files.get("mesh"), sample=garment.name) from None
    return out, gap
