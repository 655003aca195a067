"""Batch annotation: GCD-format garment folders → a new dataset, or a rendered dataset in place.

A sample is the unit of work. Each one is read, annotated and written on its own; any error
fails only that sample (recorded in ``manifest.jsonl`` with its reason) and the batch goes on.
Writes are atomic: new samples are built in the dataset's staging folder and renamed into
``samples/<id>``; in-place annotations are written to temporary names and renamed. A sample whose
``annotation.json`` records the same inputs digest (annotator version, parameters, sha256 of
every input file) and whose npz matches is skipped unless ``force``.

Samples run in :class:`~gcdts.dataset.executor.WorkerPool` subprocesses (``workers`` of them;
0: in this process): a sample that segfaults, passes the memory cap or hangs past ``timeout_s``
fails alone, with its ``failure_class``; the parent writes every manifest line.
"""

from __future__ import annotations

import logging
import os
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from gcdts.annotate.build import SEED_PURPOSE, AnnotationParams, annotate, inputs_digest
from gcdts.annotate.garment import read_gcd_folder, read_rendered_sample
from gcdts.annotate.store import annotation_is_current, write_annotation
from gcdts.annotate.views import DEPTH_TOL_M, has_views, read_views, view_files
from gcdts.dataset.executor import WorkItem
from gcdts.dataset.pools import make_pool
from gcdts.dataset.locks import error_record
from gcdts.dataset.store import check_sample_id, derive_seed, open_dataset, select_shard
from gcdts.errors import GcdtsError

STAGE = "annotate"
TARGET = "gcdts.annotate.batch:worker_task"
# Per-sample worker limits: an annotation takes seconds and a few hundred MB (the largest GCD
# garments ~1 GB); recycling bounds what leaks across samples.
TIMEOUT_S = 900.0
ITEMS_PER_WORKER = 100
MAX_WORKER_MB = 4000.0

log = logging.getLogger(__name__)


@dataclass
class Settings:
    seed: int = 0                  # dataset seed; each sample derives its own
    depth_tol: float = DEPTH_TOL_M
    force: bool = False

    def params(self, sample_id: str) -> AnnotationParams:
        return AnnotationParams(seed=derive_seed(self.seed, sample_id, SEED_PURPOSE),
                                depth_tol=self.depth_tol)

    def config(self) -> dict:
        p = AnnotationParams(depth_tol=self.depth_tol).to_dict()
        p.pop("seed")
        return {"seed": self.seed, "seed_purpose": SEED_PURPOSE, **p}


@dataclass
class Summary:
    done: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[dict] = field(default_factory=list)     # {"id", "error": {...}}

    @property
    def n(self) -> int:
        return len(self.done) + len(self.skipped) + len(self.failed)


def find_garment_folders(root: str | os.PathLike) -> list[Path]:
    """``root`` itself when it is a garment folder, else every folder below it that holds a
    ``*_specification.json`` (not descending into those), sorted by path."""
    root = Path(root)
    if any(root.glob("*_specification.json")):
        return [root]
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        dirnames[:] = [d for d in dirnames if not d.startswith(".")]
        if any(f.endswith("_specification.json") for f in filenames):
            found.append(Path(dirpath))
            dirnames[:] = []
    return sorted(found)


def garment_files(folder: Path) -> dict[str, Path]:
    from gcdts.gcd.sample import spec_path_of
    spec = spec_path_of(folder)
    stem = spec.name[: -len("_specification.json")]
    return {"specification": spec, "boxmesh": folder / f"{stem}_boxmesh.ply",
            "segmentation": folder / f"{stem}_sim_segmentation.txt",
            "mesh": folder / f"{stem}_sim.ply"}


