"""Consistency checks of a GCD sample's mesh against its spec (used by ``gcdts validate``).

Measured on the 5 real GCD samples: boundary vertices lie ≤ 1e-4 cm from the spec curves,
stitched vertex pairs meet the t-pairing rule to ≤ 1e-6, UV-recovered 2D coordinates match
``R_Pᵀ(v − t_P)`` to ≤ 1e-5 cm. The tolerances below leave room for other meshers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gcdts.errors import SampleError
from gcdts.gcd.sample import GcdSample
from gcdts.pattern import Issue, pattern_edges, project_to_polyline

BOUNDARY_TOL_CM = 0.05
T_PAIRING_TOL = 0.01
POLYLINE_CM = 0.05            # spec curves sampled this finely for the boundary distances


@dataclass
class SampleCheck:
    boundary_max_cm: float
    t_pairing_max: float
    uv_residual_cm: float
    edge_params: dict = field(repr=False, default_factory=dict)   # (panel, edge) → (orig ids, s)
    issues: list[Issue] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"boundary_max_cm": self.boundary_max_cm, "t_pairing_max": self.t_pairing_max,
                "uv_residual_cm": self.uv_residual_cm}


def check_sample(sample: GcdSample, spacing_cm: float = POLYLINE_CM,
                 boundary_tol_cm: float = BOUNDARY_TOL_CM) -> SampleCheck:
    """Distances of every boundary vertex to its spec edge (the spec's curves as polylines of
    ``spacing_cm``), and the stitch t-pairing error."""
    chains = sample.edge_chains()
    batch, rows = pattern_edges(sample.pattern)
    lines = batch.polyline(spacing_cm)
    row_of = {r: i for i, r in enumerate(rows)}
    issues: list[Issue] = []
    params = {}
    worst_d = 0.0
    for key, chain in chains.items():
        d, s = project_to_polyline(sample.uv2d[chain.vertices], lines[row_of[key]])
        params[key] = (sample.orig_id[chain.vertices], s)
        worst_d = max(worst_d, float(d.max()))
        if d.max() > boundary_tol_cm:
            issues.append(Issue("error", f"panels.{key[0]}.edges[{key[1]}]",
                                f"mesh boundary is {d.max():.3g} cm from the spec curve "
                                f"(tolerance {boundary_tol_cm} cm)"))
    worst_t = 0.0
    for k, st in enumerate(sample.pattern.stitches):
        ida, sa = params[(st.a.panel, st.a.edge)]
        idb, sb = params[(st.b.panel, st.b.edge)]
        common, ia, ib = np.intersect1d(ida, idb, return_indices=True)
        if len(common) == 0:
            issues.append(Issue("error", f"stitches[{k}]", "the two stitched edges share no mesh vertex"))
            continue
        err = float(np.max(np.abs(sa[ia] - st.partner_t(sb[ib]))))
        worst_t = max(worst_t, err)
        if err > T_PAIRING_TOL:
            issues.append(Issue("error", f"stitches[{k}]",
                                f"stitched vertices break the t-pairing rule by {err:.3g}"))
    return SampleCheck(worst_d, worst_t, sample.uv_residual, params, issues)


# What ``gcdts annotate`` checks before annotating a GCD folder: a guard against a box mesh that
# is not its spec's (a 14 cm mismatch from an edited spec was annotated silently before), on a
# polyline 10× coarser than validate's (the cost grows with boundary vertices × polyline points).
# Measured on the 5 GCD samples (2026-12-17, load average 6, nice 19): 0.07-1.8 s a sample at
# 0.05 cm, 0.02-0.17 s at 0.5 cm, which finds them within 0.004 cm (1e-4 cm at 0.05 cm); a
# 0.5 cm polyline's chord error stays under 0.5 cm for curve radii above 0.07 cm.
GUARD_SPACING_CM = 0.5
GUARD_TOL_CM = 0.5


def require_consistent(sample: GcdSample, spacing_cm: float = POLYLINE_CM,
                       boundary_tol_cm: float = BOUNDARY_TOL_CM) -> SampleCheck:
    """:func:`check_sample`, raising :class:`SampleError` on its first error. The issue is a
    location in the spec (``panels.<name>.edges[k]``, ``stitches[k]``) where the spec and the
    box mesh disagree, so the error names the spec file."""
    check = check_sample(sample, spacing_cm, boundary_tol_cm)
    errors = [i for i in check.issues if i.severity == "error"]
    if errors:
        box = f"{sample.pattern.name}_boxmesh.ply"
        raise SampleError(f"{errors[0].message} ({box} does not match this spec)",
                          file=sample.pattern.source or sample.folder,
                          location=errors[0].location, sample=sample.name)
    return check
