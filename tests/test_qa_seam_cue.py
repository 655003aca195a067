"""``gcdts qa``'s seam-cue figure per garment texture mode, and ``--paired``: the same samples
rendered in the other mode, compared view by view, one sample's two renders side by side.
Mock-rendered GCD samples (no Blender); the gcd-mode dataset is built by painting each panel
its own flat colour from GCD's fills, which is what GCD's texture does to an image."""

from __future__ import annotations

import base64
import io
import json
import re
import shutil

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from gcdts.cli import main
from gcdts.dataset import VIEWS
from gcdts.io.images import read_index, read_rgb, write_png
from gcdts.qa import run_qa
from gcdts.qa.checks import seam_cue_views

PALETTE = np.array([[226, 217, 226], [140, 175, 197], [154, 55, 80], [70, 18, 64],
                    [79, 25, 112], [96, 102, 182]], np.uint8)


@pytest.fixture(scope="module")
def pair(gcd_sample_dirs, tmp_path_factory):
    """(tileable dataset, gcd-style dataset of the same samples and cameras)."""
    from gcdts.testing.fake_render import fake_rendered_dataset
    base = tmp_path_factory.mktemp("seamcue")
    ds = fake_rendered_dataset(gcd_sample_dirs[1:4], base / "tile", size=96)
    r = CliRunner().invoke(main, ["annotate", str(ds)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    pds = base / "gcd"
    shutil.copytree(ds, pds)
    for sdir in sorted((pds / "samples").iterdir()):
        scene = json.loads((sdir / "scene.json").read_text())
        scene["render"] = {"garment_texture": "gcd"}
        (sdir / "scene.json").write_text(json.dumps(scene))
        for v in VIEWS:
            rgb = read_rgb(sdir / "views" / f"{v}.png")
            lab = read_index(sdir / "views" / f"{v}_panels.png")
            g = lab >= 2
            rgb[g] = PALETTE[(lab[g] - 2) % len(PALETTE)]
            write_png(sdir / "views" / f"{v}.png", rgb)
    return ds, pds


def test_seam_cue_per_mode_and_paired(pair, tmp_path):
    ds, pds = pair
    res = run_qa(ds, tmp_path / "qa", workers=1, paired=pds)
    sc = res.summary["seam_cue"]
    assert set(sc["by_mode"]) == {"tileable", "gcd"}
    t, g = sc["by_mode"]["tileable"]["per_view"], sc["by_mode"]["gcd"]["per_view"]
    assert t["n"] == g["n"] >= 8          # views with at least 20 seam pixel pairs
    assert g["median"] > 3 * t["median"]
    p = sc["paired"]
    assert p["dataset"] == str(pds.resolve()) and p["views_in_both_modes"] == t["n"]
    assert p["views_gcd_higher"] == 1.0 and p["median_quotient_gcd_over_tileable"] > 3
    # the figure is the one qa's seam_leak reports, per view
    sid = sorted(x.name for x in (ds / "samples").iterdir())[0]
    own = seam_cue_views(ds / "samples" / sid)
    assert own and set(own) <= set(VIEWS)
    qa = json.loads((tmp_path / "qa" / "qa.json").read_text())
    assert qa["seam_cue"] == json.loads(json.dumps(sc))
    # the report: both modes in the table, one sample's two renders side by side
    html = (tmp_path / "qa" / "report.html").read_text()
    sec = html[html.index("seam-cue ratio per garment texture mode"):]
    assert "gcd / tileable on the same view" in sec and p["side_by_side"] in sec
    m = re.search(r"data:image/jpeg;base64,([A-Za-z0-9+/=]+)", sec)
    pic = np.asarray(Image.open(io.BytesIO(base64.b64decode(m.group(1)))).convert("RGB"))
    # tiles of 256 px (+4 px gaps) under a 30 px caption: tileable front, back; gcd front, back
    sid = p["side_by_side"]
    for i, (root, view) in enumerate([(ds, "front"), (ds, "back"), (pds, "front"), (pds, "back")]):
        want = np.asarray(Image.fromarray(read_rgb(root / "samples" / sid / "views" / f"{view}.png"))
                          .resize((256, 256), Image.BILINEAR), float)
        got = pic[30:286, i * 260:i * 260 + 256].astype(float)
        other = np.asarray(Image.fromarray(read_rgb((pds if root == ds else ds) / "samples" / sid
                                                    / "views" / f"{view}.png"))
                           .resize((256, 256), Image.BILINEAR), float)
        assert np.abs(got - want).mean() < 4 < np.abs(got - other).mean(), (i, view)


def test_a_gcd_dataset_alone_reports_its_mode_and_says_why_it_leaks(pair, tmp_path):
    _, pds = pair
    res = run_qa(pds, tmp_path / "qa", workers=1)
    sc = res.summary["seam_cue"]
    assert set(sc["by_mode"]) == {"gcd"} and "paired" not in sc
    qa = json.loads((tmp_path / "qa" / "qa.json").read_text())
    msgs = [f["message"] for s in qa["samples"] for f in s["flags"] if f["check"] == "seam_leak"]
    assert msgs and all("(expected: rendered with GCD's garment texture" in m for m in msgs)


def test_paired_cli_and_bad_pairs(pair, tmp_path):
    ds, pds = pair
    r = CliRunner().invoke(main, ["qa", str(ds), "--out", str(tmp_path / "q"), "--workers", "1",
                                  "--paired", str(pds)], catch_exceptions=False)
    assert "seam cue (gcd): median" in r.output and "seam cue (tileable): median" in r.output
    assert "gcd / tileable on the same views: median quotient" in r.output
    r = CliRunner().invoke(main, ["qa", str(ds), "--out", str(tmp_path / "q2"), "--workers", "1",
                                  "--paired", str(ds)], catch_exceptions=False)
    assert r.exit_code == 2 and "names the dataset itself" in r.output
    # a paired dataset in the same mode: both figures land in one mode, no gcd/tileable quotient
    same = tmp_path / "same"
    shutil.copytree(ds, same)
    res = run_qa(ds, tmp_path / "q3", workers=1, paired=same)
    assert set(res.summary["seam_cue"]["by_mode"]) == {"tileable"}
    assert res.summary["seam_cue"]["paired"]["views_in_both_modes"] == 0
