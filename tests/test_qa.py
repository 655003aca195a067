"""gcdts qa on real GCD garments rendered with the mock renderer (no Blender needed)."""

import json
import shutil
import subprocess

import numpy as np
import pytest
from click.testing import CliRunner

from gcdts.cli import main
from gcdts.dataset import VIEWS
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


# ------------------------------------------------------------- every check catches its defect
#
# One dataset: the three clean mock-rendered GCD samples plus, per defect, a copy of one of them
# with that defect built in. QA runs once; every check must flag exactly the samples whose
# defect it exists to catch (and the declared side effects of other defects), never a clean one.

def _edit_annotation(sample, fn):
    from gcdts.annotate.store import read_annotation, write_annotation
    arrays, meta = read_annotation(sample)
    fn(arrays, meta)
    write_annotation(sample, arrays, meta)


def _view(sample, name="front"):
    from gcdts.io.images import read_depth, read_index, read_rgb
    v = sample / "views"
    return read_rgb(v / f"{name}.png"), read_index(v / f"{name}_panels.png"), read_depth(v / f"{name}_depth.exr")


def _free_curve(a):
    return int(np.flatnonzero(a["curve_stitch"] < 0)[0])


def _scale_about(points, centre, factor):
    return (centre + factor * (points - centre)).astype(np.float32)


def _defect_files(s):
    png = s / "views" / "left.png"
    png.write_bytes(png.read_bytes()[:100])


def _defect_depth_nan(s):
    from gcdts.io.images import write_depth
    _, lab, depth = _view(s)
    r, c = np.argwhere(lab >= 2)[0]
    depth[r, c] = np.nan
    write_depth(s / "views" / "front_depth.exr", depth)


def _defect_depth_background(s):
    from gcdts.io.images import write_depth
    _, lab, depth = _view(s, "back")
    depth[0, 0] = 3.0                                     # a corner pixel is background
    write_depth(s / "views" / "back_depth.exr", depth)


def _defect_finite(s):
    _edit_annotation(s, lambda a, m: a["patch_points"].__setitem__((0, 0, 0), np.nan))


def _defect_finite_pixels(s):
    """NaN pixels for curve points in front of the camera: not what annotation writes."""
    def fn(a, m):
        a["curve_pixels"][0, 0, :5] = np.nan
    _edit_annotation(s, fn)


def _behind_camera(s):
    """Not a defect: curve points behind the camera have NaN pixels (docs/format.md), written
    as annotation writes them (negative depth, not visible)."""
    def fn(a, m):
        a["curve_pixels"][0, 0, :5] = np.nan
        a["curve_depth"][0, 0, :5] = -0.2
        a["curve_visible"][0, 0, :5] = False
    _edit_annotation(s, fn)


def _defect_counts(s):
    def fn(a, m):
        for k in ("patch_points", "patch_uv", "patch_face", "patch_bary"):
            a[k] = a[k][:-1]
    _edit_annotation(s, fn)


def _defect_budget(s):
    """The garment tiled 12 times into one annotation: 72 patches, 408 curves (a self-consistent
    index structure, beyond the model's 70 / 200 queries)."""
    def fn(a, m, k=12):
        P, C, E = len(a["patch_points"]), len(a["curve_points"]), len(a["edge_points"])
        S = int(np.sum(a["curve_stitch"] >= 0))
        out = {}
        for key, arr in a.items():
            axis = 1 if key.startswith("curve_") and arr.ndim >= 3 and key != "curve_points" else 0
            if key in ("norm_center", "norm_scale"):
                out[key] = arr
            elif key == "adjacency":
                out[key] = np.kron(np.eye(k, dtype=arr.dtype), arr)
            elif key == "panel_loop_offsets":
                out[key] = np.concatenate([arr[:1]] + [arr[1:] + i * E for i in range(k)]).astype(arr.dtype)
            else:
                shift = {"curve_stitch": S, "curve_edges": E, "edge_panel": P, "edge_curve": C,
                         "panel_loop": E}.get(key, 0)
                parts = [np.where(arr >= 0, arr + i * shift, arr) if shift else arr for i in range(k)]
                out[key] = np.concatenate(parts, axis=axis).astype(arr.dtype)
        a.clear()
        a.update(out)
        m["edges"] = m["edges"] * k
        m["panels"] = m["panels"] * k
    _edit_annotation(s, fn)


def _defect_loop_closure(s):
    def fn(a, m):
        e = a["panel_loop"][a["panel_loop_offsets"][0]]
        a["edge_points"][e] += np.float32(0.04 * a["panel_scale"][0])
    _edit_annotation(s, fn)


def _defect_corner_gap(s):
    def fn(a, m):
        a["curve_points"][_free_curve(a)] += np.float32([0.02, 0.0, 0.0])     # 2 cm
    _edit_annotation(s, fn)


