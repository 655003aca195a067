"""Panel outlines built in absolute 2D coordinates (cm), converted to GarmentCode edges last.

An :class:`Outline` is a closed loop of corners; segment ``i`` runs from corner ``i`` to corner
``i + 1``. Curves are given by absolute control points (Béziers) or by radius and side (circle
arcs), so mirroring or reversing a loop is plain geometry; :meth:`Outline.to_panel` writes the
relative control points of GCD_FORMAT §1.2. Segments can carry a name (to find their edge index
after mirroring or splitting) and a GarmentCode edge label.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from gcdts.pattern import Edge, Panel
from gcdts.pattern.curves import edge_batch, KIND_CODE
from gcdts.pattern.validate import segment_crossings


@dataclass
class Seg:
    """One edge. ``ctrl``: absolute control points ([P] quadratic, [P1, P2] cubic); circle:
    ``radius`` and ``bulge_right`` (the arc bulges to the right of start→end, i.e. SVG
    sweep = 1 in the y-up frame) and ``large``."""

    kind: str = "straight"
    ctrl: list = field(default_factory=list)
    radius: float = 0.0
    bulge_right: bool = False
    large: bool = False
    name: str | None = None
    label: str | None = None

    def transformed(self, f, mirror: bool) -> "Seg":
        s = replace(self, ctrl=[f(np.asarray(c, float)) for c in self.ctrl])
        if mirror:
            s.bulge_right = not s.bulge_right
        return s

    def reversed(self) -> "Seg":
        return replace(self, ctrl=list(reversed(self.ctrl)), bulge_right=not self.bulge_right)


def line(name=None, label=None) -> Seg:
    return Seg("straight", name=name, label=label)


def quad(p, name=None, label=None) -> Seg:
    return Seg("quadratic", [np.asarray(p, float)], name=name, label=label)


def cubic(p1, p2, name=None, label=None) -> Seg:
    return Seg("cubic", [np.asarray(p1, float), np.asarray(p2, float)], name=name, label=label)


def arc(radius, bulge_right, large=False, name=None, label=None) -> Seg:
    return Seg("circle", radius=float(radius), bulge_right=bool(bulge_right), large=bool(large),
               name=name, label=label)


def relative(s: np.ndarray, e: np.ndarray, p: np.ndarray) -> list[float]:
    """Absolute control point ``p`` of edge s→e → GarmentCode's relative (c0, c1)."""
    ev = e - s
    l2 = float(ev @ ev)
    d = p - s
    return [float(d @ ev) / l2, float(d @ np.array([-ev[1], ev[0]])) / l2]


def absolute(s, e, c) -> np.ndarray:
    """Relative control point → absolute (inverse of :func:`relative`)."""
    s = np.asarray(s, float)
    ev = np.asarray(e, float) - s
    return s + c[0] * ev + c[1] * np.array([-ev[1], ev[0]])


