"""Compositor speed: 1280x720 frames of the autumn street with 300 visible leaves, from its .glb.

It prints frames per second of compositing on one process and with --jobs 2 (median of --repeat runs over the
same frames), the same for `leafusd render` into a folder of PNGs (where PNG encoding dominates and --jobs 2
pays), and the memory-bandwidth bound measured in the same run: numpy copying and blending (a masked copy) the
same number of pixels that the compositor writes per frame (the backdrop plus every visible card's bounding
box). Target: at least 60 fps of compositing on one process.

    python bench/render_speed.py [--repeat 3] [--frames 140]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from leafusd import export, render
from leafusd.compositor import Compositor
from leafusd.exchange import scenefile
from leafusd.files import jsonio

ROOT = Path(__file__).resolve().parent.parent
SIZE = (1280, 720)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--frames", type=int, default=140)
    args = ap.parse_args()
    patterns = jsonio.read(ROOT / "samples" / "patterns" / "maple.json", "leafusd.patterns")
    # enough leaves that 300 are in view at once in the middle of the shot
    cfg = scenefile.load_scene(ROOT / "samples" / "scenes" / "autumn_street.toml", leaves=330, duration=20.0, fps=30)
    tmp = Path(tempfile.mkdtemp())
    summary = export.export(patterns, cfg, tmp, formats=["glb"])
    tracks = summary["tracks"]
    visible = tracks.visible.sum(axis=0)
    start = int(np.argmax(visible >= 300)) if (visible >= 300).any() else int(np.argmax(visible))
    frames = range(start, min(start + args.frames, tracks.frames))
    scene = render.read_scene(tmp / "autumn_street.glb")
    comp = Compositor(scene, SIZE)
    comp.render(frames[0])
    one, two, png1, png2 = [], [], [], []
    for k in range(args.repeat):
        t = time.perf_counter()
        for f in frames:
            comp.render(f)
        one.append(len(frames) / (time.perf_counter() - t))
        t = time.perf_counter()
        render.render_frames(scene, frames, SIZE, jobs=2)
        two.append(len(frames) / (time.perf_counter() - t))
        for jobs, runs in ((1, png1), (2, png2)):
            t = time.perf_counter()
            render.render_folder(scene, frames, SIZE, tmp / f"png{k}_{jobs}", jobs=jobs)
            runs.append(len(frames) / (time.perf_counter() - t))
    # the bound: the same pixels copied (backdrop) and blended (each card's box, a masked copy), in numpy
    boxes = []
    for f in frames[:5]:
        world = comp._quad_world[f] @ comp._quad_points.transpose(0, 2, 1)
        scr, _ = comp._project(world.transpose(0, 2, 1))
        ok = comp._quad_visible[f] & (np.abs(np.linalg.det(comp._quad_world[f][:, :3, :3])) > 1e-18)
        ext = np.ceil(scr.max(axis=1)) - np.floor(scr.min(axis=1)) + 1
        ext = np.clip(ext, 0, SIZE)
        boxes.append(float(np.prod(ext[ok], axis=1).sum()) - SIZE[0] * SIZE[1])  # the plate is the backdrop
    card_pixels = max(int(np.median(boxes)), 0)
    frame = np.zeros((SIZE[1], SIZE[0], 3), np.uint8)
    plate = np.random.default_rng(0).integers(0, 255, frame.shape, dtype=np.uint8)
    side = int(np.sqrt(card_pixels / 300)) + 1
    patch = np.random.default_rng(1).integers(0, 255, (side, side, 3), dtype=np.uint8)
    mask = np.random.default_rng(2).random((side, side, 1)) > 0.5
    bound = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        for _ in range(len(frames)):
            np.copyto(frame, plate)
            for k in range(300):
                y, x = (k * 37) % (SIZE[1] - side), (k * 91) % (SIZE[0] - side)
                np.copyto(frame[y: y + side, x: x + side], patch, where=mask)
        bound.append(len(frames) / (time.perf_counter() - t))
    print(f"render: {SIZE[0]}x{SIZE[1]}, {int(np.median(visible[list(frames)]))} visible leaves (median), "
          f"frames {frames.start}-{frames.stop - 1} of the .glb")
    print(f"  one process      {statistics.median(one):.1f} fps (target 60)")
    print(f"  --jobs 2         {statistics.median(two):.1f} fps")
    print(f"  to PNG files     {statistics.median(png1):.1f} fps on one process, {statistics.median(png2):.1f} fps "
          "with --jobs 2")
    print(f"  bandwidth bound  {statistics.median(bound):.1f} fps: numpy copying the backdrop and blending 300 "
          f"boxes of {side}x{side} px ({card_pixels:,} card pixels a frame); the compositor runs at "
          f"{statistics.median(one) / statistics.median(bound):.2f}x it")


if __name__ == "__main__":
    main()
