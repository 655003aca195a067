"""``gcdts plan``."""

from __future__ import annotations

import json
import sys

import click


@click.command("plan")
@click.option("--samples", type=int, required=True, help="Samples the finished dataset should hold.")
@click.option("--cluster-cores", type=int, required=True, help="CPU cores available at once.")
@click.option("--gpus", type=int, default=0, show_default=True,
              help="GPUs available at once (used by stages with a measured GPU rate).")
@click.option("--rates", type=click.Path(dir_okay=False), default=None,
              help="Rates table [default: docs/rates.json, written by the benchmarks].")
@click.option("--stages", default="drape,render,annotate,qa", show_default=True,
              help="Stages to plan, comma-separated (leave out drape for garments that come "
                   "draped, e.g. GCD's).")
@click.option("--json", "as_json", is_flag=True, help="Print the plan as JSON.")
def plan_cmd(samples, cluster_cores, gpus, rates, stages, as_json):
    """Wall time, CPU-hours and disk per stage (drape, render, annotate, qa, total) of a dataset
    of --samples samples on --cluster-cores cores, from the measured per-stage rates in
    docs/rates.json (docs/cluster.md). Stages run one after another; drape attempts include the
    drapes that miss a quality gate."""
    from gcdts.dataset.plan import format_plan, load_rates, plan
    from gcdts.errors import GcdtsError
    try:
        table = load_rates(rates)
        rows = plan(samples, cluster_cores, gpus, table,
                    [s.strip() for s in stages.split(",") if s.strip()])
    except GcdtsError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    if as_json:
        click.echo(json.dumps({"samples": samples, "cluster_cores": cluster_cores, "gpus": gpus,
                               "stages": [r.__dict__ for r in rows]}, indent=1))
    else:
        click.echo(format_plan(rows, samples, cluster_cores, gpus, table))
