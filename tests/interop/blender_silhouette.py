"""Render one frame of a .glb with Blender's Cycles (CPU) through the file's camera, on a transparent film, and
write the alpha silhouette as a PNG (255 where a card covers the pixel). Runs in the Blender venv:

    .venv-blender/bin/python tests/interop/blender_silhouette.py FILE.glb OUT.png --frame 45 --size 320x180 --fps 30

The glTF importer turns MASK materials into alpha-clipped ones (KHR_materials_unlit as an emission-like shader),
so the film's alpha is the cards' cut-out coverage.
"""

import argparse
import sys

import bpy


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("png")
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--size", default="320x180")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--samples", type=int, default=16)
    args = ap.parse_args()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = int(args.fps), 1.0  # keys land on frame = t * fps at import
    bpy.ops.import_scene.gltf(filepath=args.file)
    cameras = [o for o in scene.objects if o.type == "CAMERA"]
    if not cameras:
        print(f"blender_silhouette: {args.file} has no camera", file=sys.stderr)
        return 2
    scene.camera = cameras[0]
    w, h = (int(v) for v in args.size.split("x"))
    scene.render.resolution_x, scene.render.resolution_y = w, h
    scene.render.resolution_percentage = 100
    cam = scene.camera.data
    if cam.type == "PERSP":  # the glTF yfov spans the height, as in the compositor; an orthographic camera's
        cam.sensor_fit = "VERTICAL"  # ortho_scale is already the importer's 2 * max(xmag, ymag), fitted AUTO
    print(f"blender_silhouette: camera {cam.type} ortho_scale {cam.ortho_scale:.6f}", file=sys.stderr)
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = args.samples
    scene.cycles.use_denoising = False
    scene.cycles.filter_width = 0.01  # box-like: a pixel's alpha is its own coverage
    scene.render.film_transparent = True
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    scene.view_settings.view_transform = "Standard"
    scene.frame_set(args.frame)
    scene.render.filepath = args.png
    bpy.ops.render.render(write_still=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
