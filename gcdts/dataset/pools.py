"""Choose where a stage's work items run: ``make_pool("local" | "ray", target, ...)``.

Both pools have ``run(items: Iterable[WorkItem]) -> Iterator[TaskResult]`` with the same
results, so a stage writes the same manifest lines whichever runs it::

    pool = make_pool(executor, "gcdts.render.job:worker_task", workers=2, items_per_worker=20,
                     timeout_s=900, max_rss_mb=4000, log_dir=root / "logs",
                     ray_address=None, cpus_per_item=threads)
"""

from __future__ import annotations

import os

from gcdts.dataset.executor import WorkerPool
from gcdts.dataset.ray_pool import ExecutorError, RayPool, import_ray

EXECUTORS = ("local", "ray")


def make_pool(executor: str, target: str, workers: int | None = 1, items_per_worker: int = 25,
              timeout_s: float | None = None, max_rss_mb: float | None = None,
              log_dir: str | os.PathLike | None = None, env: dict | None = None,
              startup_timeout_s: float | None = None, *, ray_address: str | None = None,
              cpus_per_item: float = 1.0, retries: int = 2):
    """A :class:`~gcdts.dataset.executor.WorkerPool` (``"local"``: ``workers`` subprocesses on
    this machine) or a :class:`~gcdts.dataset.ray_pool.RayPool` (``"ray"``: one Ray task per
    item on the cluster at ``ray_address``, or on a local Ray instance without one; ``workers``
    then caps the items in flight, ``None`` leaves it to the cluster's size).

    ``cpus_per_item`` (the CPUs each Ray task declares) and ``retries`` (how often a Ray task
    whose worker died is submitted again) only concern Ray. Raises :class:`ExecutorError` for
    an unknown executor, a ``ray_address`` without Ray, or Ray not installed."""
    env = dict(env or {})
    if executor == "local":
        if ray_address:
            raise ExecutorError(f"--ray-address {ray_address} needs --executor ray")
        kw = {} if startup_timeout_s is None else {"startup_timeout_s": startup_timeout_s}
        return WorkerPool(target, workers=max(1, int(workers or 1)),
                          items_per_worker=items_per_worker, timeout_s=timeout_s,
                          max_rss_mb=max_rss_mb, log_dir=log_dir, env=env, **kw)
    if executor == "ray":
        import_ray()                    # a clear error now rather than at the first item
        return RayPool(target, workers=workers, items_per_worker=items_per_worker,
                       timeout_s=timeout_s, max_rss_mb=max_rss_mb, log_dir=log_dir, env=env,
                       startup_timeout_s=startup_timeout_s, ray_address=ray_address,
                       cpus_per_item=cpus_per_item, retries=retries)
    raise ExecutorError(f"unknown executor {executor!r}: expected one of {', '.join(EXECUTORS)}")
