"""Draping benchmark: fidelity to GCD's own sims, solver comparison, success rate and speed.

    python tools/bench_drape.py fidelity [--solver newton|blender|both] [--recipes A,B] [--chain] [--samples DIR]
    python tools/bench_drape.py manifest RUN_DIR      # a `gcdts drape` run: success, reasons, speed
    python tools/bench_drape.py blas [--busy N]       # numpy's LAPACK on the rest matrices, threads
    python tools/bench_drape.py profile -- DRAPE_ARGS # one `gcdts drape` in-process: seconds per kernel
    python tools/bench_drape.py bound DESIGN...       # the body query's distance bound on / off
    python tools/bench_drape.py variants DESIGN... --variant NAME:K=V,... [--variant ...]
    python tools/bench_drape.py crossings DIR...       # GCD's intersection counts both ways, timed
    python tools/bench_drape.py vbd DESIGN...          # the coarse VBD stage, our bending / Newton's

``fidelity`` drapes each GCD sample's own ``_boxmesh.ply`` on its own body and compares with its
``_sim.ply`` (same vertex order): Chamfer distance (mean of both directions' mean nearest
distances), median and 90th-percentile per-vertex distance, seconds, and the quality gates.
GCD's own sims are measured against the same gates. ``manifest`` summarises a batch run.
``blas`` times numpy's batched 2 x 2 inverse / determinant / eigh of a GCD sample's triangle rest
matrices with OpenBLAS's default threads and on one thread (``one_blas_thread``, what a drape
uses), on an idle machine and with every core kept busy (a batch with a worker per core), side by
side. ``profile`` runs ``gcdts drape DRAPE_ARGS`` in this process and prints the seconds spent in
each Warp kernel (CPU launches are synchronous) and cProfile's top functions. ``bound`` drapes
each design twice at once, with the body kernels' distance bound and querying every vertex every
time (``--solver-set distance_bound=false``): seconds side by side and whether the drapes are
the same file. ``variants`` drapes each design as the default chain's first two recipes do
(coarse-vbd, then contact-vbd when it missed a gate, resuming its settle) once per variant, a
variant being NewtonConfig settings laid over both recipes (over the recipe's own fields, unlike
``gcdts drape --solver-set``): e.g. ``--variant before:settle_substeps=0,late_substeps=0,late_broadphase_every=1
--variant now:`` puts the settle and late substeps of the code before beside the defaults. The
coarse VBD stage, which no settle or late field changes, is simulated once per design and its
seconds given apart; each variant's settle and late phase are timed in the same process, one
after the other. ``vbd`` puts VBD's dihedral bending on our kernel (``vbd_bending=own``, the
default) beside Newton's evaluation (``newton``) on each design's 3 cm coarse mesh: the force and
Hessian difference on a crumpled state, milliseconds per substep (alternating, 2 rounds), and
the whole coarse stage of coarse-vbd each way (seconds, frames, the crossings it carries). Prints
Markdown tables; timings depend on the machine's load (printed with ``uptime``'s load average).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))   # tools/_rates.py
import _rates  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
SAMPLES = REPO.parent / "shared" / "data" / "gcd" / "samples"
BODIES = REPO.parent / "shared" / "data" / "garmentcode" / "bodies"


def _load():
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def _flat_positions(box):
    from gcdts.pattern import to_world
    flat = np.zeros_like(box.vertices)
    for p, name in enumerate(box.panel_names):
        m = box.vertex_panel == p
        flat[m] = to_world(box.pattern.panels[name], box.uv2d[m])
    return flat


def run_blender(box, body):
    """Blender cloth on the unsewn panels (sewing springs); copies welded at their mean."""
    from gcdts.drape.blender.cloth import BlenderClothConfig, simulate
    from gcdts.drape.metrics import BodySDF, measure
    same = box.orig_id[1:] == box.orig_id[:-1]
    sew = np.stack([np.flatnonzero(same), np.flatnonzero(same) + 1], axis=1)
    pos, frames, sec = simulate(_flat_positions(box) / 100, box.faces, sew, body.vertices / 100,
                                body.faces, BlenderClothConfig())
    q = pos * 100
    quality = measure(q, box.faces, box.uv2d, box.orig_id, box.n_stitch_vertices,
                      BodySDF(body.vertices, body.faces), float(body.vertices[:, 1].min()))
    welded = np.zeros((box.n_orig, 3))
    np.add.at(welded, box.orig_id, q)
    welded /= np.bincount(box.orig_id)[:, None]
    return welded[box.orig_id], quality, sec


def fidelity(args):
    from gcdts.drape.boxmesh import box_mesh_from_sample
    from gcdts.drape.metrics import BodySDF, fidelity as fid, measure
    from gcdts.drape.newton_solver import NewtonConfig
    from gcdts.drape.pipeline import RECIPES, check_recipes, drape_box_mesh, drape_with_recipes
    from gcdts.gcd import read_sample
    from gcdts.gcd.body import read_sample_body

    # newton: the drape recipes (gcdts.drape.pipeline.RECIPES); the pipeline keeps the first
    # that passes every gate
    newton = ([f"newton {name}" for name in check_recipes(args.recipes or list(RECIPES))]
              if not args.chain else ["newton chain"])
    solvers = {"newton": newton, "blender": ["blender"], "both": newton + ["blender"]}[args.solver]
    print(f"# fidelity to GCD's sims ({_load()})\n")
    print("| sample | vertices | solver | Chamfer cm | median vertex cm | p90 vertex cm | "
          "seconds | seam gap cm | inside % | stretch ok % | median to body cm | body x | self x | "
          "gates |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    only = set(args.only.split(",")) if args.only else None
    for d in sorted(Path(args.samples).glob("rand_*")):
        if only is not None and d.name not in only:
            continue
        s = read_sample(d)
        # the sample's own body; a folder holding the _apart mesh of the _straight body GCD
        # draped on gets it reposed with GarmentCode's template bodies (gcdts.gcd.read_sample_body)
        body, note = read_sample_body(d, s.measurements, [BODIES])
        if "reposed" in note:
            print(f"<!-- {d.name}: {note} -->")
        sdf = BodySDF(body.vertices, body.faces)
        box = box_mesh_from_sample(s)
        g = measure(s.sim_vertices, s.faces, s.uv2d, s.orig_id, s.n_stitch_vertices, sdf,
                    float(body.vertices[:, 1].min()))
        print(f"| {d.name} | {len(s.box_vertices)} | GCD's own sim | 0 | 0 | 0 | – | "
              f"{g.seam_gap_cm:.2f} | {100 * g.inside_fraction:.2f} | "
              f"{100 * g.stretch_ok_fraction:.1f} | {g.median_body_cm:.2f} | {g.body_crossings} | "
              f"{g.self_crossings} | {'pass' if g.ok else 'FAIL: ' + '; '.join(_short(m) for m in g.failures)} |",
              flush=True)
        for solver in solvers:
            t0 = time.perf_counter()
            if solver.startswith("newton"):
                waist = s.measurements.get("_waist_level")
                waist = None if waist is None else waist + body.y_shift_cm
                if solver == "newton chain":
                    # what `gcdts drape` keeps: the default recipes in turn (--recipes chooses)
                    r = drape_with_recipes(box, body.vertices, body.faces, sdf=sdf,
                                           waist_level_cm=waist,
                                           **({"recipes": args.recipes} if args.recipes else {}))
                    print(f"<!-- {d.name}: kept {r.solver['recipe']}; attempts "
                          + ", ".join(f"{a['recipe']} {a.get('seconds') or 0:.0f} s"
                                      for a in r.solver["attempts"]) + " -->", flush=True)
                else:
                    cfg = NewtonConfig(**RECIPES[solver.split()[1]])
                    r = drape_box_mesh(box, body.vertices, body.faces, sdf=sdf, config=cfg,
                                       waist_level_cm=waist)
                verts, q = r.vertices, r.quality
            else:
                verts, q, _ = run_blender(box, body)
            sec = time.perf_counter() - t0
            f = fid(verts, s.sim_vertices)
            rows.append((solver, f, q, sec))
            print(f"| {d.name} | {len(s.box_vertices)} | {solver} | {f['chamfer_cm']:.2f} | "
                  f"{f['median_vertex_cm']:.2f} | {f['p90_vertex_cm']:.2f} | {sec:.0f} | "
                  f"{q.seam_gap_cm:.2f} | {100 * q.inside_fraction:.2f} | "
                  f"{100 * q.stretch_ok_fraction:.1f} | {q.median_body_cm:.2f} | "
                  f"{q.body_crossings} | {q.self_crossings} | "
                  f"{'pass' if q.ok else 'FAIL: ' + '; '.join(_short(m) for m in q.failures)} |",
                  flush=True)
    print()
    for solver in solvers:
        rs = [r for r in rows if r[0] == solver]
        if rs:
            print(f"{solver}: median Chamfer {np.median([r[1]['chamfer_cm'] for r in rs]):.2f} cm, "
                  f"median per-vertex {np.median([r[1]['median_vertex_cm'] for r in rs]):.2f} cm, "
                  f"gates passed {sum(r[2].ok for r in rs)}/{len(rs)}, "
                  f"median {np.median([r[3] for r in rs]):.0f} s ({_load()})")


def _short(message: str) -> str:
    m = message
    for pat, rep in ((r"only ([\d.]+)% of edges.*", r"stretch ok \1%"),
                     (r"median distance to the body ([\d.]+) cm.*", r"median to body \1 cm"),
                     (r"([\d.]+)% of vertices inside.*", r"inside \1%"),
                     (r"did not settle.*", "not settled"), (r"seam gap ([\d.]+) cm.*", r"seam gap \1"),
                     (r"garment fell or exploded.*", "fell/exploded"),
                     (r"(\d+) cloth edges cross the body.*", r"body crossings \1"),
                     (r"(\d+) cloth self-intersections.*", r"self crossings \1")):
        m = re.sub(pat, rep, m)
    return m


def _spin():
    while True:
        pass


def blas(args):
    """Side by side: default OpenBLAS threads vs one thread, idle vs --busy spinning processes."""
    import multiprocessing as mp
    from threadpoolctl import threadpool_info
    from gcdts.drape.newton_solver import one_blas_thread
    from gcdts.drape.sewing import edge_matrices_2d
    from gcdts.gcd import read_sample

    folder = sorted(Path(args.samples).glob("rand_*"))[0]
    s = read_sample(folder)
    d = edge_matrices_2d(np.asarray(s.uv2d, np.float64), np.asarray(s.faces))
    d = d[np.abs(np.linalg.det(d)) > 0]
    gram = np.transpose(d, (0, 2, 1)) @ d
    threads = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]

    def once():
        t = time.perf_counter()
        out = (np.linalg.inv(d), np.linalg.det(d), np.linalg.eigh(gram)[0])
        return time.perf_counter() - t, out

    print(f"<!-- {_load()}; {len(d)} rest matrices of {folder.name}; OpenBLAS threads {threads} -->")
    print("| cores kept busy | default threads: s | one thread: s | ratio | same numbers |")
    print("|---|---|---|---|---|")
    busy = sorted({0, args.busy})
    for n in busy:
        procs = [mp.Process(target=_spin, daemon=True) for _ in range(n)]
        for p in procs:
            p.start()
        time.sleep(0.5)
        try:
            dflt, one, same = [], [], True
            for _ in range(args.repeat):
                t, a = once()
                dflt.append(t)
                with one_blas_thread():
                    t, b = once()
                one.append(t)
                same &= all(np.array_equal(x, y) for x, y in zip(a, b))
        finally:
            for p in procs:
                p.terminate()
        print(f"| {n} | {np.median(dflt):.3f} | {np.median(one):.4f} | "
              f"{np.median(dflt) / max(np.median(one), 1e-9):.0f}x | {same} |")


def profile(args):
    """One `gcdts drape` in this process, seconds per Warp kernel and cProfile's top functions."""
    import cProfile
    import pstats
    import warp as wp
    from gcdts.cli import main as gcdts_main

    spent, calls = collections.defaultdict(float), collections.Counter()
    launch = wp.launch

    def timed(kernel, *a, **k):
        t = time.perf_counter()
        try:
            return launch(kernel, *a, **k)
        finally:
            key = getattr(kernel, "key", str(kernel)).replace("_define_kernels__locals__", "gcdts:")
            spent[key] += time.perf_counter() - t
            calls[key] += 1

    wp.launch = timed
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    try:
        gcdts_main(["drape", "--workers", "0", *args.drape_args], standalone_mode=False)
    except SystemExit as exc:          # gcdts drape exits 1 when the garment failed
        print(f"<!-- gcdts drape exited {exc.code} -->")
    finally:
        prof.disable()
        wp.launch = launch
    total = time.perf_counter() - t0
    print(f"<!-- {_load()} -->")
    print(f"total {total:.1f} s, in Warp kernels {sum(spent.values()):.1f} s\n")
    print("| kernel | seconds | share | launches | ms per launch |")
    print("|---|---|---|---|---|")
    for key, sec in sorted(spent.items(), key=lambda kv: -kv[1])[:args.top]:
        print(f"| {key} | {sec:.1f} | {100 * sec / total:.0f}% | {calls[key]} | "
              f"{1e3 * sec / calls[key]:.2f} |")
    print()
    pstats.Stats(prof, stream=sys.stdout).sort_stats("tottime").print_stats(args.top)


