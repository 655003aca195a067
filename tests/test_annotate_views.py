"""Projection path: curves projected into rendered views with depth-tested visibility.

The renderer is built in parallel, so these tests make their own rendered samples following the
contract (docs/format.md) with :func:`gcdts.testing.fake_render.mock_render` (numpy rasterizer,
garment + body). Visibility is then checked against exact ray casting, not the rasterizer.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from gcdts.annotate import AnnotationParams, annotate, read_gcd_folder, read_rendered_sample
from gcdts.testing.fake_render import mock_render
from gcdts.annotate.store import read_annotation
from gcdts.cli import main
from gcdts.dataset import VIEWS, open_dataset, sha256_file
from gcdts.geometry.camera import pixel_index

SIZE = 200


def fake_render(gcd_folder: Path, root: Path, body_obj: Path | None = None,
                size: int = SIZE) -> Path:
    return mock_render(gcd_folder, root, body_obj, size=size)


def ray_occluded(eye: np.ndarray, points: np.ndarray, tri: np.ndarray, tol: float) -> np.ndarray:
    """Exact: does any triangle [F, 3, 3] cross the segment eye→point more than ``tol`` before
    the point (Möller–Trumbore)?"""
    out = np.zeros(len(points), bool)
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    for i, p in enumerate(points):
        d = p - eye
        length = np.linalg.norm(d)
        d = d / length
        h = np.cross(d, e2)
        a = np.einsum("ij,ij->i", e1, h)
        ok = np.abs(a) > 1e-12
        f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
        s = eye - tri[:, 0]
        u = f * np.einsum("ij,ij->i", s, h)
        q = np.cross(s, e1)
        v = f * (q @ d)
        t = f * np.einsum("ij,ij->i", e2, q)
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < length - tol)
        out[i] = hit.any()
    return out


@pytest.fixture(scope="module")
def rendered(gcd_sample_dirs, tmp_path_factory):
    """The real pants sample rand_2CU0AIB2VI with its body, rendered and annotated in place."""
    folder = next(d for d in gcd_sample_dirs if d.name == "rand_2CU0AIB2VI")
    root = tmp_path_factory.mktemp("rendered_ds")
    body = next(folder.glob("*.obj"))
    sample = fake_render(folder, root, body)
    res = CliRunner().invoke(main, ["annotate", str(root)])
    assert res.exit_code == 0, res.output
    return folder, root, sample


def test_projection_shapes_and_pixels(rendered):
    _, _, sample = rendered
    a, meta = read_annotation(sample)
    cams = json.loads((sample / "cameras.json").read_text())["views"]
    c = len(a["curve_points"])
    assert meta["views"] == list(VIEWS)
    assert a["curve_pixels"].shape == (4, c, 50, 2) and a["curve_pixels"].dtype == np.float32
    assert a["curve_visible"].shape == (4, c, 50) and a["curve_visible"].dtype == bool
    for i, cam in enumerate(cams):
        # back-projected through the inverse camera, pixel + depth give the curve points again
        K, R, t = (np.asarray(cam[k], float) for k in ("K", "R", "t"))
        uv = a["curve_pixels"][i].reshape(-1, 2).astype(np.float64)
        z = a["curve_depth"][i].reshape(-1).astype(np.float64)
        ray = np.linalg.solve(K, np.stack([uv[:, 0], uv[:, 1], np.ones(len(uv))]))
        world = ((ray * z).T - t) @ R
        assert np.abs(world - a["curve_points"].reshape(-1, 3)).max() < 1e-4


def test_visibility_agrees_with_ray_casting(rendered):
    """Exact ray casting (garment + body) is the truth; the depth-map test may only disagree
    within a pixel of a depth discontinuity (silhouettes and occlusion edges)."""
    folder, _, sample = rendered
    a, _ = read_annotation(sample)
    cams = json.loads((sample / "cameras.json").read_text())["views"]
    from gcdts.io.images import read_depth
    from gcdts.io import read_ply
    g = read_ply(sample / "garment.ply")
    b = read_ply(sample / "body.ply")
    tri = np.concatenate([g.vertices[g.faces], b.vertices[b.faces]])
    rng = np.random.default_rng(0)
    pts = a["curve_points"].reshape(-1, 3).astype(np.float64)
    agree = []
    for i, cam in enumerate(cams):
        R, t = np.asarray(cam["R"]), np.asarray(cam["t"])
        pick = rng.choice(len(pts), 80, replace=False)
        truth = ~ray_occluded(-R.T @ t, pts[pick], tri, tol=0.01)
        got = a["curve_visible"][i].reshape(-1)[pick]
        agree.append((truth == got).mean())
        depth = read_depth(sample / "views" / f"{cam['name']}_depth.exr")
        px = a["curve_pixels"][i].reshape(-1, 2)[pick]
        for m in np.flatnonzero(truth != got):
            c, r = (int(x) for x in pixel_index(px[m], depth.shape[1], depth.shape[0])[:2])
            win = depth[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2]
            assert not np.isfinite(win).all() or win.max() - win.min() > 0.05, (cam["name"], win)
        vis = a["curve_visible"][i]
        assert 0.1 < vis.mean() < 0.9, (cam["name"], vis.mean())   # some seen, some hidden
    assert min(agree) > 0.85 and np.mean(agree) > 0.9, agree


def test_visible_points_land_on_their_panels_in_the_index_maps(rendered):
    _, _, sample = rendered
    a, _ = read_annotation(sample)
    hits = total = 0
    for i, name in enumerate(VIEWS):
        index = np.asarray(Image.open(sample / "views" / f"{name}_panels.png")).astype(np.int64)
        pix = a["curve_pixels"][i]
        for j in range(len(pix)):
            panels = 2 + np.flatnonzero(a["adjacency"][:, j])
            vis = a["curve_visible"][i, j]
            cols, rows, _ = pixel_index(pix[j, vis], index.shape[1], index.shape[0])
            for r, c in zip(rows, cols):
                win = index[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2]
                hits += np.isin(win, panels).any()
                total += 1
    assert total > 500
    assert hits / total > 0.95, hits / total


def test_rendered_path_matches_the_gcd_path(rendered):
    folder, _, sample = rendered
    params = AnnotationParams(seed=5)
    a = annotate(read_rendered_sample(sample), params).arrays
    b = annotate(read_gcd_folder(folder), params).arrays
    assert np.abs(a["curve_points"] - b["curve_points"]).max() < 1e-6
    for key in ("edge_points", "adjacency", "edge_curve", "edge_reversed", "panel_loop_offsets"):
        assert np.array_equal(a[key], b[key]), key
    # same seed, same faces drawn (float32 mesh areas may move a rare point to a neighbour face)
    assert (a["patch_face"] == b["patch_face"]).mean() > 0.99


def test_rerun_skips_changed_inputs_reannotate_force_is_byte_identical(rendered, tmp_path):
    folder, _, _ = rendered
    root = tmp_path / "ds"
    sample = fake_render(folder, root, size=96)
    run = CliRunner()
    assert run.invoke(main, ["annotate", str(root)]).exit_code == 0
    sha = sha256_file(sample / "annotation.npz")
    res = run.invoke(main, ["annotate", str(root)])
    assert res.exit_code == 0 and "0 annotated, 1 already current" in res.output
    res = run.invoke(main, ["annotate", str(root), "--force"])
    assert res.exit_code == 0 and "1 annotated" in res.output
    assert sha256_file(sample / "annotation.npz") == sha
    cams = json.loads((sample / "cameras.json").read_text())
    cams["views"][0]["t"][0] += 0.05                   # a different camera: new projections
    (sample / "cameras.json").write_text(json.dumps(cams))
    res = run.invoke(main, ["annotate", str(root)])
    assert "1 annotated" in res.output
    assert sha256_file(sample / "annotation.npz") != sha
    recs = [json.loads(x) for x in (root / "manifest.jsonl").read_text().splitlines()]
    assert [r["status"] for r in recs if r.get("stage") == "annotate"] == ["done"] * 3


def test_a_broken_rendered_sample_fails_alone(rendered, gcd_sample_dirs, tmp_path):
    root = tmp_path / "ds"
    good = fake_render(gcd_sample_dirs[1], root, size=64)
    bad = fake_render(rendered[0], root, size=64)
    run = CliRunner()
    assert run.invoke(main, ["annotate", str(root)]).exit_code == 0
    before = (bad / "annotation.npz").read_bytes()
    # the depth map of one view goes missing: that sample fails, keeps its old annotation
    (bad / "views" / "left_depth.exr").unlink()
    (good / "annotation.json").unlink()                # and the good one needs redoing
    res = run.invoke(main, ["annotate", str(root)])
    assert res.exit_code == 1
    assert f"FAIL {bad.name}" in res.output and "left_depth.exr" in res.output
    assert "1 annotated" in res.output and (good / "annotation.json").is_file()
    assert (bad / "annotation.npz").read_bytes() == before
    last = open_dataset(root).manifest.latest("annotate")
    assert last[bad.name]["status"] == "failed" and last[good.name]["status"] == "done"


def test_show_draws_views(rendered, tmp_path):
    _, _, sample = rendered
    out = tmp_path / "show.png"
    res = CliRunner().invoke(main, ["show", str(sample), "--out", str(out)])
    assert res.exit_code == 0, res.output
    with Image.open(out) as im:
        assert im.size[0] > 1000 and im.size[1] > 1000
        px = np.asarray(im.convert("RGB"))
    assert px.std() > 10          # a picture, not a blank canvas
    # a rendered sample not annotated yet is annotated in memory, and stays unannotated
    fresh = fake_render(rendered[0], tmp_path / "ds", size=64)
    res = CliRunner().invoke(main, ["show", str(fresh), "--out", str(tmp_path / "b.png")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "b.png").is_file() and not (fresh / "annotation.npz").exists()


@pytest.mark.blender
def test_annotates_a_real_cycles_render(gcd_sample_dirs, tmp_path):
    """The contract end to end: `gcdts render` (Blender, tiny and noisy) then `gcdts annotate`
    in place; visible curve points land on their own panels in the renderer's index maps."""
    folder = next(d for d in gcd_sample_dirs if d.name == "rand_2CU0AIB2VI")
    garments = tmp_path / "garments"
    garments.mkdir()
    (garments / folder.name).symlink_to(folder)
    root = tmp_path / "ds"
    run = CliRunner()
    res = run.invoke(main, ["render", "--garments", str(garments), "--out", str(root),
                            "--resolution", "128", "--spp", "2"])
    assert res.exit_code == 0, res.output
    res = run.invoke(main, ["annotate", str(root)])
    assert res.exit_code == 0 and "1 annotated" in res.output, res.output
    sample = root / "samples" / folder.name
    a, meta = read_annotation(sample)
    assert meta["views"] == list(VIEWS) and meta["source"]["kind"] == "rendered"
    assert meta["source"]["garment_source"].endswith(folder.name)
    hits = total = 0
    for i, name in enumerate(VIEWS):
        index = np.asarray(Image.open(sample / "views" / f"{name}_panels.png")).astype(np.int64)
        pix, vis = a["curve_pixels"][i], a["curve_visible"][i]
        assert 0.1 < vis.mean() < 0.9
        for j in range(len(pix)):
            panels = 2 + np.flatnonzero(a["adjacency"][:, j])
            for c, r in zip(*pixel_index(pix[j, vis[j]], index.shape[1], index.shape[0])[:2]):
                hits += np.isin(index[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2], panels).any()
                total += 1
    assert total > 1000 and hits / total > 0.9, hits / total


def test_nan_in_a_depth_map_is_a_corrupt_view_not_background(rendered, gcd_sample_dirs, tmp_path):
    """+inf is background; a NaN depth pixel is no value at all: annotation refuses the sample
    (named file), it does not treat the pixel as far away."""
    from gcdts.annotate.views import read_views
    from gcdts.io.images import read_depth, write_depth
    sample = fake_render(rendered[0], tmp_path / "ds", size=64)
    path = sample / "views" / "back_depth.exr"
    depth = read_depth(path)
    depth[32, 32] = np.nan
    write_depth(path, depth)
    from gcdts.annotate import AnnotationError
    with pytest.raises(AnnotationError, match="1 NaN pixels") as e:
        read_views(sample)
    assert "back_depth.exr" in str(e.value)
    res = CliRunner().invoke(main, ["annotate", str(tmp_path / "ds")])
    assert res.exit_code == 1 and "NaN" in res.output
