"""Render a batch of garment folders into a dataset: what to do (skip / resume / retry), the
worker pool, manifest records, and the dataset-level files (``splits.json``, ``stats.json``).

Safe against being killed at any moment: samples appear in ``samples/`` only complete (staging
folder + rename); a sample renamed into place whose worker died before reporting is recognised
on the next run and gets its ``done`` record then; leftovers of dead runs in ``.staging`` are
removed; one run at a time per dataset (a lock file).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from gcdts.dataset.executor import WorkItem
from gcdts.dataset.locks import exclusive_lock, process_alive
from gcdts.dataset.pools import make_pool
from gcdts.dataset.store import (DEFAULT_GARMENT_TEXTURE, VIEWS, Dataset, DatasetError,
                                 atomic_write_json, open_dataset, sample_garment_texture,
                                 select_shard, staging_host)
from gcdts.render.config import RenderConfig
from gcdts.render.job import STAGE, recover_record
from gcdts.render.subject import find_garment_folders
from gcdts.render.template import TemplateError, load_template

# What a worker runs per sample (a module path: the pool imports it in the worker).
WORKER_TARGET = "gcdts.render.job:worker_task"
# Settings that never change a pixel: a rerun may differ in these.
RUNTIME_KEYS = ("texture_cache",)
# Settings added after datasets were rendered without them: the value those datasets had.
ADDED_DEFAULTS = {"garment_texture": DEFAULT_GARMENT_TEXTURE}


def is_rendered(sample_dir: Path) -> bool:
    """Whether ``samples/<id>`` holds a complete render (it may also hold annotations)."""
    need = ["scene.json", "cameras.json", "garment.ply", "body.ply", "specification.json"]
    need += [f"views/{v}{s}" for v in VIEWS for s in (".png", "_panels.png", "_depth.exr")]
    return all((sample_dir / n).is_file() for n in need)


@contextlib.contextmanager
def dataset_lock(root: Path, shard: tuple[int, int] | None = None):
    """One ``gcdts render`` per dataset (per shard, with ``--shard i/N``) at a time."""
    root.mkdir(parents=True, exist_ok=True)
    name = ".render.lock" if shard is None else f".render.shard-{shard[0]}-of-{shard[1]}.lock"
    with exclusive_lock(root / name, "another `gcdts render` is writing this dataset"):
        yield


def clean_dead_staging(ds: Dataset) -> int:
    """Remove ``.staging/<id>.<pid>.<host>-<rand>`` folders whose writer process (on this
    machine) is gone; other machines' folders are theirs to clean."""
    stage = ds.root / ".staging"
    if not stage.is_dir():
        return 0
    n = 0
    host = staging_host()
    for p in stage.iterdir():
        parts = p.name.rsplit(".", 2)
        if len(parts) == 3 and "-" in parts[2] and parts[2].rsplit("-", 1)[0] != host:
            continue
        pid = int(parts[1]) if len(parts) == 3 and parts[1].isdigit() else None
        if pid is None or not process_alive(pid):
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
            n += 1
    return n


def config_record(config: RenderConfig) -> dict:
    """What ``dataset.json`` keeps under ``config.render``: every setting plus the full content
    of the templates used (so the record stands without the files)."""
    templates = {}
    for path in list(config.lighting) + [config.camera_rig]:
        try:
            templates[str(path)] = load_template(path).to_config()
        except TemplateError as exc:
            templates[str(path)] = {"error": str(exc)}
    return {"settings": config.to_dict(), "templates": templates}


def config_differences(old: dict, new: dict) -> list[str]:
    diffs = []
    os_, ns = old.get("settings", {}), new.get("settings", {})
    for k in sorted(set(os_) | set(ns)):
        if k in RUNTIME_KEYS:
            continue
        if os_.get(k, ADDED_DEFAULTS.get(k)) != ns.get(k, ADDED_DEFAULTS.get(k)):
            diffs.append(k)
    if old.get("templates") != new.get("templates"):
        diffs.append("templates (content)")
    return diffs


