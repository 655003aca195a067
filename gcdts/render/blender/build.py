"""Build a Blender scene from a scene description: meshes from numpy arrays (data API only, no
operators, no modifiers), materials, world, lights, cameras.

The description is in the dataset's world frame (y up); Blender's world is z up, so every point
and direction goes through :data:`Y_UP_TO_Z_UP` here and nowhere else.
"""

from __future__ import annotations

import math

import numpy as np

from gcdts.render.blender import BlenderError, import_bpy
from gcdts.geometry.camera import Y_UP_TO_Z_UP
from gcdts.render.geometry import MeshPart

bpy = import_bpy()
from mathutils import Matrix, Vector  # noqa: E402  (ships with bpy)


def to_blender(points: np.ndarray) -> np.ndarray:
    """[N, 3] dataset world (y up) → Blender world (z up)."""
    return np.asarray(points, float) @ Y_UP_TO_Z_UP.T


def reset() -> None:
    """A factory-fresh, empty Blender (frees every datablock of the previous sample)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.filepaths.use_scripts_auto_execute = False


# ------------------------------------------------------------------------------------ meshes

def add_mesh(part: MeshPart, material) -> "bpy.types.Object":
    v = to_blender(part.vertices).astype(np.float32)
    f = np.asarray(part.faces, np.int32)
    me = bpy.data.meshes.new(part.name)
    me.vertices.add(len(v))
    me.vertices.foreach_set("co", v.ravel())
    me.loops.add(f.size)
    me.loops.foreach_set("vertex_index", f.ravel())
    me.polygons.add(len(f))
    me.polygons.foreach_set("loop_start", np.arange(0, f.size, 3, dtype=np.int32))
    me.update(calc_edges=True)
    if part.loop_uv is not None:
        uv = me.uv_layers.new(name="UVMap")
        uv.data.foreach_set("uv", np.asarray(part.loop_uv, np.float32).ravel())
        me.uv_layers.active = uv
        uv.active_render = True
    if part.loop_uv2 is not None:
        uv2 = me.uv_layers.new(name="texture_uv")
        uv2.data.foreach_set("uv", np.asarray(part.loop_uv2, np.float32).ravel())
    if part.colours is not None:
        attr = me.color_attributes.new("albedo", "FLOAT_COLOR", "POINT")
        rgba = np.concatenate([part.colours, np.ones((len(v), 1))], axis=1).astype(np.float32)
        attr.data.foreach_set("color", rgba.ravel())
    me.polygons.foreach_set("use_smooth", np.ones(len(f), bool))
    if part.normals is not None:
        me.normals_split_custom_set_from_vertices([tuple(n) for n in to_blender(part.normals)])
    if me.validate(verbose=False):
        raise BlenderError(f"mesh {part.name!r} was invalid (Blender had to repair it)")
    me.materials.append(material)
    ob = bpy.data.objects.new(part.name, me)
    ob.pass_index = int(part.pass_index)
    bpy.context.scene.collection.objects.link(ob)
    return ob


# --------------------------------------------------------------------------------- materials

def _image(path: str, colorspace: str):
    try:
        img = bpy.data.images.load(path, check_existing=True)
    except RuntimeError as exc:
        raise BlenderError(f"Blender cannot load image: {exc}", file=path) from exc
    img.colorspace_settings.name = colorspace
    if img.size[0] == 0 or img.size[1] == 0:
        raise BlenderError("Blender read the image as empty", file=path)
    return img


def _tex(nodes, path, colorspace, interpolation="Linear"):
    n = nodes.new("ShaderNodeTexImage")
    n.image = _image(path, colorspace)
    n.interpolation = interpolation
    n.extension = "REPEAT"
    return n


def fabric_material(name: str, d: dict):
    """Principled BSDF with sheen, textured through the garment's physical-unit UVs."""
    m = bpy.data.materials.new(name)
    nt = m.node_tree
    nodes, links = nt.nodes, nt.links
    bsdf = nodes["Principled BSDF"]
    alb = _tex(nodes, d["albedo"], "sRGB")
    if d.get("albedo_uv"):
        # the garment texture (gcd mode): the mesh's own UVs, the image's colour without its
        # alpha (GCD's fills are stored at alpha 166), no repeat past the layout's border
        uvn = nodes.new("ShaderNodeUVMap")
        uvn.uv_map = d["albedo_uv"]
        links.new(uvn.outputs["UV"], alb.inputs["Vector"])
        alb.extension = "EXTEND"
        alb.image.alpha_mode = "NONE"
    hsv = nodes.new("ShaderNodeHueSaturation")
    hsv.inputs["Hue"].default_value = (0.5 + d["tint"]["hue_shift"]) % 1.0
    hsv.inputs["Saturation"].default_value = d["tint"]["saturation"]
    hsv.inputs["Value"].default_value = d["tint"]["value"]
    links.new(alb.outputs["Color"], hsv.inputs["Color"])
    links.new(hsv.outputs["Color"], bsdf.inputs["Base Color"])
    if d.get("roughness"):
        rough = _tex(nodes, d["roughness"], "Non-Color")
        mul = nodes.new("ShaderNodeMath")
        mul.operation = "MULTIPLY"
        mul.use_clamp = True
        mul.inputs[1].default_value = d["roughness_scale"]
        links.new(rough.outputs["Color"], mul.inputs[0])
        links.new(mul.outputs["Value"], bsdf.inputs["Roughness"])
    else:
        bsdf.inputs["Roughness"].default_value = d["roughness_scale"] * 0.8
    if d.get("normal"):
        nrm = _tex(nodes, d["normal"], "Non-Color")
        nmap = nodes.new("ShaderNodeNormalMap")
        nmap.uv_map = "UVMap"
        nmap.inputs["Strength"].default_value = d["normal_strength"]
        src = nrm.outputs["Color"]
        if d.get("normal_convention", "gl") == "dx":
            # DirectX normal maps store −v in green: flip it to Blender's (OpenGL) convention.
            sep = nodes.new("ShaderNodeSeparateColor")
            inv = nodes.new("ShaderNodeMath")
            inv.operation = "SUBTRACT"
            inv.inputs[0].default_value = 1.0
            comb = nodes.new("ShaderNodeCombineColor")
            links.new(src, sep.inputs["Color"])
            links.new(sep.outputs["Green"], inv.inputs[1])
            links.new(sep.outputs["Red"], comb.inputs["Red"])
            links.new(inv.outputs["Value"], comb.inputs["Green"])
            links.new(sep.outputs["Blue"], comb.inputs["Blue"])
            src = comb.outputs["Color"]
        links.new(src, nmap.inputs["Color"])
        links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    bsdf.inputs["Sheen Weight"].default_value = d["sheen_weight"]
    bsdf.inputs["Sheen Roughness"].default_value = d["sheen_roughness"]
    bsdf.inputs["Specular IOR Level"].default_value = d["specular_ior_level"]
    return m