def _detail(rec: dict, key: str):
    """A manifest record's ``key``: at the top of a finished one, under ``error.details`` of a
    failed one."""
    return rec.get(key) or (rec.get("error") or {}).get("details", {}).get(key)


def bound(args):
    """Each design draped twice at the same time (one core each, the same load): with the body
    kernels' distance bound (NewtonConfig.distance_bound, the default) and with a query of every
    vertex every time. Seconds, their ratio, and whether the two drapes are the same file."""
    import subprocess
    import tempfile
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_bound_"))
    gcdts = [str(Path(sys.executable).with_name("gcdts"))]      # the venv's console script
    rows = []
    print(f"<!-- {_load()}; runs in {out} -->")
    print("| design | vertices | kept recipe | s with the bound | s querying every vertex | "
          "ratio | same _sim.ply |")
    print("|---|---|---|---|---|---|---|")
    for spec in args.designs:
        name = Path(spec).name
        runs = {"bound": [], "every": ["--solver-set", "distance_bound=false"]}
        procs = {k: subprocess.Popen(
            [*gcdts, "drape", spec, "--out", str(out / k / name), "--workers", "0",
             "--body-dir", args.body_dir, *extra], cwd=REPO, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL) for k, extra in runs.items()}
        recs = {}
        for k, proc in procs.items():
            proc.wait()
            lines = (out / k / name / "manifest.jsonl").read_text().splitlines()
            recs[k] = json.loads(lines[-1])
        a, b = recs["bound"], recs["every"]
        sim = f"{a['id']}_sim.ply"
        fa, fb = ((r.get("files") or {}).get(sim) for r in (a, b))
        # a failed drape writes no file: then the same status and quality record
        same = fa == fb if fa or fb else \
            (a.get("status"), _detail(a, "quality")) == (b.get("status"), _detail(b, "quality"))
        ta, tb = (float((_detail(r, "seconds") or {}).get("total", 0.0)) for r in (a, b))
        rows.append((ta, tb, same))
        print(f"| {a['id']} | {a.get('n_vertices')} | {a.get('solver', {}).get('recipe', a.get('status'))} "
              f"| {ta:.0f} | {tb:.0f} | {ta / tb:.2f} | {'yes' if same else 'NO'} |", flush=True)
    ta, tb = sum(r[0] for r in rows), sum(r[1] for r in rows)
    print(f"\nall {len(rows)}: {ta:.0f} s with the bound, {tb:.0f} s without ({ta / tb:.2f}); "
          f"same drape on {sum(r[2] for r in rows)} of {len(rows)}")