@dataclass
class Plan:
    todo: list[tuple[str, Path]] = field(default_factory=list)
    done: list[str] = field(default_factory=list)
    failed_before: list[str] = field(default_factory=list)
    recovered: list[str] = field(default_factory=list)
    blocked: dict[str, str] = field(default_factory=dict)
    restyle: list[str] = field(default_factory=list)    # rendered in another garment texture mode


def rendered_mode(sample_dir: Path, record: dict | None) -> str:
    """The garment texture mode a rendered sample has: from its last ``done`` render line, else
    from its ``scene.json`` (a sample recovered without a line), "tileable" when neither says."""
    if record and record.get("status") == "done":
        return record.get("garment_texture", DEFAULT_GARMENT_TEXTURE)
    return sample_garment_texture(sample_dir)


def plan_run(ds: Dataset, garment_roots, only=(), retry_failed=False, limit=None,
             shard: tuple[int, int] | None = None, garment_texture: str = "tileable") -> Plan:
    """What to do with every garment folder under the roots. A sample rendered in another
    garment texture mode than ``garment_texture`` is rendered again (it replaces the old one):
    the mode decides every garment pixel, so it is part of what a rendered sample is made of."""
    folders = find_garment_folders(garment_roots)
    by_id = {f.name: f for f in folders}
    by_id = dict(select_shard(by_id.items(), shard, key=lambda kv: kv[0]))
    if only:
        missing = [i for i in only if i not in by_id]
        if missing:
            raise DatasetError(f"--only {missing[0]!r}: no such garment folder under the inputs")
        by_id = {i: by_id[i] for i in only}
    latest = ds.manifest.latest(stage=STAGE)
    plan = Plan()
    for sid in sorted(by_id):
        sdir = ds.sample_dir(sid)
        if sdir.exists():
            if is_rendered(sdir):
                if rendered_mode(sdir, latest.get(sid)) != garment_texture:
                    if latest.get(sid, {}).get("status") == "failed" and not retry_failed:
                        plan.failed_before.append(sid)     # its re-render failed: as any failure
                        continue
                    plan.restyle.append(sid)
                    plan.todo.append((sid, by_id[sid]))
                    continue
                if latest.get(sid, {}).get("status") != "done":
                    plan.recovered.append(sid)
                plan.done.append(sid)
            else:
                plan.blocked[sid] = (f"{sdir} exists but holds no complete render (written by "
                                     "another stage?): move it away to render this sample")
            continue
        if latest.get(sid, {}).get("status") == "failed" and not retry_failed:
            plan.failed_before.append(sid)
            continue
        plan.todo.append((sid, by_id[sid]))
    if limit is not None:
        plan.todo = plan.todo[:max(0, int(limit))]
    return plan


def write_stats(ds: Dataset, splits: dict) -> dict:
    """``stats.json``: per-channel mean/std of the RGB views over the train split, from the
    per-sample sums in the manifest (exact, no image is re-read)."""
    latest = ds.manifest.latest(stage=STAGE)
    which = "train"
    ids = [i for i in splits.get("train", []) if latest.get(i, {}).get("image_stats")]
    if not ids:
        which = "all (train split empty)"
        ids = [i for i, r in latest.items() if r.get("status") == "done" and r.get("image_stats")]
    n, s, sq = 0, np.zeros(3), np.zeros(3)
    for i in ids:
        st = latest[i]["image_stats"]
        n += st["n"]
        s += np.asarray(st["sum"])
        sq += np.asarray(st["sumsq"])
    mean = (s / n) if n else None
    std = np.sqrt(np.maximum(sq / n - mean ** 2, 0.0)) if n else None
    stats = {"images": "views/<view>.png, RGB, values = 8-bit / 255, every pixel (background too)",
             "computed_over": which, "n_samples": len(ids), "n_pixels": int(n),
             "mean": mean.tolist() if n else None, "std": std.tolist() if n else None}
    atomic_write_json(ds.root / "stats.json", stats)
    return stats


@dataclass
class RunSummary:
    rendered: int = 0
    failed: list[tuple[str, dict]] = field(default_factory=list)
    plan: Plan | None = None
    stats: dict | None = None
    seconds: float = 0.0


