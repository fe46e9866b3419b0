"""Render one frame of an exported USD stage with Blender's Cycles (CPU), through the stage's own camera.

Runs in the Blender venv (tests/interop/setup_blender.sh), not in .venv:

    .venv-blender/bin/python docs/blender_render.py out/autumn_street.usdc docs/images/blender.png [--frame 120]
"""

import argparse

import bpy


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("stage")
    ap.add_argument("png")
    ap.add_argument("--frame", type=int, default=120)
    ap.add_argument("--size", default="960x540")
    args = ap.parse_args()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.usd_import(filepath=args.stage)
    scene = bpy.context.scene
    scene.camera = next(o for o in scene.objects if o.type == "CAMERA")
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 16
    w, h = (int(v) for v in args.size.split("x"))
    scene.render.resolution_x, scene.render.resolution_y = w, h
    scene.world = bpy.data.worlds.new("light")
    scene.world.color = (0.6, 0.6, 0.6)  # soft uniform light on the cards
    scene.view_settings.view_transform = "Standard"
    scene.frame_set(args.frame)
    scene.render.filepath = args.png
    bpy.ops.render.render(write_still=True)


if __name__ == "__main__":
    main()
