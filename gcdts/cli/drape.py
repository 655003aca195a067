"""``gcdts drape``: drape sewing patterns on bodies and write GCD-format sample folders."""

from __future__ import annotations

import sys

import click

from gcdts.cli.options import (check_executor, drape_timeout_option, executor_options,
                               run_config_options, shard_option)


def run_jobs(jobs, payload_base: dict, out, *, workers: int, timeout_s: float, stage: str,
             skip_failed: bool, progress_label: str, target: str = "gcdts.drape.job:drape_task",
             executor: str = "local", ray_address: str | None = None):
    """:func:`gcdts.drape.batch.run_drape_jobs` as (done, failed, skipped) counts: shared by
    ``gcdts drape`` and ``gcdts synth``."""
    from gcdts.drape.batch import run_drape_jobs
    c = run_drape_jobs(jobs, payload_base, out, workers=workers, timeout_s=timeout_s, stage=stage,
                       skip_failed=skip_failed, progress_label=progress_label, target=target,
                       executor=executor, ray_address=ray_address)
    return c.done, c.failed, c.skipped


def parse_solver_set(items) -> dict:
    """``NAME=VALUE`` strings → NewtonConfig overrides (values typed like the field)."""
    from dataclasses import fields

    from gcdts.drape.newton_solver import SETTLE_RULES, NewtonConfig
    types = {f.name: f.type for f in fields(NewtonConfig)}
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or name not in types:
            raise click.BadParameter(f"{item!r}: expected NAME=VALUE with NAME one of "
                                     f"{', '.join(sorted(types))}", param_hint="--solver-set")
        kind = types[name]
        try:
            if kind in (bool, "bool"):
                if value.lower() not in ("1", "0", "true", "false", "yes", "no"):
                    raise ValueError(value)
                out[name] = value.lower() in ("1", "true", "yes")
            elif kind in (str, "str"):
                if name == "settle_rule" and value not in SETTLE_RULES:
                    raise click.BadParameter(f"{item!r}: settle_rule is one of "
                                             f"{', '.join(SETTLE_RULES)}", param_hint="--solver-set")
                out[name] = value
            else:
                out[name] = int(value) if kind in (int, "int") else float(value)
        except ValueError:
            raise click.BadParameter(f"{item!r}: {name} takes a {getattr(kind, '__name__', kind)}",
                                     param_hint="--solver-set") from None
    return out


def solver_overrides(solver_set, max_frames, device: str | None = None) -> dict:
    """The NewtonConfig overrides given by ``--solver-set``, ``--max-frames`` and ``--device``."""
    solver = parse_solver_set(solver_set)
    if max_frames:
        solver["max_frames"] = max_frames
    if device:
        solver["device"] = device
    return solver


def check_device(ctx, param, value):
    """Click callback: ``--device`` is cpu, cuda or cuda:N, and Warp has it here."""
    if value is None or value == "cpu":
        return value
    import re
    if not re.fullmatch(r"cuda(:\d+)?", value):
        raise click.BadParameter(f"{value!r}: cpu, cuda or cuda:N", ctx=ctx, param=param)
    from gcdts.drape.newton_solver import use_device
    try:
        use_device(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc), ctx=ctx, param=param) from None
    return value


def recipe_list(ctx, param, value) -> list[str]:
    """Click callback: ``--recipes a,b,c`` → validated names."""
    from gcdts.drape.pipeline import DEFAULT_RECIPES, check_recipes
    try:
        return check_recipes(DEFAULT_RECIPES if value is None else value)
    except ValueError as exc:
        raise click.BadParameter(str(exc), ctx=ctx, param=param) from None


def solver_options(command):
    """``--max-frames``, ``--solver-set``, ``--recipes`` and ``--fallback``: the solver options
    ``gcdts drape`` and ``gcdts synth`` share."""
    for option in reversed([
            click.option("--max-frames", type=int, default=None,
                         help="Frame cap of a one-stage drape and of the coarse stage (default "
                              "120); the coarse recipes' full-mesh settle has its own, "
                              "--solver-set settle_frames=N (default 200)."),
            click.option("--device", default=None, callback=check_device, metavar="DEVICE",
                         help="Warp device the cloth solver runs on: cpu (default), cuda or "
                              "cuda:N (Newton/Warp on the GPU, the same code path)."),
            click.option("--solver-set", "solver_set", multiple=True, metavar="NAME=VALUE",
                         help="Override a NewtonConfig field (e.g. friction=0.02); repeatable."),
            click.option("--recipes", default=None, callback=recipe_list, metavar="A,B,...",
                         help="Drape recipes tried in order until one passes every gate; "
                              "after the first, only those that target a gate missed so far "
                              "(coarse-vbd: VBD on a 3 cm mesh, settled on the full mesh; "
                              "contact-vbd: the same, its settle ending with cloth "
                              "self-collision and the body contact in that solve; "
                              "contact-plain-vbd: the same without the body contact; contact-fine-vbd: "
                              "contact-vbd's late phase at 5 substeps a frame; limited-vbd: coarse-vbd with strain limiting; "
                              "staged: staged sewing, Style3D; soft-vbd: VBD on a 2 cm mesh, "
                              "softer bending; snap: seams closed at once; hang-vbd: soft-vbd "
                              "with a longer, less damped coarse stage). Default: the first eight "
                              "in that order (hang-vbd is tried only when named)."),
            click.option("--fallback/--no-fallback", default=True, show_default=True,
                         help="When a drape misses a gate, try the next recipe; with "
                              "--no-fallback only the first recipe is tried.")]):
        command = option(command)
    return command


