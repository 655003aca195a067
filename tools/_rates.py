"""Shared by the benchmarks: write a measured per-stage rate into ``docs/rates.json``, the one
table ``gcdts plan`` reads (``--record-rates`` on ``tools/bench_drape.py manifest``,
``bench_render.py``, ``bench_annotate.py``, ``bench_qa.py``). The benchmarks also print their
figures for ``docs/benchmarks.md``; this keeps the plan's numbers the measured ones, not a copy."""

from __future__ import annotations

import json
import shlex
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RATES = REPO / "docs" / "rates.json"
# the docs/benchmarks.md section each stage's benchmark prints its figures for: a recorded
# rate cites it (tests/test_plan.py checks the committed table does)
SECTIONS = {"drape": "Draping", "render": "Rendering", "annotate": "Annotation", "qa": "QA"}


def add_flag(parser) -> None:
    """``--record-rates [FILE]`` on a benchmark's argument parser."""
    parser.add_argument("--record-rates", nargs="?", const=str(RATES), default=None,
                        metavar="FILE", help=f"write the measured rate into FILE [default: "
                                             f"{RATES.relative_to(REPO)}] for `gcdts plan`")


def record_rate(stage: str, path: str | Path | None = None, *, source: str, **values) -> dict:
    """Update ``stages[stage]`` of the rates table with ``values`` (e.g.
    ``cpu_seconds_per_sample``, ``disk_mb_per_sample``, ``pass_rate``), today's date (UTC), the
    benchmark's command line and ``source`` (prefixed with the docs/benchmarks.md section the
    stage's figures go to, ``SECTIONS``); the other stages and fields are kept. The table
    is checked with ``gcdts plan``'s own reader before it replaces the old one (atomically)."""
    sys.path.insert(0, str(REPO))
    from gcdts.dataset.plan import load_rates
    from gcdts.dataset.store import atomic_write_bytes
    path = Path(path) if path is not None else RATES
    doc = json.loads(path.read_text()) if path.exists() else {"schema": 1, "stages": {}}
    rec = doc.setdefault("stages", {}).setdefault(stage, {})
    rec.update({k: (round(v, 4) if isinstance(v, float) else v) for k, v in values.items()})
    rec["measured"] = time.strftime("%Y-%m-%d", time.gmtime())
    rec["command"] = " ".join(shlex.quote(a) for a in [Path(sys.executable).name, *sys.argv])
    section = SECTIONS.get(stage)
    rec["source"] = f"docs/benchmarks.md § {section}: {source}" if section else source
    if "notes" not in values:
        rec.pop("notes", None)            # they described the previous measurement
    tmp = path.with_name(f".{path.name}.check")
    tmp.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
    try:
        if set(doc["stages"]) >= {"drape", "render", "annotate", "qa"}:
            load_rates(tmp)                        # refuse to write a table plan cannot read
    finally:
        tmp.unlink(missing_ok=True)
    atomic_write_bytes(path, (json.dumps(doc, indent=1, ensure_ascii=False) + "\n").encode())
    print(f"recorded {stage} rate in {path}: "
          + ", ".join(f"{k} {v}" for k, v in values.items()))
    return rec
