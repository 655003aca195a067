"""The numpy z-buffer rasterizer against geometry we can compute by hand."""

from __future__ import annotations

import numpy as np

from gcdts.geometry import intrinsics_from_fov, look_at, pixel_index, project_points, rasterize

W, H = 64, 48
K = np.array([[50.0, 0.0, 32.0], [0.0, 50.0, 24.0], [0.0, 0.0, 1.0]])
R0, T0 = np.eye(3), np.zeros(3)


def _quad(x0, x1, y0, y1, z):
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def test_pixel_centres_decide_coverage():
    # A quad over u ∈ [9.5, 19.5), v ∈ [4.5, 14.5): integer pixel centres 10..19 × 5..14
    # (camera units: (u − c)/f · z).
    z = 2.0
    v, f = _quad((9.6 - 32) / 50 * z, (19.4 - 32) / 50 * z, (4.6 - 24) / 50 * z, (14.4 - 24) / 50 * z, z)
    depth, fid = rasterize(v, f, K, R0, T0, W, H)
    hit = np.isfinite(depth)
    rows, cols = np.nonzero(hit)
    assert (cols.min(), cols.max(), rows.min(), rows.max()) == (10, 19, 5, 14)
    assert hit.sum() == 100
    assert np.allclose(depth[hit], z)
    assert set(np.unique(fid[hit])) <= {0, 1} and np.all(fid[~hit] == -1)
    assert depth.dtype == np.float32 and fid.dtype == np.int32


def test_nearest_surface_wins_and_background_is_inf():
    v1, f1 = _quad(-1, 1, -1, 1, 3.0)
    v2, f2 = _quad(-0.2, 0.2, -0.2, 0.2, 2.0)
    v = np.concatenate([v1, v2])
    f = np.concatenate([f1, f2 + 4])
    depth, fid = rasterize(v, f, K, R0, T0, W, H)
    assert np.isclose(depth[24, 32], 2.0) and fid[24, 32] in (2, 3)
    assert np.isclose(depth[20, 20], 3.0) and fid[20, 20] in (0, 1)
    assert np.isinf(depth[2, 2]) and fid[2, 2] == -1
    # same faces in the other order: same picture
    depth2, _ = rasterize(v, np.concatenate([f2 + 4, f1]), K, R0, T0, W, H)
    assert np.array_equal(depth, depth2)
    empty, fid_e = rasterize(v1 - [0, 0, 10.0], f1, K, R0, T0, W, H)   # behind the camera
    assert np.isinf(empty).all() and np.all(fid_e == -1)


def test_depth_is_perspective_correct_on_a_tilted_plane():
    # Plane z = 2 + 0.5·x seen through every pixel: depth must be the ray/plane intersection.
    v = np.array([[-3, -3, 0.5], [3, -3, 3.5], [3, 3, 3.5], [-3, 3, 0.5]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    depth, _ = rasterize(v, f, K, R0, T0, W, H)
    jj, ii = np.mgrid[0:H, 0:W]
    dx = (ii - 32) / 50.0                     # ray direction x/z at each pixel centre
    want = 2.0 / (1.0 - 0.5 * dx)             # z = 2 + 0.5·(dx·z)
    hit = np.isfinite(depth)
    assert hit.mean() > 0.9
    assert np.abs(depth[hit] - want[hit]).max() < 1e-5


def test_projected_centroids_find_their_own_faces():
    rng = np.random.default_rng(0)
    # A bumpy sphere of large faces seen by a look-at camera: the pixel under each front face's
    # centroid shows that face (up to the offset of the pixel centre on thin faces),
    # at the centroid's depth; back faces never show.
    n = 10
    th, ph = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, 2 * n, endpoint=False),
                         indexing="ij")
    r = 0.5 + 0.02 * rng.random(th.shape)
    v = np.stack([r * np.sin(th) * np.cos(ph), r * np.cos(th), r * np.sin(th) * np.sin(ph)],
                 -1).reshape(-1, 3)
    idx = np.arange(n * 2 * n).reshape(n, 2 * n)
    a, b = idx[:-1], np.roll(idx, -1, axis=1)[:-1]
    c, d = idx[1:], np.roll(idx, -1, axis=1)[1:]
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                            np.stack([a, d, c], -1).reshape(-1, 3)])
    Kc = intrinsics_from_fov(200, 200, 30.0)
    R, t = look_at([0, 0.3, 3.0], [0, 0, 0])
    depth, fid = rasterize(v, faces, Kc, R, t, 200, 200)
    cent = v[faces].mean(axis=1)
    px, z = project_points(cent, Kc, R, t)
    normal = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    eye = -R.T @ t
    view = cent - eye
    cos = -np.einsum("ij,ij->i", normal, view) / (np.linalg.norm(normal, axis=1)
                                                  * np.linalg.norm(view, axis=1) + 1e-12)
    pp, _ = project_points(v[faces], Kc, R, t)
    e1, e2 = pp[:, 1] - pp[:, 0], pp[:, 2] - pp[:, 0]
    big = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) / 2 > 20.0   # not the pole slivers
    for sel, want in ((np.flatnonzero(big & (cos > 0.3)), True),
                      (np.flatnonzero(big & (cos < -0.3)), False)):
        assert len(sel) > 30
        cols, rows, _ = pixel_index(px[sel], 200, 200)      # the one pixel rule
        own = fid[rows, cols] == sel
        if want:
            assert own.mean() > 0.95
            assert np.all(np.abs(depth[rows, cols] - z[sel]) < 0.02)
        else:
            assert not own.any()
