"""Geometric and topological checks of a loaded pattern.

Structural problems (bad JSON, missing keys, unknown curvature type, NaN, indices out of range,
stitches naming missing panels/edges) are raised while loading (:mod:`gcdts.pattern.spec`);
this module checks what a well-formed file can still get wrong.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcdts.pattern.curves import panel_areas, panel_outline, pattern_edges

# Samples per edge for the self-crossing test: the area test's density; a crossing between two
# curves that this polyline misses is shallower than the curve's sampling error.
CROSSING_SAMPLES = 20
CROSSING_MESSAGE = "panel outline crosses itself"

ZERO_LENGTH_CM = 1e-6
ZERO_AREA_CM2 = 1e-6


@dataclass(frozen=True)
class Issue:
    severity: str   # "error" | "warning"
    location: str
    message: str

    def __str__(self) -> str:
        return f"{self.location}: {self.message}"


def check_pattern(pattern) -> list[Issue]:
    issues: list[Issue] = []
    bad_panels = set()
    for name, panel in pattern.panels.items():
        where = f"panels.{name}"
        edges = panel.edges
        v = panel.vertices
        chords = np.linalg.norm(v[[e.end for e in edges]] - v[[e.start for e in edges]], axis=1)
        for k, edge in enumerate(edges):
            nxt = edges[(k + 1) % len(edges)]
            if edge.end != nxt.start:
                bad_panels.add(name)
                issues.append(Issue("error", f"{where}.edges[{k}]",
                                    f"edge loop does not close: edge {k} ends at vertex {edge.end} but "
                                    f"edge {(k + 1) % len(edges)} starts at vertex {nxt.start}"))
            if chords[k] < ZERO_LENGTH_CM:
                bad_panels.add(name)
                issues.append(Issue("error", f"{where}.edges[{k}]",
                                    f"zero-length edge (vertices {edge.start} and {edge.end} coincide)"))
            elif edge.kind == "circle" and edge.params[0] < chords[k] / 2.0 * (1 - 1e-9):
                issues.append(Issue("warning", f"{where}.edges[{k}]",
                                    f"circle radius {edge.params[0]:.4g} cm is smaller than half the "
                                    f"chord ({chords[k] / 2:.4g} cm); corrected to a half circle (SVG rule)"))
    if len(bad_panels) < len(pattern.panels):
        batch, rows = pattern_edges(pattern)
        for name, area in panel_areas(batch, rows).items():
            if name not in bad_panels and abs(area) < ZERO_AREA_CM2:
                issues.append(Issue("error", f"panels.{name}", "panel has zero area"))
                bad_panels.add(name)
        for name, panel in pattern.panels.items():
            if name in bad_panels:
                continue
            n = segment_crossings(panel_outline(panel, CROSSING_SAMPLES))
            if n:
                # A warning: 3 of GarmentCodeData's own specs cross by ~4 mm at a dart-like cut
                # of the skirt front, and real data must load. Exporters of new patterns
                # (reweaver's) refuse it: CROSSING_MESSAGE marks the issue.
                issues.append(Issue("warning", f"panels.{name}",
                                    f"{CROSSING_MESSAGE} ({n} crossing segment pairs at "
                                    f"{CROSSING_SAMPLES} samples per edge): it may not "
                                    "triangulate"))
    used: dict[tuple[str, int], int] = {}
    for k, stitch in enumerate(pattern.stitches):
        for side in stitch.sides:
            key = (side.panel, side.edge)
            if key in used:
                other = used[key]
                what = "twice in one stitch" if other == k else f"by stitches {other} and {k}"
                issues.append(Issue("error", f"stitches[{k}]",
                                    f"edge {side.edge} of panel {side.panel!r} is used {what}"))
            else:
                used[key] = k
    return issues


def segment_crossings(polygon: np.ndarray, tol: float = 1e-9) -> int:
    """Number of properly crossing pairs of non-adjacent segments of a closed polygon [M, 2]
    (touching at a point is not a crossing).

    Candidate pairs are those whose bounding boxes overlap (segments sorted by their left end,
    each paired with the ones starting before its right end), then the orientation test: about
    O(M log M + M·k) for k overlapping neighbours instead of all M²/2 pairs."""
    p = np.asarray(polygon, float)
    m = len(p)
    if m < 4:
        return 0
    a, b = p, np.roll(p, -1, axis=0)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    order = np.argsort(lo[:, 0], kind="stable")
    xs = lo[order, 0]
    upto = np.searchsorted(xs, hi[order, 0], side="right")        # sorted j < upto[i] overlap in x
    count = np.maximum(upto - np.arange(m) - 1, 0)
    if not count.any():
        return 0
    si = np.repeat(np.arange(m), count)
    sj = si + 1 + (np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count))
    i, j = order[si], order[sj]
    yes = (lo[i, 1] <= hi[j, 1]) & (lo[j, 1] <= hi[i, 1])
    d = np.abs(i - j)
    yes &= (d > 1) & (d < m - 1)                                   # neighbours share a vertex
    i, j = i[yes], j[yes]

    def orient(p1, p2, q):
        return (p2[..., 0] - p1[..., 0]) * (q[..., 1] - p1[..., 1]) - \
               (p2[..., 1] - p1[..., 1]) * (q[..., 0] - p1[..., 0])

    cross = (orient(a[i], b[i], a[j]) * orient(a[i], b[i], b[j]) < -tol) & \
            (orient(a[j], b[j], a[i]) * orient(a[j], b[j], b[i]) < -tol)
    return int(cross.sum())
