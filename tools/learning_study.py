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
5. a plot of the train / val loss curves (``STUDY/loss_curves.png``) and a summary table;
6. ``reweaver predict --drape`` on the renders of 3 test garments of distinct topology (image →
   GarmentCode pattern → ``gcdts drape``), each draped result rendered with ``gcdts render``;
   ``STUDY/predict_drape.png`` puts input, prediction and draped render side by side.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
GCD = REPO.parent / "shared" / "data" / "gcd" / "samples"
BODIES = REPO.parent / "shared" / "data" / "garmentcode" / "bodies"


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
    ap.add_argument("--only", choices=["data", "train", "eval", "plot", "predict"], default=None)
    ap.add_argument("--predict", type=int, default=3, help="test garments to predict and drape")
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
    if a.only in (None, "predict"):
        predict_and_drape(py, ds, run_dir / "model.pt", root / "predict", a.predict)


def pick_test_garments(ds: Path, n: int) -> list[str]:
    """The first ``n`` test garments (sorted ids) with pairwise distinct panel counts, topped up
    with the next ones when the split has fewer distinct counts."""
    test = sorted(json.loads((ds / "splits.json").read_text())["test"])
    seen, picked = set(), []
    for sid in test:
        ann = ds / "samples" / sid / "annotation.json"
        if not ann.is_file():
            continue
        k = json.loads(ann.read_text())["counts"]["patches"]
        if k not in seen:
            seen.add(k)
            picked.append(sid)
        if len(picked) == n:
            return picked
    return (picked + [s for s in test if s not in picked])[:n]


def predict_and_drape(py: str, ds: Path, ckpt: Path, out: Path, n: int) -> None:
    rows = []
    for sid in pick_test_garments(ds, n):
        views = [str(ds / "samples" / sid / "views" / f"{v}.png") for v in ("front", "back", "left", "right")]
        dest = out / sid
        # drape on the garment's own body where the study has it (a built-in garment's Anny
        # mesh), else GarmentCode's mean body
        own = sorted((ds.parent / "garments" / "samples" / sid).glob("*.obj"))
        body = ["--body", str(own[0])] if own else ["--body", "auto", "--body-dir", str(BODIES)]
        if not (dest / "summary.json").is_file() or "drape" not in json.loads((dest / "summary.json").read_text()) \
                or not json.loads((dest / "summary.json").read_text())["drape"].get("mesh"):
            shutil.rmtree(dest, ignore_errors=True)
            run([py, "-m", "reweaver", "predict", "--checkpoint", str(ckpt), *views, "--out", str(dest),
                 "--name", sid, "--drape", *body], ok=(0, 1))
        summary = json.loads((dest / "summary.json").read_text()) if (dest / "summary.json").is_file() else {}
        drape = summary.get("drape", {})
        render = None
        if drape.get("mesh"):
            run([py, "-m", "gcdts", "render", "--garments", str(dest / "drape" / "samples"), "--out",
                 str(dest / "render"), "--resolution", "256", "--seed", "0", "--workers", "1"], ok=(0, 1))
            hits = sorted((dest / "render" / "samples").glob("*/views/front.png"))
            render = hits[0] if hits else None
        gt = json.loads((ds / "samples" / sid / "annotation.json").read_text())["counts"]
        rows.append({"id": sid, "front": views[0], "picture": summary.get("picture"), "render": render,
                     "true_panels": gt["patches"], "panels": summary.get("panels"),
                     "exported": "specification" in summary, "drape": drape.get("status"),
                     "error": (drape.get("error") or {}).get("message") if isinstance(drape.get("error"), dict)
                     else drape.get("error") or summary.get("specification_error")})
        print(f"{sid}: panels {summary.get('panels')} (true {gt['patches']}), exported "
              f"{'specification' in summary}, drape {drape.get('status')} {rows[-1]['error'] or ''}")
    (out / "predict_drape.json").write_text(json.dumps(rows, indent=1, default=str))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(rows), 3, figsize=(15, 4.6 * len(rows)), dpi=90, squeeze=False,
                             gridspec_kw={"width_ratios": [1, 2.6, 1]})
    for r, ax in zip(rows, axes):
        for a_, path, title in ((ax[0], r["front"], f"{r['id']}: input (front of 4)"),
                                (ax[1], r["picture"], f"prediction: {r['panels']} panels (true {r['true_panels']})"),
                                (ax[2], r["render"], f"exported pattern draped: {r['drape']}")):
            a_.axis("off")
            a_.set_title(title, fontsize=9)
            if path and Path(path).is_file():
                a_.imshow(plt.imread(str(path)))
            else:
                a_.text(0.5, 0.5, str(r["error"] or "none")[:80], ha="center", va="center", fontsize=8, wrap=True)
    fig.tight_layout()
    fig.savefig(out.parent / "predict_drape.png")


if __name__ == "__main__":
    main()
