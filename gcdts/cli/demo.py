"""``gcdts demo``: the main job end to end on built-in data (no downloads, no GCD needed)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from importlib import resources
from pathlib import Path

import click


def builtin_examples() -> list[Path]:
    root = resources.files("gcdts") / "data" / "examples"
    return sorted(Path(str(p)) for p in root.iterdir() if p.name.endswith("_specification.json"))


def _stage(title: str, args: list[str], ok_codes=(0,), program: str = "gcdts") -> int:
    """Run one pipeline command (``gcdts`` or ``reweaver``) as its own process, as a user
    would, and report it."""
    click.echo(f"\n== {title}\n$ {program} {' '.join(args)}")
    t0 = time.time()
    code = subprocess.call([sys.executable, "-m", program, *args])
    click.echo(f"   ({time.time() - t0:.0f} s, exit {code})")
    if code not in ok_codes:
        raise click.ClickException(f"stage '{title}' failed (exit {code})")
    return code


def _reweaver(title: str, args: list[str], ok_codes=(0,)) -> int:
    return _stage(title, args, ok_codes, program="reweaver")


# --size: garments made, training steps of the cpu-small preset (batch 2: about 0.5 s a step on
# 2 cores), rendered image size. small is what `make demo` runs (minutes on 2 cores).
SIZES = {"small": (3, 200, 518), "medium": (12, 800, 518), "large": (48, 3000, 518)}


def _model_stages(out: Path, dataset: Path, sample: str, steps: int) -> None:
    run = out / "model"
    _reweaver(f"7. model: train reweaver (preset cpu-small, {steps} steps on this small dataset)",
              ["train", "--data", str(dataset), "--preset", "cpu-small", "--out", str(run),
               "--steps", str(steps), "--set", "optim.batch_size=2", "--train-split", "all",
               "--val-split", "all", "--resume"])
    _reweaver("   evaluate it (the paper's metrics; a smoke run scores near zero)",
              ["eval", "--checkpoint", str(run / "model.pt"), "--data", str(dataset), "--split",
               "all", "--out", str(out / "eval"), "--pictures", "1"])
    views = [str(dataset / "samples" / sample / "views" / f"{v}.png")
             for v in ("front", "back", "left", "right")]
    # a smoke-trained model may predict nothing exportable: reported, not a demo failure
    _reweaver("   predict a sewing pattern from one sample's four views",
              ["predict", "--checkpoint", str(run / "model.pt"), *views, "--out",
               str(out / "predict")], ok_codes=(0, 1))


@click.command("demo")
@click.option("--out", default="demo_out", show_default=True, type=click.Path(file_okay=False),
              help="Folder for everything the demo writes.")
@click.option("--size", type=click.Choice(list(SIZES)), default="small", show_default=True,
              help="How big a run: garments / training steps / image size "
                   + ", ".join(f"{k} {n}/{t}/{r}" for k, (n, t, r) in SIZES.items())
                   + " (--n, --train-steps and --resolution override it).")
@click.option("--n", "n_garments", default=None, type=int,
              help="Built-in garments to make (each draped on a sampled Anny body).")
@click.option("--seed", default=0, show_default=True, help="Dataset seed.")
@click.option("--resolution", default=None, type=int, help="Image size of the rendered views.")
@click.option("--workers", default=2, show_default=True, help="Worker processes for draping.")
@click.option("--until", type=click.Choice(["patterns", "synth", "render", "annotate", "qa", "show",
                                           "model"]),
              default="model", show_default=True, help="Stop after this stage.")
@click.option("--train-steps", default=None, type=int,
              help="Steps of the model's training run (preset cpu-small, batch 2).")
def demo_cmd(out, size, n_garments, seed, resolution, workers, until, train_steps):
    """Run the whole pipeline on built-in data and say where everything went.

    1. inspect + validate the built-in example patterns;
    2. synth: N built-in garment programs on sampled Anny bodies, draped on the CPU;
    3. render: four jittered Cycles views per garment;
    4. annotate: 3D curves/patches linked to the 2D panels, projected into the views;
    5. qa: report.html + qa.json;  6. show: a picture of one sample;
    7. model: reweaver trains its `cpu-small` preset on the dataset for a few minutes (a model
       that generalises needs hundreds of garments, docs/reweaver.md), evaluates it and
       predicts a sewing pattern from one sample's four views.

    --size small|medium|large scales the run (garments, training steps).

    A garment whose drape misses a quality gate is a failed sample (reported, not kept); the
    demo draws further garments of the same seed until N pass (at most 3N draws) and goes on.
    Rerunning resumes: finished stages and samples are skipped.
    """
    from gcdts.describe import describe_path, format_summary
    from gcdts.validation import validate_paths
    n_default, steps_default, res_default = SIZES[size]
    n_garments = n_default if n_garments is None else n_garments
    train_steps = steps_default if train_steps is None else train_steps
    resolution = res_default if resolution is None else resolution
    if n_garments < 1 or train_steps < 1 or resolution < 16:
        raise click.BadParameter("--n and --train-steps must be >= 1, --resolution >= 16")
    out = Path(out)
    specs_dir = out / "patterns"
    specs_dir.mkdir(parents=True, exist_ok=True)
    for spec in builtin_examples():
        shutil.copyfile(spec, specs_dir / spec.name)
    click.echo(f"== 1. inspect + validate the built-in patterns ({specs_dir})")
    for spec in sorted(specs_dir.glob("*_specification.json")):
        click.echo(format_summary(describe_path(spec)))
    results = list(validate_paths([specs_dir]))
    bad = [r for r in results if not r.ok]
    for r in bad:
        click.echo(f"FAIL {r.error['text']}")
    click.echo(f"{len(results)} checked: {len(results) - len(bad)} ok, {len(bad)} failed")
    if bad:
        sys.exit(1)
    if until == "patterns":
        return

    garments = out / "garments"
    dataset = out / "dataset"
    # A drawn garment whose drape misses a gate is a failed sample (recorded, not kept): draw
    # further garments (the next ids of the same seed) until N pass, at most 3N draws.
    made: list[str] = []
    drawn, max_draws = 0, 3 * n_garments
    while len(made) < n_garments and drawn < max_draws:
        want = min(n_garments - len(made), max_draws - drawn)
        _stage(f"2. synth: built-in garments on Anny bodies, draped (draws {drawn}-{drawn + want - 1})",
               ["synth", "--n", str(want), "--start", str(drawn), "--seed", str(seed), "--out",
                str(garments), "--workers", str(workers), "--skip-failed"], ok_codes=(0, 1))
        drawn += want
        made = sorted(p.name for p in (garments / "samples").iterdir() if p.is_dir()) \
            if (garments / "samples").is_dir() else []
    if not made:
        raise click.ClickException(f"none of {drawn} garments passed the drape quality gates; see "
                                   f"{garments / 'manifest.jsonl'} for the reasons")
    if until == "synth":
        return
    _stage("3. render: four jittered views per garment (Cycles, CPU)",
           ["render", "--garments", str(garments / "samples"), "--out", str(dataset),
            "--resolution", str(resolution), "--seed", str(seed)])
    if until == "render":
        return
    _stage("4. annotate: curves, patches, edges, projections", ["annotate", str(dataset)])
    if until == "annotate":
        return
    qa_code = _stage("5. qa: dataset report", ["qa", str(dataset), "--workers", "1"], ok_codes=(0, 1))
    if until == "qa":
        sys.exit(qa_code)
    first = sorted(p.name for p in (dataset / "samples").iterdir())[0]
    _stage("6. show: one sample at a glance",
           ["show", str(dataset / "samples" / first), "--out", str(out / f"{first}.png")])
    if until == "model":
        _model_stages(out, dataset, first, train_steps)
    qa = json.loads((dataset / "qa" / "qa.json").read_text())
    c = qa["counts"]
    click.echo(f"\n== done: {len(made)} garments draped ({drawn} drawn), {c['samples_complete']} rendered and "
               f"annotated, QA: {c['samples_with_errors']} with errors, "
               f"{c['samples_with_warnings_only']} with warnings only")
    click.echo(f"   garments (GCD format): {garments / 'samples'}\n   dataset: {dataset}\n"
               f"   QA report: {dataset / 'qa' / 'report.html'}\n   picture: {out / (first + '.png')}")
    if until == "model":
        summary = out / "predict" / "summary.json"
        spec = json.loads(summary.read_text()).get("specification") if summary.is_file() else None
        what = ("a GarmentCode spec" if spec else
                f"no GarmentCode spec: the {train_steps}-step model predicts no exportable panel") + ", USD, picture"
        click.echo(f"   model run: {out / 'model'}\n   evaluation: {out / 'eval' / 'metrics.md'}\n"
                   f"   prediction: {out / 'predict'} (summary.json, {what})")
    if qa_code:
        sys.exit(qa_code)
