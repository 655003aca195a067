"""Render the four views of one scene: Cycles settings, the RGB pass and the index/depth pass.

Per view two renders share one scene sync (persistent data keeps the BVH, shaders and images
between renders; only the camera changes):

1. RGB: Cycles with adaptive sampling and OIDN (``scene["render"]``), written as an 8-bit RGB
   PNG with no metadata (stamps off, and re-encoded without Cycles' render-time text chunks);
   pixels far from every surface get the exact background colour (:func:`snap_background`);
2. data: 1 sample through each pixel's centre (pixel filter width 0.01 px), no denoising, no
   bounces (materials stay: a material override would force a full re-sync per render, 0.4 s,
   and depth / object index do not depend on shading); the compositor writes the Depth and Object Index
   passes to a multilayer EXR, which is re-written as a 16-bit index PNG and a single-channel
   float32 "Z" EXR (+inf where nothing is hit). Nothing in that pass is anti-aliased, so every
   pixel is exactly one surface (or background) seen through its centre.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from gcdts.io import images
from gcdts.render.blender import BlenderError, import_bpy
from gcdts.render.blender import build
from gcdts.render.geometry import RenderGeometry

bpy = import_bpy()

BACKGROUND_DEPTH = 1e9        # Cycles writes 1e10 where a camera ray hits nothing
DATA_FILTER_WIDTH = 0.01      # px: the smallest Cycles allows; rays go through pixel centres


def configure(scene_desc: dict, threads: int) -> None:
    s = bpy.context.scene
    r = scene_desc["render"]
    s.render.engine = "CYCLES"
    c = s.cycles
    c.device = "CPU"
    s.render.resolution_x, s.render.resolution_y = r["resolution"]
    s.render.resolution_percentage = 100
    s.render.pixel_aspect_x = s.render.pixel_aspect_y = 1.0
    s.render.threads_mode = "FIXED"
    s.render.threads = max(1, int(threads))
    s.render.use_persistent_data = True
    s.render.film_transparent = False
    # No stamps burnt in and no metadata in the files (PNG date/time would change the bytes).
    s.render.use_stamp = False
    for prop in s.render.bl_rna.properties:
        if prop.identifier.startswith("use_stamp_"):
            setattr(s.render, prop.identifier, False)
    s.render.use_compositing = False
    s.render.use_sequencer = False
    s.view_settings.view_transform = r["view_transform"]
    s.view_settings.look = "None"
    s.view_settings.exposure = scene_desc["lighting"]["exposure"]
    s.view_settings.gamma = 1.0
    c.samples = r["samples"]
    c.use_adaptive_sampling = r["adaptive_threshold"] > 0
    c.adaptive_threshold = max(r["adaptive_threshold"], 0.0)
    c.adaptive_min_samples = r["adaptive_min_samples"]
    c.time_limit = 0.0
    c.use_denoising = r["denoiser"] != "NONE"
    if c.use_denoising:
        c.denoiser = r["denoiser"]
        c.denoising_input_passes = r["denoising_input_passes"]
        c.denoising_prefilter = r["denoising_prefilter"]
        c.denoising_quality = r["denoising_quality"]
        c.denoising_use_gpu = False
    b = r["bounces"]
    c.max_bounces = b["max"]
    c.diffuse_bounces = b["diffuse"]
    c.glossy_bounces = b["glossy"]
    c.transmission_bounces = b["transmission"]
    c.volume_bounces = b["volume"]
    c.transparent_max_bounces = b["transparent"]
    c.caustics_reflective = c.caustics_refractive = bool(r["caustics"])
    c.sample_clamp_indirect = r["clamp_indirect"]
    c.filter_width = r["filter_width"]
    c.pixel_filter_type = "BLACKMAN_HARRIS"
    c.seed = int(r["seed"]) % (2 ** 31)
    c.use_animated_seed = False
    c.use_auto_tile = False
    vl = s.view_layers[0]
    vl.use_pass_z = True
    vl.use_pass_object_index = True
    s.render.image_settings.file_format = "PNG"
    s.render.image_settings.color_mode = "RGB"
    s.render.image_settings.color_depth = "8"
    s.render.image_settings.compression = 15
    s.render.use_file_extension = True


def _data_compositor(directory: str):
    """Compositor: Depth and Object Index passes → one multilayer float32 EXR per render."""
    s = bpy.context.scene
    ng = bpy.data.node_groups.new("gcdts_passes", "CompositorNodeTree")
    s.compositing_node_group = ng
    rl = ng.nodes.new("CompositorNodeRLayers")
    fo = ng.nodes.new("CompositorNodeOutputFile")
    fo.directory = directory
    fo.file_name = "data"
    fo.format.media_type = "MULTI_LAYER_IMAGE"
    fo.format.file_format = "OPEN_EXR_MULTILAYER"
    fo.format.color_depth = "32"
    fo.format.exr_codec = "ZIP"
    fo.file_output_items.new("FLOAT", "depth")
    fo.file_output_items.new("FLOAT", "index")
    ng.links.new(rl.outputs["Depth"], fo.inputs["depth"])
    ng.links.new(rl.outputs["Object Index"], fo.inputs["index"])


def _pick(parts: dict, key: str) -> np.ndarray:
    for name, arr in parts.items():
        if key in name:
            return arr
    raise BlenderError(f"the pass EXR has no {key!r} part (parts: {sorted(parts)})")


def read_rgb(path: Path) -> np.ndarray:
    """Blender's PNG → ([H, W, 3] uint8, Cycles' own timings {"render", "synchronization",
    "total"} in s). The metadata is not kept: Cycles adds these times as text chunks even with
    every stamp off, so the bytes would differ between identical renders."""
    if not path.is_file():
        raise BlenderError("Blender did not write the RGB image", file=path)
    rgb, info = images.read_rgb(path, with_info=True)
    times = {k.rsplit(".", 1)[1].replace("_time", ""): _seconds(v) for k, v in info.items()
             if k.startswith("cycles.") and k.endswith("_time")}
    return rgb, times


def _seconds(text: str) -> float | None:
    """Cycles' "MM:SS.ss" (or "HH:MM:SS.ss") → seconds."""
    try:
        parts = [float(p) for p in str(text).split(":")]
    except ValueError:
        return None
    total = 0.0
    for p in parts:
        total = total * 60 + p
    return total


