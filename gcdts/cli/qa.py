"""``gcdts qa``."""

from __future__ import annotations

import sys

import click

from gcdts.cli.options import check_executor, executor_options, shard_option
from gcdts.errors import GcdtsError


@click.command("qa")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option("--out", type=click.Path(file_okay=False), help="Report folder (default DATASET/qa).")
@click.option("--fail-on", type=click.Choice(["error", "warning"]), default="error", show_default=True,
              help="Exit 1 when any sample has a flag of this severity (or worse), or failed.")
@click.option("--sample", "n_sample", type=int, help="Check only N randomly chosen samples.")
@click.option("--thresholds", type=click.Path(exists=True, dir_okay=False),
              help="TOML file overriding default thresholds (names as in qa.json 'thresholds').")
@click.option("--workers", type=int, default=2, show_default=True, help="Checker processes.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of --sample and the random picks.")
@click.option("--paired", type=click.Path(exists=True, file_okay=False), default=None,
              help="A dataset of the same garments rendered with the other --garment-texture: "
                   "the seam-cue figure of both modes on the same samples and views, and one "
                   "sample's two renders side by side.")
@shard_option("check")
@executor_options
def qa_cmd(dataset, out, fail_on, n_sample, thresholds, workers, seed, paired, shard, executor,
           ray_address):
    """Check a GCD-TS dataset and write report.html (self-contained) and qa.json.

    Counts and failure reasons from the manifest, timing and throughput, topology against the
    model's query budget, sampling coverage, per-view image checks (exposure, coverage, duplicate
    images), annotation invariants, whether projected annotations land on the rendered index
    maps, and seam-cue leakage. Memory stays bounded whatever the dataset size.

    With --shard I/N the report covers that shard's samples only (default folder
    DATASET/qa-shard-I-of-N). Shard reports are not combined: for one report of a job-array
    dataset, `gcdts merge` the shards (or let them write one dataset) and run one qa
    (docs/cluster.md).
    """
    from gcdts.qa import load_thresholds, run_qa
    check_executor(executor, ray_address)
    try:
        res = run_qa(dataset, out, load_thresholds(thresholds), n_sample, workers, seed,
                     progress=sys.stderr.isatty(), paired=paired, shard=shard,
                     executor=executor, ray_address=ray_address)
    except GcdtsError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    c = res.summary["counts"]
    click.echo(f"checked {c['samples_checked']} of {c['samples_complete']} samples "
               f"({c['failed_in_manifest']} failed in the manifest): {res.n_errors} with errors, "
               f"{res.n_warnings} with warnings only")
    for k, n in res.summary["flags"].items():
        click.echo(f"  {k}: {n}")
    for line in res.error_lines:
        click.echo(f"ERROR {line}")
    from gcdts.qa.run import ERROR_LINES
    if len(res.error_lines) >= ERROR_LINES:
        click.echo(f"(the first {ERROR_LINES} errors; qa.json has them all)")
    sc = res.summary.get("seam_cue", {})
    for mode, d in sc.get("by_mode", {}).items():
        st = d["per_view"]
        if st.get("n"):
            click.echo(f"seam cue ({mode}): median {st['median']:.3f} over {st['n']} views")
    p = sc.get("paired") or {}
    if p.get("views_in_both_modes"):
        click.echo(f"seam cue gcd / tileable on the same views: median quotient "
                   f"{p['median_quotient_gcd_over_tileable']:.3f} ({p['views_in_both_modes']} views)")
    click.echo(f"report: {res.out_dir / 'report.html'}\nfigures: {res.out_dir / 'qa.json'}")
    sys.exit(res.exit_code(fail_on))