def skin_material(name: str, d: dict):
    """Skin: Principled BSDF; albedo from a UV map (``skin_map``/``user_map``) or from the
    per-vertex ``albedo`` colour attribute (``skin_vertex``), times fine 3D noise."""
    m = bpy.data.materials.new(name)
    nt = m.node_tree
    nodes, links = nt.nodes, nt.links
    bsdf = nodes["Principled BSDF"]
    if d["kind"] in ("skin_map", "user_map"):
        src = _tex(nodes, d["albedo"], "sRGB").outputs["Color"]
    elif d["kind"] == "skin_vertex":
        attr = nodes.new("ShaderNodeAttribute")
        attr.attribute_name = "albedo"
        src = attr.outputs["Color"]
    else:
        raise BlenderError(f"unknown skin material kind {d['kind']!r}")
    links.new(src, bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = d["roughness"]
    bsdf.inputs["Specular IOR Level"].default_value = d["specular_ior_level"]
    bsdf.inputs["Sheen Weight"].default_value = d.get("sheen_weight", 0.0)
    return m


# ------------------------------------------------------------------------------------- world

def build_world(world: dict, background: list, exposure: float) -> None:
    """World lighting (uniform / gradient / sky) for every ray except camera rays, which see
    ``background`` (compensated for the film exposure, so a white studio stays white)."""
    w = bpy.data.worlds.new("gcdts_world")
    bpy.context.scene.world = w
    nt = w.node_tree
    nodes, links = nt.nodes, nt.links
    for n in list(nodes):
        nodes.remove(n)
    out = nodes.new("ShaderNodeOutputWorld")
    light_bg = nodes.new("ShaderNodeBackground")
    light_bg.inputs["Strength"].default_value = world["strength"]
    kind = world["kind"]
    if kind == "uniform":
        light_bg.inputs["Color"].default_value = (*world["color"], 1.0)
    elif kind == "gradient":
        coord = nodes.new("ShaderNodeTexCoord")
        sep = nodes.new("ShaderNodeSeparateXYZ")
        rng = nodes.new("ShaderNodeMapRange")
        rng.inputs["From Min"].default_value = -1.0
        rng.inputs["From Max"].default_value = 1.0
        ramp = nodes.new("ShaderNodeValToRGB")
        els = ramp.color_ramp.elements
        els[0].position, els[0].color = 0.0, (*world["ground_color"], 1.0)
        els[1].position, els[1].color = 1.0, (*world["color"], 1.0)
        g2 = els.new(0.48)
        g2.color = (*world["ground_color"], 1.0)
        h = els.new(0.5)
        h.color = (*world["horizon_color"], 1.0)
        links.new(coord.outputs["Generated"], sep.inputs["Vector"])
        links.new(sep.outputs["Z"], rng.inputs["Value"])
        links.new(rng.outputs["Result"], ramp.inputs["Fac"])
        links.new(ramp.outputs["Color"], light_bg.inputs["Color"])
    elif kind == "sky":
        sky = nodes.new("ShaderNodeTexSky")
        sky.sky_type = "SINGLE_SCATTERING"
        sky.sun_disc = False          # the sun lamp gives the direct light (less noise)
        sky.sun_elevation = math.radians(world["sun_elevation_deg"])
        sky.sun_rotation = sky_rotation(world["sun_azimuth_deg"])
        sky.air_density = world["air_density"]
        sky.aerosol_density = world["aerosol_density"]
        sky.ozone_density = world["ozone_density"]
        links.new(sky.outputs["Color"], light_bg.inputs["Color"])
    else:
        raise BlenderError(f"unknown world kind {kind!r}")
    if kind in ("gradient", "sky"):
        # The importance map is built by evaluating the world shader per texel before the first
        # render (1024² by default: ~1 s); these worlds vary slowly, a small map samples them well.
        w.cycles.sampling_method = "MANUAL"
        w.cycles.sample_map_resolution = 128 if kind == "gradient" else 256
    cam_bg = nodes.new("ShaderNodeBackground")
    cam_bg.inputs["Color"].default_value = (*background, 1.0)
    cam_bg.inputs["Strength"].default_value = 2.0 ** (-exposure)
    path = nodes.new("ShaderNodeLightPath")
    mix = nodes.new("ShaderNodeMixShader")
    links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
    links.new(light_bg.outputs["Background"], mix.inputs[1])
    links.new(cam_bg.outputs["Background"], mix.inputs[2])
    links.new(mix.outputs["Shader"], out.inputs["Surface"])


def sky_rotation(azimuth_deg: float) -> float:
    """Blender's sky ``sun_rotation`` (about Blender's +z, from +y) for a sun at our azimuth
    (about +y, 0 = towards +z, which is Blender's −y). Checked by rendering: the sky is
    brightest in the direction of a lamp placed at the same azimuth."""
    bx, by = math.sin(math.radians(azimuth_deg)), -math.cos(math.radians(azimuth_deg))
    return math.atan2(bx, by) % (2 * math.pi)


# ------------------------------------------------------------------------------------ lights

def _direction_yup(az_deg, el_deg):
    az, el = math.radians(az_deg), math.radians(el_deg)
    return np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])


