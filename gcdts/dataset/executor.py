"""A local pool of worker subprocesses in which a crash, a segfault or a hang fails one work
item, never the run. Generic: rendering uses it, draping or any other stage can.

Usage::

    pool = WorkerPool("gcdts.render.job:worker_task", workers=2, items_per_worker=20,
                      timeout_s=900, max_rss_mb=4000, log_dir=root / "logs")
    for result in pool.run([WorkItem("rand_X", {...}), ...]):
        ...  # TaskResult: id, ok, value | error, seconds, worker, rss_mb

How it works:

- each worker is ``python -m gcdts.dataset.executor`` running the target function
  ``module:function(payload: dict) -> dict`` (JSON in, JSON out) on one item at a time; items and
  results travel as JSON lines over two pipes of its own, so whatever the worker (or Blender
  inside it) prints goes to its log file and cannot corrupt the protocol;
- a worker is recycled (sent EOF, a fresh one started) after ``items_per_worker`` items or when
  its resident memory passes ``max_rss_mb``: libraries that leak across items (Blender does) are
  bounded;
- an item that raises returns an error result (``type``, ``message`` and, for
  :class:`~gcdts.errors.GcdtsError`, file / location); a worker that dies (signal, ``os._exit``)
  or exceeds ``timeout_s`` on an item is killed and that item alone fails;
- a worker acknowledges each item before it starts on it: an item sent to a worker that died
  before the acknowledgement (e.g. right after answering the previous item, or with its pipe
  already closed) never started, so it goes back to the queue (at most ``max_requeues`` times)
  instead of failing; a worker dying right after its answer costs nothing;
- every failed result has a ``failure_class`` (:data:`FAILURE_CLASSES`): ``timeout`` (killed
  after ``timeout_s``), ``oom`` (see below), ``signal`` (died by a signal the pool did not send,
  named in ``error["signal"]``), ``exit`` (exited with a non-zero status, ``error["exit_code"]``)
  or ``error`` (the target raised);
- ``oom``: the pool samples each busy worker's resident memory every ``poll_s``; a worker past
  ``kill_rss_mb`` is killed (``OutOfMemory``). A worker killed by a SIGKILL the pool did not send
  (the kernel's OOM killer, a cluster's memory enforcer) counts as ``oom`` when the last sample
  was at least :data:`OOM_NEAR` of the memory limit (``kill_rss_mb``, else ``max_rss_mb``), and
  so does a target raising ``MemoryError``;
- workers log at the parent's level (``gcdts -v``) into their log file and send each record up
  the result pipe, where the parent logs it again (``[worker N] ...``) under the same logger;
- workers die with the parent (``PR_SET_PDEATHSIG`` on Linux, and EOF on their item pipe).
"""

from __future__ import annotations

import importlib
import json
import logging
import os
import selectors
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

log = logging.getLogger(__name__)

FAILURE_CLASSES = ("timeout", "oom", "signal", "exit", "error")
# A SIGKILL the pool did not send is "oom" when the worker's last sampled resident memory was at
# least this share of its memory limit.
OOM_NEAR = 0.8
# Environment variable that carries the parent's log level to the workers.
LOG_LEVEL_ENV = "GCDTS_WORKER_LOG_LEVEL"


@dataclass
class WorkItem:
    id: str
    payload: dict


@dataclass
class TaskResult:
    id: str
    ok: bool
    value: dict | None = None
    error: dict | None = None
    seconds: float = 0.0
    worker: int = -1              # worker slot number
    pid: int = 0
    rss_mb: float | None = None   # the worker's resident memory after the item
    failure_class: str | None = None   # for a failed item: one of FAILURE_CLASSES


def _rss_mb(pid: int | str = "self") -> float | None:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def error_dict(exc: BaseException) -> dict:
    """JSON form of an exception: ``{"type", "message"}`` (+ file/location/sample for ours)."""
    to_dict = getattr(exc, "to_dict", None)
    if callable(to_dict):
        d = to_dict()
        d["text"] = str(exc)
        return d
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
    return {"type": type(exc).__name__, "message": f"{exc}{where}", "text": f"{type(exc).__name__}: {exc}"}


