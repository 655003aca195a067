"""Rendered views of a sample: cameras (``cameras.json``) and depth maps, and the projection of
3D curves into them with depth-tested visibility.

Contract (``docs/format.md``): ``cameras.json`` = ``{"views": [{"name", "K", "R", "t", "width",
"height", ...}, ...]}`` (OpenCV, world→camera ``x_cam = R·X + t``, metres, K in pixels);
``views/<name>_depth.exr`` a float32 channel "Z": camera z-depth in metres, +inf background.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcdts.annotate.errors import AnnotationError
from gcdts.geometry.camera import pixel_index, project_points
from gcdts.io.images import read_depth

DEPTH_TOL_M = 0.01     # a curve point counts as visible up to this far behind the depth map


@dataclass
class View:
    name: str
    K: np.ndarray        # [3, 3]
    R: np.ndarray        # [3, 3]
    t: np.ndarray        # [3]
    width: int
    height: int
    depth: np.ndarray    # [height, width] float32, metres, inf background


def has_views(folder: str | Path) -> bool:
    return (Path(folder) / "cameras.json").is_file()


def view_files(folder: str | Path) -> dict[str, Path]:
    """Input files of the projection step: cameras.json and each view's depth map."""
    folder = Path(folder)
    cams = _read_cameras(folder / "cameras.json")
    files = {"cameras": folder / "cameras.json"}
    for v in cams:
        files[f"depth_{v['name']}"] = folder / "views" / f"{v['name']}_depth.exr"
    return files


def _read_cameras(path: Path) -> list[dict]:
    try:
        data = json.loads(path.read_text())
        views = data["views"]
        if not isinstance(views, list) or not views:
            raise KeyError("views")
        for v in views:
            for key in ("name", "K", "R", "t", "width", "height"):
                if key not in v:
                    raise KeyError(key)
        return views
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise AnnotationError(f"invalid cameras.json ({type(exc).__name__}: {exc})",
                              file=path) from None


def read_views(folder: str | Path) -> list[View]:
    """Cameras and depth maps of a rendered sample, in ``cameras.json`` order."""
    folder = Path(folder)
    out = []
    for v in _read_cameras(folder / "cameras.json"):
        K = np.asarray(v["K"], float).reshape(3, 3)
        R = np.asarray(v["R"], float).reshape(3, 3)
        t = np.asarray(v["t"], float).reshape(3)
        w, h = int(v["width"]), int(v["height"])
        path = folder / "views" / f"{v['name']}_depth.exr"
        if not path.is_file():
            raise AnnotationError(f"missing depth map of view {v['name']!r}", file=path)
        depth = read_depth(path)
        if depth.shape != (h, w):
            raise AnnotationError(f"depth map is {depth.shape[1]}×{depth.shape[0]}, camera says "
                                  f"{w}×{h}", file=path)
        n_nan = int(np.isnan(depth).sum())
        if n_nan:
            # +inf is background; NaN is no depth at all: a corrupt view, never background
            raise AnnotationError(f"depth map has {n_nan} NaN pixels (corrupt view)", file=path)
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            raise AnnotationError(f"view {v['name']!r}: non-finite camera", file=folder / "cameras.json")
        out.append(View(str(v["name"]), K, R, t, w, h, depth))
    return out


def project_curves(points: np.ndarray, views: list[View], tol: float = DEPTH_TOL_M):
    """Project curve points [C, n, 3] (world, metres) into every view.

    Returns ``pixels`` [V, C, n, 2] (x right, y down; integer pixel centres; NaN
    behind the camera), ``depth`` [V, C, n] (camera z, metres) and ``visible`` [V, C, n] bool
    (see :func:`visible`).
    """
    n_v = len(views)
    pix = np.empty((n_v,) + points.shape[:-1] + (2,))
    dep = np.empty((n_v,) + points.shape[:-1])
    vis = np.zeros((n_v,) + points.shape[:-1], bool)
    for i, v in enumerate(views):
        px, z = project_points(points, v.K, v.R, v.t)
        pix[i], dep[i] = px, z
        vis[i] = visible(px, z, v.depth, tol)
    return pix, dep, vis


def visible(px: np.ndarray, z: np.ndarray, depth_map: np.ndarray, tol: float) -> np.ndarray:
    """Depth test of points at pixels ``px`` [..., 2] with camera depth ``z`` [...]: the point
    must be in the image, in front of the camera and at most ``tol`` behind the depth of the
    pixel that contains it (background = infinitely far, so outline points stay visible).

    Measured against exact ray casting (garment + body triangles, 1 cm) on 25 real Cycles
    renders at 518² (the 5 GCD samples and 20 built-in garments, four lighting templates;
    ``tools/bench_qa_real.py``, docs/qa.md): the rule agrees on 96.9% of 58,800 curve points;
    95% of the disagreements lie within a pixel of a depth jump of more than 5 cm or of the
    background (silhouettes and occlusion edges, where the pixel centre sees another surface
    than the point).
    """
    h, w = depth_map.shape
    i, j, inside = pixel_index(px, w, h)
    with np.errstate(invalid="ignore"):
        inside &= z > 0
    d = depth_map[j, i].astype(np.float64)
    # NaN depth (refused by read_views) would compare false: never visible
    return inside & (z <= d + tol)
