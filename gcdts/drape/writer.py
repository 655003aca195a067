"""Write a draped garment as a GCD-format sample folder (GCD_FORMAT §2, helper context).

Files: ``<id>_specification.json``, ``<id>_boxmesh.ply``, ``<id>_sim.ply`` (same vertices,
faces and UVs, only xyz differs; cm), ``<id>_sim_segmentation.txt``,
``<id>_body_measurements.yaml`` (``body: {..., body_sample: <body_id>}``), the body mesh
``<body_id>.obj`` (metres, y up, feet on y = 0) and ``body_meta.json``. ``gcdts.gcd.read_sample``
and ``find_body_mesh`` read the folder like GCD's.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import yaml

from gcdts.dataset.store import atomic_write_bytes, atomic_write_json
from gcdts.drape.boxmesh import BoxMesh
from gcdts.errors import GcdtsError
from gcdts.gcd.body import Body
from gcdts.io import write_obj, write_ply


def _check_duplication_map(vertices: np.ndarray, orig_id: np.ndarray, what: str, path: Path):
    """GCD's readers recover original vertices from runs of identical consecutive positions: the
    float32 values written must give back exactly ``orig_id``."""
    v = vertices.astype(np.float32)
    same = np.all(v[1:] == v[:-1], axis=1)
    rec = np.concatenate([[0], np.cumsum(~same)])
    if not np.array_equal(rec, orig_id):
        bad = int(np.flatnonzero(rec != orig_id)[0])
        raise GcdtsError(f"{what}: PLY vertex {bad} coincides with its neighbour or its copies "
                         "differ; the duplication map would not read back", file=path)


def write_gcd_sample(folder: str | Path, sample_id: str, box: BoxMesh, sim_vertices: np.ndarray,
                     *, spec_json: str | None = None, measurements: dict | None = None,
                     body_id: str, body_obj: str | Path | Body | None = None,
                     body_meta: dict | None = None) -> dict[str, Path]:
    """Write the files into ``folder`` (which must exist; callers stage it). ``sim_vertices``
    [N, 3] cm in PLY order. ``spec_json``: the spec text to store (default: the pattern
    re-serialised). ``body_obj``: a body mesh file to copy (metres) as ``<body_id>.obj``, or a
    :class:`~gcdts.gcd.body.Body` made here (a reposed body) to write there;
    ``body_meta``: the ``body_meta.json`` content (None: neither is written here).
    Returns name → path of every file written."""
    folder = Path(folder)
    out = {}
    spec_path = folder / f"{sample_id}_specification.json"
    if spec_json is None:
        spec_json = json.dumps(box.pattern.to_dict(), indent=2)
    atomic_write_bytes(spec_path, spec_json.encode())
    out[spec_path.name] = spec_path

    box_path = folder / f"{sample_id}_boxmesh.ply"
    _check_duplication_map(box.vertices, box.orig_id, "box mesh", box_path)
    write_ply(box_path, box.vertices.astype(np.float32), box.faces, box.uv)
    out[box_path.name] = box_path

    sim_path = folder / f"{sample_id}_sim.ply"
    sim = np.asarray(sim_vertices, np.float64)
    _check_duplication_map(sim, box.orig_id, "draped mesh", sim_path)
    write_ply(sim_path, sim.astype(np.float32), box.faces, box.uv)
    out[sim_path.name] = sim_path

    seg_path = folder / f"{sample_id}_sim_segmentation.txt"
    atomic_write_bytes(seg_path, ("\n".join(box.segmentation_lines()) + "\n").encode())
    out[seg_path.name] = seg_path

    meas = dict(measurements or {})
    meas["body_sample"] = body_id
    meas_path = folder / f"{sample_id}_body_measurements.yaml"
    atomic_write_bytes(meas_path, yaml.safe_dump({"body": meas}, sort_keys=True).encode())
    out[meas_path.name] = meas_path

    if body_obj is not None:
        dst = folder / f"{body_id}.obj"
        if isinstance(body_obj, Body):
            # a body made here (reposed): metres, in the file frame it was read in
            v = body_obj.vertices.copy()
            v[:, 1] -= body_obj.y_shift_cm
            write_obj(dst, v / 100.0, body_obj.faces, body_obj.uv, body_obj.face_uv)
        else:
            shutil.copyfile(body_obj, dst)
        out[dst.name] = dst
    if body_meta is not None:      # None: the caller writes the body files itself
        meta_path = folder / "body_meta.json"
        atomic_write_json(meta_path, body_meta)
        out[meta_path.name] = meta_path
    return out