def _signal_name(code: int) -> str:
    try:
        return signal.Signals(-code).name
    except (ValueError, TypeError):
        return f"signal {-code}"


# ------------------------------------------------------------------------------------ worker side

def _set_pdeathsig() -> None:
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGKILL)          # PR_SET_PDEATHSIG
        except OSError:
            pass


class _Protocol:
    """The worker's result pipe: one JSON object a line, whole lines only (a lock: log records
    may come from the target's threads)."""

    def __init__(self, fd: int):
        self.out = os.fdopen(fd, "w", buffering=1)
        self.lock = threading.Lock()

    def send(self, obj: dict) -> None:
        line = json.dumps(obj) + "\n"
        with self.lock:
            self.out.write(line)


class _ForwardHandler(logging.Handler):
    """The worker's log records, sent to the parent, which logs them as its own (``gcdts -v``
    shows what workers do: recipe attempts, ...)."""

    def __init__(self, proto: _Protocol, level: int):
        super().__init__(level)
        self.proto = proto

    def emit(self, record):
        try:
            self.proto.send({"log": {"name": record.name, "level": record.levelno,
                                     "message": record.getMessage()}})
        except Exception:          # noqa: BLE001 - logging must never fail an item
            self.handleError(record)


def _worker_main(target: str, fd_in: int, fd_out: int) -> int:
    _set_pdeathsig()
    proto = _Protocol(fd_out)
    # The parent's log level (``gcdts -v``): records go to the worker's log file and to the
    # parent.
    env_level = os.environ.get(LOG_LEVEL_ENV, "")
    level = int(env_level) if env_level.isdigit() else logging.WARNING
    logging.basicConfig(level=level, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    logging.getLogger().addHandler(_ForwardHandler(proto, level))
    module, _, attr = target.partition(":")
    inp = os.fdopen(fd_in, "r")
    try:
        fn = getattr(importlib.import_module(module), attr)
    except Exception as exc:        # noqa: BLE001 - reported to the parent, which fails the item
        proto.send({"fatal": error_dict(exc)})
        return 1
    proto.send({"ready": True, "pid": os.getpid()})
    for line in inp:
        msg = json.loads(line)
        proto.send({"started": msg["id"]})
        t = time.perf_counter()
        try:
            value = fn(msg["payload"])
            res = {"id": msg["id"], "ok": True, "value": value}
        except Exception as exc:    # noqa: BLE001 - any failure of one item is that item's result
            res = {"id": msg["id"], "ok": False, "error": error_dict(exc)}
        res["seconds"] = time.perf_counter() - t
        res["rss_mb"] = _rss_mb()
        sys.stdout.flush()
        sys.stderr.flush()
        try:
            proto.send(res)
        except (TypeError, ValueError) as exc:     # a value JSON cannot carry: the target's bug
            proto.send({"id": msg["id"], "ok": False, "seconds": res["seconds"],
                        "rss_mb": res["rss_mb"],
                        "error": {"type": "BadResult", "message": f"the result is not JSON: {exc}",
                                  "text": f"BadResult: the result is not JSON: {exc}"}})
    return 0


# ------------------------------------------------------------------------------------ parent side

def error_class(error: dict | None) -> str:
    """The failure class of an error the target raised: ``oom`` for ``MemoryError``."""
    return "oom" if (error or {}).get("type") == "MemoryError" else "error"


def failure_class_of(record: dict) -> str:
    """The failure class of a failed manifest record: its ``failure_class``, else (records
    written before classes existed) read from the pool's error types and messages."""
    fc = record.get("failure_class")
    if fc in FAILURE_CLASSES:
        return fc
    err = record.get("error") or {}
    etype, msg = err.get("type") or "", err.get("message") or ""
    if etype == "Timeout":
        return "timeout"
    if etype in ("OutOfMemory", "MemoryError"):
        return "oom"
    if etype == "WorkerCrashed":
        return "signal" if "killed by" in msg else "exit"
    return "error"


@dataclass
class _Slot:
    number: int
    proc: subprocess.Popen
    to_child: int
    from_child: int
    buffer: bytes = b""
    item: WorkItem | None = None
    item_started: bool = False    # the worker acknowledged the item: it is working on it
    started: float = 0.0
    done: int = 0
    ready: bool = False
    closing: bool = False
    log: object = None
    fatal: dict | None = None
    rss_mb: float | None = None   # last sample while busy
    sampled: float = 0.0
    killed: str | None = None     # why the pool killed it: "timeout" or "oom"


def child_pythonpath() -> str:
    """``PYTHONPATH`` for a child process: this process's ``sys.path`` (so what is importable here
    is importable there) without the script folders an in-process ``import bpy`` adds. One of
    them holds Blender's pure-Python ``bpy`` package, which in a child comes before
    site-packages and shadows the real module: its ``import bpy`` then fails with "No module
    named '_bpy'" (a render worker started after a test had imported bpy)."""
    def blender_scripts(p: str) -> bool:
        # bpy's own (site-packages/bpy/5.0/scripts/modules, .../startup, ...) and the user's
        # (~/.config/blender/5.0/scripts/addons/modules)
        parts = [x.lower() for x in Path(p).parts]
        return "scripts" in parts and ("bpy" in parts or "blender" in parts)
    return os.pathsep.join(p for p in sys.path if p and not blender_scripts(p))


@dataclass
class WorkerPool:
    """See the module docstring. ``env`` adds environment variables for the workers (e.g.
    ``OMP_NUM_THREADS``); the parent's ``sys.path`` is passed on so that any target importable
    here is importable there. ``max_rss_mb`` recycles a worker after an item that left it above
    (the item succeeds); ``kill_rss_mb`` kills a worker that passes it during an item (the item
    fails, class ``oom``)."""

    target: str
    workers: int = 1
    items_per_worker: int = 25
    timeout_s: float | None = None
    max_rss_mb: float | None = None
    log_dir: str | os.PathLike | None = None
    env: dict = field(default_factory=dict)
    startup_timeout_s: float = 120.0
    kill_rss_mb: float | None = None
    max_requeues: int = 2
    poll_s: float = 0.5

    def _spawn(self, number: int) -> _Slot:
        r_items, w_items = os.pipe()
        r_res, w_res = os.pipe()
        env = dict(os.environ)
        env.update({k: str(v) for k, v in self.env.items()})
        env["PYTHONPATH"] = child_pythonpath()
        env.setdefault(LOG_LEVEL_ENV, str(logging.getLogger("gcdts").getEffectiveLevel()))
        if self.log_dir is not None:
            Path(self.log_dir).mkdir(parents=True, exist_ok=True)
            logf = open(Path(self.log_dir) / f"worker-{number}.log", "ab")
        else:
            logf = open(os.devnull, "wb")
        proc = subprocess.Popen(
            [sys.executable, "-m", "gcdts.dataset.executor", self.target, str(r_items), str(w_res)],
            stdin=subprocess.DEVNULL, stdout=logf, stderr=subprocess.STDOUT,
            pass_fds=(r_items, w_res), env=env, close_fds=True)
        os.close(r_items)
        os.close(w_res)
        os.set_blocking(r_res, False)
        log.debug("worker %d started (pid %d, target %s)", number, proc.pid, self.target)
        return _Slot(number, proc, w_items, r_res, log=logf, started=time.monotonic())

    def _close(self, slot: _Slot, kill: bool = False) -> None:
        self._eof(slot)
        if kill and slot.proc.poll() is None:
            slot.proc.kill()
        try:
            slot.proc.wait(timeout=None if kill else 60)
        except subprocess.TimeoutExpired:
            log.warning("worker %d (pid %d) did not exit 60 s after EOF: killed",
                        slot.number, slot.proc.pid)
            slot.proc.kill()
            slot.proc.wait()
        try:
            os.close(slot.from_child)
        except OSError:
            pass
        slot.log.close()

    @staticmethod
    def _eof(slot: _Slot) -> None:
        """Close the item pipe: a worker exits at EOF."""
        slot.closing = True
        if slot.to_child >= 0:
            try:
                os.close(slot.to_child)
            except OSError:
                pass
            slot.to_child = -1

    def _memory_limit(self) -> float | None:
        return self.kill_rss_mb if self.kill_rss_mb is not None else self.max_rss_mb

    def _death(self, slot: _Slot, code: int) -> tuple[str, str, dict]:
        """(error type, class, extra error fields) of a worker that exited with ``code``
        while working on an item."""
        if code < 0:
            name = _signal_name(code)
            limit = self._memory_limit()
            if (-code == signal.SIGKILL and limit and slot.rss_mb is not None
                    and slot.rss_mb >= OOM_NEAR * limit):
                return "OutOfMemory", "oom", {"signal": name}
            return "WorkerCrashed", "signal", {"signal": name}
        return "WorkerCrashed", "exit", {"exit_code": code}

    def run(self, items: Iterable[WorkItem]) -> Iterator[TaskResult]:
        """Run every item; yields one :class:`TaskResult` per item as they finish. Never raises
        for what a worker does."""
        queue = deque(items)
        slots: dict[int, _Slot] = {}
        requeued: dict[str, int] = {}
        deaths = [0]                    # workers in a row that died before they were ready
        sel = selectors.DefaultSelector()
        n_workers = max(1, int(self.workers))
        next_number = 0
        log_hint = (lambda n: f" (log: {Path(self.log_dir) / f'worker-{n}.log'})"
                    if self.log_dir is not None else "")

        def start_slot(number: int) -> None:
            slot = self._spawn(number)
            slots[number] = slot
            sel.register(slot.from_child, selectors.EVENT_READ, slot)

        def retire(slot: _Slot, kill: bool = False) -> None:
            sel.unregister(slot.from_child)
            del slots[slot.number]
            self._close(slot, kill=kill)

        def requeue(slot: _Slot) -> bool:
            """Put back an item the worker never started; False when it was put back too often."""
            item, slot.item = slot.item, None
            n = requeued.get(item.id, 0)
            if n >= self.max_requeues:
                slot.item = item
                return False
            requeued[item.id] = n + 1
            queue.appendleft(item)
            log.info("item %s never started on worker %d (pid %d): back in the queue",
                     item.id, slot.number, slot.proc.pid)
            return True

        def assign(slot: _Slot) -> None:
            if not queue or slot.closing:
                return
            slot.item = queue.popleft()
            slot.item_started = False
            slot.started = time.monotonic()
            slot.rss_mb, slot.sampled = None, 0.0
            data = (json.dumps({"id": slot.item.id, "payload": slot.item.payload}) + "\n").encode()
            try:
                while data:
                    data = data[os.write(slot.to_child, data):]
            except OSError as exc:         # BrokenPipeError: the worker is gone
                log.info("worker %d (pid %d) gone before taking item %s (%s)", slot.number,
                         slot.proc.pid, slot.item.id, type(exc).__name__)
                self._eof(slot)            # its EOF on the result pipe follows: it requeues

        def fail(slot: _Slot, etype: str, message: str, fclass: str, **extra) -> TaskResult:
            item = slot.item
            slot.item = None
            return TaskResult(item.id, False, error={"type": etype, "message": message,
                                                     "text": message, **extra},
                              seconds=time.monotonic() - slot.started, worker=slot.number,
                              pid=slot.proc.pid, rss_mb=slot.rss_mb, failure_class=fclass)

        def on_exit(slot: _Slot) -> Iterator[TaskResult]:
            code = slot.proc.wait()
            if slot.item is not None:
                if slot.killed is None and not slot.item_started and not slot.fatal and requeue(slot):
                    retire(slot)
                    return
                if slot.fatal:
                    msg = f"worker could not start: {slot.fatal.get('text', slot.fatal)}"
                    etype, fclass, extra = "WorkerStartFailed", "error", {}
                else:
                    etype, fclass, extra = self._death(slot, code)
                    how = (f"killed by {_signal_name(code)}" if code < 0
                           else f"exited with status {code}")
                    msg = f"worker process {how} while handling this item"
                    if fclass == "oom":
                        msg += (f" (resident memory {slot.rss_mb:.0f} MB at the last sample, "
                                f"limit {self._memory_limit():g} MB: out of memory)")
                msg += log_hint(slot.number)
                log.info("worker %d (pid %d): item %s failed: %s", slot.number,
                         slot.proc.pid, slot.item.id, msg)
                yield fail(slot, etype, msg, fclass, **extra)
            elif slot.fatal and queue:
                # The target cannot even be imported: fail everything, clearly.
                log.error("worker %d could not start: %s", slot.number,
                          slot.fatal.get("text", slot.fatal))
                while queue:
                    slot.item = queue.popleft()
                    yield fail(slot, "WorkerStartFailed", slot.fatal.get("text", str(slot.fatal)),
                               "error")
            elif not slot.ready and queue:
                # Died before it was ready, without a word: a few more tries, then the items
                # fail (a worker that can never start must not be respawned for ever).
                deaths[0] += 1
                log.warning("worker %d (pid %d) died before it was ready (%s)", slot.number,
                            slot.proc.pid, _signal_name(code) if code < 0 else f"status {code}")
                if deaths[0] >= 3:
                    _, fclass, extra = self._death(slot, code)
                    msg = (f"workers die before they are ready ({deaths[0]} times, last: "
                           + (f"killed by {_signal_name(code)}" if code < 0 else f"status {code}")
                           + ")" + log_hint(slot.number))
                    while queue:
                        slot.item = queue.popleft()
                        yield fail(slot, "WorkerStartFailed", msg, fclass, **extra)
            elif code != 0 and not slot.closing:
                log.warning("worker %d (pid %d) exited (%s) between items", slot.number,
                            slot.proc.pid, code)
            retire(slot)

        def on_line(slot: _Slot, msg: dict) -> Iterator[TaskResult]:
            if "ready" in msg:
                slot.ready = True
                deaths[0] = 0               # counts deaths before ready in a row
                assign(slot)
                if slot.item is None:
                    self._eof(slot)
                return
            if "fatal" in msg:
                slot.fatal = msg["fatal"]
                return
            if "log" in msg:
                rec = msg["log"]
                logging.getLogger(str(rec.get("name", "gcdts"))).log(
                    int(rec.get("level", logging.INFO)), "[worker %d] %s", slot.number,
                    rec.get("message", ""))
                return
            if "started" in msg:
                if slot.item is not None and msg["started"] == slot.item.id:
                    slot.item_started = True
                return
            item, slot.item = slot.item, None
            if item is None:
                return
            slot.done += 1
            ok = bool(msg["ok"])
            yield TaskResult(item.id, ok, msg.get("value"), msg.get("error"),
                             float(msg.get("seconds", 0.0)), slot.number, slot.proc.pid,
                             msg.get("rss_mb"),
                             None if ok else error_class(msg.get("error")))
            rss = msg.get("rss_mb") or 0
            if slot.done >= self.items_per_worker:
                log.info("worker %d (pid %d) recycled after %d items", slot.number,
                         slot.proc.pid, slot.done)
                self._eof(slot)
            elif self.max_rss_mb is not None and rss > self.max_rss_mb:
                log.info("worker %d (pid %d) recycled: resident memory %.0f MB > %g MB",
                         slot.number, slot.proc.pid, rss, self.max_rss_mb)
                self._eof(slot)
            elif not queue:
                self._eof(slot)                     # EOF: the worker exits
            else:
                assign(slot)

        try:
            for _ in range(min(n_workers, len(queue))):
                start_slot(next_number)
                next_number += 1
            while slots or queue:
                now = time.monotonic()
                timeouts = []
                sample = self._memory_limit() is not None
                for slot in slots.values():
                    if slot.item is not None and self.timeout_s:
                        timeouts.append(slot.started + self.timeout_s - now)
                    elif not slot.ready:
                        timeouts.append(slot.started + self.startup_timeout_s - now)
                    if slot.item is not None and sample:
                        timeouts.append(self.poll_s)
                wait = max(0.0, min(timeouts)) if timeouts else None
                events = sel.select(timeout=wait if wait is not None else 1.0)
                for key, _ in events:
                    slot: _Slot = key.data
                    if slots.get(slot.number) is not slot:
                        continue
                    try:
                        chunk = os.read(slot.from_child, 1 << 16)
                    except BlockingIOError:
                        continue
                    if not chunk:                               # the worker exited
                        yield from on_exit(slot)
                        continue
                    slot.buffer += chunk
                    while b"\n" in slot.buffer:
                        line, slot.buffer = slot.buffer.split(b"\n", 1)
                        try:
                            msg = json.loads(line)
                        except json.JSONDecodeError:
                            log.error("worker %d sent a line that is not JSON: %r", slot.number,
                                      line[:200])
                            continue
                        yield from on_line(slot, msg)
                # Hung items, runaway memory and workers that never came up.
                now = time.monotonic()
                for slot in list(slots.values()):
                    if slot.item is not None and sample and now - slot.sampled >= self.poll_s:
                        slot.sampled = now
                        rss = _rss_mb(slot.proc.pid)
                        if rss is not None:
                            slot.rss_mb = rss
                        if (self.kill_rss_mb is not None and rss is not None
                                and rss > self.kill_rss_mb):
                            slot.killed = "oom"
                            slot.proc.kill()
                            msg = (f"resident memory {rss:.0f} MB passed the limit "
                                   f"{self.kill_rss_mb:g} MB: worker killed")
                            log.info("worker %d (pid %d): item %s: %s", slot.number,
                                     slot.proc.pid, slot.item.id, msg)
                            yield fail(slot, "OutOfMemory", msg + log_hint(slot.number), "oom")
                            retire(slot, kill=True)
                            continue
                    if slot.item is not None and self.timeout_s and now - slot.started > self.timeout_s:
                        slot.killed = "timeout"
                        slot.proc.kill()
                        log.info("worker %d (pid %d): item %s: no result after %g s, killed",
                                 slot.number, slot.proc.pid, slot.item.id, self.timeout_s)
                        yield fail(slot, "Timeout", f"no result after {self.timeout_s:g} s: "
                                   "worker killed", "timeout")
                        retire(slot, kill=True)
                    elif not slot.ready and now - slot.started > self.startup_timeout_s:
                        log.warning("worker %d (pid %d) did not start within %g s: killed",
                                    slot.number, slot.proc.pid, self.startup_timeout_s)
                        retire(slot, kill=True)
                        if queue:
                            item = queue.popleft()
                            msg = f"worker did not start within {self.startup_timeout_s:g} s"
                            yield TaskResult(item.id, False, error={"type": "WorkerStartFailed",
                                                                    "message": msg, "text": msg},
                                             failure_class="timeout")
                # Keep the pool at full strength while there is work: a worker that is not
                # ready yet will take an item when it is, so start one only for items beyond.
                active = [sl for sl in slots.values() if not sl.closing]
                waiting = sum(1 for sl in active if sl.item is None)
                while queue and len(active) < n_workers and len(queue) > waiting:
                    start_slot(next_number)
                    next_number += 1
                    active.append(None)
                    waiting += 1
        finally:
            for slot in list(slots.values()):
                try:
                    sel.unregister(slot.from_child)
                except (KeyError, ValueError):
                    pass
                self._close(slot, kill=True)
            sel.close()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 3:
        print("usage: python -m gcdts.dataset.executor module:function FD_IN FD_OUT", file=sys.stderr)
        return 2
    return _worker_main(argv[0], int(argv[1]), int(argv[2]))


if __name__ == "__main__":
    sys.exit(main())
