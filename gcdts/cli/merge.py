"""``gcdts merge``."""

from __future__ import annotations

import sys

import click


@click.command("merge")
@click.argument("out", type=click.Path(file_okay=False))
@click.argument("datasets", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--copy", is_flag=True,
              help="Always copy files (default: hard-link them when OUT is on the same filesystem).")
@click.option("--verify/--no-verify", default=True, show_default=True,
              help="Run `gcdts verify` on OUT afterwards (hashes included).")
def merge_cmd(out, datasets, copy, verify):
    """Merge shard datasets DATASETS (e.g. written by `--shard I/N` job-array tasks on separate
    disks) into OUT: samples, manifests, splits.json, stats.json.

    Refused, before anything is written, when the datasets' dataset.json disagree (other render
    settings, seed, views, …: the key is named) or one sample id has different content in two of
    them; identical copies are taken once. Rerunning after an interruption finishes the merge.
    Exit status 0 when merged (and verified), 1 when the verification finds problems, 2 when the
    merge is refused.
    """
    from gcdts.dataset.merge import merge_datasets
    from gcdts.errors import GcdtsError
    try:
        s = merge_datasets(out, datasets, link=not copy)
    except GcdtsError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    for src, n in s.per_input.items():
        click.echo(f"  {src}: {n} samples")
    click.echo(f"merged {s.copied} samples ({s.linked_files} files linked, {s.copied_files} "
               f"copied), {s.already} already in OUT, {s.duplicates} identical duplicates taken "
               f"once, {s.manifest_lines} manifest lines → {out}")
    if not verify:
        sys.exit(0)
    from gcdts.dataset.verify import verify_dataset
    report = verify_dataset(out)
    for p in report.problems:
        click.echo(str(p))
    click.echo(f"verify: {report.samples} samples, {len(report.failed)} failed in the manifest: "
               + ("OK" if report.ok else f"{len(report.problems)} problems"))
    sys.exit(0 if report.ok else 1)
