"""The four-view camera rig: jittered azimuth, elevation, look-at point, focal length and
distance, framed on the subject's bounding box. Pure numpy; every draw from one Generator."""

from __future__ import annotations

import numpy as np

from gcdts.dataset.store import VIEWS
from gcdts.geometry.camera import PinholeCamera, direction, fit_distance, intrinsics, look_at
from gcdts.render.template import Template, draw


def sample_views(rig: Template, points: np.ndarray, width: int, height: int,
                 rng: np.random.Generator) -> list[tuple[PinholeCamera, dict]]:
    """One (camera, jitter record) per view in ``VIEWS`` order.

    ``points`` [M, 3] m: the subject (body and garment vertices). The look-at point is the
    centre of their bounding box plus a uniform offset within ±``look_at_m``; the distance is
    the smallest at which every point projects inside the image minus ``margin``, times
    ``distance_scale``: the subject is never cut off, whatever the jitter, and fills the frame
    (framing on the box's corners instead would leave the A-pose's empty corners as margin)."""
    d = rig.data
    j = d["jitter"]
    points = np.asarray(points, float)
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    out = []
    for view in VIEWS:
        az = d["views"][view] + draw(rng, j["azimuth_deg"])
        el = draw(rng, j["elevation_deg"])
        focal = draw(rng, j["focal_mm"])
        offset = np.array([draw(rng, (-h, h)) for h in j["look_at_m"]])
        scale = draw(rng, j["distance_scale"])
        target = centre + offset
        K = intrinsics(focal, d["sensor_mm"], width, height)
        vdir = direction(az, el)
        dist_fit = fit_distance(points, target, vdir, K, width, height, d["margin"])
        dist = dist_fit * scale
        R, t = look_at(target + dist * vdir, target)
        jitter = {"azimuth_deg": float(az % 360.0), "elevation_deg": el, "focal_mm": focal,
                  "sensor_mm": d["sensor_mm"], "look_at": target.tolist(),
                  "look_at_offset": offset.tolist(), "distance_m": float(dist),
                  "distance_scale": scale, "fitted_distance_m": float(dist_fit)}
        out.append((PinholeCamera(K, R, t, width, height), jitter))
    return out
