"""The worker pool on a Ray cluster: the same ``run(items) -> Iterator[TaskResult]`` as
:class:`gcdts.dataset.executor.WorkerPool`, each work item one Ray task.

Usage::

    pool = RayPool("gcdts.render.job:worker_task", ray_address="10.0.0.1:6379",
                   cpus_per_item=4, max_rss_mb=4000, timeout_s=900, log_dir=root / "logs")
    for result in pool.run([WorkItem("rand_X", {...}), ...]):
        ...  # the same TaskResult as the local pool's

How it works:

- every item is one task of a streaming-generator remote function that runs the same target
  ``module:function(payload: dict) -> dict`` on the same JSON payload as a local worker does
  (JSON in, JSON out: the value the caller gets is byte-for-byte the local pool's); it first
  reports that it started (its pid and host), then its result;
- each task declares its resources: ``num_cpus=cpus_per_item`` and ``memory=max_rss_mb`` MB,
  so Ray places no more samples on a node than its CPUs and memory hold; a Ray worker process
  is replaced after ``items_per_worker`` tasks (``max_calls``), bounding libraries that leak;
- the timeout runs from the moment the task started on its node (not while it waits for a
  free CPU); past it the task is cancelled with ``force=True`` (its worker process killed) and
  the item fails with ``failure_class`` "timeout";
- a task whose worker dies (kill -9, segfault, the node lost, Ray's memory monitor) is
  submitted again, up to ``retries`` times, then fails with "signal" (the worker or its node
  died) or "oom" (Ray killed it for memory); an exception raised by the target is that item's
  result ("error"), never retried: it would raise again. A result that arrived counts even if
  the worker dies right after sending it;
- results stream back as they finish (``ray.wait``), so the caller writes its manifest lines
  as with the local pool; at most ``workers`` items are in flight (default: twice what the
  cluster's CPUs hold at the start);
- a task runs in the driver's working folder where its node has that folder (relative paths
  in payloads mean the same as locally);
- what a task prints goes to ``log_dir/ray-<host>-<pid>.log`` (``log_dir`` must then be on a
  filesystem the nodes share, as the dataset itself must be);
- no network beyond the cluster: usage statistics are off and no dashboard is started for a
  local cluster.

Without ``ray_address`` a local Ray instance is started for the run and shut down
after it; with one, the pool connects to that cluster (``host:port`` of its head node,
``ray://host:port`` for a Ray client server, or ``auto``).
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import logging
import os
import re
import socket
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

from gcdts.dataset.executor import TaskResult, WorkItem, child_pythonpath, error_dict
from gcdts.errors import GcdtsError

log = logging.getLogger(__name__)

# Ray must not phone home: set before ray is imported anywhere in this process.
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

class ExecutorError(GcdtsError):
    """The execution backend cannot be used (Ray missing, cluster unreachable)."""


def import_ray():
    """``ray``, or an :class:`ExecutorError` saying how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise ExecutorError("--executor ray needs Ray, which is not installed: "
                            "pip install 'gcdts[ray]' (or the 'ray[default]' release that "
                            f"constraints.txt pins) ({exc})") from exc
    return ray


# ------------------------------------------------------------------------------ the task (remote)

def _rss_mb() -> float | None:
    from gcdts.dataset.executor import _rss_mb as rss
    return rss("self")


