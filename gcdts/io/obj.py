"""Wavefront OBJ reading: positions, optional UVs per face corner, polygons fanned.

Body meshes (GCD ``mean_all``: 23,752 vertices, no UVs; SMPL averages: quads with ``v/vt/vn``)
keep their vertex order, which body segmentations index into.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcdts.errors import MeshError


@dataclass
class ObjMesh:
    """``vertices`` [N, 3]; ``faces`` [F, 3] int64; UVs (if any) as ``uv`` [T, 2] with
    ``face_uv`` [F, 3] indices into it (per face corner, as OBJ stores them)."""

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    face_uv: np.ndarray | None = None


def read_obj(path: str | os.PathLike) -> ObjMesh:
    path = str(path)
    try:
        text = Path(path).read_text(errors="replace")
    except OSError as exc:
        raise MeshError(f"cannot read: {exc.strerror}", file=path) from exc
    if not text.strip():
        raise MeshError("empty file", file=path)
    v_lines, vt_lines, f_lines = [], [], []
    for line in text.splitlines():
        if line.startswith("v "):
            v_lines.append(line[2:])
        elif line.startswith("vt "):
            vt_lines.append(line[3:])
        elif line.startswith("f "):
            f_lines.append(line[2:].split())
    if not v_lines:
        raise MeshError("no vertices ('v' lines)", file=path)
    if len(v_lines[-1].split()) < 3:
        raise MeshError(f"vertex line {len(v_lines)} has fewer than 3 coordinates (file cut "
                        "short?)", file=path)
    if not f_lines:
        raise MeshError("no faces ('f' lines): not a surface mesh, or the file was cut short",
                        file=path)
    if not vt_lines and all(len(c) == 3 for c in f_lines):
        return _checked(_trimesh_obj(text, path), None, None, path)
    try:
        verts = np.array([ln.split()[:3] for ln in v_lines], dtype=np.float64)
        uv = np.array([ln.split()[:2] for ln in vt_lines], dtype=np.float64) if vt_lines else None
    except ValueError as exc:
        raise MeshError(f"malformed vertex line: {exc}", file=path) from exc
    faces, face_uv = [], []
    has_uv = uv is not None
    try:
        for k, corners in enumerate(f_lines):
            idx = [c.split("/") for c in corners]
            vi = [int(c[0]) for c in idx]
            if len(vi) < 3:
                raise MeshError(f"face line {k + 1} has {len(vi)} corner(s), a face needs 3 "
                                "(file cut short?)", file=path)
            ti = [int(c[1]) if len(c) > 1 and c[1] else 0 for c in idx]
            for j in range(1, len(vi) - 1):
                faces.append((vi[0], vi[j], vi[j + 1]))
                face_uv.append((ti[0], ti[j], ti[j + 1]))
    except (ValueError, IndexError) as exc:
        raise MeshError(f"malformed face line {k + 1}: {exc}", file=path) from exc
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    faces = np.where(faces < 0, faces + len(verts), faces - 1)
    _checked((verts, faces), None, None, path)
    fuv = None
    if has_uv:
        fuv = np.asarray(face_uv, np.int64).reshape(-1, 3)
        fuv = np.where(fuv < 0, fuv + len(uv), fuv - 1)
        if fuv.min() < 0 or fuv.max() >= len(uv):
            fuv = None  # faces without vt indices: UVs unusable
            uv = None
    return ObjMesh(verts, faces, uv, fuv)


def _trimesh_obj(text: str, path: str) -> tuple[np.ndarray, np.ndarray]:
    """Positions and triangles of a UV-less, all-triangle OBJ with trimesh's parser, order
    kept (``process=False, maintain_order=True``). Measured on GCD's body (23,752 vertices):
    0.30 s instead of 1.0 s for the Python loop below, identical arrays (docs/bodies.md). With
    UVs trimesh splits vertices at UV seams and drops the per-corner indices, so those files
    take the loop."""
    import io

    import trimesh
    try:
        m = trimesh.load(io.StringIO(text), file_type="obj", process=False, maintain_order=True,
                         skip_materials=True)
    except Exception as exc:            # trimesh raises many kinds on a malformed file
        raise MeshError(f"malformed OBJ: {type(exc).__name__}: {exc}", file=path) from None
    if not isinstance(m, trimesh.Trimesh):
        raise MeshError("OBJ holds no single triangle mesh", file=path)
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64).reshape(-1, 3)


def _checked(vf, uv, face_uv, path) -> ObjMesh:
    verts, faces = vf
    if len(faces) and (faces.min() < 0 or faces.max() >= len(verts)):
        raise MeshError(f"face index out of range ({len(verts)} vertices)", file=path)
    if not np.all(np.isfinite(verts)):
        raise MeshError("non-finite vertex coordinates", file=path)
    return ObjMesh(verts, faces, uv, face_uv)


def write_obj(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
              uv: np.ndarray | None = None, face_uv: np.ndarray | None = None) -> None:
    """Write an OBJ (temporary file, then rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        fh.write("# gcdts\n")
        np.savetxt(fh, vertices, fmt="v %.7f %.7f %.7f")
        if uv is not None and face_uv is not None:
            np.savetxt(fh, uv, fmt="vt %.7f %.7f")
            f = np.concatenate([faces + 1, face_uv + 1], axis=1)[:, [0, 3, 1, 4, 2, 5]]
            np.savetxt(fh, f, fmt="f %d/%d %d/%d %d/%d")
        else:
            np.savetxt(fh, faces + 1, fmt="f %d %d %d")
    os.replace(tmp, path)
