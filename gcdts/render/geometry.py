"""Plain arrays the Blender adapter turns into meshes (no bpy here).

Everything is in the dataset's world frame: metres, y up. UVs are per face corner ("loop"),
[F·3, 2], in the order of ``faces.ravel()``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class MeshPart:
    """One Blender object: ``vertices`` [n, 3] m, ``faces`` [f, 3], ``pass_index`` (the value
    written to the index map), optional ``loop_uv`` [f·3, 2], ``normals`` [n, 3] (custom split
    normals, so shading stays smooth across seams where vertices are duplicated) and
    ``colours`` [n, 3] linear RGB (a per-vertex albedo)."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    pass_index: int
    loop_uv: np.ndarray | None = None
    normals: np.ndarray | None = None
    colours: np.ndarray | None = None
    material: str = "fabric"          # key into the scene description's materials
    loop_uv2: np.ndarray | None = None  # [f·3, 2] second UV layer "texture_uv" (garment texture)


@dataclass
class RenderGeometry:
    parts: list[MeshPart] = field(default_factory=list)


def smooth_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals [N, 3], **shared by vertices at the same position** (the UV
    copies of a GCD seam vertex), so a seam shows no shading crease."""
    _, key = np.unique(vertices, axis=0, return_inverse=True)
    key = key.ravel()
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])     # length = 2·area
    acc = np.zeros((key.max() + 1, 3))
    for k in range(3):
        np.add.at(acc, key[faces[:, k]], fn)
    n = acc[key]
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    fallback = np.array([0.0, 0.0, 1.0])
    return np.where(norm > 1e-20, n / np.maximum(norm, 1e-20), fallback)


def split_parts(vertices: np.ndarray, faces: np.ndarray, vertex_part: np.ndarray):
    """Yield (part id, vertex ids [n], local faces [f, 3], face ids [f]) for each part id present
    in ``vertex_part`` [N] (a face belongs to the part of its first vertex)."""
    face_part = vertex_part[faces[:, 0]]
    for p in np.unique(face_part):
        fid = np.flatnonzero(face_part == p)
        f = faces[fid]
        vid, local = np.unique(f, return_inverse=True)
        yield int(p), vid, local.reshape(-1, 3), fid