def _item_task(target: str, item_id: str, payload_json: str, log_dir: str | None,
               cwd: str | None = None):
    """Body of the Ray task: yields ``{"started", "pid", "host"}`` then the result line the
    local worker would send (``ok``, ``value`` | ``error``, ``seconds``, ``rss_mb``). Runs in
    the driver's working folder ``cwd`` where the node has it (relative paths in payloads
    then mean what they mean to the driver, as in a local worker)."""
    yield json.dumps({"started": time.time(), "pid": os.getpid(), "host": socket.gethostname()})
    old_cwd = os.getcwd()
    if cwd and os.path.isdir(cwd):
        os.chdir(cwd)
    saved = None
    if log_dir:
        try:
            Path(log_dir).mkdir(parents=True, exist_ok=True)
            name = re.sub(r"[^A-Za-z0-9.-]", "-", socket.gethostname())
            fd = os.open(Path(log_dir) / f"ray-{name}-{os.getpid()}.log",
                         os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            sys.stdout.flush()
            sys.stderr.flush()
            saved = (os.dup(1), os.dup(2))
            os.dup2(fd, 1)
            os.dup2(fd, 2)
            os.close(fd)
            os.write(1, f"--- item {item_id}\n".encode())
        except OSError:
            saved = None
    t = time.perf_counter()
    try:
        module, _, attr = target.partition(":")
        fn = getattr(importlib.import_module(module), attr)
        res = {"ok": True, "value": fn(json.loads(payload_json))}
        line = json.dumps({"id": item_id, **res})
    except Exception as exc:       # noqa: BLE001 - any failure of one item is that item's result
        line = json.dumps({"id": item_id, "ok": False, "error": error_dict(exc)})
    finally:
        os.chdir(old_cwd)
        if saved is not None:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
    msg = json.loads(line)
    msg["seconds"] = time.perf_counter() - t
    msg["rss_mb"] = _rss_mb()
    yield json.dumps(msg)


# ------------------------------------------------------------------------------- driver side

def check_reachable(address: str, timeout_s: float = 10.0) -> None:
    """Fail fast, naming the address, when nothing listens at ``host:port``."""
    if address == "auto" or "://" in address:
        return
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise ExecutorError(f"--ray-address {address!r}: expected HOST:PORT of the Ray head "
                            "node (e.g. 10.0.0.1:6379), ray://HOST:PORT or auto")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise ExecutorError(f"no Ray cluster reachable at {address}: {exc} (start one with "
                            f"`ray start --head --port {port}` or check the address)") from exc


def _classify(exc: BaseException) -> tuple[str, bool, str]:
    """(failure_class, retry?, message) for an error Ray raised for a task."""
    import ray.exceptions as rex
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if isinstance(exc, getattr(rex, "OutOfMemoryError", ())):
        return "oom", True, f"Ray's memory monitor killed the worker: {text}"
    if isinstance(exc, getattr(rex, "RuntimeEnvSetupError", ())):
        return "error", False, f"the task's environment could not be set up: {text}"
    died = tuple(c for c in (getattr(rex, n, None) for n in (
        "WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError", "ObjectLostError",
        "OwnerDiedError", "TaskCancelledError", "RaySystemError")) if c is not None)
    if isinstance(exc, died):
        return "signal", True, f"the worker process died ({type(exc).__name__}): {text}"
    return "error", False, f"{type(exc).__name__}: {text}"


@dataclass
class _Flight:
    item: WorkItem
    gen: object
    attempt: int
    submitted: float
    started: float | None = None
    pid: int = 0
    host: str = ""


@dataclass
class RayPool:
    """See the module docstring. Arguments as :class:`~gcdts.dataset.executor.WorkerPool`'s;
    ``workers`` caps the items in flight (``None``: twice the cluster's CPU slots);
    ``startup_timeout_s`` fails an item whose task has not started that long after it was
    submitted (``None``: wait, e.g. for an autoscaler to add nodes)."""

    target: str
    workers: int | None = None
    items_per_worker: int = 25
    timeout_s: float | None = None
    max_rss_mb: float | None = None
    log_dir: str | os.PathLike | None = None
    env: dict = field(default_factory=dict)
    startup_timeout_s: float | None = None
    ray_address: str | None = None
    cpus_per_item: float = 1.0
    retries: int = 2

    # -------------------------------------------------------------------------------- cluster
    def _connect(self):
        ray = import_ray()
        if ray.is_initialized():
            return ray, False
        kw = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        if self.ray_address:
            check_reachable(self.ray_address)
            try:
                ray.init(address=self.ray_address, **kw)
            except Exception as exc:  # noqa: BLE001 - any failure to connect, named
                raise ExecutorError(f"could not connect to the Ray cluster at {self.ray_address}: "
                                    f"{type(exc).__name__}: {exc}") from exc
            log.info("connected to the Ray cluster at %s", self.ray_address)
        else:
            # The local instance's workers import what this process imports.
            old = os.environ.get("PYTHONPATH")
            os.environ["PYTHONPATH"] = child_pythonpath()
            try:
                ray.init(**kw)
            except Exception as exc:  # noqa: BLE001
                raise ExecutorError(f"could not start a local Ray instance: "
                                    f"{type(exc).__name__}: {exc}") from exc
            finally:
                if old is None:
                    os.environ.pop("PYTHONPATH", None)
                else:
                    os.environ["PYTHONPATH"] = old
            log.info("started a local Ray instance")
        return ray, True

    def _capacity(self, ray) -> int:
        """How many items the cluster's live nodes hold at once; warns about items no node
        can take."""
        per = max(self.cpus_per_item, 1e-6)
        mem = (self.max_rss_mb or 0) * 1024 * 1024
        slots, fits = 0, False
        for node in ray.nodes():
            if not node.get("Alive"):
                continue
            res = node.get("Resources", {})
            n = int(res.get("CPU", 0) // per)
            if mem:
                n = min(n, int(res.get("memory", 0) // mem))
            slots += n
            fits = fits or n > 0
        if not fits:
            log.warning("no node of the Ray cluster has %g CPUs and %g MB memory for one item: "
                        "items wait until such a node joins", self.cpus_per_item,
                        self.max_rss_mb or 0)
        return max(1, slots)

    def _remote(self, ray):
        opts = dict(num_returns="streaming", max_retries=0, num_cpus=self.cpus_per_item,
                    max_calls=max(0, int(self.items_per_worker or 0)))
        if self.max_rss_mb:
            opts["memory"] = int(self.max_rss_mb * 1024 * 1024)
        env = {str(k): str(v) for k, v in self.env.items()}
        env.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        opts["runtime_env"] = {"env_vars": env}
        return ray.remote(**opts)(_item_task)

    # ------------------------------------------------------------------------------------ run
    def _result(self, fl: _Flight, ok: bool, *, value=None, error=None, seconds=None,
                rss_mb=None, failure_class=None) -> TaskResult:
        if error is not None:
            error = dict(error)
            error.setdefault("text", error.get("message", ""))
            error["failure_class"] = failure_class or "error"
            error["attempts"] = fl.attempt + 1
            if fl.host:
                error["host"] = fl.host
        if seconds is None:
            seconds = time.monotonic() - (fl.started if fl.started is not None else fl.submitted)
        res = TaskResult(fl.item.id, ok, value, error, float(seconds), -1, fl.pid, rss_mb)
        names = {f.name for f in dataclasses.fields(TaskResult)}
        if "failure_class" in names and not ok:       # the local pool's field, where it has it
            res.failure_class = error["failure_class"]
        if "attempts" in names:
            res.attempts = fl.attempt + 1
        return res

    def run(self, items: Iterable[WorkItem]) -> Iterator[TaskResult]:
        """Run every item on the cluster; yields one :class:`TaskResult` per item as they
        finish."""
        queue = deque(items)
        if not queue:
            return
        ray, owned = self._connect()
        flights: dict[object, _Flight] = {}
        log_dir = str(Path(self.log_dir).resolve()) if self.log_dir is not None else None
        cwd = os.getcwd()
        try:
            task = self._remote(ray)
            cap = int(self.workers) if self.workers else 2 * self._capacity(ray)
            log.info("Ray pool: %d items, at most %d in flight, %g CPUs and %s MB per item",
                     len(queue), cap, self.cpus_per_item, self.max_rss_mb)

            def submit(item: WorkItem, attempt: int) -> None:
                gen = task.remote(self.target, item.id, json.dumps(item.payload), log_dir, cwd)
                flights[gen] = _Flight(item, gen, attempt, time.monotonic())

            while queue or flights:
                while queue and len(flights) < cap:
                    submit(queue.popleft(), 0)
                now = time.monotonic()
                waits = [1.0]
                for fl in flights.values():
                    if fl.started is not None and self.timeout_s:
                        waits.append(fl.started + self.timeout_s - now)
                    elif fl.started is None and self.startup_timeout_s:
                        waits.append(fl.submitted + self.startup_timeout_s - now)
                ready, _ = ray.wait(list(flights), num_returns=1, timeout=max(0.01, min(waits)))
                for gen in ready:
                    fl = flights[gen]
                    try:
                        msg = json.loads(ray.get(next(gen)))
                    except StopIteration:
                        del flights[gen]
                        yield self._result(fl, False, failure_class="exit", error={
                            "type": "WorkerCrashed",
                            "message": "the Ray task ended without a result"})
                        continue
                    except Exception as exc:     # noqa: BLE001 - Ray's report of a dead task
                        del flights[gen]
                        cls, retry, text = _classify(exc)
                        where = f" (pid {fl.pid} on {fl.host})" if fl.pid else ""
                        if retry and fl.attempt < self.retries:
                            log.warning("item %s: %s%s; retrying (attempt %d of %d)", fl.item.id,
                                        text, where, fl.attempt + 2, self.retries + 1)
                            submit(fl.item, fl.attempt + 1)
                            continue
                        etype = "WorkerCrashed" if cls in ("signal", "oom") else type(exc).__name__
                        tries = f" after {fl.attempt + 1} attempts" if retry else ""
                        yield self._result(fl, False, failure_class=cls, error={
                            "type": etype, "message": f"{text}{where}{tries}"})
                        continue
                    if "started" in msg:
                        fl.started = time.monotonic()
                        fl.pid, fl.host = int(msg["pid"]), str(msg["host"])
                        continue
                    del flights[gen]             # the result: later errors of this task are moot
                    yield self._result(fl, bool(msg["ok"]), value=msg.get("value"),
                                       error=msg.get("error"),
                                       failure_class=None if msg["ok"] else "error",
                                       seconds=float(msg.get("seconds", 0.0)),
                                       rss_mb=msg.get("rss_mb"))
                # Hung items, and items that never started.
                now = time.monotonic()
                for gen, fl in list(flights.items()):
                    if (fl.started is not None and self.timeout_s
                            and now - fl.started > self.timeout_s):
                        del flights[gen]
                        ray.cancel(gen, force=True)
                        log.warning("item %s: no result after %g s: task cancelled, worker %d on "
                                    "%s killed", fl.item.id, self.timeout_s, fl.pid, fl.host)
                        msg = (f"no result after {self.timeout_s:g} s: worker killed "
                               f"(pid {fl.pid} on {fl.host})")
                        yield self._result(fl, False, failure_class="timeout",
                                           seconds=now - fl.started,
                                           error={"type": "Timeout", "message": msg})
                    elif (fl.started is None and self.startup_timeout_s
                          and now - fl.submitted > self.startup_timeout_s):
                        del flights[gen]
                        ray.cancel(gen, force=True)
                        yield self._result(fl, False, failure_class="timeout", error={
                            "type": "WorkerStartFailed",
                            "message": f"the Ray task did not start within "
                                       f"{self.startup_timeout_s:g} s (no free node?)"})
        finally:
            for gen in list(flights):
                try:
                    ray.cancel(gen, force=True)
                except Exception:        # noqa: BLE001 - best effort on the way out
                    pass
            if owned:
                ray.shutdown()
