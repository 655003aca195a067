"""gcdts qa counts failed samples by failure class (timeout, oom, signal, exit, error), in
qa.json and in the report, from each sample's last attempt per stage (records written before
classes existed are classified from their error); and its checker workers are WorkerPool
subprocesses: a sample whose checker segfaults is one unreadable sample, the others are checked.

``crashing_check`` runs in the pool's subprocesses (importable there: the pool passes sys.path)."""

import json
import os
import re
import signal
from pathlib import Path

from gcdts.dataset import Manifest
from gcdts.dataset.executor import FAILURE_CLASSES
from gcdts.qa import run, run_qa


def crashing_check(payload: dict) -> dict:
    """The real QA target, except that the worker segfaults on the dataset's first sample."""
    folder = Path(payload["folder"])
    if folder.name == sorted(p.name for p in folder.parent.iterdir())[0]:
        os.kill(os.getpid(), signal.SIGSEGV)
    return run.check_task(payload)


def test_qa_counts_failure_classes_and_survives_a_crashing_checker(gcd_sample_dirs, tmp_path,
                                                                    monkeypatch):
    from gcdts.testing.fake_render import fake_rendered_dataset
    root = tmp_path / "ds"
    fake_rendered_dataset(gcd_sample_dirs[1:3], root, size=64)
    m = Manifest(root / "manifest.jsonl")
    for i, fc in enumerate(FAILURE_CLASSES):
        m.append({"id": f"r{i}", "stage": "render", "status": "failed", "failure_class": fc,
                  "error": {"type": "X", "message": f"failed {fc}"}})
    # an old record without a class: read from the pool's error type and message
    m.append({"id": "old", "stage": "annotate", "status": "failed",
              "error": {"type": "WorkerCrashed", "message": "worker process killed by SIGSEGV"}})
    # only the last attempt counts: this one failed by timeout, then was done
    m.append({"id": "again", "stage": "drape", "status": "failed", "failure_class": "timeout",
              "error": {"type": "Timeout", "message": "no result after 900 s"}})
    m.append({"id": "again", "stage": "drape", "status": "done"})
    monkeypatch.setattr(run, "QA_TARGET", f"{__name__}:crashing_check")
    res = run_qa(root, tmp_path / "qa", workers=2)

    fc = res.summary["failure_classes"]
    assert fc["by_stage"]["render"] == {k: 1 for k in FAILURE_CLASSES}
    assert fc["by_stage"]["annotate"] == {"timeout": 0, "oom": 0, "signal": 1, "exit": 0,
                                          "error": 0}
    assert "drape" not in fc["by_stage"]
    assert fc["total"] == {"timeout": 1, "oom": 1, "signal": 2, "exit": 1, "error": 1}
    qa = json.loads((tmp_path / "qa" / "qa.json").read_text())
    assert qa["failure_classes"] == fc
    html = (tmp_path / "qa" / "report.html").read_text()
    assert "".join(f"<th>{k}</th>" for k in FAILURE_CLASSES) in html
    row = re.search(r"<td>all stages</td>((?:<td[^>]*>[^<]*</td>)+)", html)
    assert row and re.findall(r">(\d+)<", row.group(1)) == ["1", "1", "2", "1", "1"]

    first, second = sorted(p.name for p in (root / "samples").iterdir())
    flags = {r["id"]: r["flags"] for r in qa["samples"]}
    (crash,) = [f for f in flags[first] if f["check"] == "qa"]
    assert crash["severity"] == "error" and "WorkerCrashed (signal)" in crash["message"]
    assert "SIGSEGV" in crash["message"]
    assert not any(f["check"] == "qa" for f in flags.get(second, []))
    assert res.summary["counts"]["samples_checked"] == 2
    assert res.summary["counts"]["with_views"] == 1            # the crashed one read nothing
    assert res.exit_code("error") == 1