def annotate_garment_folder(root: str, folder: str, settings: Settings) -> dict:
    """Annotate one GCD-format folder into ``samples/<folder name>`` of the dataset at ``root``.
    Returns the manifest record (``status`` "done", "skipped" or "failed")."""
    t0 = time.perf_counter()
    folder = Path(folder)
    sid = folder.name
    rec = {"id": sid, "stage": STAGE, "source": str(folder)}
    try:
        check_sample_id(sid)
        ds = open_dataset(root)
        final = ds.sample_dir(sid)
        params = settings.params(sid)
        files = garment_files(folder)
        missing = [p.name for p in files.values() if not p.is_file()]
        if missing:
            raise GcdtsError(f"missing {', '.join(missing)}", file=folder, sample=sid)
        digest, shas = inputs_digest(files, params)
        if (final / "garment.ply").exists():
            raise GcdtsError("this sample is rendered: annotate it in place with "
                             "`gcdts annotate DATASET`", file=final, sample=sid)
        if not settings.force and annotation_is_current(final, digest):
            return {**rec, "status": "skipped"}
        t1 = time.perf_counter()
        garment = read_gcd_folder(folder)
        t2 = time.perf_counter()
        ann = annotate(garment, params)
        t3 = time.perf_counter()
        meta = dict(ann.meta, inputs={k: {"file": str(files[k]), "sha256": v}
                                      for k, v in shas.items()}, inputs_digest=digest)
        with ds.staging(sid, replace=True) as tmp:
            hashes = write_annotation(tmp, ann.arrays, meta)
            shutil.copyfile(files["specification"], tmp / "specification.json")
        t4 = time.perf_counter()
        return {**rec, "status": "done", "files": hashes, "inputs_digest": digest,
                "seconds": {"hash": round(t1 - t0, 4), "read": round(t2 - t1, 4),
                            "annotate": round(t3 - t2, 4), "write": round(t4 - t3, 4)}}
    except Exception as exc:      # noqa: BLE001 — one bad sample must never stop the batch
        return {**rec, "status": "failed", "error": error_record(exc),
                "seconds": {"total": round(time.perf_counter() - t0, 4)}}


def annotate_rendered(root: str, sid: str, settings: Settings) -> dict:
    """(Re)annotate rendered sample ``sid`` of the dataset at ``root`` in place, with
    projections into its views when it has ``cameras.json``."""
    t0 = time.perf_counter()
    rec = {"id": sid, "stage": STAGE}
    try:
        ds = open_dataset(root)
        folder = ds.sample_dir(sid)
        params = settings.params(sid)
        files = {"specification": folder / "specification.json", "mesh": folder / "garment.ply"}
        if has_views(folder):
            files.update(view_files(folder))
        missing = [str(p.relative_to(folder)) for p in files.values() if not p.is_file()]
        if missing:
            raise GcdtsError(f"missing {', '.join(missing)}", file=folder, sample=sid)
        digest, shas = inputs_digest(files, params)
        if not settings.force and annotation_is_current(folder, digest):
            return {**rec, "status": "skipped"}
        t1 = time.perf_counter()
        garment = read_rendered_sample(folder)
        views = read_views(folder) if has_views(folder) else None
        t2 = time.perf_counter()
        ann = annotate(garment, params, views)
        t3 = time.perf_counter()
        meta = dict(ann.meta, inputs={k: {"file": str(files[k].relative_to(folder)), "sha256": v}
                                      for k, v in shas.items()}, inputs_digest=digest)
        hashes = write_annotation(folder, ann.arrays, meta)
        t4 = time.perf_counter()
        return {**rec, "status": "done", "files": hashes, "inputs_digest": digest,
                "seconds": {"hash": round(t1 - t0, 4), "read": round(t2 - t1, 4),
                            "annotate": round(t3 - t2, 4), "write": round(t4 - t3, 4)}}
    except Exception as exc:      # noqa: BLE001
        if isinstance(exc, GcdtsError) and exc.sample is None:
            exc.sample = sid
        return {**rec, "status": "failed", "error": error_record(exc),
                "seconds": {"total": round(time.perf_counter() - t0, 4)}}


# What a worker runs: the payload names the function, the dataset and the item.
_TASKS = {"garment_folder": annotate_garment_folder, "rendered": annotate_rendered}


def worker_task(payload: dict) -> dict:
    """Pool target: ``{"task", "root", "item", "settings"}`` → the manifest record."""
    fn = _TASKS[payload["task"]]
    return fn(payload["root"], payload["item"], Settings(**payload["settings"]))


