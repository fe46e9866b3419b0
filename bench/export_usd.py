"""USD export at scale: 1,000 leaves as Xforms and 10,000 leaves as a PointInstancer, 10 s at 30 fps, as .usdc.

For each it prints the seconds of writing the stage (the tracks are built first and not timed), the time samples
per second, the file size in bytes per time sample and against the raw float payload, and the peak memory of the
process. In the same run it measures the floor of USD's Python API: a bare loop of Sdf.Layer.SetTimeSample calls
inside Sdf.ChangeBlock that writes the same values to the same attributes. Targets: the Xform form within 1.25x
of that floor; the PointInstancer at least 10 million leaf-samples a second; files within 1.5x the raw payload.

    python bench/export_usd.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CHILD = r"""
import json, os, resource, statistics, sys, tempfile, time
import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt
from leafusd import scene
from leafusd.exchange import scenefile, usd_write
from leafusd.files import jsonio
from leafusd.exchange.layout import AssetNames, ExportLayout

root, form, leaves, repeat = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
patterns = jsonio.read(f"{root}/samples/patterns/maple.json", "leafusd.patterns")
cfg = scenefile.load_scene(f"{root}/samples/scenes/autumn_street.toml", leaves=leaves, duration=10.0, fps=30)
tracks = scene.build_tracks(patterns, cfg)
tmp = tempfile.mkdtemp()
names = AssetNames.of(cfg)
layout = ExportLayout(tracks=tracks, name=names.name, folder=tmp, species=names.species, textures=names.textures,
                      background=None, instancing=form)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
runs = []
for k in range(repeat):
    path = f"{tmp}/s{k}.usdc"
    t = time.perf_counter()
    usd_write.write_stage(path, layout)
    runs.append(time.perf_counter() - t)
size = os.path.getsize(path)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
frames = tracks.frames
if form == "xform":
    samples = 3 * leaves * frames  # translate, orient, scale at every frame (visibility steps not counted)
    payload = leaves * frames * (12 + 32 + 12)  # float3 + quatd + float3
    # the floor: the same values through bare SetTimeSample calls, one attribute spec per op, no prims
    floor_runs = []
    for _ in range(repeat):
        layer = Sdf.Layer.CreateAnonymous(".usdc")
        paths = []
        for i in range(leaves):
            prim = Sdf.CreatePrimInLayer(layer, f"/W/l{i}")
            paths.append([Sdf.AttributeSpec(prim, n, t).path for n, t in (
                ("xformOp:translate", Sdf.ValueTypeNames.Float3), ("xformOp:orient", Sdf.ValueTypeNames.Quatd),
                ("xformOp:scale", Sdf.ValueTypeNames.Float3))])
        pos, quat = tracks.position.astype(np.float32), tracks.orientation
        sc = tracks.exported_scale().astype(np.float32)
        t = time.perf_counter()
        with Sdf.ChangeBlock():
            for i, (tp, op, sp) in enumerate(paths):
                p, q, s = pos[i].tolist(), quat[i].tolist(), sc[i].tolist()
                for f in range(frames):
                    layer.SetTimeSample(tp, float(f), Gf.Vec3f(*p[f]))
                    layer.SetTimeSample(op, float(f), Gf.Quatd(*q[f]))
                    layer.SetTimeSample(sp, float(f), Gf.Vec3f(*s[f]))
        floor_runs.append(time.perf_counter() - t)
    floor = statistics.median(floor_runs)
else:
    samples = 6 * frames  # positions, orientations, scales, velocities, protoIndices, invisibleIds per frame
    payload = leaves * frames * (12 + 8 + 12 + 12 + 4)  # float3, quath, float3, float3, int
    # the floor: the same arrays, already frame-major and converted, handed to USD and saved
    frame_major = [np.ascontiguousarray(np.swapaxes(a, 0, 1)) for a in (
        tracks.position.astype(np.float32), tracks.orientation[..., [1, 2, 3, 0]].astype(np.float16),
        tracks.scale.astype(np.float32), tracks.velocity.astype(np.float32))]
    proto = np.ascontiguousarray(np.where(tracks.front, 0, 1).T.astype(np.int32))
    hidden = np.ascontiguousarray((~tracks.visible).T)
    ids = np.arange(leaves, dtype=np.int64)
    kinds = (Vt.Vec3fArray, Vt.QuathArray, Vt.Vec3fArray, Vt.Vec3fArray)
    floor_runs = []
    for k in range(repeat):
        layer = Sdf.Layer.CreateNew(f"{tmp}/floor{k}.usdc")
        prim = Sdf.CreatePrimInLayer(layer, "/W/instancer")
        paths = [Sdf.AttributeSpec(prim, n, t).path for n, t in (
            ("positions", Sdf.ValueTypeNames.Point3fArray), ("orientations", Sdf.ValueTypeNames.QuathArray),
            ("scales", Sdf.ValueTypeNames.Float3Array), ("velocities", Sdf.ValueTypeNames.Vector3fArray),
            ("protoIndices", Sdf.ValueTypeNames.IntArray), ("invisibleIds", Sdf.ValueTypeNames.Int64Array))]
        t = time.perf_counter()
        with Sdf.ChangeBlock():
            for f in range(frames):
                for path, kind, a in zip(paths, kinds, frame_major):
                    layer.SetTimeSample(path, float(f), kind.FromNumpy(a[f]))
                layer.SetTimeSample(paths[4], float(f), Vt.IntArray.FromNumpy(proto[f]))
                layer.SetTimeSample(paths[5], float(f), Vt.Int64Array.FromNumpy(ids[hidden[f]]))
        layer.Save()
        floor_runs.append(time.perf_counter() - t)
    floor = statistics.median(floor_runs)
print(json.dumps({"seconds": statistics.median(runs), "samples": samples, "leaf_samples": leaves * frames,
                  "bytes": size, "payload": payload, "peak_mb": (peak - base) / 1024, "floor": floor}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    import os

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for form, leaves in (("xform", 1000), ("pointinstancer", 10000)):
        r = subprocess.run([sys.executable, "-c", CHILD, root, form, str(leaves), str(args.repeat)],
                           capture_output=True, text=True)
        if r.returncode:
            raise SystemExit(r.stderr)
        d = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"\n{form}: {leaves} leaves x 300 frames, .usdc")
        print(f"  write            {d['seconds']:.2f} s (median of {args.repeat})")
        print(f"  time samples     {d['samples'] / d['seconds'] / 1e6:.3f} million a second")
        print(f"  leaf-samples     {d['leaf_samples'] / d['seconds'] / 1e6:.2f} million a second"
              + ("  (target 10)" if form == "pointinstancer" else ""))
        print(f"  file             {d['bytes']:,} bytes, {d['bytes'] / d['leaf_samples']:.1f} bytes per leaf-sample, "
              f"{d['bytes'] / d['payload']:.2f}x the raw float payload (target 1.5x)")
        print(f"  peak memory      {d['peak_mb']:.0f} MB above the tracks")
        if form == "xform":
            print(f"  API floor        {d['samples'] / d['floor'] / 1e6:.3f} million samples a second "
                  f"(bare SetTimeSample in a ChangeBlock); leafusd takes {d['seconds'] / d['floor']:.2f}x it "
                  "(target 1.25x)")
        else:
            print(f"  USD floor        {d['leaf_samples'] / d['floor'] / 1e6:.2f} million leaf-samples a second "
                  f"(ready frame-major arrays: FromNumpy, SetTimeSample, Save); leafusd takes "
                  f"{d['seconds'] / d['floor']:.2f}x it")


if __name__ == "__main__":
    main()
