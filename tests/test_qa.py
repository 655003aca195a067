"""gcdts qa on real GCD garments rendered with the mock renderer (no Blender needed)."""

import json
import shutil
import subprocess

import numpy as np
import pytest
from click.testing import CliRunner

from gcdts.cli import main
from gcdts.qa import Thresholds, load_thresholds, run_qa
from gcdts.qa.report import SECTIONS

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROME_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def fake_dataset(gcd_sample_dirs, tmp_path_factory):
    from gcdts.testing.fake_render import fake_rendered_dataset
    root = tmp_path_factory.mktemp("qa") / "ds"
    fake_rendered_dataset(gcd_sample_dirs[1:4], root, size=96)
    r = CliRunner().invoke(main, ["annotate", str(root)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return root


def copy_dataset(src, dst):
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("qa"))
    return dst


def test_clean_dataset_has_no_errors_and_labels_land_on_pixels(fake_dataset, tmp_path):
    res = run_qa(fake_dataset, tmp_path / "qa", workers=1)
    s = res.summary
    assert res.n_errors == 0, s["flags"]
    assert s["counts"]["samples_checked"] == 3 and s["counts"]["with_views"] == 3
    assert s["metrics"]["curve_boundary_px"]["max"] < 1.5
    assert s["metrics"]["patch_agreement"]["min"] > 0.99
    assert s["metrics"]["loop_closure_rel"]["max"] < 1e-6
    assert s["topology"]["panels"] and s["max_curves"]["count"] <= 200
    assert s["duplicates"]["count"] == 0
    assert "seam_leak" in s["distributions"]
    qa = json.loads((tmp_path / "qa" / "qa.json").read_text())
    assert qa["counts"] == s["counts"] and isinstance(qa["samples"], list)
    assert res.exit_code("error") == 0


def _shift_curves(sample_dir, offset_m):
    """Rewrite a sample's annotation with every 3D curve moved by ``offset_m`` and re-projected:
    self-consistent arrays whose labels no longer lie on the garment's seams."""
    from gcdts.annotate.store import read_annotation, write_annotation
    from gcdts.geometry.camera import project_points
    arrays, meta = read_annotation(sample_dir)
    arrays["curve_points"] = (arrays["curve_points"] + np.asarray(offset_m, np.float32)).astype(np.float32)
    cams = json.loads((sample_dir / "cameras.json").read_text())["views"]
    for vi, cam in enumerate(cams):
        px, _ = project_points(arrays["curve_points"].reshape(-1, 3), np.asarray(cam["K"]),
                               np.asarray(cam["R"]), np.asarray(cam["t"]))
        arrays["curve_pixels"][vi] = px.reshape(arrays["curve_pixels"][vi].shape)
    write_annotation(sample_dir, arrays, meta)


def test_qa_flags_exactly_the_sample_with_shifted_curves(fake_dataset, tmp_path):
    ds = copy_dataset(fake_dataset, tmp_path / "ds")
    victim = sorted(p.name for p in (ds / "samples").iterdir())[1]
    _shift_curves(ds / "samples" / victim, [0.0, 0.15, 0.0])
    res = run_qa(ds, tmp_path / "qa", workers=2)
    qa = json.loads((tmp_path / "qa" / "qa.json").read_text())
    flagged = {rec["id"] for rec in qa["samples"]
               if any(f["check"] == "curve_agreement" and f["severity"] == "error" for f in rec["flags"])}
    assert flagged == {victim}
    assert res.n_errors == 1 and res.exit_code("error") == 1
    assert qa["worst"]["curve_agreement"][0]["id"] == victim


def test_swapped_patch_labels_stay_an_error_not_touching_layers(fake_dataset, tmp_path):
    """Patch points given to the wrong panel lie on another panel's cloth, not their own: the
    touching-layers exclusion (points on their own cloth with another panel's cloth within the
    depth tolerance) must not absorb them."""
    from gcdts.annotate.store import read_annotation, write_annotation
    ds = copy_dataset(fake_dataset, tmp_path / "ds")
    victim = sorted(p.name for p in (ds / "samples").iterdir())[0]
    arrays, meta = read_annotation(ds / "samples" / victim)
    big = np.argsort([-len(p) for p in arrays["patch_points"]])[:2]
    pts = arrays["patch_points"].copy()
    pts[big[0]], pts[big[1]] = arrays["patch_points"][big[1]], arrays["patch_points"][big[0]]
    arrays["patch_points"] = pts
    write_annotation(ds / "samples" / victim, arrays, meta)
    run_qa(ds, tmp_path / "qa", workers=1)
    qa = json.loads((tmp_path / "qa" / "qa.json").read_text())
    rec = {r["id"]: r for r in qa["samples"]}
    assert any(f["check"] == "patch_agreement" and f["severity"] == "error"
               for f in rec[victim]["flags"]), rec[victim]["flags"]
    assert rec[victim]["metrics"]["layered_patch_fraction"] < 0.02
    others = [r for k, r in rec.items() if k != victim]
    assert all(r["metrics"]["layered_patch_fraction"] < 0.02 for r in others)


def test_failures_duplicates_and_budget_are_reported(fake_dataset, tmp_path):
    ds = copy_dataset(fake_dataset, tmp_path / "ds")
    first = sorted(p.name for p in (ds / "samples").iterdir())[0]
    shutil.copytree(ds / "samples" / first, ds / "samples" / "copy_of_first")
    from gcdts.dataset import Manifest
    m = Manifest(ds / "manifest.jsonl")
    for i, msg in enumerate(["/data/a/rand_1/x_sim.ply: truncated: element 'vertex' needs 12 bytes",
                             "/data/b/rand_2/x_sim.ply: truncated: element 'vertex' needs 99 bytes"]):
        m.append({"id": f"bad{i}", "stage": "render", "status": "failed",
                  "error": {"type": "MeshError", "message": msg}, "seconds": {"render": 1.0}})
    th = Thresholds(max_curves=20)
    res = run_qa(ds, tmp_path / "qa", thresholds=th, workers=1)
    s = res.summary
    assert s["counts"]["failed_in_manifest"] == 2
    assert len(s["failures"]) == 1 and s["failures"][0]["count"] == 2     # one reason, paths folded
    assert s["duplicates"]["count"] == 4                                  # four views of the copy
    assert s["over_budget"]["count"] >= 1
    qa = json.loads((tmp_path / "qa" / "qa.json").read_text())
    assert {"bad0", "bad1"} <= {r["id"] for r in qa["samples"]}


def test_thresholds_file_and_cli_exit_status(fake_dataset, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("curve_boundary_pixels = 2\n")
    with pytest.raises(Exception, match="unknown threshold 'curve_boundary_pixels'"):
        load_thresholds(bad)
    strict = tmp_path / "strict.toml"
    strict.write_text("patch_agreement = 1.01\nstretch_high = 1.01\n")
    assert load_thresholds(strict).patch_agreement == pytest.approx(1.01)
    r = CliRunner().invoke(main, ["qa", str(fake_dataset), "--out", str(tmp_path / "a"), "--workers", "1"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["qa", str(fake_dataset), "--out", str(tmp_path / "b"), "--workers", "1",
                                  "--thresholds", str(strict)])
    assert r.exit_code == 1 and "patch_agreement/error" in r.output
    r = CliRunner().invoke(main, ["qa", str(fake_dataset), "--out", str(tmp_path / "c"), "--workers", "1",
                                  "--fail-on", "warning", "--sample", "2"])
    assert "checked 2 of 3" in r.output
    warned = json.loads((tmp_path / "c" / "qa.json").read_text())["counts"]["samples_with_warnings_only"]
    assert r.exit_code == (1 if warned else 0)


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian package 'chromium'; "
                    ".ci/run installs it)")
def test_report_opens_in_headless_chromium(fake_dataset, tmp_path):
    run_qa(fake_dataset, tmp_path / "qa", workers=1)
    report = tmp_path / "qa" / "report.html"
    flags = CHROME_FLAGS + [f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run([CHROMIUM, *flags, "--virtual-time-budget=5000", "--dump-dom", report.as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    for sid, _ in SECTIONS:
        assert f'id="{sid}"' in dom, sid
    assert 'data-broken-images="0"' in dom
    n_images = int(dom.split('data-images="')[1].split('"')[0])
    assert n_images >= 10
    shot = tmp_path / "shot.png"
    subprocess.run([CHROMIUM, *flags, "--window-size=1280,3000", f"--screenshot={shot}", report.as_uri()],
                   capture_output=True, timeout=120)
    from PIL import Image
    with Image.open(shot) as im:
        arr = np.asarray(im.convert("L"))
    assert arr.shape[1] == 1280 and arr.std() > 10          # a rendered page, not a blank one


@pytest.mark.blender
def test_real_cycles_render_annotated_passes_qa(gcd_sample_dirs, tmp_path):
    """The whole contract end to end: Cycles render → annotate in place → QA finds the labels on
    the rendered pixels."""
    src = tmp_path / "garments"
    src.mkdir()
    (src / gcd_sample_dirs[2].name).symlink_to(gcd_sample_dirs[2])
    ds = tmp_path / "ds"
    for args in (["render", "--garments", str(src), "--out", str(ds), "--resolution", "160"],
                 ["annotate", str(ds)]):
        r = CliRunner().invoke(main, args, catch_exceptions=False)
        assert r.exit_code == 0, r.output
    res = run_qa(ds, tmp_path / "qa", workers=1)
    m = res.summary["metrics"]
    assert res.n_errors == 0, res.summary["flags"]
    assert m["curve_boundary_px"]["max"] < 1.5
    assert m["patch_agreement"]["min"] > 0.97
    assert res.summary["counts"]["with_views"] == 1
    assert res.summary["coverage"]["categorical"]["lighting.template"]