def _defect_edge_scaled(s):
    def fn(a, m):
        e = a["curve_edges"][_free_curve(a), 0]
        a["edge_points"][e] = _scale_about(a["edge_points"][e], a["panel_center"][a["edge_panel"][e]], 1.05)
    _edit_annotation(s, fn)


def _defect_edge_truncated(s):
    """One edge's 50 points cover only its first 80% (resampled over points 0–39)."""
    def fn(a, m):
        e = a["curve_edges"][_free_curve(a), 0]
        p = a["edge_points"][e].astype(np.float64)[:40]
        t = np.linspace(0, 39, 50)
        a["edge_points"][e] = np.stack([np.interp(t, np.arange(40), p[:, d]) for d in (0, 1)], 1)
    _edit_annotation(s, fn)


def _defect_edge_cm(s):
    _edit_annotation(s, lambda a, m: a.__setitem__("edge_points", a["edge_points"] * np.float32(100)))


def _defect_seam_ratio(s):
    def fn(a, m):
        from gcdts.annotate.invariants import GATHER_RATIO, edge_lengths_2d
        ln = edge_lengths_2d(a)
        ce = a["curve_edges"]
        j = next(j for j in range(len(ce)) if ce[j, 1] >= 0
                 and max(ln[ce[j]]) / min(ln[ce[j]]) < GATHER_RATIO and a["edge_panel"][ce[j, 0]] != a["edge_panel"][ce[j, 1]])
        eb = ce[j, 1]
        a["edge_points"][eb] = _scale_about(a["edge_points"][eb], a["edge_points"][eb][0], 1.05)
    _edit_annotation(s, fn)


def _defect_stretch(s):
    def fn(a, m):
        c = a["curve_points"][_free_curve(a)]
        c[1:-1, 1] += np.float32(0.03) * (-1.0) ** np.arange(len(c) - 2)     # a 3 cm zigzag, ends kept
    _edit_annotation(s, fn)


def _defect_garment_visible(s):
    from gcdts.io.images import write_index_png
    _, lab, _ = _view(s)
    lab[lab >= 2] = 1                                      # the garment vanished from the view
    write_index_png(s / "views" / "front_panels.png", lab)


def _defect_exposure(s):
    from gcdts.io.images import write_png
    rgb, lab, _ = _view(s)
    rgb[lab >= 1] = 255
    write_png(s / "views" / "front.png", rgb)


def _defect_seam_leak(s):
    """Each panel painted its own flat colour: the seams show in every view."""
    from gcdts.io.images import write_png
    palette = np.array([[230, 25, 75], [60, 180, 75], [0, 130, 200], [245, 130, 48], [145, 30, 180],
                        [70, 240, 240], [240, 50, 230], [210, 245, 60]], np.uint8)
    for v in VIEWS:
        rgb, lab, _ = _view(s, v)
        g = lab >= 2
        rgb[g] = palette[(lab[g] - 2) % len(palette)]
        write_png(s / "views" / f"{v}.png", rgb)


def _defect_layered(s):
    """Another panel's cloth laid over panel A (a copy of A's vertices labelled B in
    garment.ply), and the front index map showing B where A was: visible points of A sit on
    their own cloth with another panel's cloth on top: layers the index map cannot resolve."""
    from gcdts.io import read_ply, write_ply
    from gcdts.io.images import write_index_png
    _, lab, _ = _view(s)
    panels, counts = np.unique(lab[lab >= 2] - 2, return_counts=True)
    a_, b_ = panels[np.argsort(-counts)[:2]]
    g = read_ply(s / "garment.ply")
    sel = g.vertex_data["panel"] == a_
    extra = {k: np.concatenate([v, np.full(sel.sum(), b_, v.dtype) if k == "panel" else v[sel]])
             for k, v in g.vertex_data.items()}
    write_ply(s / "garment.ply", np.concatenate([g.vertices, g.vertices[sel]]).astype(np.float32), g.faces,
              extra=extra)
    lab[lab == 2 + a_] = 2 + b_
    write_index_png(s / "views" / "front_panels.png", lab)


def _defect_spec(s):
    (s / "specification.json").unlink()


def _defect_annotation(s):
    def fn(a, m):
        m["edges"][0]["panel"] = "no_such_panel"
    _edit_annotation(s, fn)


