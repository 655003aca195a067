#!/usr/bin/env python
"""Benchmark: ``gcdts qa`` on a dataset of N distinct rendered, annotated samples (518² views).

Every sample is its own mock render (``gcdts.testing.fake_render``, numpy z-buffer) of one of
the 5 real GCD garments, with its own camera azimuth (uniform ±40° around the four nominal
views) and annotated with its own patch seed: no two samples share an image, a depth map or an
annotation (the report's duplicate count says so). Run at two sizes to show that memory does
not grow with the dataset. Real Cycles renders: ``tools/bench_qa_real.py`` (QA throughput on
those, and the figures the thresholds rest on).

Target (issue 6): 1,000 samples in under 5 minutes on 2 cores.
Usage: python tools/bench_qa.py [--n 1000] [--small 250] [--workers 2] [--size 518]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))   # tools/_rates.py
import _rates  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def build(root: Path, n: int, size: int, data: Path, seed: int = 0) -> None:
    from gcdts.annotate.batch import Settings, annotate_dataset
    from gcdts.dataset import open_dataset
    from gcdts.testing.fake_render import fake_render
    src = sorted((data / "gcd" / "samples").glob("rand_*"))
    ds = open_dataset(root, create=True, config={"renderer": "fake", "resolution": size},
                      stage="render")
    rng = np.random.default_rng(seed)
    for i in range(n):
        garment = src[i % len(src)]
        sid = f"{garment.name}_{i:06d}"
        with ds.staging(sid) as tmp:
            fake_render(garment, tmp / "s", size, yfov_deg=30.0,
                        azimuth_offset_deg=float(rng.uniform(-40.0, 40.0)))
            for p in (tmp / "s").iterdir():
                p.rename(tmp / p.name)
            (tmp / "s").rmdir()
        ds.manifest.append({"id": sid, "stage": "render", "status": "done", "seconds": {"render": 1.0}})
    ds.write_splits()
    summary, _ = annotate_dataset(root, Settings(seed=seed))
    assert not summary.failed, summary.failed


def run(root: Path, workers: int) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB, largest process) of one ``gcdts qa`` run in a subprocess."""
    code = ("import resource,sys,time;from gcdts.qa import run_qa;t=time.time();"
            f"run_qa({str(root)!r}, {str(root / 'qa')!r}, workers={workers});"
            "w=time.time()-t;a=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss;"
            "b=resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss;print(w, max(a,b)/1024)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    wall, peak = out.stdout.split()[-2:]
    return float(wall), float(peak)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--small", type=int, default=250)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--size", type=int, default=518)
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    _rates.add_flag(ap)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_qa_"))
    rows = []
    try:
        for n in (args.small, args.n):
            root = tmp / f"ds{n}"
            t0 = time.time()
            build(root, n, args.size, Path(args.data))
            tb = time.time() - t0
            wall, peak = run(root, args.workers)
            rows.append((n, wall, n / wall, peak, tb))
            shutil.rmtree(root)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"\n| samples ({args.size}² views) | QA wall s | samples/s | peak RSS (largest process) | target |")
    print("|---|---|---|---|---|")
    for n, wall, rate, peak, _ in rows:
        print(f"| {n} | {wall:.1f} | {rate:.2f} | {peak:.0f} MB | "
              f"{'< 300 s' if n == args.n else ''} |")
    print(f"\nbuild (mock render + annotate) {rows[-1][4]:.0f} s for {rows[-1][0]}; "
          f"workers {args.workers}; load average {os.getloadavg()[0]:.2f}; "
          f"peak RSS ratio {rows[-1][3] / rows[0][3]:.2f} for {rows[-1][0] / rows[0][0]:.0f}× the samples")
    if args.record_rates:
        n, wall = rows[-1][0], rows[-1][1]
        _rates.record_rate("qa", args.record_rates, cpu_seconds_per_sample=wall * args.workers / n,
                           source=f"tools/bench_qa.py: {n} samples ({args.size}²) in {wall:.1f} s "
                                  f"wall with {args.workers} QA workers (core-s = wall × workers / n)")


if __name__ == "__main__":
    main()
