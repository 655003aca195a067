#!/usr/bin/env python
"""Reliability figures: the bad-input corpus through every command, and kill -9 at seeded
points of a render, an annotate and a training run, then rerun / resume.

Corpus (gcdts/testing/bad_inputs.py, the cases tests/test_bad_inputs.py runs): per case, whether
the command failed correctly (non-zero exit, no traceback, the broken file, sample and reason
named, the other samples processed, nothing written before changed), and the samples lost (good
samples not processed, or files of earlier samples changed). Cycles cases run when bpy imports.

Kill / resume (gcdts/testing/reliability.py): an uninterrupted run, then the same command killed
(SIGKILL to its process group) ``--kills`` times at seeded points and rerun until it finishes;
the dataset's files must equal the uninterrupted run's byte for byte, except the files that
carry timestamps (reliability.TIMESTAMPED). Training is resumed with ``--resume`` and compared
on its per-step log (every loss term) and the final weights.

    .venv/bin/python tools/bench_reliability.py [--out DIR] [--seed 0] [--kills 2]
        [--render-samples 5 --resolution 32 --spp 4] [--train-steps 24] [--no-corpus]

Prints markdown tables (docs/benchmarks.md, "Reliability") and writes DIR/reliability.json.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from gcdts.testing.bad_inputs import CASES, Workspace, run_case, shared_data  # noqa: E402
from gcdts.testing.reliability import (TIMESTAMPED, KillResume, done_in_manifest,  # noqa: E402
                                       kill_then_resume)

LOST_PREFIXES = ("good sample not processed", "changed: ", "removed: ")


def corpus(work: Path, with_blender: bool, log) -> dict:
    ws = Workspace(work / "corpus", shared_data())
    rows = []
    for case in CASES:
        if case.needs_blender and not with_blender:
            rows.append({"case": case.id, "ok": None, "lost": 0, "seconds": 0.0,
                         "problems": ["skipped: bpy not importable"]})
            continue
        out = run_case(case, ws)
        lost = sum(p.startswith(LOST_PREFIXES) for p in out.problems)
        rows.append({"case": case.id, "ok": out.ok, "exit": out.exit_code, "lost": lost,
                     "seconds": round(out.seconds, 2), "problems": out.problems,
                     "known": case.known_failure})
        print(f"  {'ok  ' if out.ok else 'FAIL'} {case.id} ({out.seconds:.1f} s)", file=log,
              flush=True)
        if not out.ok:
            for p in out.problems:
                print(f"       {p.splitlines()[0]}", file=log, flush=True)
    return {"inputs": len({c.input.name for c in CASES}), "rows": rows}


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", *map(str, args)]


def kill_render(work: Path, samples: list[Path], args, rng, log) -> KillResume:
    garments = work / "render_garments"
    garments.mkdir()
    for s in samples:
        shutil.copytree(s, garments / s.name)
    cache = work / "texture_cache"

    def cmd(out):
        return _cli("gcdts", "render", "--garments", garments, "--out", out, "--resolution",
                    args.resolution, "--spp", args.spp, "--seed", args.seed, "--texture-cache",
                    cache)
    ref, out = work / "render_ref", work / "render_run"
    subprocess.run(cmd(ref), check=True, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    return kill_then_resume("render (Cycles)", cmd(out), out, ref, done_in_manifest(out, "render"),
                            len(samples), rng, kills=args.kills, delay_max_s=2.0, cwd=REPO,
                            log=log)


def kill_annotate(work: Path, samples: list[Path], args, rng, log) -> KillResume:
    def cmd(out):
        return _cli("gcdts", "annotate", "--garments", samples[0].parent, "--out", out,
                    "--seed", args.seed)
    ref, out = work / "annotate_ref", work / "annotate_run"
    subprocess.run(cmd(ref), check=True, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    return kill_then_resume("annotate", cmd(out), out, ref, done_in_manifest(out, "annotate"),
                            len(samples), rng, kills=args.kills, delay_max_s=0.2, cwd=REPO,
                            log=log)


def _rows(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# Per-step log columns that are wall-clock measurements, not results.
TRAIN_TIMED = ("time", "samples_per_s")


def kill_train(work: Path, samples: list[Path], args, rng, log) -> KillResume:
    from gcdts.annotate.batch import Settings, annotate_dataset
    from gcdts.testing.fake_render import fake_rendered_dataset, write_stats
    data = work / "train_data"
    fake_rendered_dataset(samples, data, size=56)
    summary, _ = annotate_dataset(data, Settings(seed=args.seed))
    assert not summary.failed, summary.failed
    write_stats(data)
    steps = args.train_steps

    def cmd(out, *extra):
        return _cli("reweaver", "-q", "train", "--data", data, "--preset", "tiny", "--set",
                    "optim.batch_size=2", "--out", out, "--steps", steps, "--checkpoint-every", 3,
                    "--no-progress", "--threads", 1, "--seed", args.seed, *extra)
    ref, out = work / "train_ref", work / "train_run"
    subprocess.run(cmd(ref), check=True, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)

    def progress():
        return len(_rows(out / "train_log.csv")) if (out / "last.pt").is_file() else 0

    def compare(out_dir: Path, ref_dir: Path, res: KillResume):
        import torch

        from reweaver.checkpoint import load_checkpoint
        a, b = _rows(ref_dir / "train_log.csv"), _rows(out_dir / "train_log.csv")
        res.files = len(a)
        if [r["step"] for r in b] != [r["step"] for r in a]:
            res.missing.append(f"train_log.csv steps {[r['step'] for r in b]}")
        worst = 0.0
        for ra, rb in zip(a, b):
            for k in ra:
                if k in TRAIN_TIMED or ra[k] == rb.get(k):
                    continue
                try:
                    worst = max(worst, abs(float(ra[k]) - float(rb[k])))
                except ValueError:
                    pass
                res.differ.append(f"train_log.csv step {ra['step']} {k}")
        ka, kb = load_checkpoint(ref_dir / "model.pt"), load_checkpoint(out_dir / "model.pt")
        if kb["progress"] != ka["progress"]:
            res.differ.append(f"model.pt progress {kb['progress']} != {ka['progress']}")
        wa, wb = ka["model"], kb["model"]
        diff = max((float((wa[n].double() - wb[n].double()).abs().max()) for n in wa
                    if torch.is_floating_point(wa[n])), default=0.0)
        if set(wa) != set(wb) or diff:
            res.differ.append(f"model.pt weights (max |Δ| {diff:.3g})")
        res.notes.append(f"final weights max |Δ| {diff:.3g}; log max |Δ| {worst:.3g}; "
                         f"resumed from step(s) {[k.units_at_kill for k in res.kills]}")
    return kill_then_resume("reweaver train (tiny)", cmd(out), out, ref, progress, steps, rng,
                            kills=args.kills, delay_max_s=0.5, resume_cmd=cmd(out, "--resume"),
                            compare=compare, cwd=REPO, log=log)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="work folder (default: a temporary one, removed)")
    ap.add_argument("--seed", type=int, default=0, help="seeds the kill points and the runs")
    ap.add_argument("--kills", type=int, default=2, help="kills per interrupted run")
    ap.add_argument("--render-samples", type=int, default=5)
    ap.add_argument("--resolution", type=int, default=32)
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument("--train-steps", type=int, default=24)
    ap.add_argument("--no-corpus", action="store_true", help="only the kill / resume runs")
    ap.add_argument("--no-render", action="store_true", help="skip the Cycles kill / resume")
    args = ap.parse_args()

    t0 = time.time()
    work = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_reliability_"))
    work.mkdir(parents=True, exist_ok=True)
    samples = sorted(p for p in (shared_data() / "gcd" / "samples").iterdir()
                     if p.is_dir() and p.name.startswith("rand_"))
    if not samples:
        sys.exit(f"no GCD samples under {shared_data()}")
    has_bpy = importlib.util.find_spec("bpy") is not None
    rng = np.random.default_rng(args.seed)
    log = open(work / "bench_reliability.log", "a")
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"load average {load}; {os.cpu_count()} CPUs; bpy {'yes' if has_bpy else 'no'}; "
          f"work {work}", flush=True)
    result = {"command": " ".join(sys.argv), "date": time.strftime("%Y-%m-%d %H:%M UTC",
              time.gmtime()), "load_before": load, "bpy": has_bpy, "seed": args.seed}
    try:
        if not args.no_corpus:
            print("bad-input corpus …", flush=True)
            result["corpus"] = corpus(work, has_bpy, sys.stdout)
        runs = []
        for fn, on in ((kill_render, has_bpy and not args.no_render), (kill_annotate, True),
                       (kill_train, True)):
            if not on:
                continue
            print(f"{fn.__name__} …", flush=True)
            n = args.render_samples if fn is kill_render else len(samples)
            runs.append(fn(work, samples[:n], args, rng, log))
        result["kill_resume"] = [{"name": r.name, "kills": [k.__dict__ for k in r.kills],
                                  "killed": sum(k.killed for k in r.kills),
                                  "resume_rc": r.resume_rc, "files": r.files,
                                  "differ": r.differ, "missing": r.missing, "extra": r.extra,
                                  "matches": r.matches, "notes": r.notes} for r in runs]
    finally:
        log.close()
    result["seconds"] = round(time.time() - t0, 1)
    result["load_after"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    (work / "reliability.json").write_text(json.dumps(result, indent=1))
    _print_tables(result, args)
    if not args.out:
        shutil.rmtree(work, ignore_errors=True)
    # exit 1 on a resume that does not match, a lost sample, or a case failing that is not a
    # known failure (those are counted in the table and named with their reason)
    rows = result.get("corpus", {}).get("rows", [])
    bad = any(not r["matches"] for r in result.get("kill_resume", [])) or any(
        r["ok"] is False and (not r["known"] or r["lost"]) for r in rows)
    sys.exit(1 if bad else 0)


def _print_tables(res: dict, args) -> None:
    print(f"\n{res['date']}, `{res['command']}`, load average {res['load_before']} → "
          f"{res['load_after']}, {res['seconds']} s\n")
    c = res.get("corpus")
    if c:
        rows = c["rows"]
        ran = [r for r in rows if r["ok"] is not None]
        by_kind: dict[str, list] = {}
        for r in ran:
            by_kind.setdefault(r["case"].split("/")[0], []).append(r)
        print("| inputs | broken inputs | cases (input × command) | failures reported correctly "
              "| samples lost | skipped (no bpy) |")
        print("|---|---:|---:|---:|---:|---:|")
        for kind, rs in sorted(by_kind.items()):
            n_in = len({r["case"].split(":")[0] for r in rs})
            print(f"| {kind} | {n_in} | {len(rs)} | {sum(r['ok'] for r in rs)} | "
                  f"{sum(r['lost'] for r in rs)} | |")
        print(f"| **all** | **{c['inputs']}** | **{len(ran)}** | **{sum(r['ok'] for r in ran)}** | "
              f"**{sum(r['lost'] for r in ran)}** | {len(rows) - len(ran)} |")
        bad = [r for r in ran if not r["ok"]]
        for r in bad:
            print(f"\nFAIL {r['case']}: " + "; ".join(p.splitlines()[0] for p in r["problems"])
                  + (f" (known: {r['known']})" if r.get("known") else ""))
        print()
    kr = res.get("kill_resume")
    if kr:
        print("| run | kill -9 | killed after (units done) | rerun exit | files compared | "
              "differ / missing / extra | samples lost | resume matches |")
        print("|---|---:|---|---:|---:|---|---:|---|")
        for r in kr:
            after = ", ".join(str(k["units_at_kill"]) for k in r["kills"] if k["killed"])
            lost = len({p.split("/")[1] for p in r["differ"] + r["missing"]
                        if p.startswith("samples/")})
            print(f"| {r['name']} | {r['killed']} | {after or '–'} | {r['resume_rc']} | "
                  f"{r['files']} | {len(r['differ'])} / {len(r['missing'])} / {len(r['extra'])} "
                  f"| {lost} | {'yes' if r['matches'] else 'NO'} |")
        for r in kr:
            for n in r["notes"]:
                print(f"- {r['name']}: {n}")
            for what in ("differ", "missing", "extra"):
                if r[what]:
                    print(f"- {r['name']} {what}: {', '.join(r[what][:8])}")
        print(f"\nExcluded from the byte comparison (they carry timestamps): "
              f"{', '.join(TIMESTAMPED)}; training: the log's {', '.join(TRAIN_TIMED)} columns.")


if __name__ == "__main__":
    main()
