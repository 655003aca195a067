"""``gcdts synth``: built-in garments on sampled Anny bodies, draped, as GCD-format folders."""

from __future__ import annotations

import sys

import click

from gcdts.cli.drape import solver_options
from gcdts.cli.options import check_executor, drape_timeout_option, executor_options, shard_option


@click.command("synth")
@click.option("--n", "n", type=int, required=True, help="Number of samples.")
@click.option("--seed", type=int, default=0, show_default=True, help="Dataset seed.")
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="Output folder: samples/<id>/ GCD-format folders + manifest.jsonl.")
@click.option("--start", type=int, default=0, show_default=True,
              help="First sample index (ids synth_<seed>_<index>): contiguous ranges per run "
                   "(--shard I/N splits one range over job-array tasks instead).")
@click.option("--family", type=click.Choice(["skirt", "pants", "top", "dress"]), default=None,
              help="Only this garment family (default: drawn per sample).")
@click.option("--spacing", default=1.0, show_default=True, help="Box-mesh edge length, cm.")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Worker subprocesses (crash-isolated, per-sample --timeout); 0: in this "
                   "process. Each drape uses one core.")
@drape_timeout_option("sample")
@click.option("--skip-failed", is_flag=True, help="Do not retry samples that failed before.")
@click.option("--keep-failed", is_flag=True,
              help="Also write drapes that miss a gate to OUT/failed/<id>/ for inspection.")
@shard_option("make")
@executor_options
@solver_options
def synth_cmd(n, seed, out, start, family, spacing, workers, timeout_s, max_frames, device,
              skip_failed, keep_failed, solver_set, recipes, fallback, shard, executor,
              ray_address):
    """Make N draped samples: for each, an Anny body (legs apart for pants) and a built-in
    garment program sized from its measurements, draped with Newton's cloth solvers on the CPU and
    written like a GCD sample folder. Same --seed, same samples. Every drape is measured; one
    that misses a quality gate is recorded as failed in manifest.jsonl (nothing written).
    Reruns skip finished samples. Exits 1 if any sample failed."""
    from gcdts.cli.drape import run_jobs, solver_overrides
    from gcdts.dataset import select_shard
    from gcdts.drape.synth_job import sample_ids

    check_executor(executor, ray_address)
    solver = solver_overrides(solver_set, max_frames, device)
    base = {"out": str(out), "seed": seed, "family": family, "spacing": spacing,
            "solver": solver, "keep_failed": keep_failed, "fallback": fallback,
            "recipes": recipes}
    jobs = [(sid, {**base, "id": sid})
            for sid in select_shard(sample_ids(n, seed, start), shard)]
    done, failed, skipped = run_jobs(jobs, base, out, workers=workers, timeout_s=timeout_s,
                                     stage="synth", skip_failed=skip_failed,
                                     progress_label="synth",
                                     target="gcdts.drape.synth_job:synth_task",
                                     executor=executor, ray_address=ray_address)
    click.echo(f"{len(jobs)} samples" + (f" (shard {shard[0]}/{shard[1]} of {n})" if shard else "")
               + f": {done} made, {failed} failed, {skipped} skipped")
    sys.exit(1 if failed else 0)
