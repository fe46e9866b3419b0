"""Render falling-leaf test clips with Blender's Cycles (CPU): a real leaf scan on a thin alpha-cut card, keyed
pose by pose, in front of a procedural wall, lit by one disk lamp off the camera axis and an ambient term, with
camera motion blur. Runs in the Blender venv (tests/interop/setup_blender.sh), driven by make_cycles_footage.py:

    .venv-blender/bin/python tests/interop/cycles_footage.py SCENE.json OUT_DIR

SCENE.json holds ``width``, ``height``, ``fps``, ``focal_px`` and ``clips``: each with ``name``, ``frames``,
``seed``, ``samples``, ``shutter`` (share of the frame interval), ``textures`` (``front``, ``back``, ``mask``
PNG paths), ``plane_m`` ([x0, x1, y0, y1]: the textures' extent on the plane, metres), ``card_m`` (the card's
convex outline on the plane, metres), ``keys`` (rows of [frame, x, y, z, qw, qx, qy, qz]: the plane's pose at
that, possibly fractional, frame), ``wall`` (``style``, ``rgb`` linear 0-1, ``y_m``), ``light`` (``location``,
``target``, ``size_m``, ``power_w``), ``ambient`` (linear RGB radiance for albedo 1), ``regions`` (per frame, the
[x0, y0, x1, y1] image rectangles to render) and ``silhouette`` (``frames``, ``scale``, ``samples``,
``regions``); with ``preview`` (frames) it renders only those frames and no silhouettes.

Blender's world is Z up; the camera sits at the origin looking along +Y (image x is +X, image up is +Z), a
pinhole of ``focal_px`` px at ``width`` px with the principal point at the picture's centre.

Light is direct only: the lamp (sampled without MIS) and an ambient term in the wall's and the leaf's shaders that
camera rays alone see (a world background would be occluded by the leaf all around it). With the sample pattern
the same in every frame, a pixel the leaf and its shadow do not reach renders as in the plate, bit for bit, so a
frame is rendered only in its regions.

Writes, under OUT_DIR/NAME: plate.png (the wall and lamp without the leaf, whole frame), beauty_NNNN_K.png (frame
N rendered in its region K, black elsewhere) and sil_NNNN.png (RGBA at ``scale`` times the size: the leaf alone,
no motion blur, box filter, whose alpha is its coverage); PNGs are 16-bit, display-referred sRGB ("Standard").
Exit codes: 0 ok, 2 bad arguments.
"""

import json
import math
import sys
from pathlib import Path

import bpy
from mathutils import Vector

SENSOR_MM = 36.0


def _node(tree, kind, **inputs):
    n = tree.nodes.new(kind)
    for k, v in inputs.items():
        n.inputs[k].default_value = v
    return n


def camera(scene, spec):
    data = bpy.data.cameras.new("camera")
    data.sensor_fit = "HORIZONTAL"
    data.sensor_width = SENSOR_MM
    data.lens = spec["focal_px"] * SENSOR_MM / spec["width"]
    data.clip_start, data.clip_end = 0.05, 20.0
    cam = bpy.data.objects.new("camera", data)
    cam.rotation_euler = (math.pi / 2, 0.0, 0.0)  # looks along +Y, its up is +Z
    scene.collection.objects.link(cam)
    scene.camera = cam


def leaf(scene, clip):
    """The leaf: a flat card cut to ``card_m`` (a convex polygon around the outline, in the plane's x, y), its
    textures spanning ``plane_m``, alpha-cut by the mask."""
    x0, x1, y0, y1 = clip["plane_m"]
    card = clip["card_m"]
    mesh = bpy.data.meshes.new("leaf")
    mesh.from_pydata([(x, y, 0.0) for x, y in card], [], [tuple(range(len(card)))])
    uv = mesh.uv_layers.new(name="UVMap")
    for loop in mesh.loops:
        x, y = card[loop.vertex_index]
        uv.data[loop.index].uv = ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0))
    obj = bpy.data.objects.new("leaf", mesh)
    scene.collection.objects.link(obj)
    mat = leaf_material(clip["textures"], clip["ambient"])
    mat.cycles.emission_sampling = "NONE"
    obj.data.materials.append(mat)
    obj.rotation_mode = "QUATERNION"
    obj.cycles.motion_steps = 2  # 5 poses in an exposure: the tumble curves within it
    for f, x, y, z, *q in clip["keys"]:
        obj.location = (x, y, z)
        obj.rotation_quaternion = q
        obj.keyframe_insert("location", frame=f)
        obj.keyframe_insert("rotation_quaternion", frame=f)
    action = obj.animation_data.action
    bag = action.layers[0].strips[0].channelbag(obj.animation_data.action_slot)
    for fc in bag.fcurves:  # the keys are dense: straight lines between them, no overshoot
        for k in fc.keyframe_points:
            k.interpolation = "LINEAR"
    return obj


