"""Body–cloth and cloth–cloth crossings, counted GCD's way: exact on hand-made meshes, and GCD's
own sims of the 5 reference samples stay under GCD's dataset limits; the Warp BVH count (the
default) and the k-d tree count are the same."""

from __future__ import annotations

import numpy as np
import pytest

from gcdts.drape.intersect import body_crossings, self_crossings, unique_edges, weld
from gcdts.gcd import read_sample
from gcdts.gcd.body import read_sample_body


@pytest.fixture(params=["warp", "numpy"])
def count(request):
    """(self_crossings, body_crossings) of one method."""
    m = request.param
    return (lambda *a: self_crossings(*a, method=m)), (lambda *a: body_crossings(*a, method=m))


def grid(n=10, size=10.0, z=0.0, offset=(0.0, 0.0)):
    """An n × n quad grid split into triangles, in the plane z (cm)."""
    x, y = np.meshgrid(np.linspace(0, size, n + 1) + offset[0], np.linspace(0, size, n + 1) + offset[1])
    v = np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], 1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return v, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def vertical_strip(x0=5.05, length=4.0, z0=-1.0, z1=1.0, n=4):
    """A strip in the plane x = x0 spanning z0..z1: its vertical edges pierce z = 0."""
    ys = np.linspace(2.03, 2.03 + length, n + 1)
    v = np.array([[x0, y, z] for z in (z0, z1) for y in ys])
    f = []
    for i in range(n):
        a, b, c, d = i, i + 1, n + 1 + i + 1, n + 1 + i
        f += [[a, b, c], [a, c, d]]
    return v, np.array(f)


def merged(*meshes):
    vs, fs, off = [], [], 0
    for v, f in meshes:
        vs.append(v)
        fs.append(f + off)
        off += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def test_a_flat_sheet_does_not_cross_itself_or_a_body_beside_it(count):
    self_crossings, body_crossings = count
    v, f = grid()
    assert self_crossings(v, f) == 0
    bv, bf = grid(z=0.5)                          # a parallel sheet 5 mm away: no crossing
    assert body_crossings(v, f, bv, bf) == 0


def test_a_strip_through_a_sheet_counts_each_piercing_edge(count):
    self_crossings, body_crossings = count
    sheet = grid()
    strip = vertical_strip()                      # 5 vertical edges + 4 diagonals pierce z = 0
    v, f = merged(sheet, strip)
    e = unique_edges(strip[1])
    z = strip[0][e][:, :, 2]
    piercing = int(np.sum(np.sign(z[:, 0]) != np.sign(z[:, 1])))
    assert piercing == 9
    # and the sheet's edges that cross the strip's rectangle (x = 5.05, 2.03 < y < 6.03)
    se = unique_edges(sheet[1])
    a, b = sheet[0][se[:, 0]], sheet[0][se[:, 1]]
    t = (5.05 - a[:, 0]) / np.where(b[:, 0] != a[:, 0], b[:, 0] - a[:, 0], np.inf)
    y = a[:, 1] + t * (b[:, 1] - a[:, 1])
    through = int(np.sum((t > 0) & (t < 1) & (y > 2.03) & (y < 6.03)))
    assert through == 8
    assert self_crossings(v, f) == piercing + through      # both sheets' edges count
    # the same strip as cloth against the sheet as body: the body count is cloth edges
    assert body_crossings(strip[0], strip[1], *sheet) == piercing
    # lifted clear of the sheet: nothing
    lifted = strip[0] + [0, 0, 1.5]
    assert body_crossings(lifted, strip[1], *sheet) == 0


