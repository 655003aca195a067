"""The ``gcdts`` command line. Commands load lazily (``gcdts --help`` stays fast and a command
never imports Blender unless it needs it). Add a command: one line in ``COMMANDS``."""

from __future__ import annotations

import importlib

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


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gcdts")
def main():
    """gcdts: build GCD-TS, multi-view images of dressed bodies with sewing-pattern annotations.

    Pipeline: synth/drape → render → annotate → qa. Every command takes --help.
    """