def _image(tree, path, colour):
    node = tree.nodes.new("ShaderNodeTexImage")
    node.image = bpy.data.images.load(path)
    node.image.colorspace_settings.name = "sRGB" if colour else "Non-Color"
    node.interpolation, node.extension = "Linear", "CLIP"
    return node


def leaf_material(textures, ambient):
    mat = bpy.data.materials.new("leaf")
    mat.use_nodes = True
    t = mat.node_tree
    t.nodes.clear()
    front, back = _image(t, textures["front"], True), _image(t, textures["back"], True)
    mask = _image(t, textures["mask"], False)
    geo = t.nodes.new("ShaderNodeNewGeometry")
    side = _node(t, "ShaderNodeMix")
    side.data_type = "RGBA"
    t.links.new(geo.outputs["Backfacing"], side.inputs["Factor"])
    t.links.new(front.outputs["Color"], side.inputs[6])
    t.links.new(back.outputs["Color"], side.inputs[7])
    colour = side.outputs[2]
    diffuse = t.nodes.new("ShaderNodeBsdfDiffuse")
    through = t.nodes.new("ShaderNodeBsdfTranslucent")  # a leaf lets light through
    glint = _node(t, "ShaderNodeBsdfGlossy", Roughness=0.35)  # and its wax shines a little
    for n in (diffuse, through):
        t.links.new(colour, n.inputs["Color"])
    body = _mix(t, 0.25, diffuse.outputs[0], through.outputs[0])
    body = _mix(t, 0.06, body, glint.outputs[0])
    body = _add(t, body, _emission(t, colour, ambient))
    cut = _node(t, "ShaderNodeMath")  # a hard alpha cut at half coverage of the outline's mask
    cut.operation = "GREATER_THAN"
    cut.inputs[1].default_value = 0.5
    t.links.new(mask.outputs["Color"], cut.inputs[0])
    out = _node(t, "ShaderNodeMixShader")
    t.links.new(cut.outputs[0], out.inputs["Fac"])
    t.links.new(t.nodes.new("ShaderNodeBsdfTransparent").outputs[0], out.inputs[1])
    t.links.new(body, out.inputs[2])
    t.links.new(out.outputs[0], t.nodes.new("ShaderNodeOutputMaterial").inputs["Surface"])
    return mat


def _mix(t, fac, a, b):
    m = _node(t, "ShaderNodeMixShader", Fac=fac)
    t.links.new(a, m.inputs[1])
    t.links.new(b, m.inputs[2])
    return m.outputs[0]


def _add(t, a, b):
    m = t.nodes.new("ShaderNodeAddShader")
    t.links.new(a, m.inputs[0])
    t.links.new(b, m.inputs[1])
    return m.outputs[0]


def _emission(t, colour, ambient):
    """The ambient light a surface of albedo ``colour`` sends back: albedo times the room's radiance, which no
    leaf occludes (so the leaf's effect on the picture stays within its outline and its shadow)."""
    tint = _node(t, "ShaderNodeMix")
    tint.data_type, tint.blend_type = "RGBA", "MULTIPLY"
    tint.inputs["Factor"].default_value = 1.0
    t.links.new(colour, tint.inputs[6])
    tint.inputs[7].default_value = (*ambient, 1.0)
    e = t.nodes.new("ShaderNodeEmission")
    t.links.new(tint.outputs[2], e.inputs["Color"])
    # seen by the camera only: a ray from the wall that met the leaf would otherwise take the leaf's ambient as
    # light bounced off it, all around the leaf
    t.links.new(t.nodes.new("ShaderNodeLightPath").outputs["Is Camera Ray"], e.inputs["Strength"])
    return e.outputs[0]


def _noise(t, coord, scale, detail, roughness=0.55):
    n = _node(t, "ShaderNodeTexNoise", Scale=scale, Detail=detail, Roughness=roughness)
    t.links.new(coord, n.inputs["Vector"])
    return n.outputs["Fac"]


