"""The one camera model: pinhole intrinsics, look-at extrinsics, framing, projection, and the
pixel-rounding rule. Pure numpy; used by the renderer (rig and Blender adapter), annotation,
QA, the numpy rasterizer and the mock renderer.

Conventions (every stage, ``docs/format.md``):

- world frame: the dataset's, metres, **y up**, the body faces +z, wearer's left is +x;
- OpenCV camera: x right, y down, z forward; world → camera ``x_cam = R @ X + t``;
- ``K`` in pixels with **integer pixel centres**: pixel (column i, row j) has its centre at
  (u, v) = (i, j) and covers [i − ½, i + ½) × [j − ½, j + ½), so the principal point of a
  centred camera is ((W − 1)/2, (H − 1)/2) and the pixel containing (u, v) is
  ``(floor(u + ½), floor(v + ½))`` (:func:`pixel_index`, the only rounding rule);
- Blender camera: x right, y up, looking down −z; ``cam2world_blender`` [4, 4] maps Blender
  camera coordinates to the dataset's world frame (not Blender's z-up world: the adapter adds
  that fixed rotation, :data:`Y_UP_TO_Z_UP`);
- view azimuth: rotation about +y of the camera position around the look-at point, 0° = camera
  on +z (sees the front), 90° = on +x (sees the wearer's left side); elevation above the
  horizontal through the look-at point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Dataset world (y up) → Blender world (z up): (x, y, z) ↦ (x, −z, y).
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
# OpenCV camera axes → Blender camera axes (flip y and z).
CV_TO_BLENDER_CAM = np.diag([1.0, -1.0, -1.0])


# ------------------------------------------------------------------------------ projection

def world_to_camera(points: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """World points [..., 3] → OpenCV camera coordinates [..., 3] (``R·X + t``; z = depth
    along the optical axis)."""
    return np.asarray(points, float) @ np.asarray(R, float).T + np.asarray(t, float)


def project_points(points: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray):
    """World points [..., 3] → (pixels [..., 2] (u, v), integer pixel centres; camera z [...]).

    Points with z ≤ 0 get NaN pixels (they are behind the camera).
    """
    xc = world_to_camera(points, R, t)
    z = xc[..., 2]
    K = np.asarray(K, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = xc[..., 0] / z
        y = xc[..., 1] / z
    u = K[0, 0] * x + K[0, 1] * y + K[0, 2]
    v = K[1, 1] * y + K[1, 2]
    px = np.stack([u, v], axis=-1)
    px[z <= 0] = np.nan
    return px, z


def pixel_index(px: np.ndarray, width: int, height: int):
    """The pixel containing each point (u, v) of ``px`` [..., 2] (integer pixel centres: pixel i
    covers [i − ½, i + ½)) → (column [...] int64, row [...] int64, inside [...] bool).

    Points outside the image or with NaN coordinates get ``inside`` False and index 0.
    """
    px = np.asarray(px, float)
    u, v = px[..., 0], px[..., 1]
    with np.errstate(invalid="ignore"):
        inside = (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)
    # the clip only catches u + ½ rounding up to the image size for u a hair below W − ½
    i = np.clip(np.floor(np.where(inside, u, 0.0) + 0.5).astype(np.int64), 0, width - 1)
    j = np.clip(np.floor(np.where(inside, v, 0.0) + 0.5).astype(np.int64), 0, height - 1)
    return i, j, inside


# ------------------------------------------------------------------------------ the camera

@dataclass
class PinholeCamera:
    """One view. ``K`` [3, 3] px, ``R`` [3, 3], ``t`` [3] m (world → OpenCV camera)."""

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int

    @property
    def center(self) -> np.ndarray:
        """Camera position in the world [3] m."""
        return -self.R.T @ self.t

    @property
    def cam2world_blender(self) -> np.ndarray:
        """[4, 4]: Blender camera coordinates → world (y up, metres)."""
        m = np.eye(4)
        m[:3, :3] = self.R.T @ CV_TO_BLENDER_CAM
        m[:3, 3] = self.center
        return m

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """[..., 3] world → [..., 3] OpenCV camera coordinates."""
        return world_to_camera(points, self.R, self.t)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """[..., 3] world → (pixels [..., 2], NaN behind the camera; depth [...] m)."""
        return project_points(points, self.K, self.R, self.t)

    def to_dict(self) -> dict:
        return {"K": self.K.tolist(), "R": self.R.tolist(), "t": self.t.tolist(),
                "width": int(self.width), "height": int(self.height),
                "cam2world_blender": self.cam2world_blender.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "PinholeCamera":
        """From a ``cameras.json`` view (or :meth:`to_dict`)."""
        return cls(np.asarray(d["K"], float).reshape(3, 3), np.asarray(d["R"], float).reshape(3, 3),
                   np.asarray(d["t"], float).reshape(3), int(d["width"]), int(d["height"]))


# ---------------------------------------------------------------------- building cameras

def intrinsics(focal_mm: float, sensor_mm: float, width: int, height: int) -> np.ndarray:
    """K [3, 3] for a horizontal sensor fit (Blender ``sensor_fit='HORIZONTAL'``), square
    pixels, principal point at the image centre, integer pixel centres."""
    f = focal_mm / sensor_mm * width
    return _k(f, width, height)


def intrinsics_from_fov(width: int, height: int, yfov_deg: float) -> np.ndarray:
    """K [3, 3] for square pixels, vertical field of view ``yfov_deg``, centred principal point
    (integer pixel centres)."""
    return _k(0.5 * height / np.tan(0.5 * np.radians(yfov_deg)), width, height)


def _k(f: float, width: int, height: int) -> np.ndarray:
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Unit vector [3] from the look-at point towards the camera (see module docstring)."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)])


def look_at(center, target, up=(0.0, 1.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV (R [3, 3], t [3]) of a camera at ``center`` looking at ``target``, world ``up``
    pointing up in the image (rows of R are the camera's right, down, forward axes)."""
    center = np.asarray(center, float)
    fwd = np.asarray(target, float) - center
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, np.asarray(up, float))
    n = np.linalg.norm(right)
    if n < 1e-9:
        raise ValueError("look_at: the camera looks along the up vector")
    right /= n
    down = np.cross(fwd, right)
    R = np.stack([right, down, fwd])
    return R, -R @ center


