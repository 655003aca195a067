"""``gcdts render``."""

from __future__ import annotations

import sys
import time

import click

from gcdts.cli.options import run_config_options
from gcdts.render.config import GARMENT_TEXTURES


@click.command("render")
@click.option("--garments", "garments", multiple=True,
              type=click.Path(exists=True, file_okay=False),
              help="Folder of GCD-format garment folders (or one such folder); repeatable.")
@click.option("--out", type=click.Path(file_okay=False), help="Dataset folder.")
@run_config_options("render", "docs/render.md", "DATASET",
                    "Render with the settings DATASET records (its dataset.json); options given "
                    "here override them.")
@click.option("--resolution", type=int, default=518, show_default=True, help="Image size N (N×N).")
@click.option("--quality", type=click.Choice(["fast", "balanced", "blenderproc", "reference"]),
              default="fast", show_default=True, help="Cycles settings preset (docs/render.md).")
@click.option("--spp", type=int, default=None, help="Override the preset's samples per pixel.")
@click.option("--lighting", multiple=True,
              help="Lighting template name or .toml path; repeatable; one is drawn per sample "
                   "[default: every built-in lighting template].")
@click.option("--camera-rig", default="camera", show_default=True,
              help="Camera rig template name or .toml path.")
@click.option("--background", default=None, help="Override the templates' background, R,G,B linear.")
@click.option("--textures", multiple=True, type=click.Path(exists=True, file_okay=False),
              help="Folder of tileable fabric sets (ambientCG / Poly Haven naming); repeatable.")
@click.option("--no-builtin-fabrics", is_flag=True, help="Only use the --textures sets.")
@click.option("--user-fabric-prob", type=float, default=0.5, show_default=True,
              help="Chance of a --textures set when built-in fabrics are on too.")
@click.option("--body-textures", multiple=True, type=click.Path(exists=True, file_okay=False),
              help="Folder of body albedo maps <dir>/<smpl|smplx|anny>/*_ALB.*; repeatable.")
@click.option("--body-dir", "body_dirs", multiple=True, type=click.Path(exists=True, file_okay=False),
              help="Extra folders to look for body meshes in (GCD body-shape sets).")
@click.option("--seed", type=int, default=0, show_default=True, help="Dataset seed.")
@click.option("--usd", is_flag=True, help="Also write scene.usdc per sample (usd-core).")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Worker processes (with --executor ray: N > 1 caps the samples in flight; "
                   "1 leaves it to the cluster's size).")
@click.option("--threads", type=int, default=None,
              help="Cycles threads per worker [default: CPUs / workers; with --executor ray: 1]; "
                   "with --executor ray each sample's task declares this many CPUs.")
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local",
              show_default=True,
              help="Where samples render: worker subprocesses here, or one Ray task per sample "
                   "(needs Ray and a dataset folder every node can write; docs/render.md).")
@click.option("--ray-address", default=None, metavar="HOST:PORT",
              help="Ray cluster to run on (its head node, ray://HOST:PORT or auto) "
                   "[default: start a local Ray instance]; needs --executor ray.")
@click.option("--items-per-worker", type=int, default=20, show_default=True,
              help="Recycle a worker after this many samples.")
@click.option("--max-worker-mb", type=float, default=4000, show_default=True,
              help="Recycle a worker whose memory exceeds this (with --executor ray: the memory "
                   "each sample's task declares).")
@click.option("--timeout", type=float, default=900, show_default=True, help="Seconds per sample.")
@click.option("--limit", type=int, default=None, help="Render at most this many samples now.")
@click.option("--only", multiple=True, help="Render only this sample id; repeatable.")
@click.option("--shard", default=None, metavar="I/N",
              help="Job arrays (Slurm, …): render only shard I of N (0-based; a stable hash of the "
                   "id). Shards may run at once on one dataset folder.")
@click.option("--retry-failed", is_flag=True, help="Retry samples that failed before.")
@click.option("--force-config", is_flag=True,
              help="Allow settings that differ from the ones this dataset was rendered with.")
@click.option("--garment-texture", type=click.Choice(GARMENT_TEXTURES), default="tileable",
              show_default=True,
              help="Garment albedo: tileable fabrics (no seam cue), or GCD's own per-panel "
                   "texture <name>_texture.png through the mesh's UVs (flat colour per panel, "
                   "dark outlines on every panel edge; drawn in that style for garments that "
                   "have none).")
@click.option("--texture-cache", type=click.Path(file_okay=False), default=None,
              help="Where generated fabrics are cached [default: $GCDTS_CACHE or ~/.cache/gcdts].")
