"""Every way a worker can go wrong, in one run with good items between: exactly the bad items
fail, each with its failure class; a worker that dies right after answering costs nothing (the
answered item succeeds, the item sent to the dead worker runs on the next one); nothing raises
out of ``WorkerPool.run``.

The target below runs in the pool's subprocesses (importable there: the pool passes sys.path)."""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import time

from gcdts.dataset.executor import FAILURE_CLASSES, WorkerPool, WorkItem, failure_class_of

_HOARD = []


def _answer_and_die(payload: dict, close_input: bool) -> None:
    """Answer the item on the result pipe as the worker would, then die at once: the parent
    sees the answer, then (maybe after sending the next item into a closed pipe) EOF."""
    fd_in, fd_out = int(sys.argv[2]), int(sys.argv[3])
    if close_input:
        os.close(fd_in)        # the parent's next write gets EPIPE, deterministically
    line = {"id": payload["id"], "ok": True, "value": {"answered": payload["id"]},
            "seconds": 0.0, "rss_mb": 1.0}
    os.write(fd_out, (json.dumps(line) + "\n").encode())
    os._exit(0)


def _hoard(mb: int) -> None:
    block = bytearray(mb * 1024 * 1024)
    for i in range(0, len(block), 4096):          # touch the pages so they count in RSS
        block[i] = 1
    _HOARD.append(block)


def bad(payload: dict) -> dict:
    do = payload.get("do", "ok")
    if do == "segfault":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif do == "hang":
        time.sleep(60)
    elif do == "hoard":                       # past kill_rss_mb: the pool kills it
        _hoard(400)
        time.sleep(30)
    elif do == "sigkill_big":                 # killed from outside with the RSS near the limit
        _hoard(220)
        time.sleep(1.0)                       # let the pool sample it
        os.kill(os.getpid(), signal.SIGKILL)
    elif do == "sigkill_small":               # the same signal, far from the limit
        time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGKILL)
    elif do == "exit3":
        os._exit(3)
    elif do == "raise":
        raise ValueError("bad input value")
    elif do == "memory":
        raise MemoryError("cannot allocate")
    elif do == "answer_then_die":
        _answer_and_die(payload, close_input=True)
    elif do == "answer_then_exit":
        _answer_and_die(payload, close_input=False)
    elif do == "log":
        logging.getLogger("gcdts.testing.worker").info("working on %s", payload["id"])
        logging.getLogger("gcdts.testing.worker").debug("detail of %s", payload["id"])
    elif do == "not_json":
        return {"x": object()}
    return {"id": payload["id"], "pid": os.getpid()}


EXPECTED = {"segv": "signal", "hang": "timeout", "hoard": "oom", "killed_big": "oom",
            "killed_small": "signal", "exit3": "exit", "raise": "error", "memory": "oom"}


def test_every_failure_fails_its_item_only_with_its_class(tmp_path):
    plan = [("g0", "ok"), ("segv", "segfault"), ("g1", "ok"), ("hang", "hang"), ("g2", "ok"),
            ("hoard", "hoard"), ("g3", "ok"), ("killed_big", "sigkill_big"), ("g4", "ok"),
            ("killed_small", "sigkill_small"), ("g5", "ok"), ("exit3", "exit3"), ("g6", "ok"),
            ("raise", "raise"), ("g7", "ok"), ("memory", "memory"), ("g8", "ok"),
            ("answered1", "answer_then_die"), ("g9", "ok"), ("answered2", "answer_then_exit"),
            ("g10", "ok")]
    items = [WorkItem(i, {"id": i, "do": do}) for i, do in plan]
    pool = WorkerPool(f"{__name__}:bad", workers=1, timeout_s=4, max_rss_mb=250,
                      kill_rss_mb=300, poll_s=0.1, log_dir=tmp_path)
    results = list(pool.run(items))
    res = {r.id: r for r in results}
    assert sorted(res) == sorted(i for i, _ in plan) and len(results) == len(plan)
    failed = {r.id: r.failure_class for r in results if not r.ok}
    assert failed == EXPECTED
    for r in results:
        if r.ok:
            assert r.failure_class is None and r.value
        else:
            assert r.failure_class in FAILURE_CLASSES and r.error["message"]
            # the manifest's reading of the pool's error agrees with the class it gave
            assert failure_class_of({"error": r.error}) == r.failure_class
    assert res["segv"].error["signal"] == "SIGSEGV"
    assert res["killed_small"].error["signal"] == "SIGKILL"
    assert res["exit3"].error["exit_code"] == 3
    assert res["hoard"].error["type"] == "OutOfMemory" and "300" in res["hoard"].error["message"]
    assert "out of memory" in res["killed_big"].error["message"]
    assert res["raise"].error["type"] == "ValueError"
    # died right after answering: the answer counts, and the item that was sent to the dead
    # worker ran on a fresh one
    assert res["answered1"].value == {"answered": "answered1"}
    assert res["answered2"].value == {"answered": "answered2"}
    assert res["g9"].ok and res["g10"].ok and res["g9"].pid != res["answered1"].pid


