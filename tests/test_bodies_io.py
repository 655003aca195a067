"""Reading user bodies (GCD, SMPL; .obj and .ply; metres or cm) into GCD's body frame."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcdts.bodies import BodyMesh, read_body_mesh, write_body
from gcdts.bodies.mesh import facing_sign
from gcdts.errors import MeshError
from gcdts.gcd import read_body
from gcdts.io import read_obj, write_ply


def test_gcd_and_smpl_bodies(garmentcode_assets):
    b = read_body_mesh(garmentcode_assets / "bodies" / "mean_all.obj")
    assert b.source == "gcd" and b.uv is None and len(b.vertices) == 23752
    assert b.meta["frame_fixes"] == [] and b.vertices[:, 1].min() == 0.0
    s = read_body_mesh(garmentcode_assets / "bodies" / "f_smpl_average_A40.obj")
    assert s.source == "smpl" and s.uv is not None and s.face_uv.shape == s.faces.shape
    assert len(s.uv) == 7576


def test_body_below_floor_is_lifted_like_gcd(garmentcode_assets):
    """GCD's body-shape set stands at y = −1.6 cm; GCD (and gcdts.gcd.read_body) lifts it."""
    path = garmentcode_assets / "body_samples" / "garment-first-samples" / "meshes" / "00000_straight.obj"
    ours = read_body_mesh(path)
    theirs = read_body(path)                     # garment frame, cm
    assert np.allclose(ours.vertices_cm, theirs.vertices, atol=1e-6)
    assert ours.meta["frame_fixes"] and "shifted y" in ours.meta["frame_fixes"][0]


def test_ply_cm_and_backwards_body(tmp_path, garmentcode_assets):
    src = read_obj(garmentcode_assets / "bodies" / "f_smpl_average_A40.obj")
    v = src.vertices.copy() * 100.0               # cm
    v[:, [0, 2]] *= -1.0                          # facing −z
    assert facing_sign(v) < 0
    uv = np.zeros((len(v), 2))
    write_ply(tmp_path / "b.ply", v, src.faces, uv)
    b = read_body_mesh(tmp_path / "b.ply")
    assert b.uv is not None and b.face_uv.shape == b.faces.shape
    assert any("rotated 180" in f for f in b.meta["frame_fixes"])
    assert facing_sign(b.vertices) > 0
    assert np.allclose(b.vertices[:, [0, 2]], src.vertices[:, [0, 2]], atol=1e-5)
    assert b.measure()["height"] == pytest.approx(100 * np.ptp(src.vertices[:, 1]), abs=0.01)


def test_bad_bodies_are_rejected(tmp_path):
    (tmp_path / "x.stl").write_text("solid")
    with pytest.raises(MeshError):
        read_body_mesh(tmp_path / "x.stl")
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 0.01, 0]], float)       # 1 cm tall in "metres"
    write_ply(tmp_path / "flat.ply", v, np.array([[0, 1, 2]]))
    with pytest.raises(MeshError, match="tall"):
        read_body_mesh(tmp_path / "flat.ply")


def test_write_body_meta(tmp_path, garmentcode_assets):
    b = read_body_mesh(garmentcode_assets / "bodies" / "mean_all.obj")
    b = BodyMesh("mean_all", b.vertices, b.faces, source="gcd", licence="GCD", meta={"k": 1})
    path = write_body(tmp_path, b)
    meta = json.loads((tmp_path / "body_meta.json").read_text())
    assert meta["source"] == "gcd" and meta["licence"] == "GCD" and meta["k"] == 1
    assert np.allclose(read_obj(path).vertices, b.vertices, atol=1e-6)


def test_uvless_obj_read_by_trimesh_equals_the_loop(gcd_sample_dirs, tmp_path):
    """UV-less triangle OBJs (GCD's bodies) are parsed by trimesh (order kept); files with UVs
    or polygons by our loop. Both give the same arrays: the same body written with a UV line
    and without one reads back identically."""
    import gcdts.io.obj as obj
    path = next(gcd_sample_dirs[0].glob("*.obj"))
    fast = read_obj(path)
    text = path.read_text()
    assert "\nvt " not in text and fast.uv is None
    loop_file = tmp_path / "with_uv.obj"                  # one vt line sends it down the loop
    loop_file.write_text(text + "\nvt 0.5 0.5\n")
    slow = read_obj(loop_file)
    assert np.array_equal(fast.vertices, slow.vertices) and np.array_equal(fast.faces, slow.faces)
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(MeshError, match="bad.obj: malformed OBJ"):
        obj.read_obj(bad)
