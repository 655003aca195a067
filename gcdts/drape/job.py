"""One drape job = one garment: find its inputs, drape, gate, write a GCD-format folder.

``find_jobs(paths)`` turns ``gcdts drape`` arguments (spec files, GCD sample folders, folders of
them) into :class:`DrapeJob` s; ``drape_task(payload)`` runs one (JSON in, JSON out, so it runs
in-process or in a worker of :mod:`gcdts.dataset.executor`). A job writes its folder through
``Dataset.staging``: a failed drape leaves nothing under ``samples/``.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import yaml

from gcdts.errors import GcdtsError, SampleError

SPEC_SUFFIX = "_specification.json"
PANTS_PREFIX = "pant_"


@dataclass
class DrapeJob:
    id: str
    spec: str                   # spec file
    folder: str | None          # GCD sample folder the spec came from (its box mesh, body ref)
    measurements: str | None    # *_body_measurements.yaml next to the spec
    design_params: str | None

    def to_payload(self) -> dict:
        return asdict(self)


def _job_for_spec(spec: Path) -> DrapeJob:
    folder = spec.parent
    stem = spec.name[: -len(SPEC_SUFFIX)] if spec.name.endswith(SPEC_SUFFIX) else spec.stem
    meas = folder / f"{stem}_body_measurements.yaml"
    design = folder / f"{stem}_design_params.yaml"
    in_sample = spec.name.endswith(SPEC_SUFFIX) and folder.name == stem
    return DrapeJob(stem, str(spec), str(folder) if in_sample else None,
                    str(meas) if meas.is_file() else None,
                    str(design) if design.is_file() else None)


def find_jobs(paths) -> list[DrapeJob]:
    """Spec files and (recursively) folders holding ``*_specification.json`` → jobs, sorted by
    id; duplicate ids raise (they would overwrite each other)."""
    jobs: dict[str, DrapeJob] = {}
    for p in map(Path, paths):
        if p.is_file():
            specs = [p]
        elif p.is_dir():
            specs = sorted(Path(root) / f for root, _, files in os.walk(p, followlinks=True)
                           for f in files if f.endswith(SPEC_SUFFIX))
            if not specs:
                raise GcdtsError(f"no *{SPEC_SUFFIX} under this folder", file=p)
        else:
            raise GcdtsError("no such file or folder", file=p)
        for spec in specs:
            job = _job_for_spec(spec)
            if job.id in jobs and jobs[job.id].spec != job.spec:
                raise GcdtsError(f"two inputs have the sample id {job.id!r}: {jobs[job.id].spec} "
                                 f"and {job.spec}", file=spec)
            jobs[job.id] = job
    return [jobs[k] for k in sorted(jobs)]


def is_pants(pattern, design_params: dict | None = None) -> bool:
    """Pants drape on the legs-apart body (GCD's rule). From the design parameters when given
    (``meta.bottom.v == 'Pants'``), else from GarmentCode's panel names (``pant_*``)."""
    if design_params:
        try:
            return design_params["design"]["meta"]["bottom"]["v"] == "Pants"
        except (KeyError, TypeError):
            pass
    return any(name.startswith(PANTS_PREFIX) for name in pattern.panels)


def builtin_body_dirs() -> list[Path]:
    """Folders searched for bodies named by a sample (``mean_all``, ``<id>_apart`` ...):
    ``$GCDTS_BODY_DIRS`` (``os.pathsep``-separated)."""
    env = os.environ.get("GCDTS_BODY_DIRS", "")
    return [Path(p) for p in env.split(os.pathsep) if p]


def resolve_body(job: DrapeJob, pattern, body_arg: str, body_dirs: list[str]):
    """→ (body in the garment frame, body id, note). ``body_arg``: a mesh file, or ``auto`` (the
    sample's own ``body_sample``, else ``mean_all``; pants take the ``_apart`` variant of
    ``mean_all``). A sample folder holding another pose of its body (the ``_apart`` mesh of a
    ``_straight`` body) gets that mesh reposed when the body folders hold GarmentCode's template
    bodies (:func:`gcdts.gcd.read_sample_body`); its ``name`` is then the body asked for."""
    from gcdts.gcd.body import body_name_of, read_body, read_measurements, read_sample_body

    if body_arg != "auto":
        path = Path(body_arg)
        if not path.is_file():
            raise SampleError("body mesh not found", file=path, sample=job.id)
        return read_body(path), path.stem, f"body {path.name} (given)"
    meas = read_measurements(job.measurements) if job.measurements else {}
    name = body_name_of(meas)
    design = None
    if job.design_params:
        design = yaml.safe_load(Path(job.design_params).read_text())
    if name == "mean_all" and is_pants(pattern, design):
        meas = dict(meas, body_sample="mean_all_apart")
    folder = Path(job.folder) if job.folder else Path(job.spec).parent
    dirs = [*body_dirs, *builtin_body_dirs()]
    body, note = read_sample_body(folder, meas, dirs)
    if body is None:
        raise SampleError(f"{note} (searched the sample folder and {', '.join(map(str, dirs)) or 'no body folders'}; "
                          "pass --body FILE or --body-dir DIR)", file=folder, sample=job.id)
    return body, body.name, note


def box_mesh_for(job: DrapeJob, payload: dict):
    """The box mesh a drape of ``job`` uses → (pattern, box mesh, "sample" | "built"): the GCD
    sample's own ``_boxmesh.ply`` when the job has a folder holding one (and
    ``use_sample_boxmesh`` is on), else one built from the spec at ``spacing`` cm."""
    from gcdts.drape.boxmesh import box_mesh_from_sample, build_box_mesh
    from gcdts.gcd import read_sample
    from gcdts.pattern import load_pattern

    if job.folder and payload.get("use_sample_boxmesh", True) and \
            (Path(job.folder) / f"{job.id}_boxmesh.ply").is_file():
        sample = read_sample(job.folder)
        return sample.pattern, box_mesh_from_sample(sample), "sample"
    pattern = load_pattern(job.spec)
    return pattern, build_box_mesh(pattern, float(payload.get("spacing", 1.0))), "built"


def body_and_waist(job: DrapeJob, pattern, payload: dict):
    """The body a drape of ``job`` uses and the waist level it holds the waistband at →
    (body, body id, body note, measurements, waist cm or None)."""
    from gcdts.gcd.body import read_measurements

    body, body_id, body_note = resolve_body(job, pattern, payload.get("body", "auto"),
                                            payload.get("body_dirs", []))
    # The spec's measurements describe its own body (auto); a body given by --body may not
    # match them, so its waist is estimated from the mesh instead.
    meas = read_measurements(job.measurements) if job.measurements else {}
    waist = None
    if payload.get("body", "auto") == "auto" and "_waist_level" in meas:
        waist = float(meas["_waist_level"]) + body.y_shift_cm
    return body, body_id, body_note, meas, waist


def drape_task(payload: dict) -> dict:
    """Worker entry: ``payload`` = job fields + ``out``, ``body``, ``body_dirs``, ``spacing``,
    ``use_sample_boxmesh``, ``solver`` (NewtonConfig overrides), ``fallback`` (try the next of
    ``recipes`` when a drape misses a gate). Returns the manifest record. Runs on one core
    (numpy's BLAS on one thread: ``newton_solver.one_blas_thread``)."""
    from gcdts.drape.newton_solver import one_blas_thread

    with one_blas_thread():
        return _drape(payload)


def _drape(payload: dict) -> dict:
    from gcdts.dataset.store import atomic_write_json, open_dataset, sha256_file
    from gcdts.drape.metrics import BodySDF
    from gcdts.drape.pipeline import (DrapeError, drape_with_recipes, failure_message,
                                       recipe_options)
    from gcdts.drape.writer import write_gcd_sample

    job = DrapeJob(**{k: payload[k] for k in DrapeJob.__dataclass_fields__})
    t0 = time.perf_counter()
    seconds = {}
    pattern, box, box_source = box_mesh_for(job, payload)
    seconds["boxmesh"] = round(time.perf_counter() - t0, 3)
    body, body_id, body_note, meas, waist = body_and_waist(job, pattern, payload)
    body_path = body.path
    # a body made here (reposed: named for the pose asked for, not its file) is written as a
    # mesh; a body read as it is, copied
    body_obj = body if body.name != body_path.stem else body_path
    result = drape_with_recipes(box, body.vertices, body.faces, **recipe_options(payload),
                                sdf=BodySDF(body.vertices, body.faces), waist_level_cm=waist)
    seconds.update(result.seconds)
    record = {"id": job.id, "stage": "drape", "source": job.spec, "body": str(body_path),
              "body_note": body_note, "boxmesh": box_source,
              "n_vertices": int(len(box.vertices)), "quality": result.quality.to_dict(),
              "solver": {k: v for k, v in result.solver.items() if k != "config"}}
    meta = {"source": "gcd" if body_id.startswith("mean_all") or job.folder else "user",
            "file": f"{body_id}.obj" if body_obj is body else body_path.name,
            "y_shift_cm": body.y_shift_cm}
    if body_obj is body:
        meta["reposed_from"] = body_path.name
    if not result.ok:
        seconds["total"] = round(time.perf_counter() - t0, 3)
        if payload.get("keep_failed"):
            # for inspection only: outside samples/, so no later stage mistakes it for a sample
            bad = Path(payload["out"]) / "failed" / job.id
            shutil.rmtree(bad, ignore_errors=True)
            bad.mkdir(parents=True)
            write_gcd_sample(bad, job.id, box, result.vertices,
                             spec_json=Path(job.spec).read_text(), measurements=meas,
                             body_id=body_id, body_obj=body_obj, body_meta=meta)
            atomic_write_json(bad / "drape_failure.json", {**record, "failures": result.failures})
        raise DrapeError(failure_message(result), file=job.spec,
                         sample=job.id).with_record(record, seconds)
    ds = open_dataset(payload["out"], create=True)
    with ds.staging(job.id, replace=bool(payload.get("replace", False))) as tmp:
        files = write_gcd_sample(tmp, job.id, box, result.vertices,
                                 spec_json=Path(job.spec).read_text(), measurements=meas,
                                 body_id=body_id, body_obj=body_obj, body_meta=meta)
        hashes = {name: sha256_file(p) for name, p in files.items()}
    seconds["total"] = round(time.perf_counter() - t0, 3)
    record.update({"status": "done", "seconds": seconds, "files": hashes})
    return record

