"""Strain limiting (gcdts.drape.strain) on real GCD patterns: flat panels are left exactly as they
are, a stretched garment is brought back into the band, pinned vertices stay put, and seams
between panels are constrained from both sides."""

from __future__ import annotations

import numpy as np
import pytest

from gcdts.drape.boxmesh import build_box_mesh
from gcdts.drape.pipeline import rest_coordinates
from gcdts.drape.strain import StrainLimiter
from gcdts.gcd import read_sample


@pytest.fixture(scope="module")
def box(gcd_sample_dirs):
    return build_box_mesh(read_sample(gcd_sample_dirs[0]).pattern, 1.0)


def _f32(x):
    """Positions as the simulation holds them (float32): unmoved vertices compare exactly."""
    return np.asarray(x, np.float32).astype(np.float64)


def _ratios(lim, x):
    ln = np.linalg.norm(x[lim.edges[:, 1]] - x[lim.edges[:, 0]], axis=1)
    return ln / (0.5 * (lim.lo + lim.hi))


def test_flat_panels_are_left_exactly_as_they_are(box):
    """Every panel laid flat at its rest shape is inside the band: no constraint acts."""
    uv = rest_coordinates(box)
    lim = StrainLimiter(box.faces, uv, box.faces, 0.05)
    flat = _f32(np.c_[uv, np.zeros(len(uv))])
    assert lim.violation(flat) == 0.0
    assert np.array_equal(lim.project(flat, 20), flat)


def test_local_stretch_spreads_back_into_the_band(box):
    """A bulge stretched into a flat panel (up to 24% around its middle, as contact leaves a
    sleeve at the armhole): the passes bring every edge back to within ±5% (to a hair) by
    spreading the excess into the slack cloth around it; the other panels are not touched."""
    uv = rest_coordinates(box)
    lim = StrainLimiter(box.faces, uv, box.faces, 0.05)
    flat = _f32(np.c_[uv, np.zeros(len(uv))])
    panel = box.vertex_panel == 0
    c = flat[panel][np.argmin(np.linalg.norm(flat[panel] - flat[panel].mean(axis=0), axis=1))]
    w = np.exp(-np.sum((flat - c) ** 2, axis=1) / 5.0 ** 2) * panel
    x = _f32(flat + 0.25 * (flat - c) * w[:, None])
    assert _ratios(lim, x).max() > 1.2
    y = lim.project(x, 200)
    r = _ratios(lim, y)
    assert 0.945 < r.min() and r.max() < 1.055
    assert np.array_equal(y[~panel], x[~panel])


def test_pinned_vertices_do_not_move(box):
    uv = rest_coordinates(box)
    pinned = box.labelled_vertices("lower_interface")
    if not len(pinned):
        pinned = np.arange(0, box.n_orig, 50)
    lim = StrainLimiter(box.welded_faces, uv, box.faces, 0.05, pinned=pinned)
    x = _f32(box.welded_vertices * 1.2)
    y = lim.project(x, 50)
    assert np.array_equal(y[pinned], x[pinned])
    assert not np.allclose(y, x)


def test_seams_are_limited_from_both_panels(box):
    """A welded seam edge carries one constraint per panel beside it, each with that panel's
    rest length (gathered seams: two different lengths)."""
    uv = rest_coordinates(box)
    lim = StrainLimiter(box.welded_faces, uv, box.faces, 0.05)
    pairs = np.sort(lim.edges, axis=1)
    _, counts = np.unique(pairs, axis=0, return_counts=True)
    assert counts.max() == 2                      # a seam edge: one per side
    seam_edges = (counts == 2).sum()
    assert seam_edges > 0
    # the constraints are the panel edges: as many as the PLY mesh's unique edges
    from gcdts.drape.metrics import unique_edges
    assert len(lim.edges) == len(unique_edges(box.faces))


def test_bad_arguments_are_refused(box):
    uv = rest_coordinates(box)
    with pytest.raises(ValueError, match="strain limit"):
        StrainLimiter(box.welded_faces, uv, box.faces, 1.5)
    with pytest.raises(ValueError, match="same triangles"):
        StrainLimiter(box.welded_faces[:-1], uv, box.faces, 0.05)
