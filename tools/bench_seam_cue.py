#!/usr/bin/env python
"""The seam-cue figure of GCD's garment texture vs tileable fabrics, on the same garments and
cameras: the measurement behind the paper's texture argument (docs/benchmarks.md).

Renders every garment twice with ``gcdts render`` (same ``--seed``, so the same cameras, lights,
body and fabric draws): once with ``--garment-texture tileable`` and once with
``--garment-texture gcd`` (GCD's own ``<name>_texture.png``; built-in garments get one drawn in
its style). Then, per view, the seam-cue ratio ``gcdts qa`` reports as ``seam_leak``:
(mean colour jump between neighbouring pixels on two different panels + 1) / (mean jump between
neighbouring pixels of one panel + 1), 0-255 units, from the RGB view and its index map.

Usage:
  nice -n 19 python tools/bench_seam_cue.py --out DIR [--gcd ../shared/data/gcd/samples]
      [--builtin FOLDER_OF_DRAPED_GARMENTS] [--n-builtin 20] [--resolution 256] [--spp 8]

Prints a Markdown table: per group (GCD samples, built-in garments, all) the median seam-cue
ratio of each mode over views, the median per-view quotient gcd / tileable and the share of
views where gcd is higher; then one row per garment (median over its views).

``--decompose``: also render the GCD samples with two edited copies of their texture (written
under ``--out``; the inputs are only read): every fill one grey (outlines only) and every
outline pixel given its nearest fill's colour (colours only), to tell which part of GCD's
texture carries the cue.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
MODES = ("tileable", "gcd")


def garment_links(out: Path, gcd: Path | None, builtin: Path | None, n_builtin: int) -> tuple[Path, dict]:
    """A folder of symlinks to the garments (inputs stay untouched) and {id: group}."""
    root = out / "garments"
    root.mkdir(parents=True, exist_ok=True)
    groups = {}
    picks = []
    if gcd is not None:
        picks += [(p, "GCD sample") for p in sorted(gcd.iterdir())
                  if p.is_dir() and any(p.glob("*_texture.png"))]
    if builtin is not None:
        cands = sorted(p for p in builtin.iterdir() if p.is_dir() and any(p.glob("*_sim.ply")))
        picks += [(p, "built-in") for p in cands[:n_builtin]]
    for p, group in picks:
        link = root / p.name
        if not link.exists():
            link.symlink_to(p.resolve(), target_is_directory=True)
        groups[p.name] = group
    return root, groups


def render(garments: Path, ds: Path, mode: str, args) -> float:
    cmd = [sys.executable, "-m", "gcdts", "render", "--garments", str(garments), "--out", str(ds),
           "--resolution", str(args.resolution), "--spp", str(args.spp), "--seed", str(args.seed),
           "--workers", "1", "--garment-texture", mode]
    if args.texture_cache:
        cmd += ["--texture-cache", args.texture_cache]
    t0 = time.monotonic()
    subprocess.run(cmd, check=False, cwd=REPO)
    return time.monotonic() - t0


def edited_copies(out: Path, gcd: Path) -> dict[str, Path]:
    """Garment roots holding copies of the GCD samples with edited textures (see --decompose)."""
    from PIL import Image
    from scipy import ndimage

    from gcdts.textures.gcd_style import FILL_ALPHA
    roots = {}
    for kind in ("outlines_only", "colours_only"):
        root = out / f"garments_{kind}"
        roots[kind] = root
        for src in sorted(p for p in gcd.iterdir() if p.is_dir() and any(p.glob("*_texture.png"))):
            dst = root / src.name
            if dst.exists():
                continue
            dst.mkdir(parents=True)
            for f in src.iterdir():                  # links to the inputs, an edited texture
                if not f.name.endswith("_texture.png"):
                    (dst / f.name).symlink_to(f.resolve())
            tex = next(src.glob("*_texture.png"))
            a = np.asarray(Image.open(tex).convert("RGBA")).copy()
            fill = a[..., 3] == FILL_ALPHA
            line = (a[..., 3] > 200) & (a[..., :3].max(axis=-1) < 40)
            if kind == "outlines_only":
                a[fill, :3] = 190
            else:
                iy, ix = ndimage.distance_transform_edt(~fill, return_distances=False,
                                                        return_indices=True)
                a[line] = a[iy[line], ix[line]]
            Image.fromarray(a).save(dst / tex.name)
    return roots


def figures(ds: Path, ids) -> dict[str, dict[str, float]]:
    from gcdts.qa.checks import seam_cue_views
    return {i: seam_cue_views(ds / "samples" / i) for i in ids if (ds / "samples" / i).is_dir()}


def fmt(x: float) -> str:
    return f"{x:.2f}" if np.isfinite(x) else "–"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="work folder (two datasets)")
    ap.add_argument("--gcd", type=Path, default=REPO.parent / "shared" / "data" / "gcd" / "samples")
    ap.add_argument("--builtin", type=Path, default=None,
                    help="a folder of draped built-in garments (gcdts synth output samples/); "
                         "default: drape them with `gcdts synth --seed 7` into OUT/synth")
    ap.add_argument("--n-builtin", type=int, default=20)
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--texture-cache", default=None)
    ap.add_argument("--decompose", action="store_true",
                    help="also render the GCD samples with outline-only and colour-only textures")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.builtin is None and args.n_builtin > 0:
        # drapes that miss a quality gate are skipped; draw more until n_builtin pass (bounded)
        synth = args.out / "synth"
        for n in (args.n_builtin, 2 * args.n_builtin):
            subprocess.run([sys.executable, "-m", "gcdts", "synth", "--n", str(n), "--seed", "7",
                            "--out", str(synth), "--workers", "1", "--skip-failed"],
                           check=False, cwd=REPO)
            done = [p for p in (synth / "samples").glob("*") if p.is_dir()] \
                if (synth / "samples").is_dir() else []
            if len(done) >= args.n_builtin:
                break
        args.builtin = synth / "samples"
    garments, groups = garment_links(args.out, args.gcd if args.gcd and args.gcd.is_dir() else None,
                                     args.builtin, args.n_builtin)
    secs = {m: render(garments, args.out / f"ds_{m}", m, args) for m in MODES}
    fig = {m: figures(args.out / f"ds_{m}", groups) for m in MODES}
    rows = []           # (group, id, view, tileable, gcd)
    for sid, group in groups.items():
        t, g = fig["tileable"].get(sid, {}), fig["gcd"].get(sid, {})
        for v in sorted(set(t) & set(g)):
            rows.append((group, sid, v, t[v], g[v]))
    print(f"seam-cue ratio, {len(groups)} garments, {args.resolution}² px, {args.spp} spp, seed "
          f"{args.seed}; render wall time tileable {secs['tileable']:.0f} s, gcd {secs['gcd']:.0f} s; "
          f"load average {os.getloadavg()[0]:.1f}\n")
    print("| garments | views | tileable: median seam cue | gcd: median seam cue | "
          "median of gcd / tileable per view | views where gcd > tileable |")
    print("|---|---|---|---|---|---|")
    for name in ("GCD sample", "built-in", "all"):
        sel = [r for r in rows if name == "all" or r[0] == name]
        if not sel:
            continue
        t = np.array([r[3] for r in sel])
        g = np.array([r[4] for r in sel])
        n_g = len({r[1] for r in sel})
        print(f"| {name} ({n_g}) | {len(sel)} | {fmt(np.median(t))} | {fmt(np.median(g))} | "
              f"{fmt(np.median(g / t))} | {np.mean(g > t) * 100:.0f}% |")
    print("\n| garment | group | tileable (median of views) | gcd (median of views) |")
    print("|---|---|---|---|")
    for sid, group in groups.items():
        sel = [r for r in rows if r[1] == sid]
        if sel:
            print(f"| {sid} | {group} | {fmt(np.median([r[3] for r in sel]))} | "
                  f"{fmt(np.median([r[4] for r in sel]))} |")
        else:
            print(f"| {sid} | {group} | not rendered in both modes | |")
    if args.decompose and args.gcd and args.gcd.is_dir():
        parts = {}
        for kind, root in edited_copies(args.out, args.gcd).items():
            render(root, args.out / f"ds_gcd_{kind}", "gcd", args)
            parts[kind] = figures(args.out / f"ds_gcd_{kind}", [p.name for p in root.iterdir()])
        print("\nGCD samples, which part of the texture carries the cue (median over views):\n")
        print("| garment | tileable | gcd: outlines only (one grey fill) | gcd: colours only "
              "(no outlines) | gcd: GCD's texture |")
        print("|---|---|---|---|---|")
        for sid in sorted(parts["outlines_only"]):
            cols = [fig["tileable"].get(sid, {}), parts["outlines_only"].get(sid, {}),
                    parts["colours_only"].get(sid, {}), fig["gcd"].get(sid, {})]
            print(f"| {sid} | " + " | ".join(fmt(float(np.median(list(c.values()))) if c else np.nan)
                                              for c in cols) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