def _parse_variant(text: str):
    """``NAME:K=V,K=V`` (``NAME:`` for the recipes as they are) → (name, NewtonConfig overrides)."""
    from gcdts.cli.drape import parse_solver_set
    name, sep, sets = text.partition(":")
    if not sep or not name:
        raise SystemExit(f"--variant {text!r}: expected NAME:K=V,... (NAME: for no change)")
    return name, parse_solver_set([s for s in sets.split(",") if s])


def variants(args):
    """Each design through coarse-vbd (+ contact-vbd when it missed) once per variant; the coarse
    VBD stage shared (no variant field is read there: checked), settle and late phase timed."""
    from gcdts.drape.job import body_and_waist, box_mesh_for, find_jobs
    from gcdts.drape.metrics import BodySDF
    from gcdts.drape.newton_solver import NewtonConfig
    from gcdts.drape.pipeline import RECIPES, SETTLE_ONLY_FIELDS, drape_box_mesh

    named = [_parse_variant(v) for v in args.variant]
    for name, sets in named:
        coarse = sorted(set(sets) - set(SETTLE_ONLY_FIELDS))
        if coarse:
            raise SystemExit(f"--variant {name}: {', '.join(coarse)} would change the shared "
                             "coarse stage (only settle and late fields can vary)")
    payload = {"body_dirs": [args.body_dir]}
    print(f"<!-- {_load()} -->")
    print("| design | variant | coarse stage s | settle s | late s | total s | kept | "
          "self crossings (coarse-vbd → kept) | body crossings | still moving | passed |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    totals = collections.defaultdict(list)
    for spec in args.designs:
        job = find_jobs([spec])[0]
        pattern, box, _ = box_mesh_for(job, payload)
        body, _, _, _, waist = body_and_waist(job, pattern, payload)
        sdf = BodySDF(body.vertices, body.faces)
        cache: dict = {}
        coarse_s = None
        for name, sets in named:
            def run(recipe):
                cfg = NewtonConfig(**{**RECIPES[recipe], **sets})
                return drape_box_mesh(box, body.vertices, body.faces, config=cfg, sdf=sdf,
                                      waist_level_cm=waist, coarse_cache=cache)
            first = run("coarse-vbd")
            info = first.solver["coarse"]
            if not info["reused"]:
                coarse_s = info["seconds"]
            settle_s = first.seconds["simulate"] - info["seconds"]
            kept, late_s, recipe = first, 0.0, "coarse-vbd"
            if not first.ok:
                kept, recipe = run("contact-vbd"), "contact-vbd"
                late_s = kept.seconds["simulate"]
            q = kept.quality
            total = coarse_s + settle_s + late_s
            totals[name].append(total)
            print(f"| {job.id} | {name} | {coarse_s:.1f} | {settle_s:.1f} | {late_s:.1f} | "
                  f"{total:.1f} | {recipe} ({kept.solver['frames']} frames) | "
                  f"{first.quality.self_crossings} → {q.self_crossings} | {q.body_crossings} | "
                  f"{100 * (kept.solver['non_static'] or 0):.1f}% | {'yes' if kept.ok else 'NO: ' + '/'.join(q.failure_kinds)} |",
                  flush=True)
    base = named[0][0]
    print()
    for name, _ in named:
        t = np.asarray(totals[name])
        ratio = np.median(t / np.asarray(totals[base]))
        print(f"{name}: total {t.sum():.0f} s over {len(t)} designs, median {np.median(t):.0f} s; "
              f"median per-design ratio to {base} {ratio:.2f}")


def crossings(args):
    """GCD's intersection counts of every garment folder under the given folders (a drape run's
    samples/ and failed/, GCD samples), counted both ways (gcdts.drape.intersect's ``method``):
    the counts must agree; seconds side by side."""
    from gcdts.drape.intersect import body_crossings, self_crossings, weld
    from gcdts.errors import GcdtsError
    from gcdts.gcd import read_sample
    from gcdts.gcd.body import read_sample_body

    dirs = sorted(d for root in map(Path, args.dirs)
                  for d in ([root] if (root / "body_meta.json").exists() or any(root.glob("*_sim.ply"))
                            else root.iterdir()) if d.is_dir() and any(d.glob("*_sim.ply")))
    self_crossings(np.zeros((3, 3)), np.array([[0, 1, 2]]))      # Warp's kernel load, not timed
    rows, differ, unread = [], [], []
    for d in dirs:
        try:
            s = read_sample(d)
        except GcdtsError as exc:           # e.g. a box mesh gcdts.gcd rejects: named, skipped
            unread.append(f"{d.name} ({exc})")
            continue
        body, _ = read_sample_body(d, s.measurements, [Path(args.body_dir)])
        v, f = weld(s.sim_vertices, s.faces, s.orig_id)
        row = {"id": d.name, "vertices": len(v)}
        for m in ("numpy", "warp"):
            t = time.perf_counter()
            row[m] = (body_crossings(v, f, body.vertices, body.faces, method=m),
                      self_crossings(v, f, method=m))
            row[m + "_s"] = time.perf_counter() - t
        if row["numpy"] != row["warp"]:
            differ.append(d.name)
        rows.append(row)
    if not rows:
        raise SystemExit("no garment folders (with a *_sim.ply) under " + ", ".join(args.dirs))
    ns, ws = np.array([r["numpy_s"] for r in rows]), np.array([r["warp_s"] for r in rows])
    selfs = np.array([r["numpy"][1] for r in rows])
    print(f"{len(rows)} garments ({int(np.median([r['vertices'] for r in rows]))} vertices "
          f"median; self crossings median {int(np.median(selfs))}, max {selfs.max()}); counts "
          f"the same on {len(rows) - len(differ)}" + (f", differ on {', '.join(differ)}" if differ else ""))
    print("| method | seconds median | p90 | max | sum |")
    print("|---|---|---|---|---|")
    for name, x in (("numpy (k-d tree pairs)", ns), ("warp (BVH)", ws)):
        print(f"| {name} | {np.median(x):.3f} | {np.percentile(x, 90):.3f} | {x.max():.3f} | {x.sum():.1f} |")
    print(f"| ratio warp / numpy | {np.median(ws / ns):.3f} | | | {ws.sum() / ns.sum():.3f} |")
    for u in unread:
        print(f"not read: {u}")
    if differ:
        raise SystemExit(1)


def manifest(args):
    from gcdts.dataset.store import Manifest
    recs = list(Manifest(Path(args.run) / "manifest.jsonl").latest().values())
    done = [r for r in recs if r.get("status") == "done"]
    failed = [r for r in recs if r.get("status") == "failed"]
    print(f"# {args.run}: {len(recs)} garments, {len(done)} passed the gates "
          f"({100 * len(done) / max(1, len(recs)):.0f}%), {len(failed)} failed\n")
    reasons = collections.Counter()
    for r in failed:
        q = _quality(r)
        msg = r.get("error", {}).get("message", "")
        msg = msg.replace("quality gates missed: ", "")
        # one reason per missed gate (a message may itself hold "; ")
        for part in (q.get("failures") or msg.split("; ")):
            if part.startswith("p5") or part.startswith("p95"):
                continue
            reasons[re.sub(r"[\d.]+", "#", _short(part))] += 1
    kept = collections.Counter(r.get("solver", {}).get("recipe", "staged") for r in done)
    if kept:
        print("kept drapes by recipe: " + ", ".join(f"{k} {v}" for k, v in sorted(kept.items())) + "\n")
    tried, passed = collections.Counter(), collections.Counter()
    for r in recs:
        for a in _attempts(r):
            tried[a["recipe"]] += 1
            passed[a["recipe"]] += bool(a.get("ok"))
    if tried:
        print("attempts by recipe (in the order tried): " + ", ".join(
            f"{k} passed {passed[k]} of {tried[k]}" for k in tried) + "\n")
    print("| failure reason of the kept attempt (a sample may have several) | samples |\n|---|---|")
    for k, v in reasons.most_common():
        print(f"| {k} | {v} |")
    secs = [r["seconds"]["total"] for r in recs if "total" in r.get("seconds", {})]
    verts = [r["n_vertices"] for r in recs if "n_vertices" in r]
    if secs:
        order = np.argsort(verts) if len(verts) == len(secs) else None
        print(f"\nseconds per garment: median {np.median(secs):.0f}, p10 {np.percentile(secs, 10):.0f}, "
              f"p90 {np.percentile(secs, 90):.0f}; vertices median {np.median(verts):.0f}")
        if order is not None:
            mid = order[len(order) // 2]
            print(f"median-size garment: {recs[mid]['id']} ({verts[mid]} vertices) "
                  f"{secs[mid]:.0f} s")
    if getattr(args, "record_rates", None):
        if not secs or not recs:
            raise SystemExit("--record-rates: no timed garments in this manifest")
        folders = [Path(args.run) / "samples" / r["id"] for r in done]
        sizes = [sum(p.stat().st_size for p in f.rglob("*") if p.is_file())
                 for f in folders if f.is_dir()]
        values = {"cpu_seconds_per_sample": float(np.mean(secs)), "cores_per_task": 1,
                  "pass_rate": len(done) / len(recs)}
        if sizes:
            values["disk_mb_per_sample"] = float(np.mean(sizes)) / 1e6
        _rates.record_rate("drape", args.record_rates, **values,
                           source=f"tools/bench_drape.py manifest {args.run}: mean seconds per "
                                  f"garment (one core each, failures included) over {len(secs)}, "
                                  f"{len(done)} of {len(recs)} passed; disk = mean sample folder")
    _acceptance_tables(recs, done, failed)


def _pcts(xs) -> str:
    xs = np.asarray([x for x in xs if x is not None and x >= 0], float)
    if not len(xs):
        return "–"
    return f"{np.median(xs):.0f} / {np.percentile(xs, 90):.0f} / {xs.max():.0f}"


def _attempts(rec) -> list[dict]:
    return (rec.get("solver", {}).get("attempts")
            or rec.get("error", {}).get("details", {}).get("solver", {}).get("attempts") or [])


def _quality(rec) -> dict:
    """A record's quality figures: a finished one's, or a failed one's kept attempt's."""
    return _detail(rec, "quality") or {}


def _acceptance_tables(recs, done, failed):
    """Failures by kind, the recorded figures (intersections, distance to the body, stretch) of
    passed and failed garments, and what the self-contact fallback did."""
    from gcdts.drape.metrics import MAX_BODY_CROSSINGS, MAX_SELF_CROSSINGS
    kinds = collections.Counter()
    for r in failed:
        q = _quality(r)
        ks = set(q.get("failure_kinds") or ["other"])
        for k in ks:
            kinds[k] += 1
    print("\n| failure kind of the kept attempt (a garment may have several) | garments |\n|---|---|")
    for k, v in kinds.most_common():
        print(f"| {k} | {v} |")

    print(f"\n| garments | n | body crossings p50 / p90 / max | > {MAX_BODY_CROSSINGS} | "
          f"self crossings p50 / p90 / max | > {MAX_SELF_CROSSINGS} | median to body cm p50 / p90 / max "
          "| stretch ok p50 |\n|---|---|---|---|---|---|---|---|")
    for name, rs in (("passed", done), ("failed (kept attempt)", failed), ("all", recs)):
        qs = [_quality(r) for r in rs]
        b = [q.get("body_crossings") for q in qs]
        sc = [q.get("self_crossings") for q in qs]
        med = np.asarray([q["median_body_cm"] for q in qs if "median_body_cm" in q], float)
        st = [q["stretch_ok_fraction"] for q in qs if "stretch_ok_fraction" in q]
        print(f"| {name} | {len(rs)} | {_pcts(b)} | {sum(1 for x in b if x is not None and x > MAX_BODY_CROSSINGS)} "
              f"| {_pcts(sc)} | {sum(1 for x in sc if x is not None and x > MAX_SELF_CROSSINGS)} | "
              + (f"{np.median(med):.2f} / {np.percentile(med, 90):.2f} / {med.max():.2f}" if len(med) else "–")
              + f" | {np.median(st) if st else float('nan'):.3f} |")
    # the self-contact fallbacks: self crossings of the first attempt and each one's own
    for recipe in ("contact-vbd", "contact-plain-vbd", "contact-fine-vbd"):
        rows = []
        for r in recs:
            atts = _attempts(r)
            ct = [a for a in atts if a.get("recipe") == recipe and "self_crossings" in a]
            first = [a for a in atts if "self_crossings" in a]
            if ct and first:
                # its settle before the late self-collision is coarse-vbd's frame for frame
                # (pipeline), so its frames past a coarse-vbd attempt's are the late phase's
                late = (ct[0]["frames"] - first[0]["frames"]
                        if first[0].get("recipe") == "coarse-vbd"
                        and "frames" in ct[0] and "frames" in first[0] else None)
                rows.append((r["id"], first[0]["self_crossings"], ct[0]["self_crossings"],
                             ct[0].get("body_crossings"), ct[0].get("ok"),
                             ct[0].get("failure_kinds"), ct[0].get("seconds"),
                             first[0].get("seconds"), late))
        if not rows:
            continue
        print(f"\n| garment ({recipe} tried) | self before | self after | body after | passed | "
              f"missed | seconds {recipe} | seconds first attempt | late frames |\n"
              "|---|---|---|---|---|---|---|---|---|")
        for row in rows:
            print("| " + " | ".join(str(x) for x in row) + " |")
        before, after = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])
        print(f"\n{recipe} on {len(rows)}: self crossings median {np.median(before):.0f} → "
              f"{np.median(after):.0f}, passed {sum(bool(r[4]) for r in rows)}; time "
              f"{np.median([r[6] or 0 for r in rows]) / max(1e-9, np.median([r[7] or 0 for r in rows])):.1f}× "
              "the first attempt's (medians)")
        for label, ok in (("passed", True), ("failed", False)):
            lf = np.array([r[8] for r in rows if bool(r[4]) == ok and r[8] is not None], float)
            sec = sum(r[6] or 0 for r in rows if bool(r[4]) == ok)
            if len(lf):
                print(f"{recipe} {label} ({len(lf)}): late frames p10 / median / p90 / max "
                      f"{np.percentile(lf, 10):.0f} / {np.median(lf):.0f} / "
                      f"{np.percentile(lf, 90):.0f} / {lf.max():.0f}; {sec:.0f} s in all")


