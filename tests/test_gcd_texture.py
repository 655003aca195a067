"""The ``gcd`` garment texture mode without Blender: GCD-style textures drawn from a mesh's UVs
(checked against GCD's own textures and, for built-in garments, against the UV islands), the
scene description and the render plan of the mode, and the defects each check catches."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from gcdts.gcd import read_sample
from gcdts.render.config import RenderConfig
from gcdts.render.scene import GARMENT_TEXTURE_FILE, describe_scene
from gcdts.render.subject import load_subject
from gcdts.render.template import builtin_templates, find_template
from gcdts.textures import gcd_style
from gcdts.textures.library import TextureError


def _classes(rgba: np.ndarray) -> np.ndarray:
    """0 background (transparent), 1 fill, 2 outline (opaque and dark)."""
    outline = (rgba[..., 3] > 200) & (rgba[..., :3].max(axis=-1) < 40)
    return np.where(rgba[..., 3] == 0, 0, np.where(outline, 2, 1))


def _texture_of(gs) -> np.ndarray:
    n = len(gs.panel_names)
    img, _ = gcd_style.make_texture(gs.uv, gs.faces, gs.vertex_panel, n, gs.uv_scale,
                                    gcd_style.panel_colours(np.random.default_rng(0), n))
    return img


def _config(tmp_path, **kw) -> RenderConfig:
    return RenderConfig(resolution=64, lighting=[str(p) for p in builtin_templates("lighting")],
                        camera_rig=str(find_template("camera", "camera")),
                        texture_cache=str(tmp_path / "cache"), fabric_size=64, **kw)


# --------------------------------------------------------------------------- GCD's own textures

def test_drawn_texture_reproduces_gcds_own_layout(gcd_sample_dirs):
    """Drawn from a GCD sample's PLY UVs, our texture puts background, fill and outline where
    GCD's own ``_texture.png`` has them (x = s·W, y = (1 − t)·H; 5 px outlines)."""
    for d in gcd_sample_dirs:
        gs = read_sample(d)
        theirs = np.asarray(Image.open(d / f"{d.name}_texture.png"))
        ours = _texture_of(gs)
        assert abs(ours.shape[1] - theirs.shape[1]) <= 2 and abs(ours.shape[0] - theirs.shape[0]) <= 2
        ours = np.asarray(Image.fromarray(ours).resize(theirs.shape[1::-1], Image.NEAREST))
        a, b = _classes(theirs), _classes(ours)
        agree = [((a == c) & (b == c)).sum() / (a == c).sum() for c in range(3)]
        assert agree[0] > 0.995 and agree[1] > 0.97 and agree[2] > 0.85, (d.name, agree)
        # GCD's fill: one colour per panel at alpha 166, outline opaque black
        fill = theirs[a == 1]
        assert np.median(fill[:, 3]) == gcd_style.FILL_ALPHA
        gcd_style.check_layout(theirs.shape[1::-1], gs.uv_scale)       # its own layout passes
    # the comparison catches a wrong layout: t not flipped to image rows
    flipped = gs.uv.copy()
    flipped[:, 1] = 1.0 - flipped[:, 1]
    n = len(gs.panel_names)
    bad, _ = gcd_style.make_texture(flipped, gs.faces, gs.vertex_panel, n, gs.uv_scale,
                                    gcd_style.panel_colours(np.random.default_rng(0), n))
    b = _classes(np.asarray(Image.fromarray(bad).resize(theirs.shape[1::-1], Image.NEAREST)))
    assert ((a == 2) & (b == 2)).sum() / (a == 2).sum() < 0.5


def test_a_texture_of_another_layout_is_refused(gcd_sample_dirs, tmp_path):
    """A ``_texture.png`` whose aspect is not the mesh's UV layout's (resized, or another
    garment's) fails that sample with a TextureError naming the file and the sample."""
    from gcdts.render.job import _garment_texture
    src = gcd_sample_dirs[2]
    dst = tmp_path / src.name
    shutil.copytree(src, dst)
    tex = dst / f"{src.name}_texture.png"
    im = Image.open(tex)
    im.resize((im.size[0], im.size[0])).save(tex)                      # square: wrong aspect
    subject = load_subject(dst)
    scene = describe_scene(subject, _config(tmp_path, garment_texture="gcd"), 0)
    with pytest.raises(TextureError) as exc:
        _garment_texture(subject, scene, json.loads(json.dumps(scene)), tmp_path)
    assert exc.value.file == str(tex) and "not this garment's texture" in exc.value.message
    assert exc.value.sample == src.name and src.name in str(exc.value)
    tex.write_bytes(tex.read_bytes()[:2000])                            # truncated
    with pytest.raises(TextureError) as exc:
        _garment_texture(subject, scene, json.loads(json.dumps(scene)), tmp_path)
    assert exc.value.file == str(tex) and exc.value.sample == src.name


