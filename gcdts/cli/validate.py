"""``gcdts validate``."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click


@click.command("validate")
@click.argument("paths", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--report", type=click.Path(dir_okay=False), help="Write every result as JSON here.")
@click.option("--warnings/--no-warnings", "show_warnings", default=False,
              help="Also print one line per warning.")
def validate_cmd(paths, report, show_warnings):
    """Validate every pattern spec and GCD sample folder under PATHS.

    Specs: JSON structure, curvature types, finite coordinates, closed edge loops, no zero-length
    edges or zero-area panels, stitches naming real edges once each, circle radii. Sample folders
    (spec + _boxmesh.ply + _sim_segmentation.txt) additionally: the PLY duplication map against the
    segmentation, panels ↔ mesh islands, exact 2D coordinates, mesh boundary on the spec curves,
    the stitch t-pairing rule, the sim mesh, the body measurements (required) and the body mesh
    (read whole: finite vertices, a face list not cut short, its height against the measured one,
    which catches a mesh in cm instead of metres), and GCD's <name>_texture.png when present
    (decoded whole; its aspect against the mesh's UV layout).

    Prints one line per failed item with the reason and a summary; exits 1 if any failed.
    """
    from gcdts.validation import validate_paths
    results = []
    n_fail = n_warn = 0
    for r in validate_paths(paths, progress=sys.stderr.isatty()):
        results.append(r.to_dict())
        if not r.ok:
            n_fail += 1
            click.echo(f"FAIL {r.error['text']}")
        elif r.warnings:
            n_warn += 1
            if show_warnings:
                for w in r.warnings:
                    click.echo(f"WARN {r.path}: {w}")
    n = len(results)
    click.echo(f"{n} checked: {n - n_fail} ok, {n_fail} failed, {n_warn} with warnings")
    if report:
        tmp = Path(str(report) + ".tmp")
        tmp.write_text(json.dumps({"checked": n, "failed": n_fail, "results": results}, indent=1))
        os.replace(tmp, report)
    sys.exit(1 if n_fail else 0)
