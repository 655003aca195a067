"""The ``reweaver`` command line. torch is imported inside the commands, so ``--help`` is fast."""

from __future__ import annotations

import json
import logging
import sys

import click

from reweaver import __version__


def _logging(verbose: int, quiet: bool) -> None:
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", force=True)


def _fail(exc: Exception) -> None:
    click.echo(f"error: {exc}", err=True)
    sys.exit(1)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="reweaver")
@click.option("-v", "--verbose", count=True, help="More log output (-vv: debug).")
@click.option("-q", "--quiet", is_flag=True, help="Warnings and errors only.")
def main(verbose, quiet):
    """reweaver: train, evaluate and run the ReWeaver model on GCD-TS datasets."""
    _logging(verbose, quiet)


def _config(preset_name: str, overrides: tuple[str, ...]):
    from reweaver.config import preset
    return preset(preset_name).with_overrides(list(overrides))


@main.command("info")
@click.option("--preset", "preset_name", default="cpu-small", show_default=True,
              type=click.Choice(["paper", "cpu-small", "tiny"]))
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a config value (e.g. model.decoder.layers=4); repeatable.")
@click.option("--checkpoint", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Describe the model a checkpoint holds instead of a preset.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def info_cmd(preset_name, overrides, checkpoint, as_json):
    """Parameters per module (encoder / 3D / 2D, as the paper splits them) and the config."""
    import torch

    from reweaver.models.reweaver import build_model, count_parameters
    try:
        if checkpoint:
            from reweaver.checkpoint import load_checkpoint
            cfg = load_checkpoint(checkpoint)["config_obj"]
        else:
            cfg = _config(preset_name, overrides)
    except Exception as exc:                      # noqa: BLE001
        _fail(exc)
    with torch.device("meta"):                    # no memory for the paper's 447M weights
        model = build_model(cfg.model)
    counts = count_parameters(model)
    if as_json:
        click.echo(json.dumps({"preset": cfg.preset, "parameters": counts,
                               "config": cfg.to_dict()}, indent=1))
        return
    click.echo(f"preset {cfg.preset}")
    paper = {"encoder": 65e6, "3d": 263e6, "2d": 120e6, "total": 447e6}
    for k, v in counts.items():
        ref = f"   (paper {paper[k] / 1e6:.0f}M)" if cfg.preset == "paper" else ""
        click.echo(f"  {k:8s} {v / 1e6:9.2f}M{ref}")
    click.echo(json.dumps(cfg.to_dict(), indent=1))


@main.command("train")
@click.option("--data", required=True, type=click.Path(exists=True, file_okay=False),
              help="A GCD-TS dataset (gcdts render + gcdts annotate).")
@click.option("--preset", "preset_name", default="cpu-small", show_default=True,
              type=click.Choice(["paper", "cpu-small", "tiny"]))
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a config value (e.g. optim.batch_size=4); repeatable.")
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="Run folder: checkpoints, train_log.csv, val_log.csv.")
@click.option("--epochs", type=int, default=None, help="Epochs [default: the preset's].")
@click.option("--steps", type=int, default=None, help="A step budget instead of epochs.")
@click.option("--resume", is_flag=True, help="Continue OUT/last.pt exactly where it stopped.")
@click.option("--device", default="auto", show_default=True, help="auto, cpu or cuda.")
@click.option("--init-encoder", type=click.Path(exists=True, dir_okay=False), default=None,
              help="A local DINOv2 ViT/14-reg4 checkpoint (official key names) for the encoder.")
@click.option("--checkpoint-every", type=int, default=200, show_default=True,
              help="Write OUT/last.pt every N steps (and at each epoch end).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--threads", type=int, default=None, help="torch CPU threads.")
@click.option("--train-split", default="train", show_default=True,
              type=click.Choice(["train", "val", "test", "all"]), help="Split to train on.")
@click.option("--val-split", default="val", show_default=True,
              type=click.Choice(["train", "val", "test", "all"]), help="Split to validate on.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
def train_cmd(data, preset_name, overrides, out, epochs, steps, resume, device, init_encoder,
              checkpoint_every, seed, threads, train_split, val_split, no_progress):
    """Train ReWeaver on DATA's train split (validation loss on its val split every epoch).

    Runs under `torchrun --nproc-per-node N` as well: DDP with gloo on CPU, NCCL on GPU;
    optim.batch_size is per process."""
    from reweaver.errors import ReweaverError
    from reweaver.train import TrainOptions, train
    try:
        cfg = _config(preset_name, overrides)
        result = train(cfg, TrainOptions(data=data, out=out, epochs=epochs, steps=steps,
                                         resume=resume, device=device, init_encoder=init_encoder,
                                         checkpoint_every=checkpoint_every, seed=seed,
                                         threads=threads, train_split=train_split,
                                         val_split=val_split, progress=not no_progress))
    except (ReweaverError, ValueError) as exc:
        _fail(exc)
    final = result["final"]
    val = result["val"]
    click.echo(f"{result['steps']} steps, {result['epochs']} epochs; last train loss "
               f"{final.get('loss', float('nan')):.4g}"
               + (f", val loss {val['loss']:.4g}" if val else "") + f" → {out}")


@main.command("eval")
@click.option("--checkpoint", type=click.Path(exists=True, dir_okay=False), default=None,
              help="A model checkpoint (RUN/model.pt).")
@click.option("--data", type=click.Path(exists=True, file_okay=False), default=None,
              help="The dataset to score on.")
@click.option("--split", default=None, type=click.Choice(["train", "val", "test", "all"]),
              help="Split to score [default: test; all with --oracle].")
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="Report folder: metrics.md, metrics.json, per_garment.csv, pictures/.")
@click.option("--ablation", is_flag=True,
              help="Also score each refinement step switched on in turn (the paper's ablation).")