def test_workers_dying_after_every_answer_lose_nothing():
    """Each worker answers one item and dies (its input pipe closed first): every item is
    answered once, the items sent to dead workers are put back, nothing raises."""
    items = [WorkItem(f"a{i}", {"id": f"a{i}", "do": "answer_then_die"}) for i in range(4)]
    results = list(WorkerPool(f"{__name__}:bad", workers=2).run(items))
    assert sorted(r.id for r in results) == ["a0", "a1", "a2", "a3"]
    assert all(r.ok and r.value == {"answered": r.id} for r in results)
    assert len({r.pid for r in results}) == 4


def test_failure_class_of_old_records():
    assert failure_class_of({"error": {"type": "Timeout", "message": "no result"}}) == "timeout"
    assert failure_class_of({"error": {"type": "WorkerCrashed",
                                       "message": "worker process killed by SIGSEGV"}}) == "signal"
    assert failure_class_of({"error": {"type": "WorkerCrashed",
                                       "message": "worker process exited with status 3"}}) == "exit"
    assert failure_class_of({"error": {"type": "SampleError", "message": "x"}}) == "error"
    assert failure_class_of({"failure_class": "oom", "error": {"type": "X"}}) == "oom"


def test_worker_log_records_reach_the_parent_at_its_level(caplog):
    """A worker logs at the parent's level; its records are logged again in the parent."""
    items = [WorkItem("a", {"id": "a", "do": "log"}), WorkItem("b", {"id": "b", "do": "not_json"})]
    with caplog.at_level(logging.INFO, logger="gcdts"):
        res = {r.id: r for r in WorkerPool(f"{__name__}:bad", workers=1).run(items)}
    assert res["a"].ok
    # a value JSON cannot carry fails its item (class error), the worker goes on
    assert not res["b"].ok and res["b"].error["type"] == "BadResult"
    assert res["b"].failure_class == "error" and res["b"].pid == res["a"].pid
    got = [(r.name, r.levelno, r.getMessage()) for r in caplog.records
           if r.name == "gcdts.testing.worker"]
    assert got == [("gcdts.testing.worker", logging.INFO, "[worker 0] working on a")]


def test_workers_that_die_before_ready_fail_the_items_instead_of_respawning_for_ever(
        tmp_path, monkeypatch):
    """A target whose import kills the process (no error to report): after three such deaths in
    a row the items fail, class ``exit`` with the status."""
    (tmp_path / "dies_on_import.py").write_text("import os\nos._exit(7)\n")
    monkeypatch.syspath_prepend(str(tmp_path))          # the pool passes sys.path on
    items = [WorkItem("a", {}), WorkItem("b", {})]
    t = time.monotonic()
    res = {r.id: r for r in WorkerPool("dies_on_import:work", workers=1).run(items)}
    assert time.monotonic() - t < 30
    assert sorted(res) == ["a", "b"]
    assert all(not r.ok and r.failure_class == "exit" and r.error["exit_code"] == 7
               and r.error["type"] == "WorkerStartFailed" for r in res.values())
