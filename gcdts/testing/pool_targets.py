"""Work-item targets for the pool tests (local and Ray): importable by module path on any
worker, as ``"gcdts.testing.pool_targets:work"`` etc.

``fake_render_task`` is ``gcdts.render.job:worker_task`` with the mock renderer: the same
payload, the same staging-then-rename write and the same kind of manifest fields, in seconds
and without Blender. ``GCDTS_TEST_HOLD=<sample id>:<folder>`` in a worker's environment makes
the first attempt at that sample, while ``<folder>`` exists, write half of it into its staging
folder, its pid to ``<folder>/<id>.pid``, and wait there (to be killed); later attempts find the
pid file and go on.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

from gcdts.errors import SampleError


def work(payload: dict) -> dict:
    """Behaves as ``payload["do"]`` says; returns a value derived from the payload only."""
    do = payload.get("do", "ok")
    if do == "raise":
        raise SampleError("broken input", file="/x/y.ply", sample=payload.get("id"))
    if do == "cwd":
        return {"cwd": os.getcwd(), "relative": Path("x").resolve().as_posix()}
    if do == "hang":
        time.sleep(float(payload.get("hang_s", 120)))
    if do == "segfault":
        os.kill(os.getpid(), signal.SIGSEGV)
    if do == "hold_once":                    # first attempt: pid file and wait to be killed
        pid_file = Path(payload["pid_file"])
        if not pid_file.exists():
            tmp = pid_file.with_suffix(".tmp")
            tmp.write_text(str(os.getpid()))
            tmp.rename(pid_file)
            time.sleep(120)
    if payload.get("sleep"):
        time.sleep(float(payload["sleep"]))
    x = payload.get("x", 0)
    print(f"work x={x}", flush=True)
    return {"x2": x * 2, "echo": payload.get("echo"), "nested": {"t": (x, str(x)), "f": x / 3}}


def fake_render_task(payload: dict) -> dict:
    """``gcdts.render.job:worker_task``'s contract, rendered by
    :func:`gcdts.testing.fake_render.fake_render`."""
    from gcdts.dataset import open_dataset
    from gcdts.render.job import file_hashes, image_stats
    from gcdts.testing.fake_render import fake_render

    t0 = time.perf_counter()
    garment = Path(payload["garment_dir"])
    sid = garment.name
    ds = open_dataset(payload["dataset"])
    size = int(payload["config"].get("resolution", 48))
    hold = os.environ.get("GCDTS_TEST_HOLD", "")
    with ds.staging(sid, replace=bool(payload.get("replace"))) as tmp:
        fake_render(garment, tmp / "s", size=size)
        for p in (tmp / "s").iterdir():
            p.rename(tmp / p.name)
        (tmp / "s").rmdir()
        hold_id, _, hold_dir = hold.partition(":")
        if hold_id == sid and Path(hold_dir).is_dir():
            pid_file = Path(hold_dir) / f"{sid}.pid"
            if not pid_file.exists():
                (tmp / "views" / "front.png").write_bytes(b"half")     # half written
                part = pid_file.with_suffix(".tmp")
                part.write_text(str(os.getpid()))
                part.rename(pid_file)
                time.sleep(120)
    sdir = ds.sample_dir(sid)
    return {"source": str(garment), "seconds": {"total": round(time.perf_counter() - t0, 3)},
            "files": file_hashes(sdir), "image_stats": image_stats(sdir / "views"),
            "garment_texture": payload["config"].get("garment_texture", "tileable")}
