"""The worker pool: one bad item (exception, segfault, hang, memory) never costs the others.

The worker functions below run in the pool's subprocesses (this module is importable there
because the pool passes ``sys.path`` on)."""

from __future__ import annotations

import os
import signal
import time

import pytest

from gcdts.dataset.executor import WorkerPool, WorkItem
from gcdts.errors import SampleError

_HOARD = []


def work(payload: dict) -> dict:
    """Test worker: behaves as ``payload["do"]`` says."""
    do = payload.get("do", "ok")
    if do == "raise":
        raise SampleError("broken input", file="/x/y.ply", sample=payload.get("id"))
    if do == "value_error":
        raise ValueError("plain failure")
    if do == "segfault":
        os.kill(os.getpid(), signal.SIGSEGV)
    if do == "exit":
        os._exit(3)
    if do == "hang":
        time.sleep(60)
    if do == "hoard":
        _HOARD.append(bytearray(200 * 1024 * 1024))
        for i in range(0, len(_HOARD[-1]), 4096):      # touch the pages so they count in RSS
            _HOARD[-1][i] = 1
    if payload.get("sleep"):
        time.sleep(payload["sleep"])
    if do == "noisy":
        print("garbage on stdout {not json")
        os.write(1, b"\n{\"id\": \"fake\"}\n")
    if do == "bpy":
        import bpy
        return {"blender": list(bpy.app.version)}
    return {"x2": payload.get("x", 0) * 2, "pid": os.getpid()}


def _run(items, **kw):
    pool = WorkerPool(f"{__name__}:work", **kw)
    return {r.id: r for r in pool.run(items)}


def test_all_items_done_with_values_and_two_workers():
    items = [WorkItem(f"s{i}", {"x": i, "sleep": 0.4}) for i in range(6)]
    res = _run(items, workers=2, items_per_worker=10)
    assert sorted(res) == sorted(i.id for i in items)
    assert all(r.ok for r in res.values())
    assert [res[f"s{i}"].value["x2"] for i in range(6)] == [2 * i for i in range(6)]
    assert len({r.pid for r in res.values()}) == 2            # both workers were used
    assert all(r.rss_mb and r.rss_mb > 1 for r in res.values())


def test_exceptions_fail_only_their_item_with_a_clear_reason():
    items = [WorkItem("a", {"x": 1}), WorkItem("b", {"do": "raise", "id": "b"}),
             WorkItem("c", {"do": "value_error"}), WorkItem("d", {"x": 4})]
    res = _run(items, workers=1)
    assert res["a"].ok and res["d"].ok and res["d"].value["x2"] == 8
    assert not res["b"].ok and res["b"].error["type"] == "SampleError"
    assert res["b"].error["file"] == "/x/y.ply" and "broken input" in res["b"].error["message"]
    assert res["c"].error["type"] == "ValueError" and "plain failure" in res["c"].error["message"]
    assert res["a"].pid == res["d"].pid                      # an exception does not kill the worker


def test_segfault_and_exit_fail_only_that_item(tmp_path):
    items = [WorkItem("a", {}), WorkItem("boom", {"do": "segfault"}), WorkItem("b", {}),
             WorkItem("quit", {"do": "exit"}), WorkItem("c", {"x": 5})]
    res = _run(items, workers=1, log_dir=tmp_path)
    assert res["a"].ok and res["b"].ok and res["c"].ok and res["c"].value["x2"] == 10
    assert res["boom"].error["type"] == "WorkerCrashed" and "SIGSEGV" in res["boom"].error["message"]
    assert "status 3" in res["quit"].error["message"]
    assert str(tmp_path) in res["boom"].error["message"]      # points at the worker's log
    assert len({res[k].pid for k in "abc"}) == 3              # a fresh worker after each crash


def test_hang_times_out_and_the_run_goes_on():
    items = [WorkItem("slow", {"do": "hang"}), WorkItem("fast", {"x": 2})]
    t = time.monotonic()
    res = _run(items, workers=1, timeout_s=3)
    assert time.monotonic() - t < 30
    assert res["slow"].error["type"] == "Timeout"
    assert res["fast"].ok and res["fast"].value["x2"] == 4


def test_workers_are_recycled_after_n_items():
    items = [WorkItem(f"s{i}", {}) for i in range(5)]
    res = _run(items, workers=1, items_per_worker=2)
    pids = [res[f"s{i}"].pid for i in range(5)]
    assert pids[0] == pids[1] != pids[2] == pids[3] != pids[4]


def test_workers_are_recycled_past_the_memory_cap():
    items = [WorkItem("big", {"do": "hoard"}), WorkItem("next", {})]
    res = _run(items, workers=1, items_per_worker=10, max_rss_mb=150)
    assert res["big"].ok and res["big"].rss_mb > 150
    assert res["next"].ok and res["next"].pid != res["big"].pid


def test_worker_output_cannot_corrupt_the_protocol(tmp_path):
    items = [WorkItem("n", {"do": "noisy", "x": 3}), WorkItem("m", {"x": 1})]
    res = _run(items, workers=1, log_dir=tmp_path)
    assert set(res) == {"n", "m"} and res["n"].ok and res["n"].value["x2"] == 6
    assert "garbage on stdout" in (tmp_path / "worker-0.log").read_text()


def test_an_unimportable_target_fails_every_item_clearly():
    pool = WorkerPool("gcdts_no_such_module:work", workers=1)
    res = list(pool.run([WorkItem("a", {}), WorkItem("b", {})]))
    assert sorted(r.id for r in res) == ["a", "b"]
    assert all(not r.ok and "gcdts_no_such_module" in r.error["message"] for r in res)


@pytest.mark.parametrize("n", [0])
def test_no_items_no_workers(n):
    assert list(WorkerPool(f"{__name__}:work").run([])) == []


def test_child_pythonpath_drops_the_script_folders_an_import_of_bpy_adds(tmp_path, monkeypatch):
    """The defect: after ``import bpy`` in the parent, sys.path holds bpy/5.0/scripts/modules,
    whose pure-Python bpy package shadowed the real module in every worker started later."""
    import sys

    from gcdts.dataset.executor import child_pythonpath
    pkg = tmp_path / "site" / "bpy"
    (pkg / "5.0" / "scripts" / "modules").mkdir(parents=True)
    (pkg / "5.0" / "scripts" / "startup").mkdir()
    (pkg / "__init__.py").write_text("")
    user = tmp_path / ".config" / "blender" / "5.0" / "scripts" / "addons" / "modules"
    user.mkdir(parents=True)
    keep = [str(tmp_path / "site"), str(tmp_path / "src"), str(tmp_path / "scripts")]
    added = [str(pkg / "5.0" / "scripts" / "startup"), str(pkg / "5.0" / "scripts" / "modules"),
             str(user)]
    monkeypatch.setattr(sys, "path", [added[0], keep[0], added[1], keep[1], added[2], keep[2]])
    assert child_pythonpath().split(os.pathsep) == keep


@pytest.mark.blender
def test_a_worker_imports_bpy_after_its_parent_did():
    """The order dependence once seen in full test runs: a process that has imported bpy starts a
    pool whose worker imports bpy too (a render worker after an in-process Blender test)."""
    import json
    import subprocess
    import sys
    from pathlib import Path
    code = ("import bpy, json; from gcdts.dataset.executor import WorkerPool, WorkItem; "
            "r = list(WorkerPool('test_executor:work', timeout_s=120).run("
            "[WorkItem('a', {'do': 'bpy'})])); print(json.dumps([r[0].ok, r[0].error]))")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parent), *sys.path]))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.strip().splitlines()[-1]) == [True, None]
