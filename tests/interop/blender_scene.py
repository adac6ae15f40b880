"""Blender (the `bpy` module) side of the interop tests: stock importers, default options.

Only called from tests/interop (where `bpy` is installed: `make test-interop`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def bpy():
    import bpy as module

    return module


def reset():
    bpy().ops.wm.read_factory_settings(use_empty=True)


def import_file(path):
    """Import with Blender's stock importer for the suffix, default options; return new meshes."""
    b = bpy()
    before = set(b.data.objects)
    path = str(path)
    suffix = Path(path).suffix.lower()
    if suffix == ".ply":
        b.ops.wm.ply_import(filepath=path)
    elif suffix in (".glb", ".gltf"):
        b.ops.import_scene.gltf(filepath=path)
    elif suffix == ".obj":
        b.ops.wm.obj_import(filepath=path)
    elif suffix in (".usd", ".usda", ".usdc"):
        b.ops.wm.usd_import(filepath=path)
    else:
        raise ValueError(path)
    b.context.view_layer.update()
    return [o for o in b.data.objects if o not in before and o.type == "MESH"]


def world_points(obj):
    m = np.array(obj.matrix_world)
    co = np.empty(len(obj.data.vertices) * 3)
    obj.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    return co @ m[:3, :3].T + m[:3, 3]


def bbox(objs):
    pts = np.concatenate([world_points(o) for o in objs])
    return pts.min(axis=0), pts.max(axis=0)


def normal_map_nodes(material):
    """(normal_map_node, image_node) of a material whose BSDF Normal comes from a Normal Map."""
    nodes = material.node_tree.nodes
    bsdf = next(n for n in nodes if n.type == "BSDF_PRINCIPLED")
    links = bsdf.inputs["Normal"].links
    if not links or links[0].from_node.type != "NORMAL_MAP":
        return None, None
    nm = links[0].from_node
    src = nm.inputs["Color"].links
    image = src[0].from_node if src and src[0].from_node.type == "TEX_IMAGE" else None
    return nm, image