def _math(t, op, a, b):
    m = t.nodes.new("ShaderNodeMath")
    m.operation = op
    for i, v in enumerate((a, b)):
        if isinstance(v, float | int):
            m.inputs[i].default_value = v
        else:
            t.links.new(v, m.inputs[i])
    return m.outputs[0]


def _wobble(t, fac, amount):
    """``amount`` x (noise - 0.5): a zero-mean variation (a noise texture's Fac centres on 0.5)."""
    m = t.nodes.new("ShaderNodeMath")
    m.operation = "MULTIPLY_ADD"  # a * b + c; c must be set, its default is 0.5
    t.links.new(fac, m.inputs[0])
    m.inputs[1].default_value, m.inputs[2].default_value = amount, -0.5 * amount
    return m.outputs[0]


def wall_material(spec, ambient):
    """Paint over plaster or brick: stains and roller grain in the colour, a fine bump that the light rakes."""
    mat = bpy.data.materials.new("wall")
    mat.use_nodes = True
    t = mat.node_tree
    t.nodes.clear()
    coord = t.nodes.new("ShaderNodeTexCoord").outputs["Object"]  # metres on the wall
    stains = _wobble(t, _noise(t, coord, 2.5, 3.0), 0.24)  # broad blotches, +-12 %
    mottle = _wobble(t, _noise(t, coord, 18.0, 2.0), 0.08)  # the roller's patches, +-4 %
    grain = _wobble(t, _noise(t, coord, 260.0, 2.0, 0.7), 0.10)  # paint grain, +-5 %
    shade = _math(t, "ADD", _math(t, "ADD", _math(t, "ADD", stains, mottle), grain), 1.0)
    height = _noise(t, coord, 420.0, 3.0, 0.6)
    if spec["style"] == "brick":  # painted brick: the mortar a little darker and recessed, bricks not all alike
        brick = _node(t, "ShaderNodeTexBrick", Scale=1.0, **{"Mortar Size": 0.009, "Brick Width": 0.215,
                                                             "Row Height": 0.075, "Bias": 0.0, "Mortar Smooth": 0.3})
        brick.inputs["Color1"].default_value = (1, 1, 1, 1)
        brick.inputs["Color2"].default_value = (0.9, 0.9, 0.9, 1)
        brick.inputs["Mortar"].default_value = (0.9, 0.9, 0.9, 1)
        t.links.new(coord, brick.inputs["Vector"])
        shade = _math(t, "MULTIPLY", shade, brick.outputs["Color"])
        height = _math(t, "ADD", _math(t, "MULTIPLY", height, 0.3), _math(t, "SUBTRACT", 1.0, brick.outputs["Fac"]))
    elif spec["style"] == "stucco":
        cells = _node(t, "ShaderNodeTexVoronoi", Scale=90.0)
        t.links.new(coord, cells.inputs["Vector"])
        height = _math(t, "ADD", height, _math(t, "MULTIPLY", cells.outputs["Distance"], 1.5))
    paint = _node(t, "ShaderNodeMix")
    paint.data_type, paint.blend_type = "RGBA", "MULTIPLY"
    paint.inputs["Factor"].default_value = 1.0
    paint.inputs[6].default_value = (*spec["rgb"], 1.0)
    t.links.new(shade, paint.inputs[7])
    bump = _node(t, "ShaderNodeBump", Strength=0.4, Distance=0.0015)
    t.links.new(height, bump.inputs["Height"])
    bsdf = t.nodes.new("ShaderNodeBsdfDiffuse")
    t.links.new(paint.outputs[2], bsdf.inputs["Color"])
    t.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    lit = _add(t, bsdf.outputs[0], _emission(t, paint.outputs[2], ambient))
    t.links.new(lit, t.nodes.new("ShaderNodeOutputMaterial").inputs["Surface"])
    mat.cycles.emission_sampling = "NONE"  # the ambient term is not a lamp
    return mat


def wall(scene, spec, ambient):
    bpy.ops.mesh.primitive_plane_add(size=3.0, location=(0.0, spec["y_m"], 0.0), rotation=(math.pi / 2, 0, 0))
    obj = bpy.context.object
    obj.name = "wall"
    obj.data.materials.append(wall_material(spec, ambient))
    return obj


def light(scene, spec):
    data = bpy.data.lights.new("lamp", "AREA")
    data.shape, data.size, data.energy = "DISK", spec["size_m"], spec["power_w"]
    # Light sampling only: a BSDF-sampled ray towards the lamp from anywhere on the wall could hit the leaf, and
    # the leaf would then change pixels far from itself and its shadow.
    data.cycles.use_multiple_importance_sampling = False
    obj = bpy.data.objects.new("lamp", data)
    obj.location = spec["location"]
    obj.rotation_euler = (Vector(spec["target"]) - Vector(spec["location"])).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(obj)


