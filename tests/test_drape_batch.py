"""The drape / synth batch (gcdts.drape.batch.run_drape_jobs) with a stand-in drape target: a
payload whose worker segfaults, exits or hangs fails alone, recorded with its failure class;
reruns skip finished samples and retry failed ones (unless skip_failed); in-process (workers=0)
gives the same records.

``fake_drape`` runs in the pool's subprocesses (importable there: the pool passes sys.path)."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest

from gcdts.drape.batch import run_drape_jobs

TARGET = f"{__name__}:fake_drape"


def fake_drape(payload: dict) -> dict:
    """Writes samples/<id>/ and returns its done record, or fails as ``payload["do"]`` says."""
    do = payload.get("do")
    if do == "segfault":
        os.kill(os.getpid(), signal.SIGSEGV)
    if do == "exit":
        os._exit(5)
    if do == "hang":
        time.sleep(60)
    if do == "gate":
        from gcdts.drape.pipeline import DrapeError     # here: workers start faster without it
        raise DrapeError("quality gates missed: seam gap 3 cm", file=payload["id"]).with_record(
            {"quality": {"ok": False}}, {"simulate": 1.5})
    d = Path(payload["out"]) / "samples" / payload["id"]
    d.mkdir(parents=True, exist_ok=True)
    (d / "x.txt").write_text(payload["id"])
    return {"id": payload["id"], "stage": "drape", "status": "done"}


def _jobs(out, plan):
    return [(i, {"id": i, "out": str(out), "do": do}) for i, do in plan]


def _latest(out):
    recs = {}
    for line in (out / "manifest.jsonl").read_text().splitlines():
        r = json.loads(line)
        recs[r["id"]] = r
    return recs


PLAN = [("a", None), ("crash", "segfault"), ("b", None), ("quit", "exit"), ("hung", "hang"),
        ("gate", "gate"), ("c", None)]


def test_each_failure_fails_alone_with_its_class_and_reruns_resume(tmp_path):
    out = tmp_path / "ds"
    c = run_drape_jobs(_jobs(out, PLAN), {"out": str(out)}, out, workers=2, timeout_s=3,
                       stage="drape", skip_failed=False, progress_label="drape", target=TARGET)
    assert (c.done, c.failed, c.skipped) == (3, 4, 0)
    rec = _latest(out)
    assert {i: r["status"] for i, r in rec.items()} == {
        "a": "done", "b": "done", "c": "done", "crash": "failed", "quit": "failed",
        "hung": "failed", "gate": "failed"}
    assert {i: rec[i]["failure_class"] for i in ("crash", "quit", "hung", "gate")} == {
        "crash": "signal", "quit": "exit", "hung": "timeout", "gate": "error"}
    assert "SIGSEGV" in rec["crash"]["error"]["message"]
    # a missed gate's details (quality, per-step seconds) are in the record
    assert rec["gate"]["quality"] == {"ok": False} and rec["gate"]["seconds"] == {"simulate": 1.5}
    assert sorted(p.name for p in (out / "samples").iterdir()) == ["a", "b", "c"]
    # rerun: done ones skipped, failed ones tried again (the crashed one passes now) ...
    c = run_drape_jobs(_jobs(out, [("a", None), ("crash", None), ("gate", "gate")]),
                       {"out": str(out)}, out, workers=1, timeout_s=3, stage="drape",
                       skip_failed=False, progress_label="drape", target=TARGET)
    assert (c.done, c.failed, c.skipped) == (1, 1, 1)
    assert _latest(out)["crash"]["status"] == "done"
    # ... or skipped too with skip_failed
    c = run_drape_jobs(_jobs(out, PLAN), {"out": str(out)}, out, workers=1, timeout_s=3,
                       stage="drape", skip_failed=True, progress_label="drape", target=TARGET)
    assert (c.done, c.failed, c.skipped) == (0, 0, 7)


@pytest.mark.parametrize("workers", [0, 1])
def test_in_process_and_worker_records_agree(tmp_path, workers):
    out = tmp_path / "ds"
    plan = [("a", None), ("gate", "gate")]
    c = run_drape_jobs(_jobs(out, plan), {"out": str(out)}, out, workers=workers, timeout_s=30,
                       stage="drape", skip_failed=False, progress_label="drape", target=TARGET)
    assert (c.done, c.failed) == (1, 1)
    rec = _latest(out)
    assert rec["gate"]["failure_class"] == "error" and rec["gate"]["error"]["type"] == "DrapeError"
    assert "quality gates missed" in rec["gate"]["error"]["message"]
    assert rec["a"]["status"] == "done" and (out / "samples" / "a" / "x.txt").read_text() == "a"