def bare_copy(material):
    """A copy of ``material`` with nothing plugged into the BSDF's Normal."""
    copy = material.copy()
    bsdf = next(n for n in copy.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    for link in list(bsdf.inputs["Normal"].links):
        copy.node_tree.links.remove(link)
    return copy


def setup_render(objs, *, resolution=128, samples=16, elevation=12.0, azimuth=35.0):
    """Cycles CPU, direct light only, a grazing sun without shadows, an orthographic top view."""
    b = bpy()
    scene = b.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.cycles.max_bounces = 0
    scene.cycles.seed = 0
    scene.render.resolution_x = scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.view_settings.view_transform = "Standard"
    if scene.world is None:
        scene.world = b.data.worlds.new("black")
    scene.world.use_nodes = True
    bg = scene.world.node_tree.nodes.get("Background")
    if bg is not None:
        bg.inputs["Strength"].default_value = 0.0
    # one camera and one sun: a second call (another test on the same import) replaces them
    for o in [o for o in b.data.objects if o.type in ("CAMERA", "LIGHT")]:
        b.data.objects.remove(o, do_unlink=True)
    lo, hi = bbox(objs)
    centre = 0.5 * (lo + hi)
    cam_data = b.data.cameras.new("cam")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = float(max(hi[0] - lo[0], hi[1] - lo[1]) * 1.02)
    cam = b.data.objects.new("cam", cam_data)
    cam.location = (float(centre[0]), float(centre[1]), float(hi[2] + 2.0))
    cam.rotation_euler = (0.0, 0.0, 0.0)   # looks down -Z
    cam_data.clip_end = 100.0
    scene.collection.objects.link(cam)
    scene.camera = cam
    sun_data = b.data.lights.new("sun", "SUN")
    sun_data.energy = 3.0
    if hasattr(sun_data, "use_shadow"):
        sun_data.use_shadow = False
    if hasattr(sun_data, "cycles") and hasattr(sun_data.cycles, "cast_shadow"):
        sun_data.cycles.cast_shadow = False
    sun = b.data.objects.new("sun", sun_data)
    # A sun shines along its local -Z: tilt it to `elevation` degrees above the horizon.
    sun.rotation_euler = (np.radians(90.0 - elevation), 0.0, np.radians(azimuth))
    scene.collection.objects.link(sun)
    return scene


def render(scene, path, *, seed=0):
    """Render to an EXR and return (H, W, 4) float pixels (row 0 at the bottom)."""
    b = bpy()
    scene.cycles.seed = seed
    scene.render.filepath = str(path)
    b.ops.render.render(write_still=True)
    image = b.data.images.load(str(path), check_existing=False)
    w, h = image.size
    px = np.empty(w * h * 4, dtype=np.float32)
    image.pixels.foreach_get(px)
    b.data.images.remove(image)
    return px.reshape(h, w, 4)


def render_with_depth(scene, path, *, seed=0):
    """Render to a multilayer EXR with the Z pass; return ((H, W, 4) radiance, (H, W) depth along
    the view axis in metres), row 0 at the bottom. Leaves the scene's output settings as found."""
    import OpenEXR

    b = bpy()
    layer = b.context.view_layer
    settings = scene.render.image_settings
    saved = settings.file_format, layer.use_pass_z
    settings.file_format = "OPEN_EXR_MULTILAYER"
    layer.use_pass_z = True
    try:
        scene.cycles.seed = seed
        scene.render.filepath = str(path)
        b.ops.render.render(write_still=True)
    finally:
        settings.file_format, layer.use_pass_z = saved
    channels = OpenEXR.File(str(path), separate_channels=True).channels()

    def channel(suffix):
        (name,) = [n for n in channels if n.endswith(suffix)]
        return np.asarray(channels[name].pixels, dtype=np.float32)[::-1]

    rgba = np.stack([channel(f".Combined.{c}") for c in "RGBA"], axis=-1)
    return rgba, channel(".Depth.Z")


def show_only(objs):
    b = bpy()
    keep = set(objs)
    for o in b.data.objects:
        if o.type == "MESH":
            o.hide_render = o not in keep


def shade_smooth(obj):
    """Smooth shading (interpolated vertex normals): folded.ply carries no normals, and Blender's
    PLY importer shades a mesh without normals flat."""
    polys = obj.data.polygons
    polys.foreach_set("use_smooth", np.ones(len(polys), dtype=bool))
    obj.data.update()


def evaluated_vertex_count(obj):
    b = bpy()
    depsgraph = b.context.evaluated_depsgraph_get()
    return len(obj.evaluated_get(depsgraph).data.vertices)


def subdivide(obj, target_vertices, max_level=5):
    """A Simple Subdivision Surface modifier (linear UVs, custom normals interpolated) at the
    smallest level whose mesh has at least ``target_vertices`` vertices, capped at ``max_level``.
    Returns (modifier, level, vertex count)."""
    mod = obj.modifiers.new("foldgen_subdiv", "SUBSURF")
    mod.subdivision_type = "SIMPLE"
    mod.uv_smooth = "NONE"            # UVs interpolated linearly, as the bake's barycentrics
    mod.use_custom_normals = True     # keep the glTF NORMALs the maps were baked in
    mod.use_limit_surface = False

    def count_at(level):
        mod.levels = mod.render_levels = level
        bpy().context.view_layer.update()
        return evaluated_vertex_count(obj)

    counts = [count_at(0)]
    while counts[-1] < target_vertices and len(counts) <= max_level:
        counts.append(count_at(len(counts)))
    return mod, len(counts) - 1, counts[-1]


def displacement_material(base, image_path, kind, uv_map):
    """A copy of ``base`` (its Normal input unplugged) whose Material Output Displacement comes from
    ``image_path`` (Image Texture: Non-Color, Linear, UV Map node ``uv_map``), displacement only.

    ``kind``: "scalar" (Displacement node, Height = the image's red = its Y, Midlevel 0, Scale 1,
    along the normal), "tangent" or "object" (Vector Displacement node in that space, Midlevel 0,
    Scale 1), "tangent_gb_swapped" (tangent space with G and B exchanged: a wrong reading)."""
    b = bpy()
    mat = bare_copy(base)
    mat.name = f"{base.name}_{kind}_displacement"
    mat.displacement_method = "DISPLACEMENT"
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    out = next(n for n in nodes if n.type == "OUTPUT_MATERIAL" and n.is_active_output)
    uv = nodes.new("ShaderNodeUVMap")
    uv.uv_map = uv_map
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = b.data.images.load(str(image_path), check_existing=False)
    tex.image.colorspace_settings.name = "Non-Color"
    tex.interpolation = "Linear"
    tex.extension = "EXTEND"
    links.new(uv.outputs["UV"], tex.inputs["Vector"])
    if kind == "scalar":
        sep = nodes.new("ShaderNodeSeparateColor")
        links.new(tex.outputs["Color"], sep.inputs["Color"])
        disp = nodes.new("ShaderNodeDisplacement")
        disp.space = "OBJECT"
        links.new(sep.outputs["Red"], disp.inputs["Height"])
    elif kind in ("tangent", "object"):
        disp = nodes.new("ShaderNodeVectorDisplacement")
        disp.space = kind.upper()
        links.new(tex.outputs["Color"], disp.inputs["Vector"])
    elif kind == "tangent_gb_swapped":
        # a negative control: the map read as (T, B, N), the other ("Z-up") tangent convention
        disp = nodes.new("ShaderNodeVectorDisplacement")
        disp.space = "TANGENT"
        sep = nodes.new("ShaderNodeSeparateColor")
        comb = nodes.new("ShaderNodeCombineColor")
        links.new(tex.outputs["Color"], sep.inputs["Color"])
        for a, b_ in (("Red", "Red"), ("Green", "Blue"), ("Blue", "Green")):
            links.new(sep.outputs[a], comb.inputs[b_])
        links.new(comb.outputs["Color"], disp.inputs["Vector"])
    else:
        raise ValueError(kind)
    disp.inputs["Midlevel"].default_value = 0.0
    disp.inputs["Scale"].default_value = 1.0
    links.new(disp.outputs["Displacement"], out.inputs["Displacement"])
    return mat


def corner_frames(obj, uv_map):
    """Per corner (loop) of ``obj``'s mesh: position, UV, corner normal, and Blender's own
    MikkTSpace tangent and bitangent sign for ``uv_map`` (what Cycles' tangent-space nodes use)."""
    me = obj.data
    me.calc_tangents(uvmap=uv_map)
    nl = len(me.loops)

    def get(seq, attr, width):
        a = np.empty(nl * width)
        seq.foreach_get(attr, a)
        return a.reshape(nl, width) if width > 1 else a

    vi = get(me.loops, "vertex_index", 1).astype(int)
    out = {"position": world_points(obj)[vi], "uv": get(me.uv_layers[uv_map].data, "uv", 2),
           "normal": get(me.corner_normals, "vector", 3), "tangent": get(me.loops, "tangent", 3),
           "sign": get(me.loops, "bitangent_sign", 1)}
    me.free_tangents()
    return out
