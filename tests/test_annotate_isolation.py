"""An annotate batch runs its samples in worker subprocesses: a sample whose worker dies (here a
real SIGSEGV in the worker, through a wrapped pool target) fails alone with its failure class,
the others annotate with the same bytes as in-process, and the exit status is non-zero.

``crashing_task`` runs in the pool's subprocesses (importable there: the pool passes sys.path)."""

from __future__ import annotations

import os
import signal
from pathlib import Path

from click.testing import CliRunner

from gcdts.annotate import batch
from gcdts.cli import main
from gcdts.dataset import open_dataset, sha256_file
from test_annotate_synthetic import EXAMPLES, make_gcd_sample

CRASH = "crash_skirt"


def crashing_task(payload: dict) -> dict:
    """The real annotate pool target, except that the worker segfaults on ``CRASH``."""
    if Path(payload["item"]).name == CRASH:
        os.kill(os.getpid(), signal.SIGSEGV)
    return batch.worker_task(payload)


def test_a_crashing_sample_fails_alone(tmp_path, monkeypatch):
    root = tmp_path / "garments"
    make_gcd_sample(EXAMPLES / "skirt_2panel_specification.json", root, "good_skirt")
    make_gcd_sample(EXAMPLES / "skirt_2panel_specification.json", root, CRASH)
    make_gcd_sample(EXAMPLES / "top_dart_specification.json", root, "good_dart")
    monkeypatch.setattr(batch, "TARGET", f"{__name__}:crashing_task")
    out = tmp_path / "ds"
    res = CliRunner().invoke(main, ["annotate", "--garments", str(root), "--out", str(out)])
    assert res.exit_code == 1, res.output
    assert "2 annotated, 0 already current, 1 failed" in res.output
    assert f"FAIL {CRASH}: WorkerCrashed" in res.output and "SIGSEGV" in res.output
    ds = open_dataset(out)
    latest = ds.manifest.latest("annotate")
    assert latest[CRASH]["status"] == "failed" and latest[CRASH]["failure_class"] == "signal"
    assert latest[CRASH]["source"] == str(root / CRASH)
    assert {latest[i]["status"] for i in ("good_skirt", "good_dart")} == {"done"}
    assert ds.sample_ids() == ["good_dart", "good_skirt"]      # nothing half written
    # the worker's annotations are the in-process ones, byte for byte
    ref = tmp_path / "ref"
    monkeypatch.setattr(batch, "TARGET", "gcdts.annotate.batch:worker_task")
    res = CliRunner().invoke(main, ["annotate", "--garments", str(root), "--out", str(ref),
                                    "--workers", "0"])
    assert res.exit_code == 0 and "3 annotated" in res.output
    for sid in ("good_skirt", "good_dart"):
        assert (sha256_file(out / "samples" / sid / "annotation.npz")
                == sha256_file(ref / "samples" / sid / "annotation.npz"))
    # a rerun annotates the crashed sample only; the others are current
    res = CliRunner().invoke(main, ["annotate", "--garments", str(root), "--out", str(out)])
    assert res.exit_code == 0 and "1 annotated, 2 already current, 0 failed" in res.output


def test_an_error_raised_by_a_sample_is_class_error(tmp_path):
    root = tmp_path / "garments"
    good = make_gcd_sample(EXAMPLES / "skirt_2panel_specification.json", root, "good_skirt")
    bad = root / "broken"
    bad.mkdir()
    for p in good.iterdir():
        (bad / p.name).write_bytes(p.read_bytes())
    next(bad.glob("*_sim_segmentation.txt")).write_text("no_such_panel\n")
    res = CliRunner().invoke(main, ["annotate", "--garments", str(root), "--out",
                                    str(tmp_path / "ds"), "--workers", "2"])
    assert res.exit_code == 1 and "1 annotated" in res.output
    rec = open_dataset(tmp_path / "ds").manifest.latest("annotate")["broken"]
    assert rec["status"] == "failed" and rec["failure_class"] == "error"
