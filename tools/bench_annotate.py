#!/usr/bin/env python
"""Benchmark ``gcdts annotate`` on the 5 real GCD samples.

Prints per sample the time to read + annotate + encode (in memory) and end to end (hash inputs,
read, annotate, write into a dataset with fsync), the throughput per core (1 / CPU seconds) and
the process's peak resident memory; then the 3D-curve stretch distribution (3D length / shorter
2D edge) with gathered seams in their own row.

    .venv/bin/python tools/bench_annotate.py [--repeats 7] [--samples DIR]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from gcdts.annotate import AnnotationParams, annotate, read_gcd_folder  # noqa: E402
from gcdts.annotate import invariants as inv  # noqa: E402
from gcdts.annotate.batch import Settings, annotate_garment_folder, annotate_rendered  # noqa: E402
from gcdts.testing.fake_render import mock_render  # noqa: E402
from gcdts.annotate.store import json_bytes, npz_bytes  # noqa: E402
from gcdts.dataset import open_dataset  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))   # tools/_rates.py
import _rates  # noqa: E402


def _times(fn, repeats):
    wall, cpu = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--size", type=int, default=518, help="mock render resolution (pixels)")
    ap.add_argument("--samples", default=str(REPO.parent / "shared" / "data" / "gcd" / "samples"))
    _rates.add_flag(ap)
    args = ap.parse_args()
    dirs = sorted(p for p in Path(args.samples).iterdir() if p.is_dir() and p.name.startswith("rand_"))
    if not dirs:
        sys.exit(f"no rand_* sample folders in {args.samples}")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"{os.cpu_count()} CPUs; repeats {args.repeats} (median reported)")
    tmp = Path(tempfile.mkdtemp(prefix="bench_annotate_"))
    try:
        root = tmp / "ds"
        open_dataset(root, create=True)
        settings = Settings(seed=0, force=True)
        rows, stretch = [], {"free": [], "seam": [], "gathered": []}
        for d in dirs:
            def in_memory(d=d):
                ann = annotate(read_gcd_folder(d), AnnotationParams(seed=1))
                npz_bytes(ann.arrays), json_bytes(ann.meta)
                return ann

            ann = in_memory()                                  # warm-up (imports, caches)
            for k, r in inv.curve_stretch(ann.arrays).items():
                stretch[k] += list(r)
            mw, mc = _times(in_memory, args.repeats)

            def end_to_end(d=d):
                rec = annotate_garment_folder(str(root), str(d), settings)
                assert rec["status"] == "done", rec

            ew, ec = _times(end_to_end, args.repeats)
            g = read_gcd_folder(d)
            rows.append((d.name, len(g.vertices), len(g.pattern.panel_order),
                         len(ann.arrays["curve_points"]), mw, mc, ew, ec))
        peak_gcd_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        # In place on a rendered sample (4 views, 518² depth EXRs from the mock renderer): adds
        # reading the depth maps, projection and the depth test.
        med_dir = sorted(dirs, key=lambda d: len(read_gcd_folder(d).vertices))[len(dirs) // 2]
        rroot = tmp / "rendered"
        body = next(iter(sorted(med_dir.glob("*.obj"))), None)
        mock_render(med_dir, rroot, body, size=args.size)

        def rendered(sid=med_dir.name):
            rec = annotate_rendered(str(rroot), sid, settings)
            assert rec["status"] == "done", rec

        rw, rc = _times(rendered, args.repeats)
        ann_mb = sum((rroot / "samples" / med_dir.name / f).stat().st_size
                     for f in ("annotation.npz", "annotation.json")) / 1e6
        peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    print()
    print("| sample | vertices | panels | curves | in-memory wall s | CPU s | samples/s/core "
          "| end-to-end wall s | CPU s | samples/s/core |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, nv, npn, nc, mw, mc, ew, ec in rows:
        print(f"| {name} | {nv} | {npn} | {nc} | {mw:.3f} | {mc:.3f} | {1 / mc:.1f} "
              f"| {ew:.3f} | {ec:.3f} | {1 / ec:.1f} |")
    order = sorted(rows, key=lambda r: r[1])
    med = order[len(order) // 2]
    print(f"\nmedian garment ({med[0]}, {med[1]} vertices): {1 / med[5]:.1f} samples/s per core "
          f"in memory, {1 / med[7]:.1f} end to end (target ≥ 5)")
    print(f"rendered {med_dir.name} in place (4 views {args.size}², projections + depth test): "
          f"{rw:.3f} s wall, {rc:.3f} s CPU = {1 / rc:.1f} samples/s per core")
    allc = sum(r[7] for r in rows)
    if args.record_rates:
        _rates.record_rate("annotate", args.record_rates, cpu_seconds_per_sample=rc,
                           disk_mb_per_sample=ann_mb,
                           source=f"tools/bench_annotate.py: rendered {med_dir.name} annotated in "
                                  f"place (4 views {args.size}², mock renderer), median CPU s of "
                                  f"{args.repeats}; disk = its annotation.npz + annotation.json")
    print(f"all {len(rows)} samples end to end: {len(rows) / allc:.1f} samples/s per core")
    print(f"peak resident memory: {peak_gcd_mb:.0f} MB after annotating the GCD samples "
          f"(target < 500 MB); {peak_mb:.0f} MB after the rendered part (includes the mock "
          "renderer's rasterization)")

    print("\n3D curve length / shorter 2D edge (GCD's own draped meshes):")
    print("| curves | n | min | p5 | median | p95 | max |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    labels = {"free": "free edges (hems, openings)", "seam": "seams, edges within 2%",
              "gathered": "gathered seams (edges differ > 2%)"}
    for k, r in stretch.items():
        q = np.percentile(r, [0, 5, 50, 95, 100])
        print(f"| {labels[k]} | {len(r)} | " + " | ".join(f"{x:.3f}" for x in q) + " |")


if __name__ == "__main__":
    main()
