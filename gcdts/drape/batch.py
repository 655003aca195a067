"""A batch of drapes (``gcdts drape``) or synthesized samples (``gcdts synth``) into a dataset:
what to skip (resume), the worker pool, one manifest line per attempt, the progress bar.

Every payload runs in a :class:`~gcdts.dataset.executor.WorkerPool` subprocess (``workers`` of
them; 0: in this process, for debugging), or with ``executor="ray"`` as one Ray task
(:func:`gcdts.dataset.pools.make_pool`): a drape that segfaults, hangs past ``timeout_s`` or
blows up its memory fails alone, recorded with its ``failure_class``.
"""

from __future__ import annotations

import importlib
import logging
import sys
import time
from dataclasses import dataclass

from gcdts.dataset.executor import WorkItem, error_class
from gcdts.dataset.pools import make_pool
from gcdts.dataset.store import open_dataset

log = logging.getLogger(__name__)

DRAPE_TARGET = "gcdts.drape.job:drape_task"
ITEMS_PER_WORKER = 25
MAX_WORKER_MB = 6000.0


@dataclass
class BatchCounts:
    done: int = 0
    failed: int = 0
    skipped: int = 0


def failure_record(job_id: str, stage: str, error: dict | None, seconds: float,
                   failure_class: str) -> dict:
    """The manifest line of a failed payload: the error's type and message, its ``details``
    (a missed gate's quality, per-step seconds) spread into the record."""
    err = dict(error or {})
    details = dict(err.pop("details", {}) or {})
    rec = {"id": job_id, "stage": stage, "status": "failed",
           "error": {"type": err.get("type", "Error"), "message": err.get("message", ""),
                     **{k: err[k] for k in ("file", "location") if err.get(k) is not None}},
           "failure_class": failure_class,
           "seconds": details.pop("seconds", {"total": round(seconds, 3)})}
    rec.update(details)
    return rec


def _in_process(target: str, todo):
    """The payloads run here, one after the other, as (id, ok, value, error, seconds, class)."""
    module, _, attr = target.partition(":")
    task = getattr(importlib.import_module(module), attr)
    for job_id, payload in todo:
        t0 = time.perf_counter()
        try:
            yield job_id, True, task(payload), None, time.perf_counter() - t0, None
        except Exception as exc:     # noqa: BLE001 - every failure is recorded per sample
            to_dict = getattr(exc, "to_dict", None)
            err = to_dict() if callable(to_dict) else {"type": type(exc).__name__,
                                                        "message": str(exc)}
            yield job_id, False, None, err, time.perf_counter() - t0, error_class(err)


def run_drape_jobs(jobs, config: dict, out, *, workers: int, timeout_s: float | None, stage: str,
                   skip_failed: bool, progress_label: str,
                   target: str = DRAPE_TARGET, executor: str = "local",
                   ray_address: str | None = None) -> BatchCounts:
    """Run ``jobs`` ((id, payload) pairs) into the dataset ``out`` (created with ``config``
    recorded under ``config.<stage>``), resuming: ids already ``done`` (folder present) are
    skipped, and so are ids that failed before with ``skip_failed``. Appends one manifest record
    per attempt."""
    from tqdm import tqdm

    ds = open_dataset(out, create=True, config={k: v for k, v in config.items() if k != "out"},
                      stage=stage)
    latest = ds.manifest.latest(stage)
    counts = BatchCounts()
    todo = []
    for job_id, payload in jobs:
        rec = latest.get(job_id)
        if rec and rec.get("status") == "done" and ds.sample_dir(job_id).is_dir():
            counts.skipped += 1
        elif rec and rec.get("status") == "failed" and skip_failed:
            counts.skipped += 1
        else:
            todo.append((job_id, payload))
    bar = tqdm(total=len(todo), desc=progress_label, unit="garment", file=sys.stderr,
               disable=not todo)
    if workers > 0 or executor != "local":
        pool = make_pool(executor, target, workers=max(workers, 1), items_per_worker=ITEMS_PER_WORKER,
                         timeout_s=timeout_s, max_rss_mb=MAX_WORKER_MB, log_dir=ds.root / "logs",
                         ray_address=ray_address)
        results = ((r.id, r.ok, r.value, r.error, r.seconds, r.failure_class)
                   for r in pool.run([WorkItem(i, p) for i, p in todo]))
    else:
        results = _in_process(target, todo)
    for job_id, ok, value, error, seconds, fclass in results:
        if ok:
            counts.done += 1
            ds.manifest.append(value)
        else:
            counts.failed += 1
            rec = failure_record(job_id, stage, error, seconds, fclass or "error")
            ds.manifest.append(rec)
            log.info("%s %s failed (%s)", stage, job_id, rec["failure_class"])
            msg = f"FAIL {job_id}: {rec['error']['type']}: {rec['error']['message']}"
            if rec["error"].get("file"):
                msg += f" [{rec['error']['file']}]"        # as render's FAIL line names it
            tqdm.write(msg, file=sys.stderr)
        bar.set_postfix(done=counts.done, failed=counts.failed)
        bar.update(1)
    bar.close()
    return counts
