"""Render one sample end to end (what a worker process runs for each work item).

read + check inputs → describe the scene (pure) → make textures → Blender renders into a
staging folder → cameras/scene/geometry/USD files → hashes and image statistics → the staging
folder is renamed into ``samples/<id>``. Any error leaves ``samples/`` untouched.
"""

from __future__ import annotations

import copy
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from gcdts.dataset.store import (VIEWS, atomic_write_json, open_dataset, scene_garment_texture,
                                 sha256_file)
from gcdts.errors import GcdtsError
from gcdts.io.images import read_rgb, write_png
from gcdts.render.config import RenderConfig
from gcdts.render.outputs import write_cameras, write_geometry, write_usd
from gcdts.render.scene import GARMENT_TEXTURE_FILE, build_geometry, describe_scene
from gcdts.render.subject import load_subject
from gcdts.textures import gcd_style
from gcdts.textures.library import check_image
from gcdts.textures.skin import SkinParams, skin_albedo_map, skin_vertex_colours

STAGE = "render"


def image_stats(views_dir: Path) -> dict:
    """Per-channel sums over the RGB views (values in [0, 1]): ``{"n", "sum", "sumsq"}``, so
    means and stds over any set of samples can be combined exactly."""
    n, s, sq = 0, np.zeros(3), np.zeros(3)
    for view in VIEWS:
        a = read_rgb(views_dir / f"{view}.png").astype(np.float64).reshape(-1, 3) / 255.0
        n += len(a)
        s += a.sum(axis=0)
        sq += (a * a).sum(axis=0)
    return {"n": int(n), "sum": s.tolist(), "sumsq": sq.tolist()}


def file_hashes(sample_dir: Path) -> dict[str, str]:
    return {p.relative_to(sample_dir).as_posix(): sha256_file(p)
            for p in sorted(sample_dir.rglob("*")) if p.is_file()}


def _skin_params(d: dict) -> SkinParams:
    d = dict(d)
    if d.get("top_band") is not None:
        d["top_band"] = tuple(d["top_band"])
    return SkinParams(**d)


def _garment_texture(subject, scene: dict, runtime: dict, scratch: Path) -> Path | None:
    """``gcd`` mode: check the sample's own texture against the mesh's UV layout (decoded in
    full, aspect = the UV divisors'), or draw one in GCD's style into ``scratch``; record its
    size and sha256 in ``scene`` and point the runtime material at the file. Returns the
    generated file (moved into the sample later), else None."""
    tex = scene["garment"]["texture"]
    if tex["mode"] == "tileable":
        return None
    try:
        if tex["source"] == "gcd":
            size = check_image(tex["file"], "garment texture")
            gcd_style.check_layout(size, subject.uv_scale, file=tex["file"])
            tex.update({"size": list(size), "sha256": sha256_file(Path(tex["file"]))})
            return None
        img, info = gcd_style.make_texture(subject.texture_uv, subject.garment_faces,
                                           subject.vertex_panel, len(subject.panel_names),
                                           subject.uv_scale, tex["panel_colours"])
    except GcdtsError as exc:
        exc.file = exc.file or str(subject.folder)
        exc.sample = exc.sample or subject.sample_id
        raise
    path = scratch / GARMENT_TEXTURE_FILE
    write_png(path, img)
    tex.update({k: info[k] for k in ("size", "px_per_cm", "outline_px", "outline_cm")})
    runtime["materials"]["fabric"]["albedo"] = str(path)
    runtime["garment"]["texture"] = copy.deepcopy(tex)
    return path


