"""Staged sewing: rest shapes morph from the stretched box-mesh triangles to the flat panels."""

from __future__ import annotations

import numpy as np
import pytest

from gcdts.drape.sewing import RestMorph


def _edge_lengths_of_rest(inv_rest: np.ndarray) -> np.ndarray:
    """[F, 3] edge lengths of the rest triangles whose inverse edge matrices are given."""
    d = np.linalg.inv(inv_rest)                           # columns e1, e2
    e1, e2 = d[:, :, 0], d[:, :, 1]
    return np.stack([np.linalg.norm(e1, axis=1), np.linalg.norm(e2, axis=1),
                     np.linalg.norm(e2 - e1, axis=1)], axis=1)


def _lengths_3d(x, faces):
    a, b, c = x[faces[:, 0]], x[faces[:, 1]], x[faces[:, 2]]
    return np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - a, axis=1),
                     np.linalg.norm(c - b, axis=1)], axis=1)


@pytest.fixture
def strip():
    """Four triangles of a 2D strip; in 3D the first two are stretched 1.5x along u (a seam
    strip pulled across the body), the last two are at their panel shape and rotated."""
    uv = np.array([[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]], float)
    faces = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return uv, faces, q


def test_morph_ends_at_the_panel_shape_and_starts_at_the_box_shape(strip):
    uv, faces, q = strip
    start = np.c_[uv, np.zeros(len(uv))]
    start[:, 0] *= 1.5                                     # everything stretched 1.5x along u
    start = start @ q.T                                    # placed anywhere in 3D
    m = RestMorph(start, faces, uv, faces)
    np.testing.assert_allclose(m.inverse_rest(1.0), np.linalg.inv(m.d_panel), atol=1e-12)
    # at t = 0 every rest edge has its box-mesh (3D) length: no force at the start
    np.testing.assert_allclose(_edge_lengths_of_rest(m.inverse_rest(0.0)),
                               _lengths_3d(start, faces), rtol=1e-9)
    np.testing.assert_allclose(m.stretch, 1.5, rtol=1e-9)
    # in between, the rest u-length goes linearly from 1.5 to 1 (unit panel edges along u)
    mid = _edge_lengths_of_rest(m.inverse_rest(0.5))
    np.testing.assert_allclose(mid[[0, 2], 0], 1.25, rtol=1e-9)   # faces whose e1 is along u
    assert np.all(np.diff([_edge_lengths_of_rest(m.inverse_rest(t)).sum() for t in
                           np.linspace(0, 1, 5)]) < 0)


def test_compressed_triangles_start_at_their_panel_shape(strip):
    """A gathered seam compresses triangles in the box mesh: the stretch is clamped at 1, so no
    rest shape is ever smaller than the panel (the solver's constant system matrix, built from
    the panel shapes, stays an upper bound)."""
    uv, faces, q = strip
    start = np.c_[uv, np.zeros(len(uv))]
    start[:, 0] *= 0.6
    m = RestMorph(start @ q.T, faces, uv, faces)
    np.testing.assert_allclose(m.stretch, 1.0, atol=1e-9)
    for t in (0.0, 0.3, 1.0):
        np.testing.assert_allclose(_edge_lengths_of_rest(m.inverse_rest(t)),
                                   _edge_lengths_of_rest(np.linalg.inv(m.d_panel)), rtol=1e-9)


def test_unchanged_triangles_keep_their_shape_throughout(strip):
    uv, faces, q = strip
    start = (np.c_[uv, np.zeros(len(uv))] @ q.T) + [3.0, -2.0, 1.0]
    m = RestMorph(start, faces, uv, faces)
    for t in (0.0, 0.5, 1.0):
        np.testing.assert_allclose(m.inverse_rest(t), np.linalg.inv(m.d_panel), atol=1e-9)