def vbd(args):
    """The coarse VBD stage with our bending kernel beside Newton's, per design."""
    from dataclasses import replace

    from gcdts.drape.boxmesh import build_box_mesh
    from gcdts.drape.job import body_and_waist, box_mesh_for, find_jobs
    from gcdts.drape.newton_solver import NewtonConfig, _build, _warp
    from gcdts.drape.pipeline import RECIPES, _coarse_stage, rest_coordinates

    wp = _warp()
    import newton
    print(f"<!-- {_load()} -->")
    print("| design | coarse vertices | force / Hessian rel. diff | ms per substep own / newton | "
          "ratio | coarse stage s own / newton | ratio | frames own / newton | carried self "
          "crossings own / newton |")
    print("|---|---|---|---|---|---|---|---|---|")
    payload = {"body_dirs": [args.body_dir]}
    sub_r, stage_r = [], []
    for spec in args.designs:
        for job in find_jobs([spec]):
            pattern, box, _ = box_mesh_for(job, payload)
            body, _, _, _, waist = body_and_waist(job, pattern, payload)
            coarse = build_box_mesh(pattern, 3.0, own_vertex=False)
            ms = {"own": [], "newton": []}
            built = {}
            for mode in ("own", "newton", "own", "newton"):
                cfg = replace(NewtonConfig(), **RECIPES["coarse-vbd"], vbd_bending=mode)
                model, solver = _build(cfg, wp, newton, coarse.welded_vertices / 100.0,
                                       coarse.welded_faces, rest_coordinates(coarse) / 100.0,
                                       coarse.faces)
                built[mode] = (model, solver)
                model.set_gravity((0.0, -9.81, 0.0))
                s0, s1, control = model.state(), model.state(), model.control()
                solver.step(s0, s1, control, None, 1.0 / 300.0)   # compiles, records
                t = time.perf_counter()
                for _ in range(args.substeps):
                    s0.clear_forces()
                    solver.step(s0, s1, control, None, 1.0 / 300.0)
                    s0, s1 = s1, s0
                ms[mode].append(1e3 * (time.perf_counter() - t) / args.substeps)
            diff = _bending_difference(wp, coarse, *built["own"])
            own, nw = min(ms["own"]), min(ms["newton"])
            stage = {"own": (float("nan"), "–", "–"), "newton": (float("nan"), "–", "–")}
            for mode in (("own", "newton") if args.stage else ()):
                cfg = replace(NewtonConfig(), **RECIPES["coarse-vbd"], vbd_bending=mode)
                t = time.perf_counter()
                _, cres, _, _, _, carried = _coarse_stage(box, body.vertices, body.faces, cfg, waist)
                stage[mode] = (time.perf_counter() - t, cres.frames, carried)
            sub_r.append(own / nw)
            stage_r.append(stage["own"][0] / stage["newton"][0])
            print(f"| {job.id} | {coarse.n_orig} | {diff[0]:.1e} / {diff[1]:.1e} | "
                  f"{own:.1f} / {nw:.1f} | {own / nw:.2f} | {stage['own'][0]:.1f} / "
                  f"{stage['newton'][0]:.1f} | {stage_r[-1]:.2f} | {stage['own'][1]} / "
                  f"{stage['newton'][1]} | {stage['own'][2]} / {stage['newton'][2]} |", flush=True)
    print(f"\nratio own / newton, median over {len(sub_r)}: per substep {np.median(sub_r):.2f}, "
          f"coarse stage {np.median(stage_r):.2f}")


