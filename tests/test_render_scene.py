"""Pure-Python scene description: templates, camera maths, framing, jitter, seeds (no bpy)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcdts.geometry.camera import (PinholeCamera, Y_UP_TO_Z_UP, bbox_corners, direction,
                                 fit_distance, intrinsics, look_at)
from gcdts.render.config import RenderConfig
from gcdts.render.rig import sample_views
from gcdts.render.scene import describe_scene, fabric_uv, rng_for
from gcdts.render.subject import load_subject
from gcdts.render.template import (TemplateError, builtin_templates, find_template, kelvin_to_rgb,
                                   load_template, sample_lighting)


def _config(tmp_path, **kw) -> RenderConfig:
    return RenderConfig(resolution=kw.pop("resolution", 128),
                        lighting=kw.pop("lighting", [str(p) for p in builtin_templates("lighting")]),
                        camera_rig=str(find_template("camera", "camera")),
                        texture_cache=str(tmp_path / "cache"), fabric_size=64, **kw)


@pytest.fixture(scope="module")
def subject(gcd_sample_dirs):
    return load_subject(gcd_sample_dirs[2])


# ------------------------------------------------------------------------------------ templates

def test_builtin_templates_are_valid_and_complete():
    lighting = {load_template(p).name for p in builtin_templates("lighting")}
    assert lighting == {"studio", "softbox", "overcast", "sun_sky"}
    rig = load_template(find_template("camera", "camera"))
    assert rig.kind == "camera" and set(rig.data["views"]) == {"front", "back", "left", "right"}


@pytest.mark.parametrize("text, key", [
    ('kind = "lighting"\n[world]\nkind = "uniform"\ncolour = [1, 1, 1]\n', "world.colour"),
    ('kind = "lighting"\nbrightness = 2\n', "brightness"),
    ('kind = "lighting"\n[[light]]\nname = "k"\nkind = "area"\npower = 100\n', "light[0].power"),
    ('kind = "camera"\n[jitter]\nazimuth = [0, 1]\n', "jitter.azimuth"),
])
def test_unknown_keys_are_errors_naming_file_and_key(tmp_path, text, key):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(TemplateError) as exc:
        load_template(p)
    assert exc.value.location == key and "unknown key" in exc.value.message
    assert str(p) in str(exc.value)


@pytest.mark.parametrize("text, what", [
    ('kind = "lighting"\n[world]\nstrength = [2, 1]\n', "lo > hi"),
    ('kind = "lighting"\n[world]\nstrength = "bright"\n', "expected a number"),
    ('kind = "lighting"\n[[light]]\nkind = "area"\n', "missing required key 'name'"),
    ('kind = "lighting"\n[[light]]\nname = "a"\nkind = "laser"\n', "not one of"),
    ('kind = "cameras"\n', "'kind' must be"),
    ('kind = "lighting"\nworld = [1, 2\n', "invalid TOML"),
])
def test_malformed_templates_say_what_is_wrong(tmp_path, text, what):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(TemplateError, match=what):
        load_template(p)


def test_sampled_lighting_stays_in_the_template_ranges():
    t = load_template(find_template("studio", "lighting"))
    for seed in range(20):
        light = sample_lighting(t, np.random.default_rng(seed))
        lo, hi = t.data["world"]["strength"]
        assert lo <= light["world"]["strength"] <= hi
        for li, spec in zip(light["lights"], t.data["light"]):
            for key in ("power_w", "size_m", "distance_m", "elevation_deg", "temperature_k"):
                lo, hi = spec[key]
                assert lo <= li[key] <= hi, key
            rel = (li["azimuth_deg"] - light["rig_azimuth_deg"]) % 360
            lo, hi = spec["azimuth_deg"]
            assert any(lo - 1e-9 <= a <= hi + 1e-9 for a in (rel, rel - 360)), (rel, lo, hi)
        assert light["background"] == [1.0, 1.0, 1.0]


def test_black_body_colours_run_from_warm_to_cold():
    warm, day, cold = kelvin_to_rgb(2700), kelvin_to_rgb(6500), kelvin_to_rgb(12000)
    assert warm[0] == 1.0 and warm[2] < 0.3
    assert min(day) > 0.9
    assert cold[2] == 1.0 and cold[0] < 0.8


# ---------------------------------------------------------------------------------- camera maths

def test_look_at_is_a_rotation_and_sees_its_target():
    rng = np.random.default_rng(0)
    K = intrinsics(50.0, 36.0, 200, 200)
    for _ in range(20):
        eye, target = rng.normal(size=3) * 3, rng.normal(size=3) * 0.3
        R, t = look_at(eye, target)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)
        cam = PinholeCamera(K, R, t, 200, 200)
        assert np.allclose(cam.center, eye)
        uv, z = cam.project(target[None])
        assert np.allclose(uv, [[99.5, 99.5]]) and z[0] > 0      # principal point, in front
        up = cam.project((target + [0, 0.1, 0])[None])[0]
        assert up[0, 1] < 99.5                                     # world up is image up


def test_front_view_conventions():
    """Azimuth 0 looks at the front (+z side); the wearer's left (+x) is on the image right."""
    R, t = look_at(direction(0.0, 0.0) * 3.0, np.zeros(3))
    cam = PinholeCamera(intrinsics(50, 36, 100, 100), R, t, 100, 100)
    left_hand = cam.project(np.array([[0.3, 0.0, 0.0]]))[0][0]
    assert left_hand[0] > 49.5
    assert np.allclose(direction(90.0, 0.0), [1, 0, 0])            # left view: camera on +x


