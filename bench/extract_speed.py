"""Speed of `leafusd extract` against decoding alone, on the same clips in the same run.

Prints frames per second of: decoding alone (OpenCV into one reused buffer, the floor), pinned to one core;
leafusd's reader (decode, RGB, one array a clip); extraction pinned to one core; extraction with --jobs 2 on two
cores, where one clip decodes while another is segmented; and the naive approach, a per-pixel float median of
every frame, for context. Ratios are against one-core decoding; each figure is the median of --repeat runs.
Targets: extraction at least 0.5x decode speed on one core, at least 0.9x with decoding overlapped, on tripod
footage. Then the same clips shaken by the camera (1.5 px), which are registered frame by frame: their
extraction should take at most twice as long as the tripod clips'. Last, with the texture cues at work (issue 22):
a veined leaf casting its shadow on a textured wall, where the shadow test judges the changed pixels by the wall's
texture seen through them; its extraction on one core against its own decoding on one core, target 0.5x.

    python bench/extract_speed.py [--clips 24] [--codec ffv1|h264|both] [--repeat 3] [--no-textured]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np
import timing  # bench/timing.py, beside this script

from leafusd import extract, synth
from leafusd.files import video


def decode_only(paths: list[Path]) -> int:
    """The floor: OpenCV decoding into one reused BGR buffer, no conversion, nothing kept."""
    n = 0
    for p in paths:
        cap = cv2.VideoCapture(str(p))
        buf = None
        while True:
            ok, buf = cap.read(buf)
            if not ok:
                break
            n += 1
        cap.release()
    return n


def naive(paths: list[Path]) -> None:
    for p in paths:
        frames = video.read_clip(p).frames
        bg = np.median(frames.astype(np.float32), axis=0).astype(np.uint8)
        seg = extract.Segmenter(bg, frames[len(frames) // 2])
        for f in frames:
            seg.regions(f, bg)


def on_cores(cores: set[int], fn):
    """Run ``fn`` with this process (and the decoder threads it starts) pinned to ``cores``."""
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, cores)
    try:
        return fn()
    finally:
        os.sched_setaffinity(0, before)


def bench(folder: Path, repeat: int) -> float:
    paths = sorted(p for p in folder.iterdir() if p.suffix in (".avi", ".mp4"))
    frames = sum(len(video.read_clip(p).frames) for p in paths)  # also warms the file cache
    one_core, two_cores = {0}, {0, 1}
    decode = on_cores(one_core, lambda: timing.median_seconds(lambda: decode_only(paths), repeat))
    decode2 = on_cores(two_cores, lambda: timing.median_seconds(lambda: decode_only(paths), repeat))
    reader = on_cores(one_core, lambda: timing.median_seconds(lambda: [video.read_clip(p) for p in paths], repeat))
    one = on_cores(one_core, lambda: timing.median_seconds(lambda: extract.extract(paths, jobs=1), repeat))
    two = on_cores(two_cores, lambda: timing.median_seconds(lambda: extract.extract(paths, jobs=2), repeat))
    slow = on_cores(one_core, lambda: timing.median_seconds(lambda: naive(paths[:3]), 1)) * len(paths) / 3
    fps = {k: frames / v for k, v in {"decode": decode, "one": one, "two": two, "naive": slow}.items()}
    print(f"\n{folder.name}: {len(paths)} clips, {frames} frames of 480x420")
    print(f"  decode only, one core       {fps['decode']:8.1f} fps")
    print(f"  decode only, two cores      {frames / decode2:8.1f} fps  (the decoder's own threads)")
    print(f"  leafusd reader, one core    {frames / reader:8.1f} fps  (decode, RGB, one array a clip)")
    print(f"  extract, one core           {fps['one']:8.1f} fps  {fps['one'] / fps['decode']:.2f}x decode "
          "(target 0.5x)")
    print(f"  extract, --jobs 2           {fps['two']:8.1f} fps  {fps['two'] / fps['decode']:.2f}x decode "
          "(target 0.9x; two cores, --jobs 2)")
    print(f"  naive float median          {fps['naive']:8.1f} fps  {fps['naive'] / fps['decode']:.2f}x decode "
          "(one core)")
    return one


def bench_shaken(folder: Path, repeat: int, tripod_seconds: float) -> None:
    paths = sorted(p for p in folder.iterdir() if p.suffix in (".avi", ".mp4"))
    frames = sum(len(video.read_clip(p).frames) for p in paths)
    one = on_cores({0}, lambda: timing.median_seconds(lambda: extract.extract(paths, jobs=1), repeat))
    print(f"\n{folder.name}: the same clips, shaken by 1.5 px, registered frame by frame")
    print(f"  extract, one core           {frames / one:8.1f} fps  {one / tripod_seconds:.2f}x the tripod clips' time "
          "(target at most 2x)")


#: The textured set: a veined leaf (contrast 0.7) and its shadow cast by geometry (light 50 degrees off the axis,
#: the leaf 0.22 m from the wall) on a wall of texture 0.25, as bench/extract_accuracy.py's detached-shadow set.
TEXTURED = {"texture": "veins", "texture_contrast": 0.7, "wall_texture": 0.25, "light_angle": 50.0,
            "wall_distance": 0.22}


def bench_textured(folder: Path, repeat: int) -> float:
    """Extraction on one core against decoding on one core, the texture cues at work; returns the ratio."""
    paths = sorted(p for p in folder.iterdir() if p.suffix in (".avi", ".mp4"))
    frames = sum(len(video.read_clip(p).frames) for p in paths)  # also warms the file cache
    decode = on_cores({0}, lambda: timing.median_seconds(lambda: decode_only(paths), repeat))
    one = on_cores({0}, lambda: timing.median_seconds(lambda: extract.extract(paths, jobs=1), repeat))
    ratio = decode / one
    print(f"\n{folder.name}: {len(paths)} clips, {frames} frames: a veined leaf and its shadow on a textured wall "
          "(the texture cues at work)")
    print(f"  decode only, one core       {frames / decode:8.1f} fps")
    print(f"  extract, one core           {frames / one:8.1f} fps  {ratio:.2f}x decode (target 0.5x)")
    return ratio


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", type=int, default=24)
    ap.add_argument("--codec", default="both", choices=["ffv1", "h264", "both"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=777)
    ap.add_argument("--no-textured", action="store_true", help="skip the textured set (the texture cues at work)")
    args = ap.parse_args()
    codecs = ["ffv1", "h264"] if args.codec == "both" else [args.codec]
    with tempfile.TemporaryDirectory() as tmp:
        for codec in codecs:
            folder = Path(tmp) / codec
            synth.synthesize(folder, clips=args.clips, seed=args.seed, codec=codec, jobs=2)
            tripod = bench(folder, args.repeat)
            shaken = Path(tmp) / f"{codec}-shaken"
            synth.synthesize(shaken, clips=args.clips, seed=args.seed, codec=codec, jobs=2,
                             conditions=synth.make_conditions(shake=1.5))
            bench_shaken(shaken, args.repeat, tripod)
            if not args.no_textured:
                textured = Path(tmp) / f"{codec}-textured"
                synth.synthesize(textured, clips=args.clips, seed=args.seed, codec=codec, jobs=2,
                                 conditions=synth.make_conditions(**TEXTURED))
                bench_textured(textured, args.repeat)


if __name__ == "__main__":
    main()