def render_sample(garment_dir: str | Path, dataset_root: str | Path, config: RenderConfig,
                  threads: int = 1, replace: bool = False) -> dict:
    """Render ``garment_dir`` into ``dataset_root/samples/<id>``; returns the manifest fields
    (``seconds``, ``files``, ``image_stats``, ``timings`` per view, ``source``, ``body``,
    ``garment_texture``). ``replace``: swap out an existing ``samples/<id>`` (a sample rendered
    in another garment texture mode; its annotation files go with it)."""
    t0 = time.perf_counter()
    seconds = {}
    subject = load_subject(garment_dir, config.body_dirs)
    seconds["load"] = time.perf_counter() - t0
    t = time.perf_counter()
    scene = describe_scene(subject, config, config.seed)
    seconds["describe"] = time.perf_counter() - t
    ds = open_dataset(dataset_root)
    with tempfile.TemporaryDirectory(prefix="gcdts_render_") as scratch:
        t = time.perf_counter()
        fabric = scene["materials"]["fabric"]
        for key in ("albedo", "normal", "roughness"):
            if key == "albedo" and fabric.get("albedo_uv"):
                continue              # the garment texture: checked by _garment_texture
            if fabric.get(key):
                check_image(fabric[key], f"fabric {key} map ({fabric['set']['id']})")
        runtime = copy.deepcopy(scene)
        generated_texture = _garment_texture(subject, scene, runtime, Path(scratch))
        skin = scene["materials"]["skin"]
        colours = None
        if skin["kind"] == "user_map":
            check_image(skin["albedo"], "body albedo map")
        elif skin["kind"] == "skin_map":
            from gcdts.textures.noise import to_u8
            img = skin_albedo_map(subject.body_vertices, subject.body_faces, subject.body_uv,
                                  subject.body_face_uv, _skin_params(skin["skin"]), skin["size"])
            path = Path(scratch) / "skin_albedo.png"
            write_png(path, to_u8(img))
            runtime["materials"]["skin"]["albedo"] = str(path)
        else:
            colours = skin_vertex_colours(subject.body_vertices, subject.body_faces,
                                          _skin_params(skin["skin"]))
        geometry = build_geometry(subject, scene, colours)
        seconds["textures"] = time.perf_counter() - t

        with ds.staging(subject.sample_id, replace=replace) as tmp:
            tmp = Path(tmp)
            t = time.perf_counter()
            from gcdts.render.blender.engine import render_views
            timings = render_views(runtime, geometry, tmp / "views", threads)
            seconds["render"] = time.perf_counter() - t
            t = time.perf_counter()
            # Wall times go to the manifest, not scene.json: a sample's files are the same
            # bytes for the same inputs and seed, so their hashes are reproducible.
            view_timings = {"build": timings["build"], "rgb_per_view": timings["rgb"],
                            "cycles_per_view": timings.get("cycles", {}),
                            "data_per_view": timings["data"], "threads": int(threads)}
            if generated_texture is not None:
                shutil.copyfile(generated_texture, tmp / GARMENT_TEXTURE_FILE)
            write_cameras(tmp / "cameras.json", scene)
            write_geometry(tmp, subject)
            if config.usd:
                write_usd(tmp / "scene.usdc", subject, scene)
            atomic_write_json(tmp / "scene.json", scene)
            stats = image_stats(tmp / "views")
            files = file_hashes(tmp)
            seconds["write"] = time.perf_counter() - t
            seconds["total"] = time.perf_counter() - t0
    return {"source": str(Path(garment_dir)), "seconds": {k: round(v, 3) for k, v in seconds.items()},
            "files": files, "image_stats": stats, "timings": view_timings,
            "garment_texture": scene["render"]["garment_texture"],
            "body": {"source": scene["body"]["source"], "licence": scene["body"]["licence"],
                     "appearance": scene["body"]["appearance"]["kind"]},
            "warnings": scene["garment"]["warnings"]}


def worker_task(payload: dict) -> dict:
    """Executor entry point: ``{"garment_dir", "dataset", "config", "threads"}``."""
    config = RenderConfig.from_dict(payload["config"])
    return render_sample(payload["garment_dir"], payload["dataset"], config,
                         int(payload.get("threads", 1)), bool(payload.get("replace", False)))


def recover_record(sample_dir: Path) -> dict:
    """Manifest fields of a sample that is complete on disk but has no ``done`` record (its
    worker was killed between the rename and the report)."""
    scene = json.loads((sample_dir / "scene.json").read_text())
    return {"source": scene["garment"]["source"], "seconds": {}, "files": file_hashes(sample_dir),
            "image_stats": image_stats(sample_dir / "views"),
            "body": {"source": scene["body"]["source"], "licence": scene["body"]["licence"],
                     "appearance": scene["body"]["appearance"]["kind"]},
            "garment_texture": scene_garment_texture(scene),
            "recovered": True}
