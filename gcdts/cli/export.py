"""``gcdts export``."""

from __future__ import annotations

import sys

import click


def _fmt(values) -> str:
    return "[" + ", ".join(f"{float(x):.6f}" for x in values) + "]"


@click.command("export")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option("--layout", required=True, type=click.Choice(["reweaver-reference"]),
              help="Target layout: reweaver-reference = the sample layout the ReWeaver "
                   "authors' public code reads.")
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="Export root (created if needed; reruns update it).")
@click.option("--split", type=click.Choice(["train", "val", "test", "all"]), default=None,
              help="Export one split (and write its list file), or all of them plus all.txt "
                   "[default: train, val and test, their three list files].")
@click.option("--force", is_flag=True, help="Re-export samples that are already current.")
@click.option("--paired", type=click.Path(exists=True, file_okay=False), default=None,
              help="A second dataset: the same garments rendered in the other --garment-texture "
                   "mode (same seed and cameras). Each sample then gets both view folders: "
                   "render_output/ (tileable) and render_output_ori_texture/ (gcd).")
def export_cmd(dataset, layout, out, split, force, paired):
    """Write DATASET in another codebase's layout.

    \b
    gcdts export DATASET --layout reweaver-reference --out ROOT
        ROOT/<id>/render_output/rgb/<i>_<view>.png, ROOT/<id>/<id>_2d_panel.json,
        ROOT/<id>/<id>_3d_geo.npz, list files ROOT/<split>.txt and ROOT/reweaver_reference.json
        (source, image mean/std for the reader's config, counts). docs/format.md has the mapping.
        A dataset rendered with --garment-texture gcd goes to render_output_ori_texture/rgb.
    gcdts export TILEABLE_DS --layout reweaver-reference --out ROOT --paired GCD_DS
        both folders per sample (annotations, splits and image mean/std from TILEABLE_DS).

    Only samples that are rendered and annotated (last manifest lines done) with a current
    annotation are exported. Samples already exported from the same inputs are skipped unless
    --force. A sample that cannot be exported is reported (one line), recorded in
    ROOT/.gcdts_export.jsonl and left out of the list files; the others go on; the exit status
    is 1 if any failed.
    """
    from gcdts.errors import GcdtsError
    from gcdts.export import export_dataset

    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(unit="sample", file=sys.stderr, dynamic_ncols=True)

    def on_result(rec):
        if rec["status"] == "failed":
            msg = f"FAIL {rec['id']}: {rec['error']['type']}: {rec['error']['message']}"
            (bar.write(msg) if bar else click.echo(msg))
        if bar:
            bar.update(1)

    try:
        summary = export_dataset(dataset, out, split=split, force=force, on_result=on_result,
                                 paired=paired)
    except GcdtsError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    finally:
        if bar:
            bar.close()
    lists = ", ".join(f"{name}.txt {len(ids)}" for name, ids in summary.lists.items())
    click.echo(f"{summary.n} samples: {len(summary.exported)} exported, {len(summary.skipped)} "
               f"already current, {len(summary.failed)} failed → {out} ({lists})")
    st = summary.stats
    click.echo(f"image mean (RGB, 0-1, over {st.get('computed_over', '?')}): {_fmt(st['mean'])}")
    click.echo(f"image std  (RGB, 0-1, over {st.get('computed_over', '?')}): {_fmt(st['std'])}")
    sys.exit(1 if summary.failed else 0)