def snap_background(rgb: np.ndarray, index: np.ndarray, background: list) -> np.ndarray:
    """Pixels more than 2 px from every surface hit of the index pass see only background
    through their whole pixel filter: give them the exact background colour. The denoiser
    (OIDN, fast modes) otherwise leaves a faint tint of up to ~8 % at the image borders."""
    from scipy.ndimage import binary_dilation
    from gcdts.textures.noise import linear_to_srgb
    far = ~binary_dilation(index > 0, iterations=2)
    out = rgb.copy()
    out[far] = np.round(linear_to_srgb(np.asarray(background, float)) * 255).astype(np.uint8)
    return out


def build_scene(scene_desc: dict, geometry: RenderGeometry, threads: int) -> list:
    """Reset Blender and build everything; returns the camera objects in view order."""
    build.reset()
    configure(scene_desc, threads)
    mats = {}
    for key, d in scene_desc["materials"].items():
        mats[key] = (build.fabric_material(key, d) if d["kind"] == "fabric"
                     else build.skin_material(key, d))
    for part in geometry.parts:
        build.add_mesh(part, mats[part.material])
    lighting = scene_desc["lighting"]
    build.build_world(lighting["world"], lighting["background"], lighting["exposure"])
    centre = np.asarray(scene_desc["subject"]["bbox_centre"], float)
    build.build_lights(lighting["lights"], centre, lighting.get("sun"))
    cams = []
    for view in scene_desc["views"]:
        cams.append(build.add_camera(f"cam_{view['name']}", view["cam2world_blender"],
                                     view["jitter"]["focal_mm"], view["jitter"]["sensor_mm"]))
    return cams


def render_views(scene_desc: dict, geometry: RenderGeometry, views_dir: Path, threads: int) -> dict:
    """Render every view of ``scene_desc`` into ``views_dir``; returns timings (seconds)."""
    views_dir = Path(views_dir)
    views_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cams = build_scene(scene_desc, geometry, threads)
    s = bpy.context.scene
    timings = {"build": time.perf_counter() - t0, "rgb": {}, "data": {}}
    rgb = {}
    with tempfile.TemporaryDirectory(prefix="gcdts_rgb_") as tmp:
        for view, cam in zip(scene_desc["views"], cams):
            s.camera = cam
            s.render.filepath = str(Path(tmp) / view["name"])
            t, cpu = time.perf_counter(), time.process_time()
            bpy.ops.render.render(write_still=True)
            timings["rgb"][view["name"]] = time.perf_counter() - t
            # CPU seconds of all threads: on a shared machine, wall time measures the neighbours.
            timings.setdefault("rgb_cpu", {})[view["name"]] = time.process_time() - cpu
            rgb[view["name"]], cycles_times = read_rgb(Path(tmp) / f"{view['name']}.png")
            timings.setdefault("cycles", {})[view["name"]] = cycles_times
    # Index/depth pass: switch the settings once, then the same four cameras.
    c = s.cycles
    c.samples = 1
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.max_bounces = 0
    c.filter_width = DATA_FILTER_WIDTH
    s.render.use_compositing = True
    with tempfile.TemporaryDirectory(prefix="gcdts_passes_") as tmp:
        _data_compositor(tmp)
        for view, cam in zip(scene_desc["views"], cams):
            s.camera = cam
            t, cpu = time.perf_counter(), time.process_time()
            for f in Path(tmp).iterdir():
                f.unlink()
            bpy.ops.render.render(write_still=False)
            files = sorted(Path(tmp).glob("*.exr"))
            if len(files) != 1:
                raise BlenderError(f"expected one pass EXR, found {[f.name for f in files]}", file=tmp)
            parts = images.read_exr_parts(files[0])
            depth = _pick(parts, "depth").astype(np.float32)
            index = np.rint(_pick(parts, "index")).astype(np.int64)
            depth[depth >= BACKGROUND_DEPTH] = np.inf
            if index.min() < 0 or index.max() > 65535:
                raise BlenderError(f"index pass out of range [{index.min()}, {index.max()}]")
            images.write_index_png(views_dir / f"{view['name']}_panels.png", index)
            images.write_png(views_dir / f"{view['name']}.png",
                             snap_background(rgb[view["name"]], index, scene_desc["lighting"]["background"]))
            images.write_depth(views_dir / f"{view['name']}_depth.exr", depth)
            timings["data"][view["name"]] = time.perf_counter() - t
            timings.setdefault("data_cpu", {})[view["name"]] = time.process_time() - cpu
    timings["total"] = time.perf_counter() - t0
    return timings