def build_lights(lights: list[dict], centre: np.ndarray, sun: dict | None) -> None:
    """Lamps placed around ``centre`` [3] m (dataset frame) and aimed at it."""
    specs = list(lights)
    if sun is not None:
        specs.append(sun)
    c_b = Vector(to_blender(centre[None])[0])
    for li in specs:
        kind = li["kind"]
        data = bpy.data.lights.new(li["name"], kind.upper())
        data.color = li["color"][:3]
        d_b = Vector(to_blender(_direction_yup(li["azimuth_deg"], li["elevation_deg"])[None])[0])
        ob = bpy.data.objects.new(li["name"], data)
        if kind == "sun":
            data.energy = li["strength"]
            data.angle = math.radians(li["angle_deg"])
            ob.location = c_b + 10.0 * d_b
        else:
            data.energy = li["power_w"]
            ob.location = c_b + li["distance_m"] * d_b
            if kind == "area":
                data.shape = "DISK" if li.get("shape") == "disk" else "SQUARE"
                data.size = li["size_m"]
            else:
                data.shadow_soft_size = li["size_m"] / 2.0
            if kind == "spot":
                data.spot_size = math.radians(li["spot_size_deg"])
                data.spot_blend = li["spot_blend"]
        # Lamps shine along their local −z: point it from the lamp to the subject.
        ob.rotation_euler = (-d_b).to_track_quat("-Z", "Y").to_euler()
        bpy.context.scene.collection.objects.link(ob)


# ----------------------------------------------------------------------------------- cameras

def add_camera(name: str, cam2world_blender: list, focal_mm: float, sensor_mm: float):
    """A camera whose pose is ``cam2world_blender`` (dataset frame) moved into Blender's."""
    data = bpy.data.cameras.new(name)
    data.lens = focal_mm
    data.sensor_fit = "HORIZONTAL"
    data.sensor_width = sensor_mm
    data.clip_start = 0.05
    data.clip_end = 1000.0
    ob = bpy.data.objects.new(name, data)
    a = np.eye(4)
    a[:3, :3] = Y_UP_TO_Z_UP
    ob.matrix_world = Matrix((a @ np.asarray(cam2world_blender, float)).tolist())
    bpy.context.scene.collection.objects.link(ob)
    return ob
