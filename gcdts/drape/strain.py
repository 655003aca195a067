"""Strain limiting: keep every panel edge of a drape within a band around its rest length.

Woven fabric is nearly inextensible past a few percent, and a cloth solver with soft stretch
forces (Style3D's projective-dynamics step, run to a fixed iteration budget, with friction on the
body) leaves strain where contact first put it: a sleeve pulled over the shoulder stays stretched
near the armhole while the rest of it is slack. Strain limiting (Provot 1995; the biphasic
fabrics of Wang et al. 2010 and ARCSim) is the standard remedy: after each frame, edges longer
than ``(1 + limit)`` or shorter than ``(1 - limit)`` times their rest length are moved back to
the band by a few Jacobi passes, so excess strain spreads to the slack cloth around it. It does
not fit a garment that is narrower than the body: the body collision runs after it, and what
cannot fit stays stretched (and is measured as such by :mod:`gcdts.drape.metrics`).

The constraints are the panels' own edges: one per edge of every panel triangle, with the rest
length of its panel (a seam joining two panels gives two constraints on the same welded edge,
one per side; gathered seams cannot satisfy both, and the passes meet in between).

Pure numpy; units of the inputs.
"""

from __future__ import annotations

import numpy as np


class StrainLimiter:
    """Edge-length limits of a sewn mesh.

    ``faces`` [F, 3] into the welded vertices, ``panel_uv`` [N, 2] rest coordinates and
    ``panel_faces`` [F, 3] into them (face f is the same triangle in both lists);
    ``limit``: the band half-width (0.05 keeps edges within ±5% of rest length);
    ``pinned``: welded ids that do not move (their partner takes the whole correction).
    """

    def __init__(self, faces: np.ndarray, panel_uv: np.ndarray, panel_faces: np.ndarray,
                 limit: float, pinned: np.ndarray | None = None):
        faces = np.asarray(faces, np.int64)
        panel_faces = np.asarray(panel_faces, np.int64)
        if faces.shape != panel_faces.shape:
            raise ValueError("faces and panel_faces must list the same triangles")
        if not 0.0 < limit < 1.0:
            raise ValueError(f"strain limit {limit} must be in (0, 1)")
        corners = [(0, 1), (1, 2), (2, 0)]
        pe = np.concatenate([panel_faces[:, list(c)] for c in corners])     # panel-vertex pairs
        we = np.concatenate([faces[:, list(c)] for c in corners])           # welded pairs
        # one constraint per panel edge (the two triangles beside an interior edge share it)
        key = np.sort(pe, axis=1)
        _, first = np.unique(key, axis=0, return_index=True)
        self.edges = we[first]
        rest = np.linalg.norm(np.asarray(panel_uv, np.float64)[pe[first, 0]]
                              - np.asarray(panel_uv, np.float64)[pe[first, 1]], axis=1)
        keep = (rest > 1e-12) & (self.edges[:, 0] != self.edges[:, 1])
        self.edges, rest = self.edges[keep], rest[keep]
        self.lo, self.hi = rest * (1.0 - limit), rest * (1.0 + limit)
        n = int(faces.max()) + 1 if len(faces) else 0
        self.inv_mass = np.ones(n)
        if pinned is not None and len(pinned):
            self.inv_mass[np.asarray(pinned, np.int64)] = 0.0

    def violation(self, x: np.ndarray) -> float:
        """Fraction of constraints outside their band at positions ``x`` [n, 3]."""
        ln = np.linalg.norm(x[self.edges[:, 1]] - x[self.edges[:, 0]], axis=1)
        return float(np.mean((ln < self.lo) | (ln > self.hi)))

    def project(self, x: np.ndarray, iterations: int, relax: float = 1.5) -> np.ndarray:
        """Positions ``x`` [n, 3] after ``iterations`` Jacobi passes (averaged corrections, times
        ``relax``); returns a new array."""
        x = np.array(x, np.float64)
        i, j = self.edges[:, 0], self.edges[:, 1]
        wi, wj = self.inv_mass[i], self.inv_mass[j]
        wsum = wi + wj
        n = len(x)
        for _ in range(iterations):
            d = x[j] - x[i]
            ln = np.linalg.norm(d, axis=1)
            target = np.clip(ln, self.lo, self.hi)
            active = (target != ln) & (wsum > 0) & (ln > 1e-12)
            if not active.any():
                break
            a = np.flatnonzero(active)
            # move both ends along the edge so its length becomes the target, by inverse mass
            c = ((ln[a] - target[a]) / (ln[a] * wsum[a]))[:, None] * d[a]
            dx = np.zeros((n, 3))
            cnt = np.zeros(n)
            for k in range(3):
                dx[:, k] += np.bincount(i[a], weights=c[:, k] * wi[a], minlength=n)
                dx[:, k] -= np.bincount(j[a], weights=c[:, k] * wj[a], minlength=n)
            cnt += np.bincount(i[a], weights=(wi[a] > 0).astype(float), minlength=n)
            cnt += np.bincount(j[a], weights=(wj[a] > 0).astype(float), minlength=n)
            x += relax * dx / np.maximum(cnt, 1.0)[:, None]
        return x
