"""Scene synthesis at scale: 100, 1,000 and 10,000 leaves over 10 s at 30 fps.

Each size is built in a fresh process pinned to one core; the script prints the seconds (median of --repeat),
the peak resident memory of that process above its baseline after imports, and the cost per leaf, which stays
flat when the cost grows linearly. Target: 10,000 leaves in under 5 s on one core.

    python bench/scene_scale.py [--sizes 100,1000,10000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, os, resource, statistics, sys, time
os.sched_setaffinity(0, {0})
from leafusd import scene
from leafusd.exchange import scenefile
from leafusd.files import jsonio
patterns = jsonio.read(sys.argv[1], "leafusd.patterns")
cfg = scenefile.load_scene(sys.argv[2], leaves=int(sys.argv[3]), duration=10.0, fps=30)
scene.build_tracks(patterns, scenefile.load_scene(sys.argv[2], leaves=10, duration=1.0))  # warm caches
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
runs = []
for _ in range(int(sys.argv[4])):
    t = time.perf_counter()
    tracks = scene.build_tracks(patterns, cfg)
    runs.append(time.perf_counter() - t)
    del tracks
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"seconds": statistics.median(runs), "peak_mb": (peak - base) / 1024}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="100,1000,10000")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    patterns = os.path.join(root, "samples", "patterns", "maple.json")
    scene_file = os.path.join(root, "samples", "scenes", "autumn_street.toml")
    print("leaves  frames  seconds  peak MB  us per leaf-frame")
    for n in (int(s) for s in args.sizes.split(",")):
        out = subprocess.run([sys.executable, "-c", CHILD, patterns, scene_file, str(n), str(args.repeat)],
                             capture_output=True, text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{n:6d}  {300:6d}  {r['seconds']:7.3f}  {r['peak_mb']:7.1f}  {1e6 * r['seconds'] / (n * 300):10.3f}")
    print("target: 10,000 leaves in under 5 s on one core")


if __name__ == "__main__":
    main()
