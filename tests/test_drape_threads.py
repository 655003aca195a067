"""A drape runs numpy's BLAS / LAPACK on one thread (``newton_solver.one_blas_thread``): the
drape and synth workers' entries run inside it, the limit is undone afterwards, and the numbers
numpy's LAPACK gives the drape (stacks of 2 x 2 rest matrices) are the same on one thread."""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_info

from gcdts.drape import job, synth_job
from gcdts.drape.newton_solver import one_blas_thread


def _blas_threads() -> list[int]:
    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


def test_one_blas_thread_limits_and_restores():
    before = _blas_threads()
    assert before, "numpy's BLAS is not visible to threadpoolctl"
    with one_blas_thread():
        assert _blas_threads() == [1] * len(before)
    assert _blas_threads() == before


def test_drape_and_synth_workers_run_on_one_blas_thread(monkeypatch):
    seen = {}
    monkeypatch.setattr(job, "_drape", lambda payload: seen.setdefault("drape", _blas_threads()))
    monkeypatch.setattr(synth_job, "_synth",
                        lambda payload: seen.setdefault("synth", _blas_threads()))
    job.drape_task({})
    synth_job.synth_task({})
    assert set(seen) == {"drape", "synth"}
    assert all(v and set(v) == {1} for v in seen.values()), seen


def test_rest_matrix_inverses_do_not_depend_on_the_thread_count():
    rng = np.random.default_rng(3)
    d = rng.normal(size=(500, 2, 2)) + 2.0 * np.eye(2)
    inv, det = np.linalg.inv(d), np.linalg.det(d)
    with one_blas_thread():
        assert np.array_equal(np.linalg.inv(d), inv)
        assert np.array_equal(np.linalg.det(d), det)