def fit_distance(points: np.ndarray, target: np.ndarray, view_dir: np.ndarray, K: np.ndarray,
                 width: int, height: int, margin: float) -> float:
    """Smallest camera distance along ``view_dir`` from ``target`` at which every one of
    ``points`` [M, 3] projects inside the image shrunk by ``margin`` (fraction of the half
    size on each side) and lies in front of the camera. Bisection: exact to 1e-4 m."""
    half_w, half_h = (1.0 - margin) * width / 2.0, (1.0 - margin) * height / 2.0
    cx, cy = K[0, 2], K[1, 2]

    def fits(d: float) -> bool:
        R, t = look_at(target + d * view_dir, target)
        px, z = project_points(points, K, R, t)
        if np.any(z <= 1e-3):
            return False
        return bool(np.all(np.abs(px[:, 0] - cx) <= half_w) and np.all(np.abs(px[:, 1] - cy) <= half_h))

    lo, hi = 0.05, 1.0
    while not fits(hi):
        hi *= 2.0
        if hi > 1e4:
            raise ValueError("cannot frame the subject (is the look-at point inside the image?)")
    while hi - lo > 1e-4:
        mid = 0.5 * (lo + hi)
        if fits(mid):
            hi = mid
        else:
            lo = mid
    return hi


def bbox_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The 8 corners [8, 3] of an axis-aligned box."""
    idx = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    return np.where(idx == 0, lo, hi).astype(float)
