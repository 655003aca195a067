"""Blender renders of real GCD samples at small resolution: every output file, cameras against
the rendered index map (silhouette IoU), depth, determinism, kill -9 and resume, bad inputs."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from gcdts.cli import main as cli
from gcdts.dataset.store import VIEWS, Manifest, sha256_file
from gcdts.gcd import find_body_mesh, read_body, read_sample
from gcdts.io import read_ply
from gcdts.geometry.camera import PinholeCamera

pytestmark = pytest.mark.blender

RES = 128
SMALL = ["rand_2CU0AIB2VI", "rand_0YN1FIW5GU", "rand_3MX8P0MTR6"]      # the three lightest meshes


def _garments(tmp: Path, dirs, names) -> Path:
    root = tmp / "garments"
    root.mkdir(parents=True, exist_ok=True)
    by_name = {d.name: d for d in dirs}
    for n in names:
        (root / n).symlink_to(by_name[n], target_is_directory=True)
    return root


def _render(args, cache) -> tuple[int, str]:
    r = CliRunner().invoke(cli, ["render", *map(str, args), "--texture-cache", str(cache)],
                           catch_exceptions=False)
    return r.exit_code, r.output


def read_exr(path: Path) -> tuple[np.ndarray, tuple]:
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    spec = inp.spec()
    px = inp.read_image(0, 0, 0, spec.nchannels, "float")
    names, fmt = tuple(spec.channelnames), str(spec.format)
    inp.close()
    return np.asarray(px).reshape(spec.height, spec.width, spec.nchannels), (names, fmt)


def decoded(sample_dir: Path) -> dict[str, np.ndarray]:
    out = {}
    for v in VIEWS:
        out[v] = np.asarray(Image.open(sample_dir / "views" / f"{v}.png"))
        out[v + "_panels"] = np.asarray(Image.open(sample_dir / "views" / f"{v}_panels.png"))
        out[v + "_depth"] = read_exr(sample_dir / "views" / f"{v}_depth.exr")[0]
    return out


def rasterize(cam: PinholeCamera, meshes) -> tuple[np.ndarray, np.ndarray]:
    """Reference z-buffer (:func:`gcdts.geometry.rasterize`, numpy, pixel centres) of triangle
    meshes [(vertices [N, 3] m, faces [F, 3], label per face [F])] → (label map [H, W], z-depth
    [H, W], +inf background)."""
    from gcdts.geometry import rasterize as zbuffer
    verts = np.concatenate([m[0] for m in meshes])
    offsets = np.cumsum([0] + [len(m[0]) for m in meshes[:-1]])
    faces = np.concatenate([m[1] + o for m, o in zip(meshes, offsets)])
    labels = np.concatenate([m[2] for m in meshes])
    depth, fid = zbuffer(verts, faces, cam.K, cam.R, cam.t, cam.width, cam.height)
    return np.where(fid >= 0, labels[np.maximum(fid, 0)], 0), depth


# --------------------------------------------------------------------------------- fixtures

@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("texcache")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, gcd_sample_dirs, cache):
    tmp = tmp_path_factory.mktemp("render_one")
    root = _garments(tmp, gcd_sample_dirs, SMALL[:1])
    out = tmp / "ds"
    code, text = _render(["--garments", root, "--out", out, "--resolution", RES, "--usd"], cache)
    assert code == 0, text
    return out, {d.name: d for d in gcd_sample_dirs}[SMALL[0]]


# ------------------------------------------------------------------------------ every output

def test_every_output_file_of_a_real_sample(rendered):
    out, src = rendered
    sid = src.name
    sd = out / "samples" / sid
    gs = read_sample(src)
    n_panels = len(gs.panel_names)
    for v in VIEWS:
        im = Image.open(sd / "views" / f"{v}.png")
        assert im.mode == "RGB" and im.size == (RES, RES)
        assert not [k for k in im.info if "time" in k.lower() or "date" in k.lower()], im.info
        idx = np.asarray(Image.open(sd / "views" / f"{v}_panels.png"))
        assert idx.dtype == np.uint16 and idx.shape == (RES, RES)
        labels = set(np.unique(idx).tolist())
        assert {0, 1} <= labels and labels - {0, 1} and max(labels) < 2 + n_panels
        assert idx[0, 0] == idx[0, -1] == idx[-1, 0] == idx[-1, -1] == 0
        depth, (names, fmt) = read_exr(sd / "views" / f"{v}_depth.exr")
        assert names == ("Z",) and fmt == "float" and depth.shape == (RES, RES, 1)
        d = depth[..., 0]
        assert np.all(np.isinf(d[idx == 0])) and np.all(np.isfinite(d[idx > 0]))
        assert d[idx > 0].min() > 0.5 and d[idx > 0].max() < 20
        rgb = np.asarray(im)
        from scipy.ndimage import binary_dilation
        far_bg = ~binary_dilation(idx > 0, iterations=2)        # away from anti-aliased edges
        assert (rgb[far_bg] == 255).all()                       # the white studio background
        assert rgb[idx >= 2].std() > 2                          # a textured, shaded garment

    cams = json.loads((sd / "cameras.json").read_text())
    assert [c["name"] for c in cams["views"]] == list(VIEWS)
    for c in cams["views"]:
        R, t, K = np.array(c["R"]), np.array(c["t"]), np.array(c["K"])
        assert R.shape == (3, 3) and t.shape == (3,) and K.shape == (3, 3)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-9) and c["width"] == c["height"] == RES
        m = np.array(c["cam2world_blender"])
        assert np.allclose(m[:3, 3], -R.T @ t) and np.allclose(m[:3, :3] @ [0, 0, -1], R[2])
        assert {"azimuth_deg", "elevation_deg", "focal_mm", "distance_m", "look_at"} <= set(c["jitter"])

    scene = json.loads((sd / "scene.json").read_text())
    assert scene["sample"] == sid and scene["garment"]["source"].endswith(sid)
    assert scene["lighting"]["template"] in {"studio", "softbox", "overcast", "sun_sky"}
    assert scene["body"]["licence"] and scene["body"]["source"] == "gcd"
    assert "timings" not in scene          # wall times vary: in the manifest, not in the sample

    g = read_ply(sd / "garment.ply")
    assert np.allclose(g.vertices, gs.sim_vertices / 100.0, atol=1e-6)
    assert np.array_equal(g.faces, gs.faces)
    assert np.array_equal(g.vertex_data["panel"], gs.vertex_panel)
    assert np.allclose(g.vertex_data["u"], gs.uv2d[:, 0] / 100.0)
    assert np.allclose(g.vertex_data["v"], gs.uv2d[:, 1] / 100.0)
    body_path, _ = find_body_mesh(src, gs.measurements)
    b = read_ply(sd / "body.ply")
    assert np.allclose(b.vertices, read_body(body_path).vertices / 100.0, atol=1e-6)
    spec = next(src.glob("*_specification.json"))
    assert (sd / "specification.json").read_bytes() == spec.read_bytes()

    from pxr import Usd, UsdGeom
    stage = Usd.Stage.Open(str(sd / "scene.usdc"))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    garment = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Garment"))
    pv = UsdGeom.PrimvarsAPI(garment.GetPrim())
    assert np.array_equal(np.asarray(pv.GetPrimvar("panel").Get()), gs.vertex_panel)
    assert np.allclose(np.asarray(pv.GetPrimvar("pattern_uv").Get()), gs.uv2d / 100.0, atol=1e-6)
    assert len(garment.GetPointsAttr().Get()) == len(gs.sim_vertices)
    cams_usd = [p for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]
    assert sorted(p.GetName() for p in cams_usd) == sorted(VIEWS)

    info = json.loads((out / "dataset.json").read_text())
    assert info["config"]["render"]["settings"]["resolution"] == RES
    rec = Manifest(out / "manifest.jsonl").latest(stage="render")[sid]
    assert rec["status"] == "done" and rec["source"].endswith(sid)
    assert set(rec["timings"]["rgb_per_view"]) == set(VIEWS)
    files = sorted(str(p.relative_to(sd)) for p in sd.rglob("*") if p.is_file())
    assert sorted(rec["files"]) == files
    assert all(sha256_file(sd / f) == h for f, h in rec["files"].items())
    splits = json.loads((out / "splits.json").read_text())
    assert sum(sid in ids for ids in splits.values()) == 1
    stats = json.loads((out / "stats.json").read_text())
    assert stats["n_samples"] == 1 and len(stats["mean"]) == 3 and all(0 < s < 0.5 for s in stats["std"])


def test_cameras_reproduce_the_rendered_index_map(rendered):
    """Project the garment and body faces with cameras.json (z-buffer at pixel centres) and
    compare with the rendered index map: the garment silhouette IoU must be ≥ 0.98."""
    out, src = rendered
    sd = out / "samples" / src.name
    g, b = read_ply(sd / "garment.ply"), read_ply(sd / "body.ply")
    meshes = [(g.vertices, g.faces, 2 + g.vertex_data["panel"][g.faces[:, 0]].astype(np.int64)),
              (b.vertices, b.faces, np.ones(len(b.faces), np.int64))]
    for c in json.loads((sd / "cameras.json").read_text())["views"]:
        cam = PinholeCamera.from_dict(c)
        pred, zbuf = rasterize(cam, meshes)
        got = np.asarray(Image.open(sd / "views" / f"{c['name']}_panels.png")).astype(np.int64)
        a, r = pred >= 2, got >= 2
        iou = (a & r).sum() / (a | r).sum()
        assert iou >= 0.98, (c["name"], iou)
        fg = (pred > 0) | (got > 0)
        assert (pred[fg] == got[fg]).mean() >= 0.97, c["name"]       # panels and body too
        depth = read_exr(sd / "views" / f"{c['name']}_depth.exr")[0][..., 0]
        same = (pred == got) & (got > 0)
        assert np.median(np.abs(depth[same] - zbuf[same])) < 1e-3, c["name"]


# ------------------------------------------------------------------ determinism, kill, resume

def _run_cli_process(args, cache, **kw):
    return subprocess.Popen([sys.executable, "-c", "from gcdts.cli import main; main()", "render",
                             *map(str, args), "--texture-cache", str(cache)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True, **kw)


def test_kill_minus_9_then_rerun_finishes_with_nothing_corrupt(tmp_path, gcd_sample_dirs, cache, rendered):
    root = _garments(tmp_path, gcd_sample_dirs, SMALL)
    out = tmp_path / "ds"
    args = ["--garments", root, "--out", out, "--resolution", RES]
    proc = _run_cli_process(args, cache)
    t0 = time.monotonic()
    samples = out / "samples"
    while time.monotonic() - t0 < 240:
        if samples.is_dir() and any(samples.iterdir()):
            break
        if proc.poll() is not None:
            pytest.fail("render finished before it could be killed: " + proc.stdout.read().decode())
        time.sleep(0.05)
    time.sleep(0.5)                                      # well into the next sample
    os.killpg(proc.pid, signal.SIGKILL)                  # the CLI and its worker, like kill -9
    proc.wait()
    done_at_kill = sorted(p.name for p in samples.iterdir())
    assert 1 <= len(done_at_kill) < len(SMALL)
    staged = list((out / ".staging").iterdir()) if (out / ".staging").is_dir() else []

    rerun = _run_cli_process(args, cache)
    log, _ = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, log.decode()
    assert f"{len(done_at_kill)} done already" in log.decode()
    assert sorted(p.name for p in samples.iterdir()) == sorted(SMALL)
    assert not (out / ".staging").exists() or not any((out / ".staging").iterdir()), staged
    latest = Manifest(out / "manifest.jsonl").latest(stage="render")
    for sid in SMALL:
        sd = samples / sid
        assert latest[sid]["status"] == "done"
        assert all(sha256_file(sd / f) == h for f, h in latest[sid]["files"].items())
        for name, arr in decoded(sd).items():
            assert arr.size > 0, name
    # Same seed and settings in another process and run: pixel-identical to the first dataset.
    ref = decoded(rendered[0] / "samples" / SMALL[0])
    again = decoded(samples / SMALL[0])
    for name in ref:
        assert np.array_equal(ref[name], again[name]), name
    # ... and byte-identical: no file carries a time (no PNG text chunks, no EXR date header,
    # timings in the manifest), so the manifest's hashes agree. scene.json names the garment's
    # folder, which differs between the two runs; the first also wrote USD.
    ref_files = Manifest(rendered[0] / "manifest.jsonl").latest(stage="render")[SMALL[0]]["files"]
    again_files = latest[SMALL[0]]["files"]
    same = [f for f in again_files if f.startswith("views/") or f in ("cameras.json", "garment.ply", "body.ply")]
    assert len(same) >= 3 * len(VIEWS) + 3, sorted(again_files)
    assert {f: again_files[f] for f in same} == {f: ref_files[f] for f in same}


def test_rerun_skips_finished_samples_and_refuses_other_settings(rendered, cache):
    out, src = rendered
    garments = out.parent / "garments"
    before = (out / "manifest.jsonl").read_bytes()
    code, text = _render(["--garments", garments, "--out", out, "--resolution", RES, "--usd"], cache)
    assert code == 0 and "0 to render, 1 done already" in text
    assert (out / "manifest.jsonl").read_bytes() == before
    code, text = _render(["--garments", garments, "--out", out, "--resolution", RES + 32], cache)
    assert code != 0 and "other settings" in text and "resolution" in text


# ------------------------------------------------------------------------------------ bad input

def _copy_sample(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    for f in dst.iterdir():                               # files keep the source's stem
        if f.name.startswith(src.name):
            f.rename(dst / f.name.replace(src.name, dst.name))
    return dst


def test_bad_inputs_fail_alone_with_clear_reasons(tmp_path, gcd_sample_dirs, cache, garmentcode_assets):
    by = {d.name: d for d in gcd_sample_dirs}
    root = tmp_path / "garments"
    root.mkdir()
    # A good sample on an SMPL body with UVs: exercises the procedural skin map path.
    good = _copy_sample(by[SMALL[0]], root / "good_smpl")
    for obj in good.glob("*.obj"):
        obj.unlink()
    shutil.copy(garmentcode_assets / "bodies" / "f_smpl_average_A40.obj", good / "f_smpl_average_A40.obj")
    meas = good / "good_smpl_body_measurements.yaml"
    meas.write_text(meas.read_text().replace("body_sample: 01258_apart", "body_sample: f_smpl_average_A40"))
    (good / "body_meta.json").write_text(json.dumps({"source": "smpl", "licence": "CC BY 4.0", "sex": "female"}))
    corrupt = _copy_sample(by[SMALL[0]], root / "corrupt_ply")
    sim = corrupt / "corrupt_ply_sim.ply"
    sim.write_bytes(sim.read_bytes()[:5000])
    nobody = _copy_sample(by[SMALL[0]], root / "no_body")
    for obj in nobody.glob("*.obj"):
        obj.unlink()
    flat = _copy_sample(by[SMALL[0]], root / "zero_area")
    from gcdts.io import write_ply
    ply = read_ply(flat / "zero_area_sim.ply")
    gs = read_sample(by[SMALL[0]])
    v = ply.vertices.copy()
    v[gs.vertex_panel == 0] = v[gs.vertex_panel == 0][0]      # collapse panel 0 to a point
    write_ply(flat / "zero_area_sim.ply", v.astype(np.float32), ply.faces, ply.uv)
    undraped = _copy_sample(by[SMALL[0]], root / "undraped")
    (undraped / "undraped_sim.ply").unlink()
    out = tmp_path / "ds"
    code, text = _render(["--garments", root, "--out", out, "--resolution", 64, "--lighting", "studio"], cache)
    assert code == 1, text
    latest = Manifest(out / "manifest.jsonl").latest(stage="render")
    assert latest["good_smpl"]["status"] == "done", latest["good_smpl"]
    assert latest["good_smpl"]["body"] == {"source": "smpl", "licence": "CC BY 4.0", "appearance": "skin_map"}
    expect = {"corrupt_ply": ("MeshError", "truncated"), "no_body": ("SampleError", "not found"),
              "zero_area": ("SampleError", "zero area"), "undraped": ("SampleError", "not draped")}
    for sid, (etype, words) in expect.items():
        rec = latest[sid]
        assert rec["status"] == "failed" and rec["error"]["type"] == etype, rec
        assert words in rec["error"]["message"], rec
        assert f"FAIL {sid}" in text
    assert sorted(p.name for p in (out / "samples").iterdir()) == ["good_smpl"]
    scene = json.loads((out / "samples" / "good_smpl" / "scene.json").read_text())
    assert scene["body"]["uv_layout"] == "smpl" and scene["body"]["appearance"]["skin"]["sex"] == "female"

    # A rerun skips both the done and the failed samples; --retry-failed retries the failed ones.
    code, text = _render(["--garments", root, "--out", out, "--resolution", 64, "--lighting", "studio"], cache)
    assert code == 1 and "0 to render" in text and "4 failed before" in text
    shutil.rmtree(undraped)
    _copy_sample(by[SMALL[0]], root / "undraped")
    code, text = _render(["--garments", root, "--out", out, "--resolution", 64, "--lighting", "studio",
                          "--retry-failed", "--only", "undraped"], cache)
    assert code == 0 and "rendered 1, failed 0" in text        # the exit status covers --only's ids
    assert Manifest(out / "manifest.jsonl").latest(stage="render")["undraped"]["status"] == "done"


def test_unreadable_textures_and_templates_are_clear_errors(tmp_path, gcd_sample_dirs, cache):
    root = _garments(tmp_path, gcd_sample_dirs, SMALL[:2])
    tex = tmp_path / "textures"
    tex.mkdir()
    good = tmp_path / "x.png"
    Image.fromarray(np.zeros((32, 32, 3), np.uint8)).save(good)
    (tex / "broken_Color.png").write_bytes(good.read_bytes()[:60])
    code, text = _render(["--garments", root, "--out", tmp_path / "ds", "--resolution", 64,
                          "--no-builtin-fabrics", "--textures", tex], cache)
    assert code == 1 and text.count("FAIL ") == 2 and "TextureError" in text and "broken_Color.png" in text
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "lighting"\n[world]\ncolour = [1, 1, 1]\n')
    code, text = _render(["--garments", root, "--out", tmp_path / "ds2", "--resolution", 64,
                          "--lighting", bad], cache)
    assert code != 0 and "unknown key 'colour'" in text and str(bad) in text


@pytest.mark.slow
def test_worker_memory_stays_flat_over_50_samples(tmp_path, gcd_sample_dirs, cache):
    root = tmp_path / "garments"
    root.mkdir()
    for i in range(50):
        (root / f"s{i:02d}").symlink_to(gcd_sample_dirs[i % 5], target_is_directory=True)
    # Folder names differ from the file stems: read_sample finds the spec by its only match.
    out = tmp_path / "ds"
    code, text = _render(["--garments", root, "--out", out, "--resolution", 64,
                          "--items-per-worker", 1000, "--max-worker-mb", 100000], cache)
    assert code == 0, text
    recs = [r for r in Manifest(out / "manifest.jsonl").records() if r.get("status") == "done"]
    assert len({r["worker"]["pid"] for r in recs}) == 1
    rss = [r["worker"]["rss_mb"] for r in sorted(recs, key=lambda r: r["time"])]
    growth = max(rss[10:]) - rss[9]
    print(f"RSS after 10 samples {rss[9]:.0f} MB, max after {max(rss[10:]):.0f} MB, growth {growth:.1f} MB")
    assert growth < 50, rss