def settings(scene, spec, clip):
    r = scene.render
    r.engine = "CYCLES"
    r.resolution_x, r.resolution_y, r.resolution_percentage = spec["width"], spec["height"], 100
    r.fps, r.fps_base = int(spec["fps"]), 1.0
    scene.frame_start, scene.frame_end = 0, clip["frames"] - 1
    r.threads_mode, r.threads = "FIXED", 2
    r.use_motion_blur, r.motion_blur_shutter = True, clip["shutter"]
    r.motion_blur_position = "CENTER"  # the frame's time is mid-exposure, as in the truth
    r.use_border, r.use_crop_to_border = False, False
    c = scene.cycles
    c.device, c.samples, c.use_denoising, c.use_adaptive_sampling = "CPU", clip["samples"], False, False
    # The same sample pattern in every frame: a pixel the leaf does not reach renders as in the plate, bit for
    # bit, so a frame needs rendering only where the leaf and its shadow are (the sensor noise is added later).
    c.seed, c.use_animated_seed = clip["seed"], False
    c.max_bounces, c.transparent_max_bounces = 0, 8  # direct light: the lamp; the ambient is in the shaders
    c.caustics_reflective = c.caustics_refractive = False
    c.use_auto_tile, c.use_light_tree = False, False
    r.image_settings.file_format, r.image_settings.color_mode, r.image_settings.color_depth = "PNG", "RGB", "16"
    scene.view_settings.view_transform, scene.view_settings.look = "Standard", "None"
    world = bpy.data.worlds.new("room")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    scene.world = world


def border(scene, spec, rect):
    """Render only ``rect`` (x0, y0, x1, y1 image px, y down) of the picture, the rest left black."""
    w, h = spec["width"], spec["height"]
    x0, y0, x1, y1 = rect
    r = scene.render
    r.use_border = True
    r.border_min_x, r.border_max_x = max(x0 / w, 0.0), min(x1 / w, 1.0)
    r.border_min_y, r.border_max_y = max(1.0 - y1 / h, 0.0), min(1.0 - y0 / h, 1.0)


def still(scene, path, frame):
    scene.frame_set(frame)
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)


def silhouettes(scene, spec, clip, out):
    """The leaf alone at the frames' mid-exposure times: no wall, no blur, a box filter, at ``scale`` x."""
    sil = clip["silhouette"]
    r = scene.render
    r.use_motion_blur, r.film_transparent = False, True
    r.resolution_x, r.resolution_y = spec["width"] * sil["scale"], spec["height"] * sil["scale"]
    r.image_settings.color_mode = "RGBA"
    scene.cycles.pixel_filter_type, scene.cycles.filter_width = "BOX", 1.0  # a pixel's alpha: its coverage
    scene.cycles.samples = sil["samples"]
    for f, rect in zip(sil["frames"], sil["regions"], strict=True):
        border(scene, spec, rect)
        still(scene, out / f"sil_{f:04d}.png", f)


def build(spec, clip, *, with_leaf=True, with_wall=True):
    """A fresh scene of the clip. Each pass starts from one: toggling an object's visibility or the motion blur
    between renders of one scene leaves Cycles with stale motion (the leaf came out blurred over a wide area, or
    not at all)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    settings(scene, spec, clip)
    camera(scene, spec)
    if with_leaf:
        leaf(scene, clip)
    if with_wall:
        wall(scene, clip["wall"], clip["ambient"])
        light(scene, clip["light"])
    return scene


def render_clip(spec, clip, out):
    out.mkdir(parents=True, exist_ok=True)
    still(build(spec, clip, with_leaf=False), out / "plate.png", 0)  # the wall and its light, once
    scene = build(spec, clip)
    for f in clip.get("preview", range(clip["frames"])):
        for k, rect in enumerate(clip["regions"][f]):
            border(scene, spec, rect)
            still(scene, out / f"beauty_{f:04d}_{k}.png", f)
    if "preview" not in clip:  # a look at a few frames has no silhouettes
        silhouettes(build(spec, clip, with_wall=False), spec, clip, out)


def main(argv):
    if len(argv) != 2:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    spec = json.loads(Path(argv[0]).read_text())
    for clip in spec["clips"]:
        render_clip(spec, clip, Path(argv[1]) / clip["name"])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