# --------------------------------------------------------------------------- built-in garments

@pytest.fixture(scope="module")
def builtin_sample(tmp_path_factory) -> Path:
    """A built-in garment (``gcdts synth``'s pattern and box mesh, written in GCD's format; not
    draped: the texture lives in UV space only)."""
    from gcdts.drape.boxmesh import build_box_mesh
    from gcdts.drape.writer import write_gcd_sample
    from gcdts.synth import sample_garment
    folder = tmp_path_factory.mktemp("builtin") / "synth_t"
    folder.mkdir()
    pattern, _ = sample_garment(5, name="synth_t")          # 15 panels: sleeves, cuffs, darts
    box = build_box_mesh(pattern, 1.0)
    write_gcd_sample(folder, "synth_t", box, box.vertices, body_id="none")
    return folder


def test_builtin_garment_texture_fills_its_islands_and_outlines_their_boundaries(builtin_sample):
    from matplotlib.tri import Triangulation
    from scipy.spatial import cKDTree
    gs = read_sample(builtin_sample)
    n = len(gs.panel_names)
    assert n >= 3
    colours = gcd_style.panel_colours(np.random.default_rng(1), n)
    img, info = gcd_style.make_texture(gs.uv, gs.faces, gs.vertex_panel, n, gs.uv_scale, colours)
    H, W = img.shape[:2]
    assert [W, H] == info["size"] and info["outline_px"] == 5
    assert abs(info["px_per_cm"] - gcd_style.PX_PER_CM) < 1e-9        # this garment fits at GCD's
    px = gcd_style.to_pixels(gs.uv, W, H)
    ys, xs = np.mgrid[0:H, 0:W]
    centres = np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], axis=1)
    cls = _classes(img).ravel()
    outline_px = centres[cls == 2]
    half = info["outline_px"] / 2.0
    all_bnd = []
    for k in range(n):
        # the island: the panel's own triangles in pixel space (independent of the drawing)
        fk = gs.faces[gs.vertex_panel[gs.faces[:, 0]] == k]
        tri = Triangulation(px[:, 0], px[:, 1], fk)
        inside = (tri.get_trifinder()(centres[:, 0], centres[:, 1]) >= 0)
        is_fill = np.all(img.reshape(-1, 4) == [*colours[k], gcd_style.FILL_ALPHA], axis=1)
        assert is_fill.sum() > 100
        # fill lies inside the island (a pixel's centre inside, or within the outline's reach)
        tol_inside = inside[is_fill].mean()
        assert tol_inside > 0.995, (k, tol_inside)
        # … and covers it: island pixels are this panel's fill or outline
        covered = (is_fill | (cls == 2))[inside].mean()
        assert covered > 0.99, (k, covered)
        # the outline follows the island's boundary: every boundary vertex has outline pixels on
        # it, and no outline pixel of this island lies farther than the half width (+ 1.5 px)
        edges = np.concatenate([fk[:, [0, 1]], fk[:, [1, 2]], fk[:, [2, 0]]])
        keys = {tuple(e) for e in edges.tolist()}
        bnd = np.array([e for e in edges.tolist() if (e[1], e[0]) not in keys])
        t = np.linspace(0, 1, 8)[:, None, None]
        bpts = (px[bnd[:, 0]][None] * (1 - t) + px[bnd[:, 1]][None] * t).reshape(-1, 2)
        all_bnd.append(bpts)
        d_out, _ = cKDTree(outline_px).query(bpts)
        assert d_out.max() < 1.5, (k, d_out.max())
        near = cKDTree(bpts).query(outline_px, distance_upper_bound=half + 1.5)[0]
        mine = cKDTree(px[np.unique(fk)]).query(outline_px)[0] < 3 * half
        assert np.isfinite(near[mine]).all()
    # every outline pixel is on some island's boundary: nothing is drawn elsewhere
    d = cKDTree(np.concatenate(all_bnd)).query(outline_px)[0]
    assert d.max() < half + 1.5, d.max()


def test_texture_inputs_that_are_not_a_layout_are_refused(builtin_sample):
    gs = read_sample(builtin_sample)
    n = len(gs.panel_names)
    cols = gcd_style.panel_colours(np.random.default_rng(0), n)
    with pytest.raises(TextureError, match="leave"):
        gcd_style.make_texture(gs.uv * 3.0, gs.faces, gs.vertex_panel, n, gs.uv_scale, cols)
    with pytest.raises(TextureError, match="colours"):
        gcd_style.make_texture(gs.uv, gs.faces, gs.vertex_panel, n, gs.uv_scale, cols[:1])
    with pytest.raises(TextureError, match="positive"):
        gcd_style.make_texture(gs.uv, gs.faces, gs.vertex_panel, n, [0.0, 10.0], cols)
    # a huge garment is drawn at fewer pixels per cm, never above MAX_SIDE
    W, H, ppc = gcd_style.texture_size([1000.0, 500.0])
    assert max(W, H) <= gcd_style.MAX_SIDE and ppc < gcd_style.PX_PER_CM


