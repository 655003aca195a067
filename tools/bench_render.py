"""Rendering speed and quality: tuned Cycles presets vs BlenderProc's default settings.

One real GCD sample, one scene (same seed, template, fabric, cameras), rendered with each
preset of ``gcdts.render.config.QUALITY`` in its own fresh process (so peak memory is the
preset's own), side by side in one run:

- ``reference``: 1024 spp, no adaptive stop, no denoiser, Blender's default light paths;
- ``blenderproc``: BlenderProc's defaults (1024 spp, adaptive threshold 0.01, OIDN at default
  quality, 3 bounces);
- ``fast`` (the default) and ``balanced``: adaptive sampling, OIDN at a chosen quality and
  prefilter, light paths cut to what cloth needs; the four views share one scene sync.

Reports seconds per view (wall time per view including the one scene sync shared by the views;
CPU seconds of all threads ÷ threads, which is what an idle machine would take and does not
count the neighbours on a shared one; Cycles' own render time), PSNR against the reference on the garment pixels (index map ≥ 2),
peak memory (RSS) of the process. ``--memory N`` also renders N samples in one worker and
reports its RSS growth.

    python tools/bench_render.py                      # 518², 2 views compared, all presets
    python tools/bench_render.py --views 4 --resolution 518 --memory 50
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))   # tools/_rates.py
import _rates  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO.parent / "shared" / "data" / "gcd" / "samples"
PRESETS = ("reference", "blenderproc", "balanced", "fast:samples=16", "fast")


def cycles_of(spec: str) -> dict:
    """A preset name, optionally with overrides: ``fast:samples=8,bounces.max=3``."""
    from gcdts.render.config import QUALITY
    name, _, over = spec.partition(":")
    q = json.loads(json.dumps(QUALITY[name]))
    for item in filter(None, over.split(",")):
        key, _, val = item.partition("=")
        try:
            val = json.loads(val)
        except json.JSONDecodeError:
            pass
        if key.startswith("bounces."):
            q["bounces"][key.split(".", 1)[1]] = val
        else:
            q[key] = val
    return q


def _config(preset: str, resolution: int, cache: str, template: str):
    from gcdts.render.config import RenderConfig
    from gcdts.render.template import find_template
    return RenderConfig(resolution=resolution, quality=preset, cycles=cycles_of(preset),
                        lighting=[str(find_template(template, "lighting"))],
                        camera_rig=str(find_template("camera", "camera")), texture_cache=cache)


def child(args) -> None:
    """Render the scene with one preset; print one JSON line of timings."""
    from gcdts.render.job import _skin_params
    from gcdts.render.scene import build_geometry, describe_scene
    from gcdts.render.subject import load_subject
    from gcdts.textures.skin import skin_vertex_colours
    cfg = _config(args.child, args.resolution, args.cache, args.template)
    subject = load_subject(args.sample)
    scene = describe_scene(subject, cfg, args.seed)
    scene["views"] = scene["views"][: args.n_views]
    skin = scene["materials"]["skin"]
    colours = skin_vertex_colours(subject.body_vertices, subject.body_faces, _skin_params(skin["skin"]))
    geometry = build_geometry(subject, scene, colours)
    from gcdts.render.blender.engine import render_views
    t = time.perf_counter()
    timings = render_views(scene, geometry, Path(args.out), args.threads)
    wall = time.perf_counter() - t
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print("RESULT " + json.dumps({"preset": args.child, "timings": timings, "wall": wall,
                                  "peak_rss_mb": peak, "template": scene["lighting"]["template"],
                                  "fabric": scene["garment"]["fabric"]["id"]}))


def psnr_garment(img: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> float:
    diff = img[mask].astype(float) - ref[mask].astype(float)
    mse = float(np.mean(diff ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)


def memory_run(n: int, resolution: int, cache: str) -> dict:
    """N samples (the 5 real ones, cycled) through one worker; RSS after each sample."""
    from gcdts.dataset.store import Manifest
    from gcdts.render.batch import render_dataset
    with tempfile.TemporaryDirectory(prefix="bench_mem_") as tmp:
        root = Path(tmp) / "garments"
        root.mkdir()
        dirs = sorted(p for p in SAMPLES.iterdir() if p.is_dir() and p.name.startswith("rand_"))
        for i in range(n):
            (root / f"s{i:03d}").symlink_to(dirs[i % len(dirs)], target_is_directory=True)
        cfg = _config("fast", resolution, cache, "studio")
        from gcdts.render.template import builtin_templates
        cfg.lighting = [str(p) for p in builtin_templates("lighting")]
        t = time.perf_counter()
        render_dataset([root], Path(tmp) / "ds", cfg, workers=1, items_per_worker=n + 1,
                       max_worker_mb=1e9)
        wall = time.perf_counter() - t
        recs = sorted((r for r in Manifest(Path(tmp) / "ds" / "manifest.jsonl").records()
                       if r.get("status") == "done"), key=lambda r: r["time"])
    rss = [r["worker"]["rss_mb"] for r in recs]
    return {"n": len(rss), "rss": rss, "wall": wall, "pids": len({r["worker"]["pid"] for r in recs})}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sample", default=str(SAMPLES / "rand_0AAY3NQH8J"))
    ap.add_argument("--resolution", type=int, default=518)
    ap.add_argument("--views", dest="n_views", type=int, default=2, help="views rendered per preset")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--template", default="studio")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--presets", default=";".join(PRESETS),
                    help="';'-separated presets, each optionally with overrides: fast:samples=8")
    ap.add_argument("--ref-dir", help="keep / reuse the reference renders in this folder")
    ap.add_argument("--memory", type=int, default=0, help="also run N samples through one worker")
    ap.add_argument("--memory-resolution", type=int, default=128)
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "gcdts_bench_cache"))
    _rates.add_flag(ap)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args)
        return
    from PIL import Image
    presets = args.presets.split(";")
    load = os.getloadavg()
    print(f"# bench_render: {Path(args.sample).name}, {args.resolution}², {args.n_views} views, "
          f"{args.threads} threads, template {args.template}; load average at start "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs", flush=True)
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench_render_") as tmp:
        for p in presets:
            out = Path(tmp) / p.replace(":", "_").replace(",", "_")
            if p == "reference" and args.ref_dir:
                key = f"{Path(args.sample).name}_{args.resolution}_{args.n_views}_{args.template}_{args.seed}"
                out = Path(args.ref_dir) / key
                cached = out / "result.json"
                if cached.is_file():
                    r = json.loads(cached.read_text())
                    views = list(r["timings"]["rgb"])
                    r["images"] = {v: np.asarray(Image.open(out / f"{v}.png").convert("RGB")) for v in views}
                    r["index"] = {v: np.asarray(Image.open(out / f"{v}_panels.png")) for v in views}
                    results[p] = r
                    print(f"  {p}: reused from {out} (rendered {r['wall']:.1f} s)", flush=True)
                    continue
            cmd = [sys.executable, __file__, "--child", p, "--out", str(out), "--sample", args.sample,
                   "--resolution", str(args.resolution), "--views", str(args.n_views),
                   "--threads", str(args.threads), "--template", args.template,
                   "--seed", str(args.seed), "--cache", args.cache]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
            if proc.returncode or not line:
                print(proc.stdout[-3000:], proc.stderr[-3000:])
                raise SystemExit(f"preset {p} failed")
            r = json.loads(line[0][7:])
            if p == "reference" and args.ref_dir:
                (out / "result.json").write_text(json.dumps(r))
            views = list(r["timings"]["rgb"])
            r["images"] = {v: np.asarray(Image.open(out / f"{v}.png").convert("RGB")) for v in views}
            r["index"] = {v: np.asarray(Image.open(out / f"{v}_panels.png")) for v in views}
            results[p] = r
            print(f"  {p}: done ({r['wall']:.1f} s)", flush=True)
    ref = results.get("reference")
    bp = results.get("blenderproc")
    rows = []
    for p in presets:
        r = results[p]
        q = cycles_of(p)
        views = list(r["timings"]["rgb"])
        per_view = np.mean([r["timings"]["rgb"][v] for v in views])
        cpu = r["timings"].get("rgb_cpu", {})
        cpu_view = np.mean([cpu[v] for v in views]) / args.threads if cpu else float("nan")
        dcpu = r["timings"].get("data_cpu", {})
        data_view = np.mean([dcpu[v] for v in views]) / args.threads if dcpu else float("nan")
        cyc = np.mean([r["timings"]["cycles"][v].get("render") or np.nan for v in views])
        sync = sum(r["timings"]["cycles"][v].get("synchronization") or 0.0 for v in views)
        if ref is not None:
            ps = [psnr_garment(r["images"][v], ref["images"][v], ref["index"][v] >= 2) for v in views]
            psnr = float(np.mean(ps))
        else:
            psnr = float("nan")
        speed = (np.mean([bp["timings"]["rgb"][v] for v in views]) / per_view) if bp else float("nan")
        den = "none" if q["denoiser"] == "NONE" else f"OIDN {q['denoising_quality']}/{q['denoising_prefilter']}"
        b = q["bounces"]
        rows.append((p, q["samples"], q["adaptive_threshold"], den,
                     f"{b['max']}/{b['diffuse']}/{b['glossy']}", per_view, cpu_view, data_view, cyc, sync,
                     speed, psnr, r["peak_rss_mb"]))
    print()
    print("| preset | spp | adaptive | denoiser | bounces max/diff/gloss | s/view (wall, sync shared) "
          "| CPU s/view ÷ threads | index+depth pass CPU s/view ÷ threads | s/view (Cycles render) "
          "| sync s (all views) | speed-up vs BlenderProc | PSNR garment dB | peak RSS MB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        p, spp, ad, den, bnc, pv, cv, dv, cyc, sync, sp, ps, mem = row
        print(f"| {p} | {spp} | {ad:g} | {den} | {bnc} | {pv:.2f} | {cv:.2f} | {dv:.2f} | {cyc:.2f} | {sync:.2f} | "
              f"{sp:.1f}× | {'ref' if p == 'reference' else f'{ps:.1f}'} | {mem:.0f} |")
    if args.memory:
        m = memory_run(args.memory, args.memory_resolution, args.cache)
        rss = m["rss"]
        k = min(10, len(rss) - 1)
        print()
        print(f"memory: {m['n']} samples at {args.memory_resolution}² in {m['pids']} worker process(es), "
              f"{m['wall']:.0f} s; RSS after sample 1: {rss[0]:.0f} MB, after {k}: {rss[k - 1]:.0f} MB, "
              f"max after that: {max(rss[k:]):.0f} MB, last: {rss[-1]:.0f} MB; "
              f"growth after warm-up: {max(rss[k:]) - rss[k - 1]:.1f} MB")
    if args.record_rates:
        fast = next((row for row in rows if row[0] == "fast"), None)
        if fast is None:
            raise SystemExit("--record-rates needs the fast preset (the default) in --presets")
        cpu_sample = 4 * (fast[6] + fast[7]) * args.threads
        _rates.record_rate("render", args.record_rates, cpu_seconds_per_sample=cpu_sample,
                           cores_per_task=args.threads,
                           source=f"tools/bench_render.py: fast preset, {Path(args.sample).name}, "
                                  f"{args.resolution}², CPU s of the RGB + index/depth passes of "
                                  f"{args.n_views} views scaled to 4 (no scene build, no I/O)")
    load = os.getloadavg()
    print(f"\n# load average at end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


if __name__ == "__main__":
    main()
