"""Staged sewing: the rest shape of every triangle morphs from its box-mesh shape to its panel shape.

GCD's box mesh merges stitched vertices at the mean of their copies, so the triangles along a
seam start stretched across 5-45 cm while the rest of every panel is at rest. Released at once,
a cloth solver closes those seams within a frame or two: whole panels jump through the body and
the collision projection pushes each vertex to whichever side is nearest (a skirt's front and
back panels met between the legs; docs/draping.md). Morphing the rest shape instead closes the
seams at a chosen pace, so the cloth wraps around the body from the outside.

Per triangle the rest edge matrix ``D = [p1 - p0, p2 - p0]`` (2×2, panel frame) goes from the
box-mesh triangle's shape (the panel shape stretched as the box mesh stretches it, see
:class:`RestMorph`) to the panel triangle. Triangles away from the seams have the same shape in
both, so only the seam strips change. Pure numpy; units of the inputs.
"""

from __future__ import annotations

import numpy as np


def edge_matrices_2d(p: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """[F, 2, 2] columns = edges p1-p0, p2-p0 of 2D triangles."""
    a, b, c = p[faces[:, 0]], p[faces[:, 1]], p[faces[:, 2]]
    return np.stack([b - a, c - a], axis=-1)


def _flatten_3d(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """[F, 2, 2] intrinsic 2D edge matrices of 3D triangles (first edge on +x, det ≥ 0)."""
    a, b, c = x[faces[:, 0]], x[faces[:, 1]], x[faces[:, 2]]
    e1, e2 = b - a, c - a
    l1 = np.linalg.norm(e1, axis=1)
    u = e1 / np.maximum(l1, 1e-12)[:, None]
    along = np.einsum("ij,ij->i", e2, u)
    perp = np.linalg.norm(e2 - along[:, None] * u, axis=1)
    d = np.zeros((len(faces), 2, 2))
    d[:, 0, 0] = l1
    d[:, 0, 1] = along
    d[:, 1, 1] = perp
    return d


class RestMorph:
    """Rest shapes between a sewn mesh's start geometry and its flat panels.

    ``start`` [n, 3] start positions of the welded vertices, ``faces`` [F, 3] into them,
    ``panel_uv`` [N, 2] rest coordinates (counter-clockwise panels), ``panel_faces`` [F, 3] into
    them (face f is the same triangle in both).

    The start rest shape of a triangle is its panel shape stretched by the symmetric part ``U``
    of the 2D deformation panel → box (``F = R·U``), with ``U``'s eigenvalues clamped to ≥ 1:
    ``D(t) = ((1 - t)·U + t·I)·D_panel``. Triangles the box mesh compresses (gathered seams)
    start at their panel shape. Clamping keeps every intermediate rest shape at least as large
    as the panel shape, so Style3D's constant projective-dynamics matrix (built from the panel
    shapes) stays an upper bound of the true stiffness: without it, triangles smaller than their
    panel shape made the solver diverge within a frame.
    """

    def __init__(self, start: np.ndarray, faces: np.ndarray, panel_uv: np.ndarray,
                 panel_faces: np.ndarray):
        self.d_panel = edge_matrices_2d(np.asarray(panel_uv, np.float64), np.asarray(panel_faces))
        d_box = _flatten_3d(np.asarray(start, np.float64), np.asarray(faces))
        self.inv_panel = np.linalg.inv(self.d_panel)
        f = d_box @ self.inv_panel                       # [F, 2, 2] panel → flattened box
        # right stretch U = sqrt(FᵀF), eigenvalues clamped to ≥ 1
        w, v = np.linalg.eigh(np.transpose(f, (0, 2, 1)) @ f)
        lam = np.maximum(np.sqrt(np.maximum(w, 0.0)), 1.0)
        self.u = (v * lam[:, None, :]) @ np.transpose(v, (0, 2, 1))
        self.stretch = lam.max(axis=1)                   # [F] largest start stretch (≥ 1)

    def inverse_rest(self, t: float) -> np.ndarray:
        """[F, 2, 2] inverse rest edge matrices ``D(t)⁻¹`` at morph fraction ``t`` in [0, 1]
        (Style3D's ``tri_poses``)."""
        t = float(np.clip(t, 0.0, 1.0))
        m = (1.0 - t) * self.u + t * np.eye(2)[None]
        return self.inv_panel @ np.linalg.inv(m)
