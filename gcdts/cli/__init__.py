"""The ``gcdts`` command line. Commands load lazily (``gcdts --help`` stays fast and a command
never imports Blender unless it needs it). Add a command: one line in ``COMMANDS``."""

from __future__ import annotations

import importlib
import logging
import sys

import click

from gcdts import __version__

# name -> "module:attribute" of a click command.
COMMANDS = {
    "annotate": "gcdts.cli.annotate:annotate_cmd",
    "demo": "gcdts.cli.demo:demo_cmd",
    "drape": "gcdts.cli.drape:drape_cmd",
    "export": "gcdts.cli.export:export_cmd",
    "inspect": "gcdts.cli.inspect:inspect_cmd",
    "merge": "gcdts.cli.merge:merge_cmd",
    "plan": "gcdts.cli.plan:plan_cmd",
    "qa": "gcdts.cli.qa:qa_cmd",
    "render": "gcdts.cli.render:render_cmd",
    "show": "gcdts.cli.show:show_cmd",
    "synth": "gcdts.cli.synth:synth_cmd",
    "validate": "gcdts.cli.validate:validate_cmd",
    "verify": "gcdts.cli.verify:verify_cmd",
}


class LazyGroup(click.Group):
    def list_commands(self, ctx):
        return sorted(COMMANDS)

    def get_command(self, ctx, name):
        target = COMMANDS.get(name)
        if target is None:
            return None
        module, attr = target.split(":")
        return getattr(importlib.import_module(module), attr)


class _TqdmHandler(logging.Handler):
    """Log records on stderr through ``tqdm.write``, so they never tear a progress bar; the
    stream is looked up at each record (click's test runner swaps it)."""

    def emit(self, record):
        try:
            msg = self.format(record)
            try:
                from tqdm import tqdm
                tqdm.write(msg, file=sys.stderr)
            except ImportError:
                print(msg, file=sys.stderr)
        except Exception:          # noqa: BLE001 - logging must never end a run
            self.handleError(record)


def log_level(verbose: int, quiet: bool) -> int:
    """``-q``: errors only; none: warnings (today's quiet output); ``-v``: info (recipe
    attempts, worker recycling and kills); ``-vv``: debug."""
    if quiet:
        return logging.ERROR
    return {0: logging.WARNING, 1: logging.INFO}.get(verbose, logging.DEBUG)


def configure_logging(level: int) -> None:
    """One stderr handler on the ``gcdts`` and ``reweaver`` loggers at ``level`` (again: the
    handler is replaced, not added twice)."""
    for name in ("gcdts", "reweaver"):
        logger = logging.getLogger(name)
        for h in [h for h in logger.handlers if isinstance(h, _TqdmHandler)]:
            logger.removeHandler(h)
        handler = _TqdmHandler()
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        logger.addHandler(handler)
        logger.setLevel(level)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gcdts")
@click.option("-v", "--verbose", count=True,
              help="More log output on stderr: -v what happens (recipe attempts, worker "
                   "recycling and kills), -vv debugging detail.")
@click.option("-q", "--quiet", is_flag=True, help="Log errors only.")
def main(verbose, quiet):
    """gcdts: build GCD-TS, multi-view images of dressed bodies with sewing-pattern annotations.

    Pipeline: synth/drape → render → annotate → qa. Every command takes --help.
    """
    if verbose and quiet:
        raise click.UsageError("-v and -q exclude each other")
    configure_logging(log_level(verbose, quiet))