def test_blender_cam2world_matches_opencv_pose():
    R, t = look_at([1.0, 1.5, 3.0], [0.0, 1.0, 0.0])
    cam = PinholeCamera(intrinsics(40, 36, 64, 64), R, t, 64, 64)
    m = cam.cam2world_blender
    assert np.allclose(m[:3, 3], cam.center)
    # Blender camera looks down its −z; its +y is image up (= −OpenCV y).
    assert np.allclose(m[:3, :3] @ [0, 0, -1], R[2])
    assert np.allclose(m[:3, :3] @ [0, 1, 0], -R[1])
    assert np.allclose(Y_UP_TO_Z_UP @ [0, 1, 0], [0, 0, 1])        # y up becomes Blender z up


def test_fit_distance_frames_the_box_tightly():
    lo, hi = np.array([-0.7, 0.0, -0.2]), np.array([0.7, 1.75, 0.2])
    corners = bbox_corners(lo, hi)
    target = 0.5 * (lo + hi)
    K = intrinsics(50.0, 36.0, 256, 256)
    for az, el in [(0, 0), (30, 10), (90, -5), (200, 15)]:
        d = direction(az, el)
        dist = fit_distance(corners, target, d, K, 256, 256, margin=0.05)

        def inside(dd):
            R, t = look_at(target + dd * d, target)
            uv, z = PinholeCamera(K, R, t, 256, 256).project(corners)
            return np.all(np.abs(uv - 127.5) <= 0.95 * 128 + 1e-6) and np.all(z > 0)
        assert inside(dist) and not inside(dist * 0.98)


# --------------------------------------------------------------------------------- the rig

def test_views_are_jittered_within_ranges_and_frame_the_subject(subject):
    rig = load_template(find_template("camera", "camera"))
    j = rig.data["jitter"]
    pts = np.concatenate([subject.garment_vertices, subject.body_vertices])
    for seed in range(5):
        views = sample_views(rig, pts, 128, 128, np.random.default_rng(seed))
        assert len(views) == 4
        for (cam, jit), name in zip(views, ("front", "back", "left", "right")):
            nominal = rig.data["views"][name]
            daz = (jit["azimuth_deg"] - nominal + 180) % 360 - 180
            assert j["azimuth_deg"][0] <= daz <= j["azimuth_deg"][1]
            assert j["elevation_deg"][0] <= jit["elevation_deg"] <= j["elevation_deg"][1]
            assert j["focal_mm"][0] <= jit["focal_mm"] <= j["focal_mm"][1]
            assert j["distance_scale"][0] <= jit["distance_scale"] <= j["distance_scale"][1]
            assert np.all(np.abs(jit["look_at_offset"]) <= np.asarray(j["look_at_m"]) + 1e-12)
            uv, z = cam.project(pts)
            assert np.all(z > 0) and uv.min() >= 0 and uv.max() <= 127       # never cut off
            # ...and fills the frame along one axis (tight framing: margin 5%, distance × ≤1.12,
            # look-at jitter)
            span = (uv.max(axis=0) - uv.min(axis=0)).max()
            assert span > 0.75 * 128
            assert np.isclose(cam.K[0, 0], jit["focal_mm"] / jit["sensor_mm"] * 128)


# ------------------------------------------------------------------------------ scene and seeds

def test_same_seed_same_scene_other_seed_other_scene(tmp_path, subject):
    cfg = _config(tmp_path)
    a = describe_scene(subject, cfg, 0)
    b = describe_scene(subject, cfg, 0)
    c = describe_scene(subject, cfg, 1)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert a["views"][0]["jitter"] != c["views"][0]["jitter"]
    assert a["seeds"] != c["seeds"]
    json.dumps(a)                                             # plain JSON


