#!/usr/bin/env python
"""QA figures on real Cycles renders: what the agreement thresholds rest on.

For every sample of the given rendered, annotated datasets (default: the five GCD samples
rendered with Cycles at 518², once per built-in lighting template, into DIR/<template>; about
10 minutes on 2 cores):

- ``curve_boundary_px`` and ``patch_agreement`` as ``gcdts qa`` computes them, on the clean
  sample and with its defect built in (every 3D curve moved by 0.5–15 cm and re-annotated
  projections: pixels, depth and depth-tested visibility; the two largest patches' points
  swapped), so the threshold's margins on both sides are measured, not guessed;
- the depth-map visibility rule of ``curve_visible`` against exact ray casting (garment + body
  triangles; a point is visible when no surface lies more than 1 cm in front of it on its own
  ray), for every curve point in front of the camera and inside the image;
- QA throughput: ``run_qa`` over the datasets (wall clock, 2 workers) and CPU seconds per sample.

Usage: python tools/bench_qa_real.py [--dataset DS ...] [--out DIR] [--resolution 518]
Prints Markdown tables (with the machine's load average) for docs/qa.md and docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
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
SHIFTS_CM = (0.5, 1.0, 2.0, 3.0, 5.0, 15.0)
TEMPLATES = ("studio", "softbox", "overcast", "sun_sky")


def render_default(out: Path, data: Path, resolution: int) -> list[Path]:
    """The five GCD samples rendered (Cycles) and annotated, one dataset per lighting template."""
    roots = []
    for tpl in TEMPLATES:
        root = out / tpl
        for args in (["render", "--garments", str(data / "gcd" / "samples"), "--out", str(root),
                      "--resolution", str(resolution), "--lighting", tpl],
                     ["annotate", str(root)]):
            subprocess.run([sys.executable, "-m", "gcdts", *args], check=True)
        roots.append(root)
    return roots


# ------------------------------------------------------------------------ exact visibility

def exact_depth_at(verts: np.ndarray, faces: np.ndarray, cam, px: np.ndarray, cell: int = 8):
    """Camera z of the first surface on the ray through each continuous pixel position ``px``
    [M, 2] (the ray through the camera centre and that image point): the smallest
    perspective-correct z over the triangles whose projection contains it; +inf where none."""
    from gcdts.geometry.camera import project_points
    uv, z = project_points(verts, cam.K, cam.R, cam.t)
    tri_uv, tri_z = uv[faces], z[faces]
    ok = np.all(tri_z > 1e-3, axis=1) & np.all(np.isfinite(tri_uv).reshape(len(faces), -1), axis=1)
    gw, gh = -(-cam.width // cell), -(-cam.height // cell)
    lo = np.floor(tri_uv.min(axis=1) / cell).astype(np.int64)
    hi = np.floor(tri_uv.max(axis=1) / cell).astype(np.int64)
    lo = np.clip(lo, 0, [gw - 1, gh - 1])
    hi = np.clip(hi, 0, [gw - 1, gh - 1])
    ok &= np.all(hi >= lo, axis=1)
    idx = np.flatnonzero(ok)
    nx, ny = hi[idx, 0] - lo[idx, 0] + 1, hi[idx, 1] - lo[idx, 1] + 1
    cnt = nx * ny
    f = np.repeat(idx, cnt)
    k = np.arange(len(f)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    cx = lo[f, 0] + k % np.repeat(nx, cnt)
    cy = lo[f, 1] + k // np.repeat(nx, cnt)
    key = cy * gw + cx
    order = np.argsort(key, kind="stable")
    key, f = key[order], f[order]
    out = np.full(len(px), np.inf)
    qcx = np.clip(np.floor(px[:, 0] / cell).astype(np.int64), 0, gw - 1)
    qcy = np.clip(np.floor(px[:, 1] / cell).astype(np.int64), 0, gh - 1)
    qkey = qcy * gw + qcx
    start, stop = np.searchsorted(key, qkey, "left"), np.searchsorted(key, qkey, "right")
    for q in range(len(px)):
        cand = f[start[q]:stop[q]]
        if not len(cand):
            continue
        a, b, c = tri_uv[cand, 0], tri_uv[cand, 1], tri_uv[cand, 2]
        p = px[q]
        area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            w0 = ((b[:, 0] - p[0]) * (c[:, 1] - p[1]) - (c[:, 0] - p[0]) * (b[:, 1] - p[1])) / area
            w1 = ((c[:, 0] - p[0]) * (a[:, 1] - p[1]) - (a[:, 0] - p[0]) * (c[:, 1] - p[1])) / area
        w2 = 1.0 - w0 - w1
        inside = (np.abs(area) > 1e-12) & (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
        if inside.any():
            tz = tri_z[cand[inside]]
            zz = 1.0 / (w0[inside] / tz[:, 0] + w1[inside] / tz[:, 1] + w2[inside] / tz[:, 2])
            out[q] = zz.min()
    return out


def visibility_agreement(sample: Path, rng: np.random.Generator, per_view: int = 600,
                         tol: float = 0.01) -> tuple[int, int, int]:
    """(points compared, agreeing with exact ray casting, disagreeing ones within a pixel of a
    depth jump > 5 cm) over up to ``per_view`` curve points per view."""
    from gcdts.annotate.store import read_annotation
    from gcdts.geometry.camera import PinholeCamera, pixel_index
    from gcdts.io import read_ply
    from gcdts.io.images import read_depth
    a, _ = read_annotation(sample)
    g, b = read_ply(sample / "garment.ply"), read_ply(sample / "body.ply")
    verts = np.concatenate([g.vertices, b.vertices])
    faces = np.concatenate([g.faces, b.faces + len(g.vertices)])
    pts = a["curve_points"].reshape(-1, 3).astype(np.float64)
    n = agree = at_jump = 0
    for vi, c in enumerate(json.loads((sample / "cameras.json").read_text())["views"]):
        cam = PinholeCamera.from_dict(c)
        px, z = cam.project(pts)
        _, _, inside = pixel_index(px, cam.width, cam.height)
        cand = np.flatnonzero(inside & (z > 0))
        pick = rng.choice(cand, min(per_view, len(cand)), replace=False)
        truth = z[pick] <= exact_depth_at(verts, faces, cam, px[pick]) + tol
        got = a["curve_visible"][vi].reshape(-1)[pick]
        n += len(pick)
        agree += int(np.sum(truth == got))
        depth = read_depth(sample / "views" / f"{c['name']}_depth.exr")
        i, j, _ = pixel_index(px[pick], cam.width, cam.height)
        for m in np.flatnonzero(truth != got):
            win = depth[max(j[m] - 1, 0):j[m] + 2, max(i[m] - 1, 0):i[m] + 2]
            fin = win[np.isfinite(win)]
            at_jump += int(len(fin) < win.size or fin.max() - fin.min() > 0.05)
    return n, agree, at_jump


# ------------------------------------------------------------------------------ defects

def reproject(sample: Path, arrays: dict) -> None:
    """Recompute curve_pixels / curve_depth / curve_visible of ``arrays`` from its curve_points
    with the sample's cameras and depth maps (what annotation writes for those curves)."""
    from gcdts.annotate.views import project_curves, read_views
    pix, dep, vis = project_curves(arrays["curve_points"].astype(np.float64), read_views(sample))
    arrays["curve_pixels"], arrays["curve_depth"], arrays["curve_visible"] = (
        pix.astype(np.float32), dep.astype(np.float32), vis)


