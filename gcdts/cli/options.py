"""Click options several commands share."""

from __future__ import annotations

import click


def _parse_shard(ctx, param, value):
    from gcdts.dataset import DatasetError, parse_shard
    try:
        return parse_shard(value)
    except DatasetError as exc:
        raise click.BadParameter(str(exc), ctx=ctx, param=param) from None


def shard_option(what: str):
    """``--shard I/N`` → ``(i, n)`` or None: the stage works on the samples whose id hashes to
    shard I of N (``gcdts.dataset.select_shard``; docs/cluster.md)."""
    return click.option("--shard", default=None, metavar="I/N", callback=_parse_shard,
                        help=f"Job arrays (Slurm, …): {what} only shard I of N (0-based; a stable "
                             "hash of the sample id, the same partition in every stage). "
                             "docs/cluster.md.")
