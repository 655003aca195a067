"""Coarse → fine drape transfer through the panels (gcdts.drape.transfer), on real GCD patterns."""

from __future__ import annotations

import numpy as np

from gcdts.drape.boxmesh import build_box_mesh
from gcdts.drape.transfer import locate, transfer_positions
from gcdts.gcd import read_sample


def test_locate_finds_containing_triangles_and_clamps_outside_points():
    pts = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], float)
    tris = np.array([[0, 1, 2], [1, 3, 2]])
    q = np.array([[0.2, 0.2], [0.8, 0.9], [1.5, 0.5]])
    tri, w = locate(q, pts, tris)
    assert tri.tolist()[:2] == [0, 1]
    assert np.allclose(w.sum(axis=1), 1.0) and (w >= 0).all()
    assert np.allclose(w[0] @ pts[tris[0]], q[0]) and np.allclose(w[1] @ pts[tris[1]], q[1])
    # outside: the nearest point of the least-outside triangle (on the x = 1 edge)
    assert np.isclose((w[2] @ pts[tris[tri[2]]])[0], 1.0)


def test_box_mesh_placement_carries_over_exactly_away_from_seams(gcd_sample_dirs):
    """The placed box mesh is each panel's 2D shape moved rigidly into 3D, except where stitches
    were merged: carried from a 3 cm mesh to the 1 cm mesh, every fine vertex inside a coarse
    triangle without stitch vertices lands where the fine box mesh has it, and every fine vertex
    lands within a few cm (seam strips: the merged coarse seam pulls the strip)."""
    for d in gcd_sample_dirs[:3]:
        pattern = read_sample(d).pattern
        fine = build_box_mesh(pattern, 1.0)
        coarse = build_box_mesh(pattern, 3.0)
        got = transfer_positions(coarse, coarse.vertices, fine)
        assert got.shape == (fine.n_orig, 3)
        want = fine.welded_vertices
        err = np.linalg.norm(got - want, axis=1)
        # which coarse triangle each fine non-stitch vertex fell in
        first = fine.first_copy
        clean = np.zeros(fine.n_orig, bool)
        edge = np.zeros(fine.n_orig, bool)
        face_panel = coarse.vertex_panel[coarse.faces[:, 0]]
        for p in range(len(fine.panel_names)):
            cf = coarse.faces[face_panel == p]
            o = np.arange(fine.n_stitch_vertices, fine.n_orig)
            o = o[fine.vertex_panel[first[o]] == p]
            tri, w = locate(fine.uv2d[first[o]], coarse.uv2d, cf)
            no_stitch = (coarse.orig_id[cf[tri]] >= coarse.n_stitch_vertices).all(axis=1)
            back = np.einsum("mk,mkc->mc", w, coarse.uv2d[cf[tri]])
            inside = np.linalg.norm(back - fine.uv2d[first[o]], axis=1) < 1e-6
            clean[o[no_stitch & inside]] = True
            edge[o[no_stitch & ~inside]] = True
        assert clean.mean() > 0.5, d.name
        assert err[clean].max() < 1e-3, (d.name, err[clean].max())
        assert np.percentile(err, 50) < 1e-3
        # outside the coarse polygon's chords (curved free edges): within the chord's sagitta
        if edge.any():
            assert err[edge].max() < 0.3, (d.name, err[edge].max())