def test_touching_and_shared_vertices_do_not_count(count):
    self_crossings, body_crossings = count
    v, f = grid()
    strip_v, strip_f = vertical_strip(z0=0.0, z1=1.0)     # standing on the sheet, not through it
    assert body_crossings(strip_v, strip_f, v, f) == 0
    # a second panel sewn to the first along x = 10 (copies welded by orig_id), folded up
    w, g = grid(offset=(10.0, 0.0))
    w = w.copy()
    w[:, 2] = (w[:, 0] - 10.0) * 0.5
    mv, mf = merged((v, f), (w, g))
    n = 11
    orig = np.arange(len(mv))
    left_edge = np.arange(n) * n + 0                       # second panel's x = 10 column
    right_col = np.arange(n) * n + n - 1                   # first panel's x = 10 column
    orig[len(v) + left_edge] = right_col
    wv, wf = weld(mv, mf, orig)
    assert len(wv) == len(mv) - n
    assert self_crossings(wv, wf) == 0


def test_a_fold_pushed_through_the_sheet_is_counted(count):
    self_crossings, body_crossings = count
    v, f = grid(n=10)
    # push a band of the sheet down through a second copy of the sheet
    band = (v[:, 0] > 3.5) & (v[:, 0] < 6.5)
    v2 = v.copy()
    v2[band, 2] = -2.0
    v3, f3 = merged((v2, f), grid(n=10, z=-1.0, offset=(0.013, 0.017)))
    assert self_crossings(v3, f3) > 0
    assert self_crossings(*merged((v, f), grid(n=10, z=-1.0))) == 0


def test_gcd_own_sims_stay_under_gcd_limits(gcd_sample_dirs, garmentcode_assets):
    """GCD accepted these sims with ≤ 35 body and ≤ 300 self intersections (DRAPING.md): our
    counts of the same definitions agree."""
    counts = {}
    for d in gcd_sample_dirs:
        s = read_sample(d)
        body, _ = read_sample_body(d, s.measurements, [garmentcode_assets / "bodies"])
        v, f = weld(s.sim_vertices, s.faces, s.orig_id)
        counts[d.name] = (body_crossings(v, f, body.vertices, body.faces), self_crossings(v, f))
    assert all(b <= 35 and sc <= 300 for b, sc in counts.values()), counts
    assert sum(sc for _, sc in counts.values()) > 0       # not vacuous: the pants fold over itself


def crumpled(seed=0, n=40):
    """A sheet crumpled by random bumps much taller than its spacing: folds through folds."""
    v, f = grid(n=n, size=20.0)
    rng = np.random.default_rng(seed)
    for _ in range(12):
        c, r, h = rng.uniform(0, 20, 2), rng.uniform(1.0, 4.0), rng.uniform(-6.0, 6.0)
        d = np.linalg.norm(v[:, :2] - c, axis=1)
        v[:, 2] += h * np.exp(-(d / r) ** 2)
        v[:, 0] += 0.8 * h * np.exp(-(d / r) ** 2) * np.sign(v[:, 0] - c[0])
    return v, f


def test_warp_and_numpy_counts_agree_on_crumpled_sheets_and_gcd_sims(gcd_sample_dirs,
                                                                     garmentcode_assets):
    for seed in range(3):
        v, f = crumpled(seed)
        numpy_self = self_crossings(v, f, method="numpy")
        assert numpy_self > 100                      # not vacuous: thousands of fold crossings
        assert self_crossings(v, f, method="warp") == numpy_self
        body = grid(n=25, size=20.0, z=0.5)          # a sheet through the crumples as the body
        numpy_body = body_crossings(v, f, *body, method="numpy")
        assert numpy_body > 10
        assert body_crossings(v, f, *body, method="warp") == numpy_body
    for d in gcd_sample_dirs:
        s = read_sample(d)
        body, _ = read_sample_body(d, s.measurements, [garmentcode_assets / "bodies"])
        v, f = weld(s.sim_vertices, s.faces, s.orig_id)
        for fn, args in ((self_crossings, (v, f)), (body_crossings, (v, f, body.vertices, body.faces))):
            assert fn(*args, method="warp") == fn(*args, method="numpy"), (d.name, fn.__name__)
    with pytest.raises(ValueError, match="crossing-count method"):
        self_crossings(v, f, method="kdtree")
