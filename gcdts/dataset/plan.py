"""``gcdts plan``: what a dataset of N samples costs on a cluster, per stage, from measured rates.

The rates live in one machine-readable table, ``docs/rates.json``, which the benchmarks write
(``tools/bench_*.py --record-rates`` through ``tools/_rates.py``) and ``docs/benchmarks.md``
explains; nothing here is typed in twice. Per stage::

    {"cpu_seconds_per_sample": s,      # CPU seconds of one sample (a drape: one attempt)
     "cores_per_task": c,              # cores one sample's task uses at once (default 1)
     "pass_rate": p,                   # fraction of attempts that give a sample (default 1)
     "disk_mb_per_sample": d,          # what a kept sample adds on disk, MB (10^6 bytes)
     "gpu_seconds_per_sample": g|null, # with --gpus, when measured
     "measured": "YYYY-MM-DD", "command": "...", "source": "docs/benchmarks.md § ..."}

Arithmetic (the stages run one after another, each over the survivors of the ones before):

- attempts of stage k = ceil(N / product of the pass rates of stage k and every later stage),
  so that N samples come out at the end;
- CPU-hours = attempts × cpu_seconds_per_sample / 3600;
- wall = ceil(attempts / tasks) × task time, with tasks = floor(C / c) side by side, each
  taking cpu_seconds_per_sample / c (c = cores_per_task, or C when the cluster has fewer):
  perfect scaling otherwise, no start-up, no queueing; with G GPUs and a measured GPU rate,
  wall = ceil(attempts / G) × gpu_seconds_per_sample and no CPU-hours;
- disk = N × disk_mb_per_sample (failed attempts write nothing).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from gcdts.errors import GcdtsError

STAGES = ("drape", "render", "annotate", "qa")
DEFAULT_RATES = Path(__file__).resolve().parents[2] / "docs" / "rates.json"
FIELDS = {"cpu_seconds_per_sample", "cores_per_task", "pass_rate", "disk_mb_per_sample",
          "gpu_seconds_per_sample", "measured", "command", "source", "notes"}


class RatesError(GcdtsError):
    """The rates table is missing, not JSON, or has a missing or impossible value."""


def _number(stage: str, key: str, value, path, *, minimum: float = 0.0, strict: bool = True,
            maximum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RatesError(f"stages.{stage}.{key} must be a number, got {value!r}", file=path)
    if (value <= minimum if strict else value < minimum) or (maximum is not None and value > maximum):
        bound = f"> {minimum:g}" if strict else f">= {minimum:g}"
        raise RatesError(f"stages.{stage}.{key} must be {bound}"
                         + (f" and <= {maximum:g}" if maximum is not None else "")
                         + f", got {value!r}", file=path)
    return float(value)


def load_rates(path: str | os.PathLike | None = None) -> dict[str, dict]:
    """The validated per-stage rates of ``path`` (default ``docs/rates.json``)."""
    path = Path(path) if path is not None else DEFAULT_RATES
    if not path.is_file():
        raise RatesError("rates table not found (written by the benchmarks' --record-rates; "
                         "pass --rates FILE)", file=path)
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise RatesError(f"invalid JSON: {exc.msg} (line {exc.lineno})", file=path) from exc
    stages = doc.get("stages") if isinstance(doc, dict) else None
    if not isinstance(stages, dict):
        raise RatesError("no \"stages\" object", file=path)
    out = {}
    for stage in STAGES:
        rec = stages.get(stage)
        if not isinstance(rec, dict):
            raise RatesError(f"no rates for stage {stage!r}", file=path)
        unknown = sorted(set(rec) - FIELDS)
        if unknown:
            raise RatesError(f"stages.{stage}: unknown key {unknown[0]!r}", file=path)
        if "cpu_seconds_per_sample" not in rec or "disk_mb_per_sample" not in rec:
            missing = "cpu_seconds_per_sample" if "cpu_seconds_per_sample" not in rec \
                else "disk_mb_per_sample"
            raise RatesError(f"stages.{stage}: missing {missing}", file=path)
        cores = rec.get("cores_per_task", 1)
        if isinstance(cores, bool) or not isinstance(cores, int) or cores < 1:
            raise RatesError(f"stages.{stage}.cores_per_task must be an integer >= 1, got "
                             f"{cores!r}", file=path)
        gpu = rec.get("gpu_seconds_per_sample")
        out[stage] = {
            "cpu_seconds_per_sample": _number(stage, "cpu_seconds_per_sample",
                                              rec["cpu_seconds_per_sample"], path),
            "cores_per_task": cores,
            "pass_rate": _number(stage, "pass_rate", rec.get("pass_rate", 1.0), path, maximum=1.0),
            "disk_mb_per_sample": _number(stage, "disk_mb_per_sample", rec["disk_mb_per_sample"],
                                          path, strict=False),
            "gpu_seconds_per_sample": None if gpu is None else
            _number(stage, "gpu_seconds_per_sample", gpu, path),
            "measured": str(rec.get("measured", "")), "source": str(rec.get("source", "")),
        }
    return out


@dataclass
class StagePlan:
    stage: str
    attempts: int
    cpu_hours: float
    wall_hours: float
    disk_gb: float
    on_gpu: bool


def plan(samples: int, cluster_cores: int, gpus: int = 0,
         rates: dict[str, dict] | None = None, stages=STAGES) -> list[StagePlan]:
    """Per stage (of ``stages``, in ``STAGES`` order; e.g. no drape for garments that come
    draped, as GCD's do) and a ``total`` row, for ``samples`` final samples."""
    if samples < 1 or cluster_cores < 1 or gpus < 0:
        raise RatesError(f"need --samples >= 1, --cluster-cores >= 1, --gpus >= 0 (got "
                         f"{samples}, {cluster_cores}, {gpus})")
    unknown = sorted(set(stages) - set(STAGES))
    if unknown or not stages:
        raise RatesError(f"unknown stage {unknown[0]!r} (stages: {', '.join(STAGES)})"
                         if unknown else "no stage to plan")
    rates = rates if rates is not None else load_rates()
    todo = [s for s in STAGES if s in set(stages)]
    rows = []
    for k, stage in enumerate(todo):
        r = rates[stage]
        survive = math.prod(rates[s]["pass_rate"] for s in todo[k:])
        attempts = math.ceil(samples / survive - 1e-9)
        cpu_h = attempts * r["cpu_seconds_per_sample"] / 3600.0
        on_gpu = bool(gpus) and r["gpu_seconds_per_sample"] is not None
        if on_gpu:
            wall_h = math.ceil(attempts / gpus) * r["gpu_seconds_per_sample"] / 3600.0
        else:
            cores = min(r["cores_per_task"], cluster_cores)       # fewer cores: a slower task
            tasks = cluster_cores // cores
            wall_h = math.ceil(attempts / tasks) * (r["cpu_seconds_per_sample"] / cores) / 3600.0
        rows.append(StagePlan(stage, attempts, 0.0 if on_gpu else cpu_h, wall_h,
                              samples * r["disk_mb_per_sample"] / 1000.0, on_gpu))
    rows.append(StagePlan("total", samples, sum(r.cpu_hours for r in rows),
                          sum(r.wall_hours for r in rows), sum(r.disk_gb for r in rows), False))
    return rows


def _hours(h: float) -> str:
    if h < 1:
        return f"{h * 60:.1f} min"
    if h < 48:
        return f"{h:.1f} h"
    return f"{h / 24:.1f} days"


def format_plan(rows: list[StagePlan], samples: int, cluster_cores: int, gpus: int,
                rates: dict[str, dict]) -> str:
    lines = [f"{samples} samples on {cluster_cores} cores" + (f" + {gpus} GPUs" if gpus else ""),
             "",
             "| stage | attempts | CPU-hours | wall | disk GB | rate (measured) |",
             "|---|---:|---:|---:|---:|---|"]
    for r in rows:
        if r.stage == "total":
            rate = ""
        else:
            x = rates[r.stage]
            rate = (f"{x['gpu_seconds_per_sample']:.3g} GPU-s/sample" if r.on_gpu else
                    f"{x['cpu_seconds_per_sample']:.3g} CPU-s/sample"
                    + (f", {x['cores_per_task']} cores/task" if x["cores_per_task"] > 1 else "")) \
                + (f", pass {x['pass_rate']:.0%}" if x["pass_rate"] < 1 else "") \
                + (f" ({x['measured']})" if x["measured"] else "")
        lines.append(f"| {r.stage} | {r.attempts:,.0f} | {r.cpu_hours:,.1f} | {_hours(r.wall_hours)} "
                     f"| {r.disk_gb:,.1f} | {rate} |")
    if gpus and not any(r.on_gpu for r in rows):
        lines.append("")
        lines.append("no stage has a measured GPU rate in the table: every stage is planned on "
                     "the CPU cores (--gpus changes nothing)")
    return "\n".join(lines)


__all__ = ["DEFAULT_RATES", "STAGES", "RatesError", "StagePlan", "format_plan", "load_rates",
           "plan"]
