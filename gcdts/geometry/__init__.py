"""Geometry shared by render, annotation, QA and the mock renderer: the one camera model
(:mod:`gcdts.geometry.camera`), triangles, a z-buffer rasterizer.

Pure numpy; no Blender. Units are whatever the caller passes (we use metres, world y up);
cameras are OpenCV (x right, y down, z forward), world→camera ``x_cam = R·X + t``.
"""

from gcdts.geometry.camera import (PinholeCamera, intrinsics, intrinsics_from_fov, look_at, pixel_index,
                                   project_points, world_to_camera)
from gcdts.geometry.raster import rasterize
from gcdts.geometry.triangles import (point_triangle_distance, sample_triangles, triangle_areas,
                                      triangle_normals)

__all__ = ["PinholeCamera", "intrinsics", "intrinsics_from_fov", "look_at", "pixel_index",
           "point_triangle_distance", "project_points", "rasterize", "sample_triangles", "triangle_areas", "triangle_normals",
           "world_to_camera"]
