"""Bodies of GCD samples: which mesh, read in the garment's frame (cm), and measurements.

GCD body meshes are metres, y up, feet on y = 0, facing +z. The garment frame is the body frame
× 100, shifted up by ``max(0, −min_y(body))·100`` (GCD_FORMAT §2.5; 0 for bodies standing on
y = 0, 1.6 cm for the body-shape set in ``garmentcode/body_samples``).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from gcdts.errors import SampleError
from gcdts.io import read_obj

_SAFE_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


@dataclass
class Body:
    """A body mesh in the garment frame (cm): ``vertices`` [N, 3], ``faces`` [F, 3]; UVs per face
    corner when the file has them. ``y_shift_cm`` is what was added to y."""

    vertices: np.ndarray
    faces: np.ndarray
    path: Path
    y_shift_cm: float
    uv: np.ndarray | None = None
    face_uv: np.ndarray | None = None
    name: str = ""


def read_measurements(path: str | os.PathLike) -> dict:
    """``{body: {...}}`` YAML → the inner dict (cm / degrees). Safe loader only."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise SampleError(f"cannot read body measurements: {exc}", file=path) from exc
    if not isinstance(data, dict) or not isinstance(data.get("body"), dict):
        raise SampleError("body measurements must be a mapping with a 'body' key", file=path)
    return data["body"]


def read_body(path: str | os.PathLike, *, y_shift: bool = True) -> Body:
    """Read a body mesh in metres (.obj) and return it in the garment frame (cm)."""
    path = Path(path)
    mesh = read_obj(path)
    v = mesh.vertices * 100.0
    shift = _y_shift(v) if y_shift else 0.0
    v[:, 1] += shift
    return Body(v, mesh.faces, path, shift, mesh.uv, mesh.face_uv, path.stem)


# A body mesh whose height is off the measured height by more than this factor is in other units
# (a mesh exported in cm reads 100× too tall) or is another body. The 5 GCD samples' _apart
# meshes are 0.996-0.997 of their measured height.
HEIGHT_FACTOR_TOL = 1.25


def check_body(body: Body, measurements: dict) -> None:
    """Raise :class:`SampleError` naming the body file when the mesh cannot be the body the
    measurements describe: its height is off the measured ``height`` (cm) by more than
    :data:`HEIGHT_FACTOR_TOL` (wrong units, another body). A torn or non-finite OBJ is the
    reader's to refuse (:func:`gcdts.io.read_obj`)."""
    v = np.asarray(body.vertices)
    height = measurements.get("height")
    if isinstance(height, (int, float)) and height > 0 and len(v):
        tall = float(np.ptp(v[:, 1]))
        if not 1.0 / HEIGHT_FACTOR_TOL <= tall / height <= HEIGHT_FACTOR_TOL:
            hint = (" (a mesh in cm? GCD body meshes are in metres)" if tall > 20 * height else
                    " (a mesh in other units, or another body?)")
            raise SampleError(f"body mesh is {tall:.4g} cm tall but the measurements say height "
                              f"{height:.4g} cm{hint}", file=body.path)


def _y_shift(v: np.ndarray) -> float:
    """cm added to y so the body stands on y = 0 (GCD_FORMAT §2.5)."""
    return max(0.0, -float(v[:, 1].min()))


def _in_body_dirs(name: str, body_dirs) -> Path | None:
    """``<name>.obj`` in the first of ``body_dirs`` that holds it (a folder of meshes, or a GCD
    body-shape set with ``meshes/``)."""
    for d in map(Path, body_dirs):
        for c in (d / f"{name}.obj", d / "meshes" / f"{name}.obj"):
            if c.is_file():
                return c
    return None


def body_name_of(measurements: dict) -> str:
    """The body a sample was simulated on: ``body_sample`` (random bodies) or ``mean_all``."""
    name = measurements.get("body_sample") or "mean_all"
    if not isinstance(name, str) or not _SAFE_NAME.match(name) or name.startswith(".."):
        raise SampleError(f"unsafe or invalid body_sample name {name!r}")
    return name