def _run(task: str, root: Path, items: list[tuple[str, str]], settings: Settings, workers: int,
         on_result, timeout_s: float | None = TIMEOUT_S, executor: str = "local",
         ray_address: str | None = None) -> Summary:
    """Annotate ``items`` ((sample id, item) pairs) with ``_TASKS[task]``; one manifest line
    per sample annotated or failed."""
    ds = open_dataset(root)
    summary = Summary()

    def take(rec):
        status = rec["status"]
        if status == "skipped":
            summary.skipped.append(rec["id"])
        else:
            if status == "failed":
                rec.setdefault("failure_class", "error")
            ds.manifest.append(rec)
            if status == "done":
                summary.done.append(rec["id"])
            else:
                summary.failed.append({"id": rec["id"], "error": rec["error"]})
        on_result(rec)

    if workers <= 0 and executor == "local":
        fn = _TASKS[task]
        for _, item in items:
            take(fn(str(root), item, settings))
    else:
        payload = {"task": task, "root": str(root), "settings": asdict(settings)}
        source = {sid: item for sid, item in items}
        pool = make_pool(executor, TARGET, workers=max(workers, 1), items_per_worker=ITEMS_PER_WORKER,
                         timeout_s=timeout_s, max_rss_mb=MAX_WORKER_MB,
                         log_dir=Path(root) / "logs", ray_address=ray_address)
        for res in pool.run([WorkItem(sid, {**payload, "item": item}) for sid, item in items]):
            if res.ok:
                take(res.value)
                continue
            # The worker died, hung or could not run the task at all: the sample fails alone.
            log.info("annotate %s failed (%s): %s", res.id, res.failure_class,
                     res.error.get("message"))
            rec = {"id": res.id, "stage": STAGE}
            if task == "garment_folder":
                rec["source"] = source[res.id]
            take({**rec, "status": "failed",
                  "error": {k: res.error[k] for k in ("type", "message", "file", "location")
                            if res.error.get(k) is not None},
                  "failure_class": res.failure_class,
                  "seconds": {"total": round(res.seconds, 4)},
                  "worker": {"pid": res.pid, "rss_mb": res.rss_mb}})
    if summary.done:
        ds.write_splits()
    return summary


def annotate_garments(garments: str | os.PathLike, out: str | os.PathLike, settings: Settings,
                      workers: int = 1, on_result=lambda rec: None,
                      timeout_s: float | None = TIMEOUT_S,
                      shard: tuple[int, int] | None = None, executor: str = "local",
                      ray_address: str | None = None) -> Summary:
    """Annotate every GCD-format folder under ``garments`` (of ``shard`` i/N: ids = folder
    names) into the dataset ``out`` (created if needed; ``dataset.json`` records the settings
    under ``config.annotate``)."""
    folders = select_shard(find_garment_folders(garments), shard, key=lambda f: f.name)
    ds = open_dataset(out, create=True, config=settings.config(), stage=STAGE)
    # Sample ids are folder names: a second folder of the same name (e.g. default_body/ and
    # random_body/ copies) would overwrite the first, so it fails instead.
    first: dict[str, Path] = {}
    unique, dupes = [], []
    for f in folders:
        if f.name in first:
            dupes.append({"id": f.name, "stage": STAGE, "source": str(f), "status": "failed",
                          "error": {"type": "SampleError", "message":
                                    f"{f}: sample id {f.name!r} already taken by {first[f.name]}"},
                          "failure_class": "error"})
        else:
            first[f.name] = f
            unique.append((f.name, str(f)))
    summary = _run("garment_folder", Path(out), unique, settings, workers, on_result, timeout_s,
                   executor, ray_address)
    for rec in dupes:
        ds.manifest.append(rec)
        summary.failed.append({"id": rec["id"], "error": rec["error"]})
        on_result(rec)
    return summary


def annotate_dataset(root: str | os.PathLike, settings: Settings, workers: int = 1,
                     on_result=lambda rec: None,
                     timeout_s: float | None = TIMEOUT_S,
                     shard: tuple[int, int] | None = None, executor: str = "local",
                     ray_address: str | None = None) -> tuple[Summary, list[str]]:
    """Annotate every rendered sample (one holding ``garment.ply``; of ``shard`` i/N only
    when given) of dataset ``root`` in place. Returns the summary and the ids of samples left
    alone because they are not rendered."""
    ds = open_dataset(root, config=settings.config(), stage=STAGE)
    ids = select_shard(ds.sample_ids(), shard)
    rendered = [i for i in ids if (ds.sample_dir(i) / "garment.ply").is_file()]
    other = [i for i in ids if i not in set(rendered)]
    return _run("rendered", Path(root), [(i, i) for i in rendered], settings, workers, on_result,
                timeout_s, executor, ray_address), other


__all__ = ["Settings", "Summary", "annotate_dataset", "annotate_garments",
           "find_garment_folders"]