def qa_metrics(sample: Path, edit=None, scratch: Path | None = None) -> dict:
    """``gcdts qa``'s per-sample figures of ``sample``, or of a copy with ``edit(arrays)``
    applied to its annotation."""
    from gcdts.annotate.store import read_annotation, write_annotation
    from gcdts.qa.checks import check_sample
    if edit is None:
        return check_sample(sample)["metrics"]
    tmp = scratch / sample.name
    shutil.copytree(sample, tmp)
    try:
        arrays, meta = read_annotation(tmp)
        edit(tmp, arrays)
        write_annotation(tmp, arrays, meta)
        return check_sample(tmp)["metrics"]
    finally:
        shutil.rmtree(tmp)


def shift_curves(cm: float):
    def edit(sample, a):
        a["curve_points"] = (a["curve_points"] + np.float32([0.0, cm / 100.0, 0.0])).astype(np.float32)
        reproject(sample, a)
    return edit


def swap_patches(sample, a):
    big = np.argsort([-len(p) for p in a["patch_points"]])[:2]
    pts = a["patch_points"].copy()
    pts[big[0]], pts[big[1]] = a["patch_points"][big[1]], a["patch_points"][big[0]]
    a["patch_points"] = pts


# --------------------------------------------------------------------------------- main

def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", action="append", default=[], help="rendered, annotated dataset (repeatable)")
    ap.add_argument("--out", default=None, help="where the default datasets are rendered")
    ap.add_argument("--resolution", type=int, default=518)
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    load0 = os.getloadavg()
    roots = [Path(d) for d in args.dataset]
    if not roots:
        out = Path(args.out or tempfile.mkdtemp(prefix="bench_qa_real_"))
        roots = render_default(out, Path(args.data), args.resolution)
    samples = [d for r in roots for d in sorted((r / "samples").iterdir()) if (d / "cameras.json").is_file()]
    rng = np.random.default_rng(0)
    rows = []
    scratch = Path(tempfile.mkdtemp(prefix="bench_qa_real_scratch_"))
    cpu = []
    try:
        for s in samples:
            t = time.process_time()
            clean = qa_metrics(s)
            cpu.append(time.process_time() - t)
            shifted = {cm: qa_metrics(s, shift_curves(cm), scratch).get("curve_boundary_px", np.nan)
                       for cm in SHIFTS_CM}
            swapped = qa_metrics(s, swap_patches, scratch).get("patch_agreement", np.nan)
            vis = visibility_agreement(s, rng)
            rows.append((s.parent.parent.name + "/" + s.name, clean, shifted, swapped, vis))
            print(f"{rows[-1][0]}: {clean.get('curve_boundary_px', np.nan):.2f} px, "
                  f"patch {clean.get('patch_agreement', np.nan):.4f}, vis {vis[1] / max(vis[0], 1):.3f}",
                  file=sys.stderr)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    t0 = time.time()
    from gcdts.qa import run_qa
    n_qa = 0
    for r in roots:
        run_qa(r, scratch.with_name(scratch.name + "_qa") / r.name, workers=args.workers)
        n_qa += len(list((r / "samples").iterdir()))
    qa_wall = time.time() - t0
    shutil.rmtree(scratch.with_name(scratch.name + "_qa"), ignore_errors=True)

    def col(f):
        return np.array([f(r) for r in rows], float)
    cb = col(lambda r: r[1].get("curve_boundary_px", np.nan))
    cb95 = col(lambda r: r[1].get("curve_boundary_px_p95", np.nan))
    pa = col(lambda r: r[1].get("patch_agreement", np.nan))
    lay = col(lambda r: r[1].get("layered_patch_fraction", np.nan))
    sw = col(lambda r: r[3])
    n_vis = sum(r[4][0] for r in rows)
    a_vis = sum(r[4][1] for r in rows)
    j_vis = sum(r[4][2] for r in rows)
    res = {s.parent.parent / "dataset.json" for s in samples}
    res = sorted({json.loads(p.read_text())["config"]["render"]["settings"]["resolution"][0]
                  if isinstance(json.loads(p.read_text())["config"]["render"]["settings"]["resolution"], list)
                  else json.loads(p.read_text())["config"]["render"]["settings"]["resolution"] for p in res})
    print(f"\n{len(rows)} real Cycles samples ({', '.join(map(str, res))} px) from {len(roots)} dataset(s); "
          f"load average {load0[0]:.2f} at the start, {os.getloadavg()[0]:.2f} at the end\n")
    print("| figure (per sample) | min | median | mean | p95 | max |")
    print("|---|---|---|---|---|---|")

    def line(name, v, digits=3):
        v = v[np.isfinite(v)]
        print(f"| {name} | {v.min():.{digits}f} | {np.median(v):.{digits}f} | {v.mean():.{digits}f} | "
              f"{np.percentile(v, 95):.{digits}f} | {v.max():.{digits}f} |")
    line("curve_boundary_px, clean", cb)
    line("curve_boundary_px_p95, clean", cb95)
    for cm in SHIFTS_CM:
        line(f"curve_boundary_px, curves moved {cm:g} cm", col(lambda r, cm=cm: r[2][cm]))
    line("patch_agreement, clean", pa, 4)
    line("layered_patch_fraction, clean", lay, 4)
    line("patch_agreement, two largest patches swapped", sw, 4)
    print(f"\nvisibility rule vs exact ray casting: {a_vis}/{n_vis} curve points agree "
          f"({100.0 * a_vis / max(n_vis, 1):.2f}%); of the {n_vis - a_vis} that disagree, {j_vis} lie "
          "within a pixel of a depth jump > 5 cm (or of background)")
    print(f"QA: {n_qa} samples in {qa_wall:.1f} s wall ({n_qa / qa_wall:.2f} samples/s, "
          f"{args.workers} workers, report included); check_sample {np.mean(cpu):.2f} CPU-s per "
          "sample (one process)")


if __name__ == "__main__":
    main()
