"""``gcdts verify``."""

from __future__ import annotations

import sys

import click

from gcdts.cli.options import shard_option


@click.command("verify")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option("--no-hash", is_flag=True,
              help="Check presence and manifest ↔ files only; do not recompute sha256.")
@click.option("--json", "json_out", type=click.Path(dir_okay=False),
              help="Also write the problems and counts to this JSON file.")
@shard_option("verify")
def verify_cmd(dataset, no_hash, json_out, shard):
    """Check DATASET: every sample the manifest says is done has all the files its stages
    promise, every file and sample folder has a manifest line, recorded sha256 hashes hold,
    JSON files parse, splits.json lists each complete sample once.

    One line per problem (kind, sample, what, [file]). Exit status 0 when there is none, 1 when
    there is any, 2 when DATASET is not a readable dataset. Failed samples (recorded failures)
    are counted, not problems.
    """
    from gcdts.dataset.store import atomic_write_json
    from gcdts.dataset.verify import verify_dataset
    from gcdts.errors import GcdtsError
    try:
        report = verify_dataset(dataset, hashes=not no_hash, shard=shard)
    except GcdtsError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    for p in report.problems:
        click.echo(str(p))
    for note in report.notes:
        click.echo(f"note: {note}", err=True)
    click.echo(f"{report.samples} samples, {report.files} files ({report.hashed} hashed), "
               f"{len(report.failed)} failed in the manifest: "
               + ("OK" if report.ok else f"{len(report.problems)} problems") + f" → {dataset}")
    if json_out:
        atomic_write_json(json_out, {"dataset": str(dataset), "ok": report.ok,
                                     "samples": report.samples, "files": report.files,
                                     "hashed": report.hashed, "failed": report.failed,
                                     "problems": [p.to_dict() for p in report.problems],
                                     "notes": report.notes})
    sys.exit(0 if report.ok else 1)
