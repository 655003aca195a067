"""``gcdts render --garment-texture gcd`` with Blender on a real GCD sample: the texture's panel
colours land where the index map says each panel is, its outlines land on the index map's panel
boundaries, a garment without ``_texture.png`` gets a generated one (in the sample, never in the
input folder), and switching the mode re-renders the sample with the same cameras."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image
from scipy import ndimage

from gcdts.cli import main as cli
from gcdts.dataset.store import VIEWS, Manifest
from gcdts.gcd import read_sample
from gcdts.io.images import read_index, read_rgb
from gcdts.textures import gcd_style

pytestmark = pytest.mark.blender

SAMPLE = "rand_0YN1FIW5GU"          # pants + waistband: six panels, a light mesh
RES = 384
# Even white light from every direction and no lamps: a panel's rendered colour is its albedo
# (up to sheen and shading), so it can be compared with the texture's fill colour.
WHITE_DOME = 'kind = "lighting"\nname = "white_dome"\n[world]\nkind = "uniform"\n' \
             'color = [1.0, 1.0, 1.0]\nstrength = 1.0\n'


def _render(garments: Path, out: Path, tmp: Path, *extra) -> tuple[int, str]:
    light = tmp / "white_dome.toml"
    light.write_text(WHITE_DOME)
    r = CliRunner().invoke(cli, ["render", "--garments", str(garments), "--out", str(out),
                                 "--lighting", str(light), "--texture-cache", str(tmp / "cache"),
                                 *map(str, extra)], catch_exceptions=False)
    return r.exit_code, r.output


def _root(tmp: Path, name: str, src: Path, texture=None, drop_texture=False) -> Path:
    """A garments folder holding ``src`` (a symlink), or a copy of it whose ``_texture.png`` is
    replaced by ``texture`` (RGBA array) or removed."""
    root = tmp / name
    root.mkdir()
    if texture is None and not drop_texture:
        (root / src.name).symlink_to(src, target_is_directory=True)
        return root
    dst = root / src.name
    shutil.copytree(src, dst)
    tex = dst / f"{src.name}_texture.png"
    tex.chmod(0o644)
    tex.unlink()
    if texture is not None:
        Image.fromarray(texture).save(tex)
    return root


@pytest.fixture(scope="module")
def renders(tmp_path_factory, gcd_sample_dirs):
    """The sample rendered with its own texture (gcd), with a copy of that texture whose panel
    fills are all one grey (outlines kept: gcd, outlines only), and with tileable fabrics."""
    tmp = tmp_path_factory.mktemp("gcd_texture")
    src = {d.name: d for d in gcd_sample_dirs}[SAMPLE]
    tex = np.asarray(Image.open(src / f"{SAMPLE}_texture.png")).copy()
    fill = tex[..., 3] == gcd_style.FILL_ALPHA
    uniform = tex.copy()
    uniform[fill, :3] = 190
    out = {}
    for name, root, mode in (("gcd", _root(tmp, "g_own", src), "gcd"),
                             ("outlines", _root(tmp, "g_uniform", src, texture=uniform), "gcd"),
                             ("tileable", _root(tmp, "g_tile", src), "tileable")):
        ds = tmp / f"ds_{name}"
        code, text = _render(root, ds, tmp, "--resolution", RES, "--garment-texture", mode)
        assert code == 0, text
        out[name] = ds / "samples" / SAMPLE
    return src, tex, out


def _fill_colours(src: Path, tex: np.ndarray) -> list[np.ndarray]:
    """Each panel's fill colour in the texture: the colour at its UV island's vertices."""
    gs = read_sample(src)
    H, W = tex.shape[:2]
    cols = []
    for k in range(len(gs.panel_names)):
        px = gcd_style.to_pixels(gs.uv[gs.vertex_panel == k], W, H).astype(int)
        c = tex[np.clip(px[:, 1], 0, H - 1), np.clip(px[:, 0], 0, W - 1)]
        c = c[c[:, 3] == gcd_style.FILL_ALPHA, :3]
        cols.append(np.median(c, axis=0))
    return cols


def test_panels_show_the_textures_fill_colours(renders):
    src, tex, out = renders
    fills = _fill_colours(src, tex)
    assert len({tuple(f) for f in fills}) >= 4                      # distinct colours to tell apart
    checked = 0
    for v in VIEWS:
        rgb = read_rgb(out["gcd"] / "views" / f"{v}.png").astype(float)
        lab = read_index(out["gcd"] / "views" / f"{v}_panels.png")
        for k, f in enumerate(fills):
            m = ndimage.binary_erosion(lab == 2 + k, iterations=2)   # away from the outlines
            if m.sum() < 40:
                continue
            med = np.median(rgb[m], axis=0)
            assert np.abs(med - f).max() <= 30, (v, k, med, f)
            # … and no other panel's fill is closer
            d = [np.linalg.norm(med - g) for g in fills]
            assert np.argmin(d) == k or np.allclose(fills[int(np.argmin(d))], f), (v, k, med)
            checked += 1
    assert checked >= 10


def _seam_profile(sample: Path, view: str):
    """Luminance relative to the panel's interior median: (on garment–garment seams of the index
    map, 3–6 px from every label boundary)."""
    rgb = read_rgb(sample / "views" / f"{view}.png").astype(float)
    lab = read_index(sample / "views" / f"{view}_panels.png")
    lum = rgb @ np.array([0.2126, 0.7152, 0.0722])
    garment = lab >= 2
    seam = np.zeros_like(garment)
    edge = np.zeros_like(garment)
    for ax in (0, 1):
        a, b = (lab[1:], lab[:-1]) if ax == 0 else (lab[:, 1:], lab[:, :-1])
        e = a != b
        s = e & (a >= 2) & (b >= 2)
        for m, arr in ((s, seam), (e, edge)):
            if ax == 0:
                arr[1:] |= m
                arr[:-1] |= m
            else:
                arr[:, 1:] |= m
                arr[:, :-1] |= m
    dist = ndimage.distance_transform_edt(~edge)
    rel = np.full(lab.shape, np.nan)
    for k in np.unique(lab[garment]):
        inner = (lab == k) & (dist > 3)
        if inner.sum() >= 20:
            rel[lab == k] = lum[lab == k] / np.median(lum[inner])
    ok = np.isfinite(rel)
    return rel[seam & ok], rel[garment & ok & (dist > 3) & (dist <= 6)]


def test_outlines_land_on_the_index_maps_panel_boundaries(renders):
    """With every panel filled in one grey, what is left of the texture is its outlines: seam
    pixels of the index map are dark, pixels a few px inside the panels are not, and the same
    garment with tileable fabrics (no outlines) has no dark seams."""
    _, _, out = renders
    n = 0
    for v in VIEWS:
        on, near = _seam_profile(out["outlines"], v)
        t_on, _ = _seam_profile(out["tileable"], v)
        if len(on) < 60:
            continue
        n += 1
        assert np.median(on) < 0.92 and np.percentile(on, 25) < 0.85, (v, np.median(on))
        assert np.median(near) > 0.97, (v, np.median(near))
        assert np.median(t_on) > 0.96, (v, np.median(t_on))
    assert n >= 3


def test_generated_texture_and_switching_the_mode(tmp_path, gcd_sample_dirs):
    """A garment without ``_texture.png`` (as `gcdts synth`/`drape` write them) gets one drawn
    in GCD's style, written into the rendered sample; the input folder stays as it was. The mode
    is part of what a sample is made of: switching it re-renders (with --force-config), cameras
    unchanged."""
    src = {d.name: d for d in gcd_sample_dirs}[SAMPLE]
    root = _root(tmp_path, "g", src, drop_texture=True)
    before = sorted(p.name for p in (root / SAMPLE).iterdir())
    ds = tmp_path / "ds"
    code, text = _render(root, ds, tmp_path, "--resolution", 96)
    assert code == 0, text
    sample = ds / "samples" / SAMPLE
    cams = (sample / "cameras.json").read_bytes()
    tile_front = (sample / "views" / "front.png").read_bytes()
    assert not (sample / "garment_texture.png").exists()
    code, text = _render(root, ds, tmp_path, "--resolution", 96, "--garment-texture", "gcd")
    assert code != 0 and "garment_texture" in text and "other settings" in text
    code, text = _render(root, ds, tmp_path, "--resolution", 96, "--garment-texture", "gcd",
                         "--force-config")
    assert code == 0 and "1 of them rendered before in another garment texture mode" in text, text
    scene = json.loads((sample / "scene.json").read_text())
    assert scene["render"]["garment_texture"] == "gcd"
    t = scene["garment"]["texture"]
    assert t["source"] == "generated" and t["file"] == "garment_texture.png"
    assert (sample / "cameras.json").read_bytes() == cams
    assert (sample / "views" / "front.png").read_bytes() != tile_front
    # the generated texture: what gcd_style draws from the mesh with the recorded colours
    gs = read_sample(root / SAMPLE)
    want, info = gcd_style.make_texture(gs.uv, gs.faces, gs.vertex_panel, len(gs.panel_names),
                                        gs.uv_scale, t["panel_colours"])
    got = np.asarray(Image.open(sample / "garment_texture.png"))
    assert np.array_equal(got, want) and t["size"] == info["size"]
    assert sorted(p.name for p in (root / SAMPLE).iterdir()) == before   # input untouched
    latest = Manifest(ds / "manifest.jsonl").latest(stage="render")[SAMPLE]
    assert latest["garment_texture"] == "gcd" and "garment_texture.png" in latest["files"]
    # the panels show the generated fills
    rgb = read_rgb(sample / "views" / "front.png").astype(float)
    lab = read_index(sample / "views" / "front_panels.png")
    for k, col in enumerate(t["panel_colours"]):
        m = ndimage.binary_erosion(lab == 2 + k, iterations=1)
        if m.sum() >= 30:
            assert np.abs(np.median(rgb[m], axis=0) - col).max() <= 35, (k, col)
