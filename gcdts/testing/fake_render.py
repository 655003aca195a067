"""A mock renderer (no Blender): writes a rendered-sample folder in the dataset format from a
GCD-format garment, with flat-shaded colours from a numpy z-buffer.

For tests and benchmarks of what comes after rendering (annotation projections, QA) on machines
or in test runs without Cycles. Index maps and depth are exact for the geometry; the RGB is a
simple diffuse shading of one fabric colour with a stripe pattern in pattern space, so textures
continue across seams like the real renderer's.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from gcdts.dataset import VIEWS

CM = 0.01
AZIMUTH = {"front": 0.0, "back": 180.0, "left": 90.0, "right": -90.0}


def fake_cameras(lo: np.ndarray, hi: np.ndarray, size: int, yfov_deg: float = 30.0,
                 distance: float | None = None, azimuth_offset_deg: float = 0.0):
    """Four OpenCV cameras (integer pixel centres) looking at the centre of the box [lo, hi]
    (metres), from ``distance`` or far enough to frame the whole box, each turned by
    ``azimuth_offset_deg`` from its nominal azimuth."""
    from gcdts.geometry.camera import direction, intrinsics_from_fov, look_at
    center = (lo + hi) / 2.0
    radius = float(np.linalg.norm(hi - lo)) / 2.0
    dist = distance or 1.15 * radius / np.tan(np.radians(yfov_deg) / 2.0)
    K = intrinsics_from_fov(size, size, yfov_deg)
    cams = []
    for name in VIEWS:
        az = AZIMUTH[name] + azimuth_offset_deg
        R, t = look_at(center + dist * direction(az, 0.0), center)
        cams.append({"name": name, "K": K.tolist(), "R": R.tolist(), "t": t.tolist(),
                     "width": size, "height": size, "jitter": {"azimuth_deg": az,
                                                               "distance_m": dist}})
    return cams


def fake_render(garment_folder: str | Path, out_sample: str | Path, size: int = 96,
                colour=(0.55, 0.25, 0.2), body_obj: str | Path | None = None,
                yfov_deg: float = 30.0, distance: float | None = None,
                azimuth_offset_deg: float = 0.0) -> Path:
    """Write ``out_sample`` (a new folder) as a rendered sample of the GCD-format garment, on
    ``body_obj`` or the body the sample names (garment alone when neither exists); the four
    cameras turned by ``azimuth_offset_deg``."""
    from gcdts.gcd import find_body_mesh, read_body, read_sample
    from gcdts.geometry.raster import rasterize
    from gcdts.io import write_ply
    from gcdts.io.images import write_depth, write_index_png, write_png

    s = read_sample(garment_folder)
    out = Path(out_sample)
    (out / "views").mkdir(parents=True)
    gv = s.sim_vertices * CM
    body_path = Path(body_obj) if body_obj is not None else find_body_mesh(s.folder, s.measurements)[0]
    if body_path is not None:
        body = read_body(body_path)
        bv, bf = body.vertices * CM, body.faces
    else:
        bv, bf = np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    verts = np.concatenate([gv, bv])
    faces = np.concatenate([s.faces, bf + len(gv)])
    face_label = np.concatenate([2 + s.vertex_panel[s.faces[:, 0]], np.ones(len(bf), int)])
    tri = verts[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    # stripes in pattern space (cm): continuous across seams, like a tileable fabric
    uvf = np.concatenate([s.uv2d[s.faces].mean(axis=1), np.zeros((len(bf), 2))])
    stripe = np.where(np.sin(uvf[:, 0] * 0.8) > 0, 1.0, 0.8)
    base = np.where((face_label >= 2)[:, None], np.asarray(colour)[None] * stripe[:, None],
                    np.array([[0.8, 0.62, 0.5]]))
    lo, hi = (gv.min(axis=0), gv.max(axis=0)) if distance else (verts.min(axis=0), verts.max(axis=0))
    cams = fake_cameras(lo, hi, size, yfov_deg, distance, azimuth_offset_deg)
    for cam in cams:
        K, R, t = (np.asarray(cam[k]) for k in ("K", "R", "t"))
        depth, fid = rasterize(verts, faces, K, R, t, size, size)
        hit = fid >= 0
        labels = np.zeros((size, size), np.uint16)
        labels[hit] = face_label[fid[hit]]
        view_dir = R[2]
        shade = np.abs(normals @ view_dir)
        rgb = np.ones((size, size, 3))
        rgb[hit] = base[fid[hit]] * (0.35 + 0.65 * shade[fid[hit], None])
        write_png(out / "views" / f"{cam['name']}.png", (rgb * 255).round().astype(np.uint8))
        write_index_png(out / "views" / f"{cam['name']}_panels.png", labels)
        write_depth(out / "views" / f"{cam['name']}_depth.exr", depth)
    (out / "cameras.json").write_text(json.dumps({"views": cams}, indent=1))
    scene = {"garment": {"source": str(s.folder), "name": s.name},
             "body": {"source": "gcd", "name": body_path.stem if body_path else None},
             "fabric": {"id": "fake_stripes", "tile_cm": 7.85},
             "light": {"rig": "fake_flat"}, "renderer": "gcdts.testing.fake_render"}
    (out / "scene.json").write_text(json.dumps(scene, indent=1))
    write_ply(out / "garment.ply", gv.astype(np.float32), s.faces,
              extra={"panel": s.vertex_panel.astype(np.int32),
                     "u": (s.uv2d[:, 0] * CM).astype(np.float32),
                     "v": (s.uv2d[:, 1] * CM).astype(np.float32)})
    if len(bf):
        write_ply(out / "body.ply", bv.astype(np.float32), bf)
    shutil.copyfile(s.pattern.source, out / "specification.json")
    return out


def mock_render(gcd_folder: str | Path, root: str | Path, body_obj: str | Path | None = None,
                size: int = 200, yfov_deg: float = 40.0, distance: float | None = 2.6) -> Path:
    """Render one GCD-format garment into dataset ``root`` (created if needed) as sample
    ``<folder name>``, replacing an existing one; returns the sample folder. By default the
    cameras look at the garment's centre from 2.6 m; ``distance=None`` frames the whole scene."""
    from gcdts.dataset import open_dataset
    gcd_folder = Path(gcd_folder)
    ds = open_dataset(root, create=True)
    with ds.staging(gcd_folder.name, replace=True) as tmp:
        fake_render(gcd_folder, tmp / "s", size, body_obj=body_obj, yfov_deg=yfov_deg,
                    distance=distance)
        for p in (tmp / "s").iterdir():
            p.rename(tmp / p.name)
        (tmp / "s").rmdir()
    return ds.sample_dir(gcd_folder.name)