@click.pass_context
def render_cmd(ctx, garments, out, config_file, like, print_config, resolution, quality, spp,
               lighting, camera_rig, background, textures, no_builtin_fabrics, user_fabric_prob,
               body_textures, body_dirs, seed, usd, workers, threads, executor, ray_address,
               items_per_worker, max_worker_mb, timeout, limit, only, shard, retry_failed,
               force_config, garment_texture, texture_cache):
    """Render draped garments on their bodies: four jittered views per sample with Cycles.

    Writes DATASET/samples/<garment folder name>/ (RGB views, 16-bit panel index maps, depth
    EXRs, cameras.json, scene.json, garment.ply, body.ply, specification.json), dataset.json,
    manifest.jsonl, splits.json and stats.json. Rerunning the same command skips finished
    samples and finishes interrupted ones; failed samples are retried with --retry-failed. One
    line per failed sample; exit status 1 if any sample failed.
    """
    from gcdts.cli.runconfig import render_config, render_toml
    from gcdts.dataset import parse_shard
    from gcdts.errors import GcdtsError
    from gcdts.render.batch import render_dataset
    from gcdts.render.template import TemplateError, load_template

    from gcdts.cli.options import check_executor
    check_executor(executor, ray_address)
    try:
        config = render_config(ctx, ctx.params, config_file=config_file, like=like)
        if print_config:
            click.echo(render_toml(config), nl=False)
            return
        if not garments or not out:
            raise click.UsageError("--garments and --out are required (unless --print-config)")
        bad = []
        for p in config.lighting:
            try:
                load_template(p)
            except TemplateError as exc:
                bad.append(p)
                click.echo(f"WARN invalid lighting template (samples drawing it will fail): {exc}",
                           err=True)
        if len(bad) == len(config.lighting):
            raise click.ClickException("no valid lighting template")
        load_template(config.camera_rig)
        if not config.builtin_fabrics and not config.user_textures:
            raise click.UsageError("--no-builtin-fabrics (builtin_fabrics = false) needs "
                                   "--textures (user_texture_dirs) holding a fabric set")
    except GcdtsError as exc:
        raise click.ClickException(str(exc)) from exc

    bar = None
    state = {"t0": time.monotonic(), "n": 0, "total": 0}

    def on_start(plan):
        state["total"] = len(plan.todo)
        click.echo(f"{len(plan.todo)} to render, {len(plan.done)} done already"
                   + (f", {len(plan.failed_before)} failed before (--retry-failed retries them)"
                      if plan.failed_before else "")
                   + (f", {len(plan.recovered)} recovered" if plan.recovered else "")
                   + (f", {len(plan.restyle)} of them rendered before in another garment texture "
                      "mode (replaced)" if plan.restyle else ""), err=True)
        nonlocal bar
        if sys.stderr.isatty() and plan.todo:
            from tqdm import tqdm
            bar = tqdm(total=len(plan.todo), unit="sample", file=sys.stderr, dynamic_ncols=True)

    def on_result(rec):
        if rec["status"] == "failed":
            err = rec["error"]
            msg = f"FAIL {rec['id']}: {err.get('type')}: {err.get('message')}"
            if err.get("file"):
                msg += f" [{err['file']}]"
            bar.write(msg) if bar else click.echo(msg)
        if bar:
            bar.update(1)
        else:
            state["n"] += 1
            dt = time.monotonic() - state["t0"]
            rate = state["n"] / dt if dt > 0 else 0.0
            left = (state["total"] - state["n"]) / rate if rate > 0 else float("nan")
            click.echo(f"[{state['n']}/{state['total']}] {rec['id']} {rec['status']} "
                       f"({rate:.3f} samples/s, ETA {left:.0f} s)", err=True)

    try:
        summary = render_dataset(garments, out, config, workers=workers, threads=threads,
                                 items_per_worker=items_per_worker, max_worker_mb=max_worker_mb,
                                 timeout_s=timeout, only=only, retry_failed=retry_failed,
                                 limit=limit, force_config=force_config, on_start=on_start,
                                 shard=parse_shard(shard), executor=executor,
                                 ray_address=ray_address, on_result=on_result)
    except GcdtsError as exc:
        raise click.ClickException(str(exc)) from exc
    finally:
        if bar:
            bar.close()
    plan = summary.plan
    n_failed = len(summary.failed) + len(plan.failed_before)
    click.echo(f"rendered {summary.rendered}, failed {len(summary.failed)}"
               + (f" (+{len(plan.failed_before)} failed earlier)" if plan.failed_before else "")
               + f", {len(plan.done)} already done, in {summary.seconds:.1f} s → {out}")
    sys.exit(1 if n_failed else 0)
