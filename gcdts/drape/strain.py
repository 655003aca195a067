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

The passes run as warp kernels on the simulation's positions (numpy builds the constraints);
units of the inputs.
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
        self._wp = None
        n = int(faces.max()) + 1 if len(faces) else 0
        self.inv_mass = np.ones(n)
        if pinned is not None and len(pinned):
            self.inv_mass[np.asarray(pinned, np.int64)] = 0.0

    def violation(self, x: np.ndarray) -> float:
        """Fraction of constraints outside their band at positions ``x`` [n, 3]."""
        ln = np.linalg.norm(x[self.edges[:, 1]] - x[self.edges[:, 0]], axis=1)
        return float(np.mean((ln < self.lo) | (ln > self.hi)))

    def project(self, x: np.ndarray, iterations: int, relax: float = 1.5) -> np.ndarray:
        """Positions ``x`` [n, 3] after ``iterations`` Jacobi passes; returns a new array."""
        wp = _warp()
        q = wp.array(np.asarray(x, np.float32), dtype=wp.vec3)
        self.project_warp(q, iterations, relax)
        return q.numpy().astype(np.float64)

    def project_warp(self, q, iterations: int, relax: float = 1.5) -> None:
        """Jacobi passes in place on a ``warp.array(dtype=vec3)`` of welded positions (the
        simulation's state): each pass moves both ends of every edge outside its band along the
        edge, by inverse mass, to the band's edge; a vertex moves by ``relax`` × the mean of its
        corrections."""
        wp = _warp()
        if self._wp is None:
            self._wp = (wp.array(self.edges[:, 0].astype(np.int32), dtype=int),
                        wp.array(self.edges[:, 1].astype(np.int32), dtype=int),
                        wp.array(self.lo.astype(np.float32), dtype=float),
                        wp.array(self.hi.astype(np.float32), dtype=float),
                        wp.array(self.inv_mass.astype(np.float32), dtype=float),
                        # per-vertex accumulators, zeroed by the apply kernel after every pass
                        wp.zeros(len(self.inv_mass), dtype=wp.vec3),
                        wp.zeros(len(self.inv_mass), dtype=float))
        ei, ej, lo, hi, w, dx, cnt = self._wp
        n = len(self.inv_mass)
        if q.shape[0] != n:
            raise ValueError(f"{q.shape[0]} positions for a mesh of {n} vertices")
        for _ in range(iterations):
            wp.launch(_KERNELS["edges"], len(self.edges), [q, ei, ej, lo, hi, w, dx, cnt])
            wp.launch(_KERNELS["apply"], n, [q, dx, cnt, float(relax)])


_KERNELS: dict = {}


def _warp():
    """warp with this module's kernels (imported lazily, as in gcdts.drape.newton_solver)."""
    import warp as wp
    if not _KERNELS:
        from gcdts.drape.warp_setup import quiet_warp
        quiet_warp()

        @wp.kernel
        def edges(q: wp.array(dtype=wp.vec3), ei: wp.array(dtype=int), ej: wp.array(dtype=int),
                  lo: wp.array(dtype=float), hi: wp.array(dtype=float),
                  w: wp.array(dtype=float), dx: wp.array(dtype=wp.vec3),
                  cnt: wp.array(dtype=float)):
            k = wp.tid()
            i = ei[k]
            j = ej[k]
            d = q[j] - q[i]
            ln = wp.length(d)
            target = wp.clamp(ln, lo[k], hi[k])
            wsum = w[i] + w[j]
            if target != ln and wsum > 0.0 and ln > 1.0e-12:
                c = d * ((ln - target) / (ln * wsum))
                if w[i] > 0.0:
                    wp.atomic_add(dx, i, c * w[i])
                    wp.atomic_add(cnt, i, 1.0)
                if w[j] > 0.0:
                    wp.atomic_sub(dx, j, c * w[j])
                    wp.atomic_add(cnt, j, 1.0)

        @wp.kernel
        def apply(q: wp.array(dtype=wp.vec3), dx: wp.array(dtype=wp.vec3),
                  cnt: wp.array(dtype=float), relax: float):
            i = wp.tid()
            if cnt[i] > 0.0:
                q[i] = q[i] + dx[i] * (relax / cnt[i])
                dx[i] = wp.vec3(0.0, 0.0, 0.0)
                cnt[i] = 0.0

        _KERNELS.update(edges=edges, apply=apply)
    return wp