class Outline:
    """A closed loop of ``points`` [N] and ``segs`` [N] (segment i: point i → point i+1)."""

    def __init__(self, points, segs):
        self.points = [np.asarray(p, float) for p in points]
        self.segs = list(segs)
        if len(self.points) != len(self.segs):
            raise ValueError("an outline needs one segment per corner")

    def copy(self) -> "Outline":
        return Outline([p.copy() for p in self.points], [replace(s) for s in self.segs])

    def __len__(self) -> int:
        return len(self.points)

    def index(self, name: str) -> int:
        for i, s in enumerate(self.segs):
            if s.name == name:
                return i
        raise KeyError(f"no edge named {name!r}")

    def names(self) -> dict[str, int]:
        return {s.name: i for i, s in enumerate(self.segs) if s.name}

    def endpoints(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        return self.points[i], self.points[(i + 1) % len(self.points)]

    def mirrored(self, axis: int = 0, about: float = 0.0) -> "Outline":
        """Mirror image (x → 2·about − x) with the loop reversed, so the winding — and the
        panel's outward side — stays the same. Segment names follow their edges."""
        def f(p):
            q = np.array(p, float)
            q[axis] = 2.0 * about - q[axis]
            return q
        n = len(self.points)
        pts = [f(self.points[(-k) % n]) for k in range(n)]
        segs = [self.segs[(-k - 1) % n].transformed(f, True).reversed() for k in range(n)]
        return Outline(pts, segs)

    def reversed(self) -> "Outline":
        """The same shape traversed the other way (flips the outward side)."""
        n = len(self.points)
        pts = [self.points[(-k) % n].copy() for k in range(n)]
        segs = [self.segs[(-k - 1) % n].reversed() for k in range(n)]
        return Outline(pts, segs)

    def transformed(self, matrix=None, offset=(0.0, 0.0)) -> "Outline":
        """Apply ``p → M·p + offset`` (M a rotation or scaling; mirrors use :meth:`mirrored`)."""
        m = np.eye(2) if matrix is None else np.asarray(matrix, float)
        off = np.asarray(offset, float)

        def f(p):
            return m @ p + off
        scale = float(np.sqrt(abs(np.linalg.det(m))))
        segs = []
        for s in self.segs:
            t = s.transformed(f, False)
            t.radius = s.radius * scale
            segs.append(t)
        return Outline([f(p) for p in self.points], segs)

    def split(self, i: int, fractions, names=None) -> "Outline":
        """Split straight segment ``i`` at the given fractions (0 < f < 1, increasing) into
        pieces named ``names`` (default: the segment's name + "_k")."""
        s = self.segs[i]
        if s.kind != "straight":
            raise ValueError("only straight segments can be split")
        a, b = self.endpoints(i)
        fr = [float(f) for f in fractions]
        new_pts = [a + f * (b - a) for f in fr]
        k = len(fr) + 1
        names = names or [f"{s.name}_{j}" if s.name else None for j in range(k)]
        pieces = [replace(s, name=names[j]) for j in range(k)]
        pts = self.points[:i + 1] + new_pts + self.points[i + 1:]
        segs = self.segs[:i] + pieces + self.segs[i + 1:]
        return Outline(pts, segs)

    # ------------------------------------------------------------------ geometry
    def batch(self):
        """The outline's edges as a :class:`~gcdts.pattern.curves.EdgeBatch`."""
        n = len(self.points)
        start = np.array(self.points)
        end = np.array([self.points[(i + 1) % n] for i in range(n)])
        kind = np.array([KIND_CODE[s.kind] for s in self.segs])
        c1 = np.zeros((n, 2))
        c2 = np.zeros((n, 2))
        radius = np.zeros(n)
        large = np.zeros(n, bool)
        right = np.zeros(n, bool)
        for i, s in enumerate(self.segs):
            if s.kind == "quadratic":
                c1[i] = relative(start[i], end[i], s.ctrl[0])
            elif s.kind == "cubic":
                c1[i] = relative(start[i], end[i], s.ctrl[0])
                c2[i] = relative(start[i], end[i], s.ctrl[1])
            elif s.kind == "circle":
                radius[i], large[i], right[i] = s.radius, s.large, s.bulge_right
        return edge_batch(start, end, kind, c1, c2, radius, large, right)

    def lengths(self) -> np.ndarray:
        return self.batch().lengths

    def length(self, name_or_index) -> float:
        i = self.index(name_or_index) if isinstance(name_or_index, str) else name_or_index
        return float(self.lengths()[i])

    def polygon(self, n_per_edge: int = 24) -> np.ndarray:
        """Closed outline [M, 2] sampled uniformly in arc length per edge."""
        return self.batch().sample(n_per_edge)[:, :-1].reshape(-1, 2)

    def signed_area(self) -> float:
        p = self.polygon()
        x, y = p[:, 0], p[:, 1]
        return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))

    def to_panel(self, name: str, translation=(0, 0, 0), rotation=(0, 0, 0),
                 label: str | None = None) -> Panel:
        n = len(self.points)
        edges = []
        for i, s in enumerate(self.segs):
            a, b = self.endpoints(i)
            j = (i + 1) % n
            if s.kind == "quadratic":
                params = [relative(a, b, s.ctrl[0])]
            elif s.kind == "cubic":
                params = [relative(a, b, s.ctrl[0]), relative(a, b, s.ctrl[1])]
            elif s.kind == "circle":
                params = [float(s.radius), bool(s.large), bool(s.bulge_right)]
            else:
                params = []
            edges.append(Edge(i, j, s.kind, params, s.label))
        return Panel(name, np.array(self.points, float), edges,
                     np.asarray(translation, float), np.asarray(rotation, float), label)


def self_intersections(polygon: np.ndarray, tol: float = 1e-9) -> int:
    """Number of crossing pairs of non-adjacent segments of a closed polygon [M, 2]
    (:func:`gcdts.pattern.validate.segment_crossings`, the rule ``gcdts validate`` applies)."""
    return segment_crossings(polygon, tol)


def arc_through_depth(chord: float, sagitta: float) -> tuple[float, bool]:
    """Radius (and the large-arc flag) of the circle arc over ``chord`` whose middle is
    ``sagitta`` away from the chord."""
    h = abs(float(sagitta))
    r = (chord * chord / 4.0 + h * h) / (2.0 * h)
    return r, h > chord / 2.0


def fit_length(make, target: float, lo: float, hi: float, iters: int = 60) -> float:
    """The parameter in [lo, hi] at which ``make(t)`` (an Outline-independent length
    function, increasing in t) equals ``target`` (bisection; clamps at the ends)."""
    f_lo, f_hi = make(lo), make(hi)
    if target <= f_lo:
        return lo
    if target >= f_hi:
        return hi
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if make(mid) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def seg_length(a, b, seg: Seg) -> float:
    """Length of one segment from ``a`` to ``b``."""
    o = Outline([a, b], [seg, line()])
    return float(o.lengths()[0])