def render_dataset(garment_roots, out, config: RenderConfig, *, workers=1, threads=None,
                   items_per_worker=20, max_worker_mb=4000.0, timeout_s=900.0, only=(),
                   retry_failed=False, limit=None, force_config=False, shard=None,
                   executor: str = "local", ray_address: str | None = None,
                   on_start: Callable[[Plan], None] | None = None,
                   on_result: Callable[[dict], None] | None = None) -> RunSummary:
    """Render every garment folder under ``garment_roots`` that is not done yet into ``out``.

    ``executor``: "local" (``workers`` subprocesses here) or "ray" (one Ray task per sample,
    each declaring ``threads`` CPUs (default 1) and ``max_worker_mb`` memory, on the cluster at
    ``ray_address`` or a local Ray instance; ``workers`` > 1 then caps the samples in flight)."""
    t0 = time.monotonic()
    root = Path(out)
    with dataset_lock(root, shard):
        record = config_record(config)
        if (root / "dataset.json").exists():
            old = open_dataset(root).info.get("config", {}).get(STAGE)
            if old and not force_config:
                diffs = config_differences(old, record)
                if diffs:
                    raise DatasetError("this dataset was rendered with other settings ("
                                       + ", ".join(diffs) + "): render into a new --out, or pass "
                                       "--force-config to mix them" + (
                                           " (samples of another garment texture mode are then "
                                           "rendered again, replacing the old ones)"
                                           if "garment_texture" in diffs else ""),
                                       file=root / "dataset.json")
        ds = open_dataset(root, create=True, config=record, stage=STAGE)
        clean_dead_staging(ds)
        plan = plan_run(ds, garment_roots, only, retry_failed, limit, shard,
                        config.garment_texture)
        for sid in plan.recovered:
            ds.manifest.append({"id": sid, "stage": STAGE, "status": "done",
                                **recover_record(ds.sample_dir(sid))})
        summary = RunSummary(plan=plan)
        for sid, why in plan.blocked.items():
            err = {"type": "DatasetError", "message": why}
            ds.manifest.append({"id": sid, "stage": STAGE, "status": "failed", "error": err,
                                "failure_class": "error"})
            summary.failed.append((sid, err))
            if on_result:
                on_result({"id": sid, "status": "failed", "error": err})
        if on_start:
            on_start(plan)
        if executor == "ray":
            n_threads = threads or 1
        else:
            n_threads = threads or max(1, (os.cpu_count() or 1) // max(1, workers))
        restyle = set(plan.restyle)
        items = [WorkItem(sid, {"garment_dir": str(folder), "dataset": str(root),
                                "config": config.to_dict(), "threads": n_threads,
                                "replace": sid in restyle})
                 for sid, folder in plan.todo]
        sources = {sid: str(folder) for sid, folder in plan.todo}
        pool = make_pool(executor, WORKER_TARGET,
                         workers=workers if executor == "local" or workers > 1 else None,
                         items_per_worker=items_per_worker, timeout_s=timeout_s,
                         max_rss_mb=max_worker_mb, log_dir=root / "logs",
                         env={"OMP_NUM_THREADS": n_threads}, ray_address=ray_address,
                         cpus_per_item=n_threads)
        for res in pool.run(items):
            if res.ok:
                rec = {"id": res.id, "stage": STAGE, "status": "done", **res.value,
                       "worker": {"pid": res.pid, "rss_mb": res.rss_mb}}
                summary.rendered += 1
            else:
                rec = {"id": res.id, "stage": STAGE, "status": "failed", "source": sources[res.id],
                       "error": {k: res.error.get(k) for k in ("type", "message", "file", "location")
                                 if res.error.get(k) is not None},
                       "failure_class": res.failure_class,
                       "seconds": {"total": round(res.seconds, 3)},
                       "worker": {"pid": res.pid, "rss_mb": res.rss_mb}}
                summary.failed.append((res.id, rec["error"]))
            ds.manifest.append(rec)
            if on_result:
                on_result(rec)
        splits = ds.write_splits()
        summary.stats = write_stats(ds, splits)
    summary.seconds = time.monotonic() - t0
    return summary
