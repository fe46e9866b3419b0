"""glTF export at scale: 1,000 leaves over 10 s at 30 fps as .glb, for both sample scenes.

For each scene (the autumn street in sprite mode, whose sides swap at every swing, and the cherry blossom in tilt
mode, whose cards turn over) it prints the seconds of writing the .glb (the tracks are built first and not
timed; median of --repeat runs), the file's bytes, and their ratio to the raw float payload of the animation
(per leaf and frame: translation float3, rotation float4, scale float3, 40 bytes). The file also holds the side
keys, the JSON and the embedded textures; each is printed. The physical floor measured in the same run is
writing the same payload bytes as one file. Targets: under 1 s; at most 1.1x the raw payload.

    python bench/export_gltf.py [--repeat 3] [--leaves 1000]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import struct
import tempfile
import time
from pathlib import Path

import numpy as np

from leafusd import export
from leafusd.exchange import gltf_write, scenefile
from leafusd.exchange.layout import AssetNames, ExportLayout
from leafusd.files import image, jsonio

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--leaves", type=int, default=1000)
    args = ap.parse_args()
    for scene in ("autumn_street", "cherry_blossom"):
        run_scene(scene, args.leaves, args.repeat)


def run_scene(scene: str, leaves: int, repeat: int) -> None:
    patterns = jsonio.read(ROOT / "samples" / "patterns" / "maple.json", "leafusd.patterns")
    cfg = scenefile.load_scene(ROOT / "samples" / "scenes" / f"{scene}.toml", leaves=leaves, duration=10.0, fps=30)
    tmp = Path(tempfile.mkdtemp())
    # the textures, written once as an export writes them; the timing is the .glb writer's
    summary = export.export(patterns, cfg, tmp, formats=["usda"], name="prep")
    tracks = summary["tracks"]
    plate = None
    if cfg.background is not None:
        bg = image.read_rgb(tmp / "textures" / "background.png")
        plate = bg.shape[1] / bg.shape[0]
    layout = ExportLayout.of(tracks, AssetNames.of(cfg, "bench"), folder=tmp, plate_aspect=plate)
    runs, floor_runs = [], []
    payload = np.concatenate([tracks.position.astype(np.float32).ravel(), tracks.orientation.astype(np.float32).ravel(),
                              tracks.scale.astype(np.float32).ravel()])
    for k in range(repeat):
        t = time.perf_counter()
        gltf_write.write_gltf(tmp / f"run{k}.glb", layout)
        runs.append(time.perf_counter() - t)
        t = time.perf_counter()
        with open(tmp / f"floor{k}.bin", "wb") as f:
            f.write(payload.tobytes())
        floor_runs.append(time.perf_counter() - t)
    path = tmp / "run0.glb"
    size = path.stat().st_size
    data = path.read_bytes()
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20: 20 + jlen])
    images = sum(doc["bufferViews"][im["bufferView"]]["byteLength"] for im in doc["images"])
    raw = payload.nbytes
    frames = tracks.frames
    seconds = statistics.median(runs)
    steps = [s for s in doc["animations"][0]["samplers"] if s.get("interpolation") == "STEP"]
    side = sum(doc["accessors"][a]["count"] * 4 for a in {s["input"] for s in steps}) + sum(
        doc["accessors"][a]["count"] * 12 for a in {s["output"] for s in steps})
    print(f"\n{scene} ({tracks.mode} mode): {len(tracks.ids)} leaves x {frames} frames, .glb")
    print(f"  write            {seconds:.2f} s (median of {repeat}; target under 1 s)")
    print(f"  floor            {statistics.median(floor_runs):.3f} s to write the raw payload as one file; "
          f"leafusd takes {seconds / statistics.median(floor_runs):.0f}x it")
    print(f"  file             {size:,} bytes: {size / raw:.3f}x the raw payload of {raw:,} bytes (target 1.1x)")
    print(f"    side keys      {side:,} bytes (STEP scales: each leaf's key times, and the shared 0/1 outputs)")
    print(f"    JSON           {jlen:,} bytes ({jlen / len(tracks.ids):.0f} per leaf)")
    print(f"    textures       {images:,} bytes (embedded PNGs)")
    print(f"    without them   {(size - images) / raw:.3f}x the raw payload")
    for p in tmp.glob("*"):
        if p.is_file():
            os.remove(p)


if __name__ == "__main__":
    main()
