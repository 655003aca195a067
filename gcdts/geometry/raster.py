"""A z-buffer triangle rasterizer in numpy: depth and face-id maps seen by a pinhole camera.

For tests and QA (a reference the renderer's depth maps can be checked against, and the
visibility ground truth of fake rendered samples); not a renderer. Conventions as in
:mod:`gcdts.geometry.camera`: OpenCV camera, world→camera ``x_cam = R·X + t``, pixel (i, j) is
covered by a triangle when its centre (i, j) (integer pixel centres) is inside the projected
triangle (edges included), depth is the camera-space z of the surface at that centre (perspective-correct).
Triangles with a corner at z ≤ ``near`` are dropped (no clipping): keep the scene in front of the
camera.
"""

from __future__ import annotations

import numpy as np

from gcdts.geometry.camera import project_points

_CHUNK = 2_000_000     # candidate pixels per batch (memory ≈ 100 bytes each)


def rasterize(vertices: np.ndarray, faces: np.ndarray, K: np.ndarray, R: np.ndarray,
              t: np.ndarray, width: int, height: int, near: float = 1e-3):
    """Render ``faces`` [F, 3] of ``vertices`` [N, 3] (world units, e.g. metres).

    Returns ``depth`` [height, width] float32 (camera z, +inf where nothing is hit) and
    ``face_id`` [height, width] int32 (index into ``faces``, −1 for background). Among triangles
    covering a pixel the nearest wins (ties: the lowest face index).
    """
    faces = np.asarray(faces, np.int64)
    px, z = project_points(vertices, K, R, t)
    u, v = px[:, 0], px[:, 1]
    depth = np.full(width * height, np.inf)
    face_id = np.full(width * height, -1, np.int64)
    zf = z[faces]
    ok = np.all(zf > near, axis=1)
    fu, fv = u[faces], v[faces]
    # Pixel index range whose centres can fall inside each triangle's bounding box.
    x0 = np.maximum(np.ceil(fu.min(axis=1)), 0)
    x1 = np.minimum(np.floor(fu.max(axis=1)), width - 1)
    y0 = np.maximum(np.ceil(fv.min(axis=1)), 0)
    y1 = np.minimum(np.floor(fv.max(axis=1)), height - 1)
    area2 = ((fu[:, 1] - fu[:, 0]) * (fv[:, 2] - fv[:, 0])
             - (fu[:, 2] - fu[:, 0]) * (fv[:, 1] - fv[:, 0]))
    ok &= (x1 >= x0) & (y1 >= y0) & (np.abs(area2) > 1e-12)
    ok &= np.isfinite(x0) & np.isfinite(x1) & np.isfinite(y0) & np.isfinite(y1)
    idx = np.flatnonzero(ok)
    nx = (x1[idx] - x0[idx] + 1).astype(np.int64)
    ny = (y1[idx] - y0[idx] + 1).astype(np.int64)
    count = nx * ny
    cum = np.cumsum(count)
    start = 0
    while start < len(idx):
        base = cum[start - 1] if start else 0
        stop = max(int(np.searchsorted(cum, base + _CHUNK, side="right")), start + 1)
        sel = slice(start, stop)
        _raster_chunk(idx[sel], nx[sel], count[sel], x0, y0, fu, fv, zf, area2, width,
                      depth, face_id)
        start = stop
    return (depth.reshape(height, width).astype(np.float32),
            face_id.reshape(height, width).astype(np.int32))


def _raster_chunk(fids, nx, count, x0, y0, fu, fv, zf, area2, width, depth, face_id):
    f = np.repeat(fids, count)
    first = np.repeat(np.cumsum(count) - count, count)
    k = np.arange(len(f)) - first                       # candidate number within its face
    nxr = np.repeat(nx, count)
    ix = x0[f].astype(np.int64) + k % nxr
    iy = y0[f].astype(np.int64) + k // nxr
    px = ix.astype(np.float64)
    py = iy.astype(np.float64)
    a, b, c = (fu[f, 0], fv[f, 0]), (fu[f, 1], fv[f, 1]), (fu[f, 2], fv[f, 2])
    inv = 1.0 / area2[f]
    w0 = ((b[0] - px) * (c[1] - py) - (c[0] - px) * (b[1] - py)) * inv
    w1 = ((c[0] - px) * (a[1] - py) - (a[0] - px) * (c[1] - py)) * inv
    w2 = 1.0 - w0 - w1
    eps = -1e-9
    inside = (w0 >= eps) & (w1 >= eps) & (w2 >= eps)
    if not inside.any():
        return
    f, ix, iy = f[inside], ix[inside], iy[inside]
    w0, w1, w2 = w0[inside], w1[inside], w2[inside]
    zz = 1.0 / (w0 / zf[f, 0] + w1 / zf[f, 1] + w2 / zf[f, 2])   # perspective-correct depth
    pix = iy * width + ix
    order = np.lexsort((f, zz, pix))                    # per pixel: nearest, then lowest face
    pix, zz, f = pix[order], zz[order], f[order]
    head = np.ones(len(pix), bool)
    head[1:] = pix[1:] != pix[:-1]
    pix, zz, f = pix[head], zz[head], f[head]
    closer = (zz < depth[pix]) | ((zz == depth[pix]) & (f < face_id[pix]))
    depth[pix[closer]] = zz[closer]
    face_id[pix[closer]] = f[closer]