def fake_rendered_dataset(garment_folders, root: str | Path, size: int = 96,
                          record_files: bool = False) -> Path:
    """A dataset of fake-rendered samples (not yet annotated). With ``record_files`` the
    manifest's render lines list every file with its sha256 and the garment folder, as
    ``gcdts render``'s do (so ``gcdts verify`` and ``gcdts export`` check the views' bytes)."""
    from gcdts.dataset import open_dataset, sha256_file
    ds = open_dataset(root, create=True, config={"renderer": "fake", "resolution": size,
                                                 "camera": {"azimuth_deg": [-180.0, 180.0]}},
                      stage="render")
    for folder in garment_folders:
        folder = Path(folder)
        sample = mock_render(folder, root, size=size, yfov_deg=30.0, distance=None)
        rec = {"id": folder.name, "stage": "render", "status": "done", "seconds": {"render": 0.1}}
        if record_files:
            rec["source"] = str(folder)
            rec["files"] = {p.relative_to(sample).as_posix(): sha256_file(p)
                            for p in sorted(sample.rglob("*")) if p.is_file()}
        ds.manifest.append(rec)
    ds.write_splits()
    return ds.root


def write_stats(root: Path) -> None:
    """stats.json over every view of a mock-rendered dataset (the mock renderer writes none;
    reweaver needs it)."""
    import numpy as np
    from PIL import Image
    s, sq, n = np.zeros(3), np.zeros(3), 0
    for png in sorted(root.glob("samples/*/views/*.png")):
        if png.name.endswith("_panels.png"):
            continue
        a = np.asarray(Image.open(png).convert("RGB"), dtype=np.float64) / 255.0
        s += a.reshape(-1, 3).sum(0)
        sq += (a.reshape(-1, 3) ** 2).sum(0)
        n += a.shape[0] * a.shape[1]
    mean = s / n
    std = np.sqrt(np.maximum(sq / n - mean ** 2, 1e-12))
    (root / "stats.json").write_text(json.dumps({"computed_over": "all", "mean": mean.tolist(),
                                                 "std": std.tolist()}))