def test_random_streams_are_independent(tmp_path, subject):
    """Changing the lighting templates changes the lighting, not the cameras or fabric."""
    a = describe_scene(subject, _config(tmp_path), 7)
    b = describe_scene(subject, _config(tmp_path, lighting=[str(find_template("studio", "lighting"))]), 7)
    assert a["views"] == b["views"]
    assert a["garment"]["fabric"] == b["garment"]["fabric"]
    assert b["lighting"]["template"] == "studio"


def test_scene_records_what_datasets_need(tmp_path, subject):
    s = describe_scene(subject, _config(tmp_path), 3)
    assert [v["name"] for v in s["views"]] == ["front", "back", "left", "right"]
    assert s["body"]["source"] == "gcd" and "GarmentCodeData" in s["body"]["licence"]
    assert s["body"]["appearance"]["kind"] == "skin_vertex"             # GCD bodies have no UVs
    f = s["garment"]["fabric"]
    assert f["source"] == "builtin" and f["tile_cm"] > 0 and 0 <= f["rotation_deg"] < 360
    assert s["render"]["resolution"] == [128, 128] and s["render"]["samples"] > 0
    assert s["index_map"] == {"background": 0, "body": 1, "panel_offset": 2}
    assert s["garment"]["panels"] == subject.panel_names


def test_a_broken_template_fails_only_the_samples_that_draw_it(tmp_path, subject):
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "lighting"\n[world]\nstrenght = 1\n')
    cfg = _config(tmp_path, lighting=[str(bad)])
    with pytest.raises(TemplateError) as exc:
        describe_scene(subject, cfg, 0)
    assert exc.value.location == "world.strenght" and str(bad) in str(exc.value)


def test_fabric_uv_is_in_physical_units():
    xy = np.array([[0.0, 0.0], [12.0, 0.0], [0.0, 12.0]])           # cm
    uv = fabric_uv(xy, tile_cm=12.0, rotation_deg=0.0, offset=[0.25, 0.5])
    assert np.allclose(uv, [[0.25, 0.5], [1.25, 0.5], [0.25, 1.5]])
    uv = fabric_uv(xy, tile_cm=6.0, rotation_deg=90.0, offset=[0, 0])
    assert np.allclose(uv[1], [0.0, 2.0]) and np.allclose(uv[2], [-2.0, 0.0])
    # distances in texture space = distances on the pattern / tile size, whatever the rotation
    uv = fabric_uv(xy, tile_cm=4.0, rotation_deg=33.0, offset=[0.1, 0.2])
    assert np.isclose(np.linalg.norm(uv[1] - uv[0]), 3.0)


def test_rng_streams_are_seeded_from_dataset_seed_id_and_purpose():
    a = rng_for(0, "x", "camera")[1]
    assert a == rng_for(0, "x", "camera")[1]
    assert len({a, rng_for(1, "x", "camera")[1], rng_for(0, "y", "camera")[1],
                rng_for(0, "x", "fabric")[1]}) == 4


def test_body_appearance_follows_the_uv_layout(tmp_path, subject, garmentcode_assets):
    """UV-less GCD bodies get per-vertex skin; SMPL-layout bodies a procedural map, or a user
    *_ALB map of their layout when one is given (never one of another layout)."""
    import dataclasses
    from gcdts.io import read_obj
    smpl = read_obj(garmentcode_assets / "bodies" / "f_smpl_average_A40.obj")
    on_smpl = dataclasses.replace(subject, body_vertices=smpl.vertices, body_faces=smpl.faces,
                                  body_uv=smpl.uv, body_face_uv=smpl.face_uv,
                                  body_meta={"source": "smpl", "licence": "CC BY 4.0"})
    s = describe_scene(on_smpl, _config(tmp_path), 0)
    assert s["body"]["uv_layout"] == "smpl" and s["materials"]["skin"]["kind"] == "skin_map"
    alb = str(tmp_path / "skin_f_01_ALB.png")
    s = describe_scene(on_smpl, _config(tmp_path, body_textures={"smpl": [alb]}), 0)
    assert s["materials"]["skin"] == {**s["materials"]["skin"], "kind": "user_map", "albedo": alb}
    s = describe_scene(on_smpl, _config(tmp_path, body_textures={"smplx": [alb]}), 0)
    assert s["materials"]["skin"]["kind"] == "skin_map"
    s = describe_scene(subject, _config(tmp_path, body_textures={"smpl": [alb]}), 0)
    assert s["materials"]["skin"]["kind"] == "skin_vertex"
