"""The learning study: does cpu-small learn garments from images, beyond a trivial baseline?

Every step is the project's own command, run as a user would; each resumes (rerun the script
and finished work is skipped), so the study can be rebuilt on a new machine with one command:

    .venv/bin/python tools/learning_study.py --root STUDY [--garments 380] [--steps 1800]

1. ``gcdts synth``: built-in garments on sampled Anny bodies, draped with the two cheap recipes
   (``coarse-vbd``, then ``limited-vbd`` for stretch failures, which reuses the coarse drape);
   a garment that misses a gate is dropped, not retried;
2. ``gcdts render`` at the preset's resolution (the GCD samples in ../shared as well), then
   ``gcdts annotate``;
3. ``reweaver train --preset cpu-small`` for a fixed step budget (validation loss every epoch);
4. ``reweaver eval`` on the val and test splits with ``--baseline`` (the training set's most
   common garment) and ``--ablation``;
5. a plot of the train / val loss curves (``STUDY/loss_curves.png``) and a summary table.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
GCD = REPO.parent / "shared" / "data" / "gcd" / "samples"


def run(args: list[str], ok=(0,)) -> int:
    print("$", " ".join(args), flush=True)
    code = subprocess.call(args, cwd=REPO)
    if code not in ok:
        sys.exit(f"failed ({code}): {' '.join(args)}")
    return code


def plot(run_dir: Path, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def rows(p):
        with open(p, newline="") as fh:
            return list(csv.DictReader(fh))
    tr = rows(run_dir / "train_log.csv")
    va = rows(run_dir / "val_log.csv") if (run_dir / "val_log.csv").is_file() else []
    terms = ["loss", "curve_geometry", "patch_geometry", "edge", "patch_validity", "curve_validity"]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), dpi=100)
    for ax, k in zip(axes.flat, terms):
        xs = [int(r["step"]) for r in tr]
        ys = [float(r[k]) for r in tr]
        w = 25
        smooth = [sum(ys[max(0, i - w):i + 1]) / len(ys[max(0, i - w):i + 1]) for i in range(len(ys))]
        ax.plot(xs, smooth, label="train (running mean of 25 steps)", color="#0969da")
        if va:
            ax.plot([int(r["step"]) for r in va], [float(r[k]) for r in va], "o-", ms=3,
                    label="val (held out)", color="#d1242f")
        ax.set_yscale("log")
        ax.set_title(k)
        ax.set_xlabel("step")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"cpu-small learning curves ({run_dir})")
    fig.tight_layout()
    fig.savefig(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", required=True, type=Path)
    ap.add_argument("--garments", type=int, default=470)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--preset", default="cpu-small")
    ap.add_argument("--resolution", type=int, default=112, help="the preset's input size")
    ap.add_argument("--steps", type=int, default=1800)
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    help="config override for training (KEY=VALUE); repeatable")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", choices=["data", "train", "eval", "plot"], default=None)
    a = ap.parse_args()
    py = sys.executable
    root = a.root.resolve()
    garments, ds, run_dir = root / "garments", root / "ds", root / "run"
    if a.only in (None, "data"):
        run([py, "-m", "gcdts", "synth", "--n", str(a.garments), "--seed", str(a.seed), "--out",
             str(garments), "--workers", str(a.workers), "--skip-failed",
             "--recipes", "coarse-vbd,limited-vbd",
             "--timeout", "600"], ok=(0, 1))
        sources = ["--garments", str(garments / "samples")]
        if GCD.is_dir():
            sources += ["--garments", str(GCD)]
        run([py, "-m", "gcdts", "render", *sources, "--out", str(ds), "--resolution",
             str(a.resolution), "--seed", str(a.seed), "--workers", "1"], ok=(0, 1))
        run([py, "-m", "gcdts", "annotate", str(ds), "--workers", str(a.workers)], ok=(0, 1))
        run([py, "-m", "reweaver", "check-dataset", str(ds), "--preset", a.preset])
    if a.only in (None, "train"):
        sets = [x for o in a.overrides for x in ("--set", o)]
        run([py, "-m", "reweaver", "train", "--data", str(ds), "--preset", a.preset, "--out",
             str(run_dir), "--steps", str(a.steps), "--resume", "--no-progress", *sets])
    if a.only in (None, "eval"):
        for split in ("val", "test"):
            run([py, "-m", "reweaver", "eval", "--checkpoint", str(run_dir / "model.pt"), "--data",
                 str(ds), "--split", split, "--out", str(root / f"eval_{split}"), "--baseline",
                 "--ablation", "--no-progress"])
    if a.only in (None, "plot", "eval"):
        plot(run_dir, root / "loss_curves.png")
        for split in ("val", "test"):
            m = root / f"eval_{split}" / "metrics.json"
            if m.is_file():
                res = json.loads(m.read_text())
                print(f"\n## {split}")
                for name, r in res.items():
                    print(f"{name:40s} Acc_p {r['acc_p']:.3f}  CD_c {r['cd_c']:.4f}  "
                          f"CD_p {r['cd_p']:.4f}  n {r['n_garments']}")


if __name__ == "__main__":
    main()
