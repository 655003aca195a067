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


DRAPE_TIMEOUT_S = 3600.0


def drape_timeout_option(what: str):
    """``--timeout`` of the drape stages (``drape``, ``synth``): seconds per ``what`` (garment,
    sample) in the worker pool. A guard against a hung drape, not a budget: with a worker per
    core some drapes take over 15 minutes (up to 32) through the default recipes
    (docs/benchmarks.md, Draping), which the former 900 s turned into timeouts."""
    return click.option("--timeout", "timeout_s", type=float, default=DRAPE_TIMEOUT_S,
                        show_default=True,
                        help=f"Per-{what} time limit in seconds (worker pool only): a guard "
                             "against a hung drape, not a budget: with a worker per core some "
                             "drapes take over 15 minutes (up to 32) through the default "
                             "recipes (docs/benchmarks.md, Draping).")


def executor_options(command):
    """``--executor local|ray`` and ``--ray-address``: where a stage's samples run (worker
    subprocesses here, or one Ray task per sample; gcdts.dataset.pools.make_pool)."""
    command = click.option("--ray-address", default=None, metavar="HOST:PORT",
                           help="Ray cluster to run on (its head node, ray://HOST:PORT or auto) "
                                "[default: start a local Ray instance]; needs --executor ray.")(command)
    return click.option("--executor", type=click.Choice(["local", "ray"]), default="local",
                        show_default=True,
                        help="Where samples run: worker subprocesses here, or one Ray task per "
                             "sample (a dataset folder every node can write; docs/cluster.md).")(command)


def check_executor(executor: str, ray_address: str | None) -> None:
    """Refuse ``--ray-address`` without ``--executor ray``, a missing Ray and an unreachable
    address before anything is written (click errors naming the address)."""
    from gcdts.errors import GcdtsError
    if ray_address and executor != "ray":
        raise click.UsageError("--ray-address needs --executor ray")
    if executor == "ray":
        from gcdts.dataset.ray_pool import check_reachable, import_ray
        try:
            import_ray()
            if ray_address:
                check_reachable(ray_address)
        except GcdtsError as exc:
            raise click.ClickException(str(exc)) from exc


def run_config_options(table: str, doc: str, like_metavar: str, like_help: str):
    """``--config run.toml`` (its ``[table]``), ``--like``, ``--print-config``: the settings
    of a run from a file or a recorded run (gcdts.cli.runconfig), options given overriding."""
    def deco(command):
        command = click.option("--print-config", is_flag=True,
                               help=f"Print the effective settings as a run.toml [{table}] table "
                                    "and exit.")(command)
        command = click.option("--like", type=click.Path(exists=True, file_okay=False),
                               metavar=like_metavar, help=like_help)(command)
        return click.option("--config", "config_file",
                            type=click.Path(exists=True, dir_okay=False),
                            help=f"run.toml whose [{table}] table sets the {table} settings "
                                 f"({doc}); options given here override it.")(command)
    return deco
