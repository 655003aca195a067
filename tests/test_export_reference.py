"""``gcdts export --layout reweaver-reference``: the ReWeaver reference code's sample layout.

Mock-rendered GCD samples (``tiny_dataset``, no Blender): shapes, dtypes and frames; reading the
exported files back recovers our arrays within float32 precision; image names sort into view
order; list files equal splits.json; reruns skip; torn samples are reported and the rest go on.
One Blender test checks the same invariants on real renders."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from gcdts.annotate.store import read_annotation
from gcdts.cli import main as cli
from gcdts.dataset.store import VIEWS, Manifest
from gcdts.export import reweaver_reference as rr
from gcdts.errors import GcdtsError
from gcdts.export.batch import check_export_name

F32 = 1e-6      # metres: float32 round-trip tolerance for coordinates of a ~1 m garment


def run(*args) -> tuple[int, str]:
    r = CliRunner().invoke(cli, list(map(str, args)), catch_exceptions=False)
    return r.exit_code, r.output


def export(ds: Path, out: Path, *extra) -> tuple[int, str]:
    return run("export", ds, "--layout", "reweaver-reference", "--out", out, *extra)


def lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def check_sample(ds: Path, out: Path, sid: str, view_folder: str = "render_output") -> None:
    """Every invariant of one exported sample, read back with plain numpy / json / PIL."""
    arrays, meta = read_annotation(ds / "samples" / sid)
    folder = out / sid
    P, n_pp = arrays["patch_points"].shape[:2]
    C = arrays["curve_points"].shape[0]

    # ---- _3d_geo.npz
    with np.load(folder / f"{sid}_3d_geo.npz", allow_pickle=False) as z:
        geo = {k: z[k] for k in z.files}
    assert sorted(geo) == sorted(["pc_sampled", "pc_labels", "PC_mat", "curves_sampled",
                                  "pc_mean", "pc_scale"])
    pc, lab = geo["pc_sampled"], geo["pc_labels"]
    assert pc.shape == (P * n_pp, 3) and pc.dtype == np.float32
    assert lab.shape == (P * n_pp,) and lab.dtype == np.int64
    assert np.array_equal(lab, np.repeat(np.arange(P), n_pp)) and lab.min() >= 0   # no stitch −1
    assert geo["PC_mat"].shape == (P, C) and geo["PC_mat"].dtype == np.float32
    assert np.array_equal(geo["PC_mat"], arrays["adjacency"].astype(np.float32))
    assert geo["curves_sampled"].shape == (C, 50, 3) and geo["curves_sampled"].dtype == np.float32
    mean, scale = geo["pc_mean"], geo["pc_scale"]
    assert mean.shape == (3,) and mean.dtype == np.float32
    assert scale.shape == () and scale.dtype == np.float32
    # pc_normalize: the centroid of the exported points, their largest radius
    pts = arrays["patch_points"].reshape(-1, 3).astype(np.float64)
    assert np.allclose(mean, pts.mean(0), atol=F32)
    assert np.isclose(scale, np.linalg.norm(pts - pts.mean(0), axis=1).max(), atol=F32)
    assert np.allclose(pc.astype(np.float64).mean(0), 0.0, atol=1e-5)
    assert np.isclose(np.linalg.norm(pc.astype(np.float64), axis=1).max(), 1.0, atol=1e-5)
    # … not our norm_center / norm_scale (area-weighted centroid, max mesh-vertex radius)
    assert not np.allclose(mean, arrays["norm_center"], atol=1e-4)
    # round trips
    back = pc.astype(np.float64) * float(scale) + mean.astype(np.float64)
    assert np.abs(back - pts).max() < F32
    cback = geo["curves_sampled"].astype(np.float64) * float(scale) + mean
    assert np.abs(cback - arrays["curve_points"]).max() < F32

    # ---- _2d_panel.json
    pj = json.loads((folder / f"{sid}_2d_panel.json").read_text())
    assert pj["panel_order"] == [p["name"] for p in meta["panels"]]
    assert list(pj["panels"]) == [str(k) for k in range(P)]
    off, loop = arrays["panel_loop_offsets"], arrays["panel_loop"]
    for k in range(P):
        ent = pj["panels"][str(k)]
        ep = np.asarray(ent["edge_points"], np.float32)
        ids = loop[off[k]:off[k + 1]]
        assert ep.shape == (len(ids), 50, 2)
        c = np.asarray(ent["mean"], np.float32)
        s = np.float32(ent["scale"])
        assert np.array_equal(c, arrays["panel_center"][k]) and s == arrays["panel_scale"][k]
        assert np.abs(ep).max() <= 1 + 1e-6 and np.isclose(np.abs(ep).max(), 1.0, atol=1e-6)
        assert np.allclose(ep.reshape(-1, 2).astype(np.float64).mean(0), 0, atol=1e-5)
        metres = ep.astype(np.float64) * float(s) + c.astype(np.float64)
        assert np.abs(metres - arrays["edge_points"][ids]).max() < F32
        # loop order: consecutive edges meet, the last meets the first
        assert np.abs(ep[:, -1] - np.roll(ep[:, 0], -1, axis=0)).max() < 1e-3

    # ---- images: sorted names = our view order, bytes unchanged
    rgb = folder / view_folder / "rgb"
    names = sorted(p.name for p in rgb.iterdir())
    assert names == ["0_front.png", "1_back.png", "2_left.png", "3_right.png"]
    assert [n[:-4].split("_", 1)[1] for n in names] == list(VIEWS)
    for n, v in zip(names, VIEWS):
        assert (rgb / n).read_bytes() == (ds / "samples" / sid / "views" / f"{v}.png").read_bytes()
        assert Image.open(rgb / n).mode == "RGB"


def check_lists(ds: Path, out: Path, with_all: bool) -> None:
    splits = json.loads((ds / "splits.json").read_text())
    for s in ("train", "val", "test"):
        assert lines(out / f"{s}.txt") == splits[s]
        for sid in splits[s]:
            assert (out / sid / f"{sid}_3d_geo.npz").is_file()      # relative to ROOT
    if with_all:
        assert lines(out / "all.txt") == splits["train"] + splits["val"] + splits["test"]
    stats = json.loads((ds / "stats.json").read_text())
    info = json.loads((out / "reweaver_reference.json").read_text())
    assert info["image_stats"]["mean"] == stats["mean"] and info["image_stats"]["std"] == stats["std"]
    assert info["source"]["dataset"] == str(ds.resolve())


# ---------------------------------------------------------------------------- mock renders

@pytest.fixture(scope="module")
def exported(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "rw"
    code, text = export(tiny_dataset, out, "--split", "all")
    assert code == 0, text
    return tiny_dataset, out, text


def test_shapes_dtypes_frames_and_round_trips(exported):
    ds, out, _ = exported
    ids = json.loads((ds / "splits.json").read_text())
    sids = [i for s in ("train", "val", "test") for i in ids[s]]
    assert len(sids) == 5
    for sid in sids:
        check_sample(ds, out, sid)


def test_list_files_stats_and_printout(exported):
    ds, out, text = exported
    check_lists(ds, out, with_all=True)
    stats = json.loads((ds / "stats.json").read_text())
    assert "5 samples: 5 exported, 0 already current, 0 failed" in text
    mean_line = next(ln for ln in text.splitlines() if ln.startswith("image mean"))
    assert f"{stats['mean'][0]:.6f}" in mean_line
    assert any(ln.startswith("image std") and f"{stats['std'][2]:.6f}" in ln for ln in text.splitlines())
    recs = list(Manifest(out / ".gcdts_export.jsonl").records())
    assert len(recs) == 5 and all(r["status"] == "done" and r["stage"] == "export" for r in recs)
    assert not (out / ".staging").exists()


def test_rerun_skips_and_redoes_changed(tiny_dataset, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(tiny_dataset, ds)
    out = tmp_path / "rw"
    assert export(ds, out)[0] == 0
    assert not (out / "all.txt").exists()                      # only with --split all
    splits = json.loads((ds / "splits.json").read_text())
    a, b = splits["train"][:2]
    geo_a = out / a / f"{a}_3d_geo.npz"
    t_a = geo_a.stat().st_mtime_ns
    code, text = export(ds, out)
    assert code == 0 and "0 exported, 5 already current" in text
    assert geo_a.stat().st_mtime_ns == t_a
    # a changed input (view image of a) and a damaged output (b) are redone, the rest skipped
    png = ds / "samples" / a / "views" / "left.png"
    im = np.asarray(Image.open(png)).copy()
    im[0, 0] = (im[0, 0] + 1) % 256
    Image.fromarray(im).save(png)
    (out / b / "render_output" / "rgb" / "1_back.png").unlink()
    code, text = export(ds, out)
    assert code == 0 and "2 exported, 3 already current" in text, text
    assert (out / a / "render_output" / "rgb" / "2_left.png").read_bytes() == png.read_bytes()
    check_sample(ds, out, a)
    check_sample(ds, out, b)
    # --force redoes everything; one split exports only that split
    assert "5 exported" in export(ds, out, "--force")[1]
    code, text = export(ds, out, "--split", "test")
    assert code == 0 and f"{len(splits['test'])} samples:" in text
    check_lists(ds, out, with_all=False)


def test_torn_samples_are_reported_and_the_rest_exported(tiny_dataset, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(tiny_dataset, ds)
    splits = json.loads((ds / "splits.json").read_text())
    order = [i for s in ("train", "val", "test") for i in splits[s]]
    no_npz, failed_line, stale, scene_orig = order[0], order[1], order[2], order[3]
    (ds / "samples" / no_npz / "annotation.npz").unlink()
    Manifest(ds / "manifest.jsonl").append({"id": failed_line, "stage": "annotate", "status": "failed",
                                            "error": {"type": "X", "message": "boom"}})
    with open(ds / "samples" / stale / "cameras.json", "a") as fh:      # render changed since
        fh.write("\n")
    # a sample rendered with GCD's garment texture goes to render_output_ori_texture
    scene_path = ds / "samples" / scene_orig / "scene.json"
    scene = json.loads(scene_path.read_text())
    scene["render"] = {"garment_texture": "gcd"}
    scene_path.write_text(json.dumps(scene))

    out = tmp_path / "rw"
    code, text = export(ds, out, "--split", "all")
    assert code == 1, text
    fails = [ln for ln in text.splitlines() if ln.startswith("FAIL")]
    assert len(fails) == 3
    assert any(no_npz in ln and "missing annotation.npz" in ln for ln in fails)
    assert any(failed_line in ln and "annotate" in ln and "failed" in ln for ln in fails)
    assert any(stale in ln and "out of date" in ln and "cameras.json" in ln for ln in fails)
    assert "2 exported, 0 already current, 3 failed" in text
    good = [i for i in order if i not in (no_npz, failed_line, stale)]
    assert lines(out / "all.txt") == good
    for s in ("train", "val", "test"):
        assert lines(out / f"{s}.txt") == [i for i in splits[s] if i in good]
    for sid in (no_npz, failed_line, stale):
        assert not (out / sid).exists()
    check_sample(ds, out, scene_orig, view_folder="render_output_ori_texture")
    assert not (out / scene_orig / "render_output").exists()
    latest = Manifest(out / ".gcdts_export.jsonl").latest(stage="export")
    assert {i for i, r in latest.items() if r["status"] == "failed"} == {no_npz, failed_line, stale}
    info = json.loads((out / "reweaver_reference.json").read_text())
    assert {f["id"] for f in info["last_run"]["failed"]} == {no_npz, failed_line, stale}


def _paired_copy(tiny_dataset: Path, dst: Path, mode: str = "gcd") -> Path:
    """A copy of the dataset whose samples say they were rendered with garment texture ``mode``
    and whose views differ (inverted), each with a render line recording the new images."""
    from gcdts.dataset.store import sha256_file
    shutil.copytree(tiny_dataset, dst)
    man = Manifest(dst / "manifest.jsonl")
    for sdir in sorted((dst / "samples").iterdir()):
        scene_path = sdir / "scene.json"
        scene = json.loads(scene_path.read_text())
        scene["render"] = {**scene.get("render", {}), "garment_texture": mode}
        scene_path.write_text(json.dumps(scene))
        files = {}
        for v in VIEWS:
            png = sdir / "views" / f"{v}.png"
            Image.fromarray(255 - np.asarray(Image.open(png).convert("RGB"))).save(png)
            files[f"views/{v}.png"] = sha256_file(png)
        man.append({"id": sdir.name, "stage": "render", "status": "done", "files": files,
                    "garment_texture": mode})
    return dst


def test_paired_dataset_exports_both_texture_modes(tiny_dataset, tmp_path):
    ds, out = tiny_dataset, tmp_path / "rw"
    pds = _paired_copy(tiny_dataset, tmp_path / "gcd_ds")
    code, text = export(ds, out, "--paired", pds)
    assert code == 0, text
    ids = sorted(p.name for p in (ds / "samples").iterdir())
    for sid in ids:
        check_sample(ds, out, sid)                                   # tileable: ours, as before
        ori = out / sid / "render_output_ori_texture" / "rgb"
        names = sorted(p.name for p in ori.iterdir())
        assert names == ["0_front.png", "1_back.png", "2_left.png", "3_right.png"]
        for n, v in zip(names, VIEWS):
            assert (ori / n).read_bytes() == (pds / "samples" / sid / "views" / f"{v}.png").read_bytes()
            assert (ori / n).read_bytes() != (out / sid / "render_output" / "rgb" / n).read_bytes()
    info = json.loads((out / "reweaver_reference.json").read_text())
    assert info["source"]["paired"] == str(pds.resolve())
    code, text = export(ds, out, "--paired", pds)
    assert code == 0 and f"0 exported, {len(ids)} already current" in text
    # a changed paired view is part of the inputs: that sample alone is exported again
    sid = ids[0]
    png = pds / "samples" / sid / "views" / "left.png"
    Image.fromarray(np.zeros((56, 56, 3), np.uint8)).save(png)
    from gcdts.dataset.store import sha256_file
    Manifest(pds / "manifest.jsonl").append({"id": sid, "stage": "render", "status": "done",
                                             "garment_texture": "gcd", "files": {
                                                 f"views/{v}.png": sha256_file(pds / "samples" / sid / "views" / f"{v}.png")
                                                 for v in VIEWS}})
    code, text = export(ds, out, "--paired", pds)
    assert code == 0 and f"1 exported, {len(ids) - 1} already current" in text
    assert (out / sid / "render_output_ori_texture" / "rgb" / "2_left.png").read_bytes() == png.read_bytes()
    # defects, one per sample: other cameras, not in the paired dataset
    with open(pds / "samples" / ids[1] / "cameras.json", "a") as fh:
        fh.write("\n")
    shutil.rmtree(pds / "samples" / ids[2])
    code, text = export(ds, tmp_path / "rw2", "--paired", pds)
    assert code == 1
    fails = [ln for ln in text.splitlines() if ln.startswith("FAIL")]
    assert len(fails) == 2, text
    assert any(ids[1] in ln and "cameras.json differs" in ln for ln in fails)
    assert any(ids[2] in ln and "not rendered in the --paired dataset" in ln for ln in fails)
    # the same mode twice is refused per sample; the dataset itself is refused up front
    same = _paired_copy(tiny_dataset, tmp_path / "tileable_again", mode="tileable")
    code, text = export(ds, tmp_path / "rw3", "--paired", same)
    assert code == 1 and text.count("--paired needs the other mode") == len(ids)
    code, text = export(ds, tmp_path / "rw4", "--paired", ds)
    assert code == 2 and "names the dataset itself" in text


def test_names_roots_and_modes_are_checked(tiny_dataset, tmp_path):
    for bad in ["../x", "a/b", ".hidden", "a\nb", "train.txt", "reweaver_reference.json", ""]:
        with pytest.raises(GcdtsError):
            check_export_name(bad)
    check_export_name("rand_0AAY3NQH8J")
    assert export(tiny_dataset, tiny_dataset)[0] == 2                  # never into the dataset
    assert export(tiny_dataset, tiny_dataset / "samples" / "x")[0] == 2
    ds = tmp_path / "ds"
    shutil.copytree(tiny_dataset, ds)
    (ds / "stats.json").unlink()
    code, text = export(ds, tmp_path / "rw")
    assert code == 2 and "stats.json" in text
    # a folder of that name not written by the export is left alone
    shutil.copyfile(tiny_dataset / "stats.json", ds / "stats.json")
    sid = json.loads((ds / "splits.json").read_text())["train"][0]
    (tmp_path / "rw" / sid).mkdir(parents=True)
    code, text = export(ds, tmp_path / "rw")
    assert code == 1 and "not written by gcdts export" in text
    # view folders and names
    assert rr.texture_mode({}) == "tileable"
    assert rr.view_sets(ds, {"render": {"garment_texture": "gcd"}}) == [
        ("views", "render_output_ori_texture")]
    with pytest.raises(rr.ExportError):
        rr.texture_mode({"render": {"garment_texture": "psychedelic"}})
    many = [f"v{i}" for i in range(12)]
    assert sorted(rr.view_file_names(many)) == rr.view_file_names(many)


# -------------------------------------------------------------------------- Blender renders

@pytest.mark.blender
def test_blender_rendered_samples_export(gcd_sample_dirs, tmp_path):
    """`gcdts render` (Blender, 32²) → `gcdts annotate` → `gcdts export` on a real GCD sample."""
    garments = tmp_path / "garments"
    garments.mkdir()
    src = {d.name: d for d in gcd_sample_dirs}["rand_2CU0AIB2VI"]      # the lightest mesh
    (garments / src.name).symlink_to(src, target_is_directory=True)
    ds = tmp_path / "ds"
    code, text = run("render", "--garments", garments, "--out", ds, "--resolution", 32)
    assert code == 0, text
    code, text = run("annotate", ds)
    assert code == 0, text
    scene = json.loads((ds / "samples" / src.name / "scene.json").read_text())
    assert scene["render"]["engine"] == "CYCLES"
    rec = Manifest(ds / "manifest.jsonl").latest(stage="render")[src.name]
    assert "views/front.png" in rec["files"]          # the export checks the PNGs against these
    out = tmp_path / "rw"
    code, text = export(ds, out, "--split", "all")
    assert code == 0, text
    check_sample(ds, out, src.name)
    check_lists(ds, out, with_all=True)
    assert Image.open(out / src.name / "render_output" / "rgb" / "0_front.png").size == (32, 32)
    code, text = export(ds, out, "--split", "all")
    assert code == 0 and "0 exported, 1 already current" in text