def _defect_failed_reannotation(s):
    """The garment mesh changes (a NaN vertex) and re-annotation fails: the old annotation
    stays, its manifest line says failed, its digest no longer matches its inputs."""
    from gcdts.annotate.batch import Settings, annotate_rendered
    from gcdts.dataset import Manifest
    from gcdts.io import read_ply, write_ply
    g = read_ply(s / "garment.ply")
    v = g.vertices.copy()
    v[0] = np.nan
    write_ply(s / "garment.ply", v.astype(np.float32), g.faces, extra=g.vertex_data)
    rec = annotate_rendered(str(s.parent.parent), s.name, Settings(seed=0))
    assert rec["status"] == "failed" and "non-finite" in rec["error"]["message"], rec
    Manifest(s.parent.parent / "manifest.jsonl").append(rec)


def _defect_unreadable(s):
    """cameras.json valid JSON but not the format (``views`` a number): the checker cannot read
    the sample at all, and that is itself an error (check ``qa``), not a skipped sample."""
    (s / "cameras.json").write_text('{"views": 5}')


# defect → (base sample index, builder, {check: severity} it must raise; side effects included)
DEFECTS = {
    "files": (0, _defect_files, {"files": "error"}),
    "depth_nan": (1, _defect_depth_nan, {"depth": "error", "stale": "error"}),
    "depth_background": (2, _defect_depth_background, {"depth": "warning", "stale": "error"}),
    "finite": (0, _defect_finite, {"finite": "error"}),
    "finite_pixels": (1, _defect_finite_pixels, {"finite": "error"}),
    "behind_camera": (2, _behind_camera, {}),                      # the format, not a defect
    "counts": (1, _defect_counts, {"counts": "error"}),
    # the tiled copies' panels are not in the images: the agreement checks fail on them too
    "budget": (0, _defect_budget, {"budget": "warning", "counts": "error", "curve_agreement": "error",
                                   "patch_agreement": "error"}),
    "loop_closure": (2, _defect_loop_closure, {"loop_closure": "error", "edge_length": "error"}),
    "corner_gap": (0, _defect_corner_gap, {"corner_gap": "error"}),
    # an edge whose ends moved also opens its panel's loop
    "edge_scaled": (1, _defect_edge_scaled, {"edge_length": "error", "loop_closure": "error"}),
    "edge_truncated": (2, _defect_edge_truncated, {"edge_length": "error", "loop_closure": "error"}),
    "edge_cm": (0, _defect_edge_cm, {"edge_length": "error", "stretch": "warning"}),
    "seam_ratio": (1, _defect_seam_ratio, {"seam_ratio": "error", "edge_length": "error",
                                           "loop_closure": "error"}),
    "stretch": (2, _defect_stretch, {"stretch": "warning"}),
    "garment_visible": (0, _defect_garment_visible, {"garment_visible": "error", "patch_agreement": "error",
                                                     "curve_agreement": "error"}),
    "exposure": (1, _defect_exposure, {"exposure": "warning"}),
    "seam_leak": (2, _defect_seam_leak, {"seam_leak": "warning"}),
    "curve_agreement": (0, lambda s: _shift_curves(s, [0.0, 0.15, 0.0]), {"curve_agreement": "error"}),
    "patch_agreement": (1, None, {"patch_agreement": "error"}),        # built below (swap)
    "layered_cloth": (2, _defect_layered, {"layered_cloth": "warning", "stale": "error"}),
    "spec": (0, _defect_spec, {"spec": "error", "stale": "error"}),
    "annotation": (1, _defect_annotation, {"annotation": "error"}),
    "failed_reannotation": (2, _defect_failed_reannotation, {"stale": "error", "failed": "error"}),
    "unreadable": (0, _defect_unreadable, {"qa": "error"}),
}


def _defect_patch_swap(s):
    def fn(a, m):
        big = np.argsort([-len(p) for p in a["patch_points"]])[:2]
        pts = a["patch_points"].copy()
        pts[big[0]], pts[big[1]] = a["patch_points"][big[1]], a["patch_points"][big[0]]
        a["patch_points"] = pts
    _edit_annotation(s, fn)