def find_body_mesh(folder: Path, measurements: dict,
                   body_dirs: list[str | os.PathLike] = ()) -> tuple[Path | None, str]:
    """Locate the body mesh of a sample. Looks in the sample folder, then in each of
    ``body_dirs`` (a folder of meshes, or a GCD body-shape set with ``meshes/``).

    Returns (path or None, a note saying what was found, e.g. a substitution).
    """
    name = body_name_of(measurements)
    found = folder / f"{name}.obj"
    if not found.is_file():
        found = _in_body_dirs(name, body_dirs)
    if found is not None:
        return found, f"body {name}"
    # GCD redistributions sometimes hold the _apart mesh of a _straight body (same shape id).
    shape_id = name.rsplit("_", 1)[0]
    others = sorted(folder.glob(f"{shape_id}_*.obj"))
    if others:
        return others[0], f"body {name} not found; using {others[0].name} (same body shape, other pose)"
    return None, f"body {name} not found"


# GarmentCode's template body in its two poses (same mesh, legs straight or apart); GCD's random
# bodies share this topology, so the pose change between the templates carries over to them.
POSE_TEMPLATES = {"straight": "mean_all", "apart": "mean_all_apart"}


def _template_pair(dirs, have: str, want: str) -> tuple[Path, Path] | None:
    """The template bodies in poses ``have`` and ``want`` found in ``dirs``, else None."""
    if have not in POSE_TEMPLATES or want not in POSE_TEMPLATES:
        return None
    pair = tuple(_in_body_dirs(POSE_TEMPLATES[pose], dirs) for pose in (have, want))
    return None if None in pair else pair


def repose(vertices: np.ndarray, faces: np.ndarray, template_from: Body,
           template_to: Body) -> np.ndarray | None:
    """Carry the pose change between two template bodies onto a body of the same topology:
    ``vertices + (template_to - template_from)`` (all in one frame, cm). The leg rotation of a
    GarmentCode body differs little between body shapes, so this is close; checked on GCD's own
    sims, which end 0.00% inside the reposed bodies (tests/test_gcd_sample.py). None when the
    topology differs (vertex count or faces)."""
    if (len(vertices) != len(template_from.vertices) or
            len(template_from.vertices) != len(template_to.vertices) or
            not np.array_equal(np.asarray(faces), np.asarray(template_from.faces)) or
            not np.array_equal(np.asarray(template_from.faces), np.asarray(template_to.faces))):
        return None
    return np.asarray(vertices, np.float64) + (template_to.vertices - template_from.vertices)


def read_sample_body(folder: str | os.PathLike, measurements: dict,
                     body_dirs=()) -> tuple[Body | None, str]:
    """The body a sample was draped on, in the garment frame: :func:`find_body_mesh`, and when
    the folder holds only another pose of the same body shape (GCD redistributions holding the
    ``_apart`` mesh of a ``_straight`` body), that mesh reposed with the GarmentCode template
    bodies when ``body_dirs`` hold them (:func:`repose`). Returns (body or None, note)."""
    folder = Path(folder)
    dirs = list(body_dirs)
    path, note = find_body_mesh(folder, measurements, dirs)
    if path is None:
        return None, note
    name = body_name_of(measurements)
    if path.stem == name:
        return read_body(path), note
    # another pose of the same body shape stands in (find_body_mesh's substitution)
    have, want = path.stem.rsplit("_", 1)[-1], name.rsplit("_", 1)[-1]
    pair = _template_pair(dirs, have, want)
    if pair is None:
        return read_body(path), note
    raw = read_body(path, y_shift=False)
    src, dst = (read_body(t, y_shift=False) for t in pair)
    moved = repose(raw.vertices, raw.faces, src, dst)
    if moved is None:
        return read_body(path), note + " (not reposed: its mesh is not the template's topology)"
    shift = _y_shift(moved)
    moved[:, 1] += shift
    body = Body(moved, raw.faces, path, shift, raw.uv, raw.face_uv, name)
    return body, (f"body {name} not found; {path.name} reposed {have} → {want} with "
                  f"{pair[0].stem} → {pair[1].stem}")