def _bending_difference(wp, coarse, model, solver):
    """max |ours − Newton's| / max |Newton's| of the bending force and Hessian on the coarse
    mesh with every vertex moved by ~1 cm."""
    from gcdts.drape.vbd_bending import both_bendings
    rng = np.random.default_rng(1)
    pos = coarse.welded_vertices / 100.0 + rng.normal(scale=0.01, size=(model.particle_count, 3))
    (fo, ho), (fn, hn) = both_bendings(wp, model, solver, pos)
    return (float(np.abs(fo - fn).max() / np.abs(fn).max()),
            float(np.abs(ho - hn).max() / np.abs(hn).max()))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("fidelity")
    f.add_argument("--solver", choices=["newton", "blender", "both"], default="newton")
    f.add_argument("--samples", default=str(SAMPLES))
    f.add_argument("--recipes", default=None, help="comma-separated drape recipes (default: all)")
    f.add_argument("--chain", action="store_true",
                   help="drape as `gcdts drape` does: the recipes in turn until one passes "
                        "(the default chain, or --recipes in that order); one row per sample")
    f.add_argument("--only", default=None, help="comma-separated sample ids (default: all)")
    m = sub.add_parser("manifest")
    m.add_argument("run")
    _rates.add_flag(m)
    b = sub.add_parser("blas")
    b.add_argument("--samples", default=str(SAMPLES))
    b.add_argument("--busy", type=int, default=os.cpu_count() or 1,
                   help="spinning processes for the busy rows [default: one per core]")
    b.add_argument("--repeat", type=int, default=3)
    bd = sub.add_parser("bound")
    bd.add_argument("designs", nargs="+", help="GCD spec folders or files")
    bd.add_argument("--body-dir", default=str(BODIES))
    bd.add_argument("--out", default=None, help="where the runs go [default: a new temp folder]")
    va = sub.add_parser("variants")
    va.add_argument("designs", nargs="+", help="GCD spec folders or files")
    va.add_argument("--variant", action="append", required=True,
                    help="NAME:K=V,... NewtonConfig settings over both recipes (repeat; the "
                         "first is the base of the ratios)")
    va.add_argument("--body-dir", default=str(BODIES))
    cr = sub.add_parser("crossings")
    cr.add_argument("dirs", nargs="+", help="garment folders, or folders of them")
    cr.add_argument("--body-dir", default=str(BODIES))
    vb = sub.add_parser("vbd")
    vb.add_argument("designs", nargs="+", help="GCD spec folders or files")
    vb.add_argument("--body-dir", default=str(BODIES))
    vb.add_argument("--substeps", type=int, default=40, help="substeps timed per round")
    vb.add_argument("--no-stage", dest="stage", action="store_false",
                    help="skip the whole coarse stage each way (the substep timing only)")
    p = sub.add_parser("profile")
    p.add_argument("--top", type=int, default=25)
    p.add_argument("drape_args", nargs=argparse.REMAINDER,
                   help="after --: gcdts drape's arguments (inputs, --out, --body-dir, ...)")
    args = ap.parse_args()
    if getattr(args, "drape_args", None) and args.drape_args[0] == "--":
        args.drape_args = args.drape_args[1:]
    if args.cmd == "blas":
        return blas(args)
    if args.cmd == "bound":
        return bound(args)
    from gcdts.drape.newton_solver import one_blas_thread

    with one_blas_thread():   # a drape uses one core, as in gcdts drape's workers
        {"fidelity": fidelity, "manifest": manifest, "profile": profile,
         "variants": variants, "crossings": crossings, "vbd": vbd}[args.cmd](args)


if __name__ == "__main__":
    main()