@click.command("drape")
@click.argument("inputs", nargs=-1, type=click.Path(exists=True))
@click.option("--body", default="auto", show_default=True,
              help="Body mesh (.obj, metres, y up) for every garment, or 'auto': each sample's "
                   "own body_sample, else mean_all (mean_all_apart for pants).")
@click.option("--body-dir", "body_dirs", multiple=True, type=click.Path(file_okay=False),
              help="Folder of body meshes (or a GCD body-shape set) searched by 'auto'; "
                   "repeatable. Also $GCDTS_BODY_DIRS.")
@click.option("--out", type=click.Path(file_okay=False),
              help="Output folder: samples/<id>/ GCD-format folders + manifest.jsonl.")
@run_config_options("drape", "docs/draping.md", "RUN",
                    "Drape with the settings the drape output folder RUN records; options given "
                    "here override them.")
@click.option("--spacing", default=1.0, show_default=True, help="Box-mesh edge length, cm.")
@click.option("--rebuild-boxmesh", is_flag=True,
              help="Triangulate the spec even when a GCD sample folder has its own _boxmesh.ply.")
@click.option("--limit", type=int, default=None, help="Only the first N inputs (sorted by id).")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Worker subprocesses (crash-isolated, per-sample --timeout); 0: in this "
                   "process. Each drape uses one core.")
@drape_timeout_option("garment")
@click.option("--skip-failed", is_flag=True, help="Do not retry garments that failed before.")
@click.option("--keep-failed", is_flag=True,
              help="Also write drapes that miss a gate to OUT/failed/<id>/ for inspection "
                   "(never under samples/).")
@shard_option("drape")
@executor_options
@solver_options
@click.pass_context
def drape_cmd(ctx, inputs, config_file, like, print_config, body, body_dirs, out, spacing,
              rebuild_boxmesh, limit, workers, timeout_s, max_frames, device, skip_failed,
              solver_set, recipes, keep_failed, fallback, shard, executor, ray_address):
    """Drape the patterns in INPUTS (spec files, GCD sample folders, or folders of them) with
    Newton's cloth solvers on the CPU and write GCD-format sample folders.

    Every drape is measured (seam gap, vertices inside the body, edge stretch, distance to the
    body); one that misses a gate is a failed sample with its reason in manifest.jsonl, and
    nothing is written for it. Reruns skip finished samples. Exits 1 if any garment failed.
    """
    from gcdts.cli.runconfig import drape_config, drape_toml
    from gcdts.dataset import select_shard
    from gcdts.drape.job import find_jobs
    from gcdts.errors import GcdtsError

    try:
        config = drape_config(ctx, ctx.params, config_file=config_file, like=like)
        if print_config:
            click.echo(drape_toml(config), nl=False)
            return
        if not inputs or not out:
            raise click.UsageError("INPUTS and --out are required (unless --print-config)")
        jobs = find_jobs(inputs)
    except GcdtsError as exc:
        raise click.ClickException(str(exc))
    if limit is not None:
        jobs = jobs[:limit]
    jobs = select_shard(jobs, shard, key=lambda j: j.id)
    check_executor(executor, ray_address)
    base = {"out": str(out), **config.to_dict()}
    payloads = [(j.id, {**j.to_payload(), **base}) for j in jobs]
    done, failed, skipped = run_jobs(payloads, base, out, workers=workers, timeout_s=timeout_s,
                                     stage="drape", skip_failed=skip_failed,
                                     progress_label="drape", executor=executor,
                                     ray_address=ray_address)
    click.echo(f"{len(jobs)} garments: {done} draped, {failed} failed, {skipped} skipped "
               f"(already done{' or failed' if skip_failed else ''})")
    sys.exit(1 if failed else 0)
