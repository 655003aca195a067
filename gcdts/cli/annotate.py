"""``gcdts annotate``."""

from __future__ import annotations

import sys

import click

from gcdts.cli.options import check_executor, executor_options, shard_option


def _dataset_seed(root) -> int | None:
    from gcdts.dataset.store import read_dataset_json
    try:
        return read_dataset_json(root).get("config", {}).get("annotate", {}).get("seed")
    except Exception:      # noqa: BLE001 — no dataset yet, or not ours: no recorded seed
        return None


@click.command("annotate")
@click.argument("dataset", required=False, type=click.Path(file_okay=False))
@click.option("--garments", type=click.Path(exists=True, file_okay=False),
              help="Folder of GCD-format garment folders (or one such folder) to annotate.")
@click.option("--out", type=click.Path(file_okay=False),
              help="Dataset to create or extend (with --garments).")
@click.option("--seed", type=int, default=None,
              help="Dataset seed for the patch sampling (default: the one recorded in "
                   "dataset.json, else 0). Each sample derives its own.")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Worker subprocesses (a crash, a hang or a memory blow-up fails that sample "
                   "only); 0: in this process.")
@click.option("--timeout", "timeout_s", type=float, default=900, show_default=True,
              help="Per-sample time limit in seconds (worker subprocesses only).")
@click.option("--force", is_flag=True, help="Re-annotate samples that are already current.")
@click.option("--depth-tol", type=float, default=None,
              help="Visibility: a curve point is visible up to this many metres behind the "
                   "depth map [default: 0.01].")
@shard_option("annotate")
@executor_options
def annotate_cmd(dataset, garments, out, seed, workers, timeout_s, force, depth_tol, shard,
                 executor, ray_address):
    """Write annotation.npz / annotation.json: 3D patches and curves linked to the 2D panels.

    \b
    gcdts annotate --garments DIR --out DATASET
        annotate GCD-format garment folders (spec, _boxmesh.ply, _sim.ply, _sim_segmentation.txt)
        into DATASET/samples/<folder name>/ (no renders needed);
    gcdts annotate DATASET
        annotate every rendered sample of DATASET in place (garment.ply + specification.json),
        adding the projection and visibility of every curve point in every view.

    Samples annotated before from the same inputs and settings are skipped unless --force. A bad
    sample is reported (one line) and recorded failed in manifest.jsonl; the others go on; the
    exit status is 1 if any failed.
    """
    from gcdts.annotate.batch import Settings, annotate_dataset, annotate_garments
    from gcdts.annotate.views import DEPTH_TOL_M
    if garments is not None:
        if out is None or dataset is not None:
            raise click.UsageError("use `--garments DIR --out DATASET` (no DATASET argument)")
        root = out
    else:
        if dataset is None or out is not None:
            raise click.UsageError("give a DATASET, or --garments DIR --out DATASET")
        root = dataset
    if seed is None:
        seed = _dataset_seed(root) or 0
    check_executor(executor, ray_address)
    settings = Settings(seed=seed, depth_tol=DEPTH_TOL_M if depth_tol is None else depth_tol,
                        force=force)
    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(unit="sample", file=sys.stderr, dynamic_ncols=True)

    def on_result(rec):
        if rec["status"] == "failed":
            msg = f"FAIL {rec['id']}: {rec['error']['type']}: {rec['error']['message']}"
            (bar.write(msg) if bar else click.echo(msg))
        if bar:
            bar.update(1)

    from gcdts.errors import GcdtsError
    try:
        if garments is not None:
            from gcdts.annotate.batch import find_garment_folders
            if bar:
                from gcdts.dataset import select_shard
                bar.total = len(select_shard(find_garment_folders(garments), shard,
                                             key=lambda f: f.name))
            summary = annotate_garments(garments, out, settings, workers, on_result, timeout_s,
                                        shard=shard, executor=executor, ray_address=ray_address)
            other = []
        else:
            summary, other = annotate_dataset(dataset, settings, workers, on_result, timeout_s,
                                              shard=shard, executor=executor,
                                              ray_address=ray_address)
    except GcdtsError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    finally:
        if bar:
            bar.close()
    line = (f"{summary.n} samples: {len(summary.done)} annotated, {len(summary.skipped)} "
            f"already current, {len(summary.failed)} failed")
    if other:
        line += f"; {len(other)} samples without garment.ply left alone"
    click.echo(line + f" → {root}")
    sys.exit(1 if summary.failed else 0)