# --------------------------------------------------------------------------- scene and plan

def test_gcd_mode_changes_only_the_albedo(gcd_sample_dirs, builtin_sample, tmp_path):
    subject = load_subject(gcd_sample_dirs[2])
    tile = describe_scene(subject, _config(tmp_path), 0)
    gcd = describe_scene(subject, _config(tmp_path, garment_texture="gcd"), 0)
    assert tile["render"]["garment_texture"] == "tileable" and gcd["render"]["garment_texture"] == "gcd"
    assert gcd["garment"]["texture"]["source"] == "gcd"
    assert gcd["garment"]["texture"]["file"] == str(subject.texture_path)
    assert gcd["materials"]["fabric"]["albedo"] == str(subject.texture_path)
    assert gcd["materials"]["fabric"]["albedo_uv"] == "texture_uv"
    # same cameras, lights, body and fabric response: the comparison isolates the texture
    for key in ("views", "lighting", "body"):
        assert gcd[key] == tile[key], key
    for key in ("normal", "roughness", "sheen_weight", "normal_strength"):
        assert gcd["materials"]["fabric"][key] == tile["materials"]["fabric"][key]
    # a garment folder without _texture.png gets a generated one, written into the sample
    g = describe_scene(_with_body(builtin_sample, gcd_sample_dirs[2]),
                       _config(tmp_path, garment_texture="gcd"), 0)
    assert g["garment"]["texture"]["source"] == "generated"
    assert g["garment"]["texture"]["file"] == GARMENT_TEXTURE_FILE
    assert len(g["garment"]["texture"]["panel_colours"]) == len(g["garment"]["panels"])
    with pytest.raises(Exception, match="unknown garment texture"):
        _config(tmp_path, garment_texture="psychedelic")


def _with_body(folder: Path, body_from: Path):
    """The built-in test garment has no body of its own: lend it a GCD sample's mesh."""
    if not (folder / "none.obj").exists():
        shutil.copyfile(sorted(body_from.glob("*.obj"))[0], folder / "none.obj")
    return load_subject(folder)


def test_switching_the_mode_re_renders(gcd_sample_dirs, tmp_path):
    """The mode is part of what a rendered sample is made of: a sample rendered in the other
    mode is planned again (replacing it), one in the same mode is done; old datasets count as
    tileable and the config check names the setting."""
    from gcdts.dataset.store import Manifest, open_dataset
    from gcdts.render.batch import config_differences, config_record, plan_run
    from gcdts.testing.fake_render import fake_render
    root = tmp_path / "ds"
    ds = open_dataset(root, create=True)
    sid = gcd_sample_dirs[2].name
    sdir = fake_render(gcd_sample_dirs[2], root / "samples" / sid, size=32)
    from gcdts.render.batch import is_rendered
    assert is_rendered(sdir)
    Manifest(root / "manifest.jsonl").append({"id": sid, "stage": "render", "status": "done",
                                              "garment_texture": "tileable"})
    garments = gcd_sample_dirs[2].parent
    plan = plan_run(ds, [garments], only=[sid], garment_texture="tileable")
    assert plan.done == [sid] and not plan.todo
    plan = plan_run(ds, [garments], only=[sid], garment_texture="gcd")
    assert [s for s, _ in plan.todo] == [sid] and plan.restyle == [sid] and not plan.done
    # a failed re-render is skipped like any failure, retried with retry_failed
    Manifest(root / "manifest.jsonl").append({"id": sid, "stage": "render", "status": "failed",
                                              "error": {"type": "X", "message": "boom"}})
    plan = plan_run(ds, [garments], only=[sid], garment_texture="gcd")
    assert plan.failed_before == [sid] and not plan.todo
    assert plan_run(ds, [garments], only=[sid], garment_texture="gcd", retry_failed=True).restyle == [sid]
    # a line from before the option: tileable
    Manifest(root / "manifest.jsonl").append({"id": sid, "stage": "render", "status": "done"})
    assert plan_run(ds, [garments], only=[sid], garment_texture="gcd").restyle == [sid]
    assert plan_run(ds, [garments], only=[sid]).done == [sid]
    old = config_record(_config(tmp_path))
    del old["settings"]["garment_texture"]
    assert config_differences(old, config_record(_config(tmp_path))) == []
    assert config_differences(old, config_record(_config(tmp_path, garment_texture="gcd"))) == [
        "garment_texture"]