@click.option("--baseline", is_flag=True,
              help="Also score the trivial baseline: the training set's most common garment.")
@click.option("--oracle", "oracle", type=click.Path(exists=True, file_okay=False), default=None,
              help="Instead of a model: the ground truth of this dataset through GarmentCode "
                   "export and back (what the export loses).")
@click.option("--pictures", type=int, default=12, show_default=True,
              help="Pictures of the first N garments.")
@click.option("--device", default="cpu", show_default=True)
@click.option("--batch-size", type=int, default=4, show_default=True)
@click.option("--no-progress", is_flag=True)
def eval_cmd(checkpoint, data, split, out, ablation, baseline, oracle, pictures, device,
             batch_size, no_progress):
    """The paper's metrics (Acc_p, Acc_e, Acc_o, CD_e, IoU, CD_p, CD_c, panel scale) of a
    checkpoint on DATA's split, with the paper's rows beside ours; or, with --oracle, what the
    GarmentCode export of the ground truth loses."""
    from reweaver.errors import ReweaverError
    from reweaver.evaluate import _row_table, evaluate, evaluate_oracle
    try:
        if oracle:
            results = evaluate_oracle(oracle, split or "all", out,
                                      progress=not no_progress)
        else:
            if not checkpoint or not data:
                raise click.UsageError("--checkpoint and --data are required (or --oracle DATASET)")
            results = evaluate(checkpoint, data, split or "test", out, ablation=ablation, baseline=baseline,
                               device=device, batch_size=batch_size, pictures=pictures,
                               progress=not no_progress)
    except (ReweaverError, ValueError) as exc:
        _fail(exc)
    click.echo(_row_table(results))
    click.echo(f"→ {out}/metrics.md")


@main.command("predict")
@click.option("--checkpoint", required=True, type=click.Path(exists=True, dir_okay=False))
@click.argument("images", nargs=4, type=click.Path(exists=True, dir_okay=False))
@click.option("--out", required=True, type=click.Path(file_okay=False))
@click.option("--name", default="prediction", show_default=True, help="Name of the exported pattern.")
@click.option("--center", default=None, help="x,y,z (m): where the garment's centre is, "
              "overriding the model's frame head.")
@click.option("--scale", type=float, default=None, help="Metres per unit-ball unit (override).")
@click.option("--drape", is_flag=True, help="Also drape the exported pattern (gcdts drape).")
@click.option("--body", default="auto", show_default=True,
              help="Body to drape on (gcdts drape --body: a mesh file, or auto = mean_all from "
                   "--body-dir / $GCDTS_BODY_DIRS).")
@click.option("--body-dir", "body_dirs", multiple=True, type=click.Path(file_okay=False),
              help="Folder of body meshes for --body auto (gcdts drape --body-dir); repeatable.")
@click.option("--device", default="cpu", show_default=True)
def predict_cmd(checkpoint, images, out, name, center, scale, drape, body, body_dirs, device):
    """Four images (front, back, left, right; any size) → curves, patches, panels, a GarmentCode
    specification (validated; --drape simulates it), a USD file and a picture in OUT."""
    from reweaver.errors import ReweaverError
    from reweaver.predict import predict
    try:
        c = [float(x) for x in center.split(",")] if center else None
        if c is not None and len(c) != 3:
            raise click.BadParameter("--center expects x,y,z")
        summary = predict(checkpoint, list(images), out, device=device, center=c, scale=scale,
                          drape=drape, name=name, body=body, body_dirs=list(body_dirs))
    except ReweaverError as exc:
        _fail(exc)
    click.echo(json.dumps(summary, indent=1))
    if "specification_error" in summary or (drape and summary.get("drape", {}).get("exit")):
        sys.exit(1)


@main.command("check-dataset")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option("--preset", "preset_name", default="cpu-small", show_default=True,
              type=click.Choice(["paper", "cpu-small", "tiny"]))
def check_dataset(dataset, preset_name):
    """Open DATASET as training would: format version, usable samples per split, every skipped
    sample with its reason, and every usable sample's annotation.npz read against its recorded
    sha256. Exits 1 when any sample is skipped or unreadable."""
    from reweaver.config import preset
    from reweaver.data.dataset import limits_of
    from reweaver.data.reader import index_dataset, load_npz
    from reweaver.errors import ReweaverError
    bad = 0
    try:
        limits = limits_of(preset(preset_name))
        for split in ("train", "val", "test"):
            idx = index_dataset(dataset, split, limits)
            click.echo(idx.summary())
            for sid, reason in idx.skipped.items():
                click.echo(f"  skip {sid}: {reason}")
            bad += len(idx.skipped)
            for entry in idx.entries:
                try:
                    load_npz(entry)
                except ReweaverError as exc:
                    click.echo(f"  unreadable {entry.id}: {exc}")
                    bad += 1
    except ReweaverError as exc:
        _fail(exc)
    if bad:
        click.echo(f"{bad} samples skipped or unreadable")
        sys.exit(1)
