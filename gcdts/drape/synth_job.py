"""One ``gcdts synth`` sample: a built-in Anny body and a built-in garment program sized to it,
draped and written as a GCD-format folder (``docs/draping.md``).

Seeds (``derive_seed(dataset_seed, sample_id, purpose)``): ``"family"`` picks the garment
family, ``"body"`` the Anny body (variant ``apart`` for pants, GCD's rule), ``"garment"`` the
design sized from that body's GarmentCode measurements. Same seed → same sample.
"""

from __future__ import annotations

import json
import time

import numpy as np

SAMPLE_PREFIX = "synth"


def sample_ids(n: int, seed: int, start: int = 0) -> list[str]:
    """``synth_<seed>_<index:05d>`` for index in [start, start + n)."""
    return [f"{SAMPLE_PREFIX}_{seed}_{i:05d}" for i in range(start, start + n)]


def synth_task(payload: dict) -> dict:
    """Worker entry: ``payload`` = ``id``, ``seed``, ``out``, optional ``family``, ``spacing``,
    ``solver`` (NewtonConfig overrides), ``fallback`` (try the next of ``recipes`` when a
    drape misses a gate), ``keep_failed``. Returns the manifest record; raises
    (DrapeError with its quality) when the drape misses a gate. Runs on one core (numpy's BLAS
    on one thread: ``newton_solver.one_blas_thread``)."""
    from gcdts.drape.newton_solver import one_blas_thread

    with one_blas_thread():
        return _synth(payload)


def _synth(payload: dict) -> dict:
    from gcdts.bodies import sample_body, write_body
    from gcdts.dataset.store import atomic_write_json, derive_seed, open_dataset, sha256_file
    from gcdts.drape.boxmesh import build_box_mesh
    from gcdts.drape.metrics import BodySDF
    from gcdts.drape.pipeline import (DrapeError, drape_with_recipes, failure_message,
                                       recipe_options)
    from gcdts.drape.writer import write_gcd_sample
    from gcdts.synth import FAMILIES, sample_garment, write_design_params
    from gcdts.synth.families import FAMILY_WEIGHTS

    sid, seed = payload["id"], int(payload["seed"])
    t0 = time.perf_counter()
    seconds = {}
    family = payload.get("family")
    if family is None:
        frng = np.random.Generator(np.random.PCG64(derive_seed(seed, sid, "family")))
        family = str(frng.choice(FAMILIES, p=list(FAMILY_WEIGHTS)))
    variant = "apart" if family == "pants" else "straight"
    body = sample_body(derive_seed(seed, sid, "body") % (2 ** 31), variant)
    meas = body.measure()
    seconds["body"] = round(time.perf_counter() - t0, 3)
    grng = np.random.Generator(np.random.PCG64(derive_seed(seed, sid, "garment")))
    pattern, design = sample_garment(grng, meas, family, name=sid)
    box = build_box_mesh(pattern, float(payload.get("spacing", 1.0)))
    seconds["boxmesh"] = round(time.perf_counter() - t0 - seconds["body"], 3)
    # garment frame: body × 100, shifted up when the body dips below y = 0 (GCD_FORMAT §2.5)
    bv = body.vertices * 100.0
    shift = max(0.0, -float(bv[:, 1].min()))
    bv[:, 1] += shift
    # Built-in programs place the waist ring at its height on this body (a dress's waistband
    # top sits half a band above the waist): the ring is held where it was placed. (Moving it
    # to the waist level pulled dress bodices 3-4 cm down: 9% vertical stretch.)
    ring = box.labelled_vertices("lower_interface")
    waist = float(np.median(box.welded_vertices[ring, 1])) + shift if len(ring) else None
    result = drape_with_recipes(box, bv, body.faces, **recipe_options(payload),
                                sdf=BodySDF(bv, body.faces), waist_level_cm=waist)
    seconds.update(result.seconds)
    record = {"id": sid, "stage": "synth", "family": family, "body": body.name,
              "n_vertices": int(len(box.vertices)), "n_panels": len(pattern.panels),
              "quality": result.quality.to_dict(),
              "solver": {k: v for k, v in result.solver.items() if k != "config"}}
    spec_json = json.dumps(pattern.to_dict(), indent=1)

    def write(folder):
        write_body(folder, body)
        files = write_gcd_sample(folder, sid, box, result.vertices, spec_json=spec_json,
                                 measurements=meas, body_id=body.name, body_obj=None,
                                 body_meta=None)
        design_path = folder / f"{sid}_design_params.yaml"
        write_design_params(design_path, design)
        files[design_path.name] = design_path
        files[f"{body.name}.obj"] = folder / f"{body.name}.obj"
        files["body_meta.json"] = folder / "body_meta.json"
        return files

    if not result.ok:
        seconds["total"] = round(time.perf_counter() - t0, 3)
        if payload.get("keep_failed"):
            import shutil
            from pathlib import Path
            bad = Path(payload["out"]) / "failed" / sid
            shutil.rmtree(bad, ignore_errors=True)
            bad.mkdir(parents=True)
            write(bad)
            atomic_write_json(bad / "drape_failure.json", {**record, "failures": result.failures})
        raise DrapeError(failure_message(result),
                         sample=sid).with_record(record, seconds)
    ds = open_dataset(payload["out"], create=True)
    with ds.staging(sid, replace=bool(payload.get("replace", False))) as tmp:
        files = write(tmp)
        hashes = {name: sha256_file(p) for name, p in files.items()}
    seconds["total"] = round(time.perf_counter() - t0, 3)
    record.update({"status": "done", "seconds": seconds, "files": hashes})
    return record