@pytest.fixture(scope="module")
def defect_qa(fake_dataset, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("defects")
    ds = copy_dataset(fake_dataset, tmp / "ds")
    base = sorted(p.name for p in (ds / "samples").iterdir())
    for name, (b, build, _) in DEFECTS.items():
        victim = ds / "samples" / f"d_{name}"
        shutil.copytree(ds / "samples" / base[b], victim)
        (build or _defect_patch_swap)(victim)
    res = run_qa(ds, tmp / "qa", workers=2)
    qa = json.loads((tmp / "qa" / "qa.json").read_text())
    flagged: dict[tuple[str, str], set[str]] = {}
    for rec in qa["samples"]:
        for f in rec["flags"]:
            flagged.setdefault((f["check"], f["severity"]), set()).add(rec["id"])
    return base, flagged, {r["id"]: r for r in qa["samples"]}, res


@pytest.mark.parametrize("check", sorted({c for _, _, exp in DEFECTS.values() for c in exp}))
def test_each_check_flags_exactly_the_samples_with_its_defect(defect_qa, check):
    base, flagged, recs, _ = defect_qa
    for sev in ("error", "warning"):
        want = {f"d_{name}" for name, (_, _, exp) in DEFECTS.items() if exp.get(check) == sev}
        got = flagged.get((check, sev), set())
        assert got == want, (check, sev, got, want)


def test_clean_samples_stay_clean_beside_the_defects(defect_qa):
    base, flagged, recs, res = defect_qa
    assert not set(base) & set(recs), {b: recs[b]["flags"] for b in base if b in recs}
    # every victim is flagged by nothing but what its defect declares
    for name, (_, _, exp) in DEFECTS.items():
        got = {(f["check"], f["severity"]) for f in recs.get(f"d_{name}", {"flags": []})["flags"]}
        assert got == set(exp.items()), (name, got)
    assert res.exit_code("error") == 1


def test_edge_points_in_centimetres_are_named_so(defect_qa):
    _, _, recs, _ = defect_qa
    msgs = [f["message"] for f in recs["d_edge_cm"]["flags"] if f["check"] == "edge_length"]
    assert any("centimetres" in m for m in msgs), msgs
    truncated = recs["d_edge_truncated"]["metrics"]
    assert 0.15 < truncated["edge_length_rel"] < 0.25 and truncated["edge_end_rel"] > 0.1
    assert abs(recs["d_edge_scaled"]["metrics"]["edge_length_rel"] - 0.05) < 0.002


def test_failed_reannotation_fails_the_cli(fake_dataset, tmp_path):
    """A re-annotation that fails keeps the old files: QA reports the sample (stale digest, the
    manifest's failed line) and ``--fail-on error`` exits 1; the untouched copy exits 0."""
    clean = copy_dataset(fake_dataset, tmp_path / "clean")
    r = CliRunner().invoke(main, ["qa", str(clean), "--workers", "1", "--fail-on", "error"])
    assert r.exit_code == 0, r.output
    ds = copy_dataset(fake_dataset, tmp_path / "ds")
    victim = sorted(p.name for p in (ds / "samples").iterdir())[1]
    _defect_failed_reannotation(ds / "samples" / victim)
    r = CliRunner().invoke(main, ["qa", str(ds), "--workers", "1", "--fail-on", "error"])
    assert r.exit_code == 1, r.output
    qa = json.loads((ds / "qa" / "qa.json").read_text())
    assert {rec["id"] for rec in qa["samples"]} == {victim}
    checks = {f["check"] for f in qa["samples"][0]["flags"]}
    assert checks == {"stale", "failed"}, qa["samples"][0]["flags"]


def test_drape_records_give_the_distance_distribution(fake_dataset, tmp_path):
    """The median distance to the body is a recorded figure, not a gate: QA shows its
    distribution (and the intersection counts) over the samples whose garment a drape run made,
    read from that run's manifest; GCD's own sims have no record and are left out."""
    from gcdts.qa.drape import drape_values
    ds = copy_dataset(fake_dataset, tmp_path / "ds")
    run = tmp_path / "run"
    ids = sorted(p.name for p in (ds / "samples").iterdir())
    lines = []
    for k, sid in enumerate(ids[:2]):
        (run / "samples" / sid).mkdir(parents=True)
        q = {"median_body_cm": 1.5 + 2.0 * k, "body_crossings": 3 * k, "self_crossings": 100 + k,
             "stretch_ok_fraction": 0.97, "ok": True}
        lines.append({"id": sid, "stage": "drape", "status": "failed", "quality": {"median_body_cm": 99.0}})
        lines.append({"id": sid, "stage": "drape", "status": "done", "quality": q})
        scene = ds / "samples" / sid / "scene.json"
        d = json.loads(scene.read_text())
        d["garment"]["source"] = str(run / "samples" / sid)
        scene.write_text(json.dumps(d))
    (run / "manifest.jsonl").write_text("\n".join(json.dumps(x) for x in lines) + "\nnot json\n")
    assert drape_values(ds / "samples" / ids[0])["drape.median_body_cm"] == [1.5]
    assert drape_values(ds / "samples" / ids[2]) == {}          # GCD's own sim: no drape record
    res = run_qa(ds, tmp_path / "qa", workers=1)
    dist = res.summary["distributions"]
    assert dist["drape.median_body_cm"]["n"] == 2
    assert dist["drape.median_body_cm"]["max"] == pytest.approx(3.5)
    assert dist["drape.self_crossings"]["min"] == pytest.approx(100)
    html = (tmp_path / "qa" / "report.html").read_text()
    assert "drape quality (2 of 3 samples" in html and "recorded, not a gate" in html
