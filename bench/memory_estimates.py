"""The memory estimates that refuse a job up front (leafusd.memory), against what a run takes, measured in the same run.

Each case runs in a fresh process and measures its peak RSS: ffmpeg's (libx264, preset medium, one thread, on
frames of noise: the most it holds) through the children's rusage, and leafusd's own as the growth of its peak
over the RSS it had before the work (/proc/self/clear_refs resets the peak). It prints the estimate, the measured
peak and their ratio, which must stay at most 1 (the estimate bounds the run) and should not fall far below it.
The cases: x264, drawing a scene, a GIF, drawing a synth clip, reading JSON (floats, empty arrays, strings) and a
USD stage of many time codes or of many instances, and extracting a synth clip.

    python bench/memory_estimates.py            # about a minute, most of it x264 at 3840x2160
    python bench/memory_estimates.py --quick    # without 3840x2160
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

PEAK = """
import re, resource, sys
import numpy as np
sys.path.insert(0, {root!r})
def rss(key):
    return int(re.search(key + r":\\s+(\\d+)", open("/proc/self/status").read()).group(1)) * 1024
def reset():
    open("/proc/self/clear_refs", "w").write("5")
"""

ENCODER = """
from leafusd.files import video
frame = np.random.default_rng(0).integers(0, 255, ({h}, {w}, 3), np.uint8)
with video.VideoWriter("x.mp4", ({w}, {h}), 30, crf=18) as out:
    for i in range(60):
        out.write(np.roll(frame, 3 * i, axis=1))
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024)
"""

DRAWING = """
from leafusd import render
scene = render.read_scene({scene!r})
reset(); base = rss("VmRSS")
for _ in render.iter_frames(scene, range(0, 90, 3), ({w}, {h})): pass
print(rss("VmHWM") - base)
"""

PREVIEW = """
from leafusd import render
from leafusd.files import gif
scene = render.read_scene({scene!r})
frames = list(render.iter_frames(scene, range(90), ({w}, {h})))
noise = np.random.default_rng(1).integers(0, 255, frames[0].shape, np.uint8)
reset(); base = rss("VmRSS")
# every frame differs (noise in a corner), so Pillow keeps every one it is given
gif.write_gif("x.gif", (np.where(np.arange({w})[None, :, None] < 40 + k % 7, noise, f) for _ in range({repeat})
                        for k, f in enumerate(frames)), 30)
print(rss("VmHWM") - base)
"""

CLIP = """
from leafusd import synth
cam = synth.Camera(synth.FOCAL_PX_480 * {w} / 480, {w}, {h}, 0.0)
c = synth.make_conditions({conditions!r}, intruder={conditions!r} == "real")
reset(); base = rss("VmRSS")
for _ in synth.clip_drawing(0, 3, "leaf", cam, 125.0, c, ".mp4")[0]: pass
print(rss("VmHWM") - base)
"""

READING = """
from leafusd.files import jsonio
reset(); base = rss("VmRSS")
doc = jsonio.read_document({path!r})
print(rss("VmHWM") - base)
"""

EXTRACTING = """
from leafusd.extraction.command import extract
reset(); base = rss("VmRSS")
extract([{path!r}], background={background!r}, jobs=1)
print(rss("VmHWM") - base)
"""

STAGE = """
from leafusd import render
from leafusd.exchange import usd_read  # pxr's libraries are loaded before: the limit is on what the reading holds
reset(); base = rss("VmRSS")
scene = render.read_scene({path!r})
print(rss("VmHWM") - base)
"""


def reading_rows(tmp: Path) -> list[tuple[str, int, int]]:
    """Reading JSON of many floats and of many empty arrays (the most per byte), and a USD stage of many time
    codes, against their estimates (``jsonio.reading_memory``, the stage's ``refuse_oversized_matrices``)."""
    import stages

    from leafusd.exchange import usd_read
    from leafusd.files import jsonio
    from leafusd.renderscene import CARD_BYTES_PER_FRAME, CARD_OBJECT_BYTES

    rows = []
    for name, body in (("2M floats", b"0.123456789012345,"), ("2M empty arrays", b"[],"), ("2M strings", b'"ab",')):
        data = b'{"a": [' + body * 2_000_000 + b'0]}'
        (tmp / "r.json").write_bytes(data)
        want = jsonio.reading_memory(len(data), values=data.count(b",") + 1,
                                     containers=data.count(b"[") + data.count(b"{"))
        rows.append((f"reading JSON of {name}", want, run(READING.format(path=str(tmp / "r.json")), tmp)))
    frames = 200_000
    (tmp / "s.usda").write_text(f"#usda 1.0\n(\n    startTimeCode = 0\n    endTimeCode = {frames - 1}\n)\n"
                                'def Mesh "card"\n{\n    point3f[] points = [(0,0,0), (1,0,0), (1,1,0), (0,1,0)]\n'
                                "    int[] faceVertexCounts = [4]\n    int[] faceVertexIndices = [0, 1, 2, 3]\n}\n")
    want = frames * (usd_read.FRAME_BYTES + CARD_BYTES_PER_FRAME) + CARD_OBJECT_BYTES
    rows.append((f"reading a stage of {frames} time codes", want, run(STAGE.format(path=str(tmp / "s.usda")), tmp)))
    count, frames = 100_000, 2
    stages.saved(tmp / "i.usdc", lambda stage: stages.instancer(stage, count, frames))
    want = (frames * (count * CARD_BYTES_PER_FRAME + usd_read.FRAME_BYTES + count * usd_read.INSTANCE_BYTES_PER_FRAME)
            + count * CARD_OBJECT_BYTES)
    rows.append((f"reading {count} instances over {frames} frames", want, run(STAGE.format(path=str(tmp / "i.usdc")),
                                                                              tmp)))
    return rows


def extracting_rows(tmp: Path) -> list[tuple[str, int, int]]:
    """Extracting a synth clip (median and mog2) against ``extraction.command.clip_memory``."""
    import cv2

    from leafusd import synth
    from leafusd.extraction.command import clip_memory
    from leafusd.memory import total

    rows = []
    for w, h in [(480, 420), (960, 840)]:
        synth.synthesize(tmp / f"clips_{w}", clips=1, size=(w, h), codec="mjpg", force=True)
        path = tmp / f"clips_{w}" / "clip_000.avi"
        frames = int(cv2.VideoCapture(str(path)).get(cv2.CAP_PROP_FRAME_COUNT))
        for background in ("median", "mog2"):
            rows.append((f"extracting {frames} frames of {w}x{h}, {background}", total(clip_memory(frames, (w, h))),
                         run(EXTRACTING.format(path=str(path), background=background), tmp)))
    return rows


def run(code: str, cwd: Path) -> int:
    r = subprocess.run([sys.executable, "-c", PEAK.format(root=str(ROOT)) + code], capture_output=True, text=True,
                       cwd=cwd)
    if r.returncode:
        raise SystemExit(r.stderr)
    return int(r.stdout.split()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="leave out 3840x2160")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "tests" / "reference"))
    sys.path.insert(0, str(ROOT / "tests"))  # stages
    import regenerate

    from leafusd import compositor, memory, render, synth
    from leafusd.files import gif, video

    tmp = Path(tempfile.mkdtemp())
    regenerate.export_sample("autumn_street", tmp)
    scene_path = tmp / "autumn_street.glb"
    scene = render.read_scene(scene_path)
    rows = []
    sizes = [(640, 360), (1280, 720), (1920, 1080)] + ([] if args.quick else [(3840, 2160)])
    for w, h in sizes:
        rows.append((f"x264 {w}x{h}", video.encoder_memory((w, h), "h264"), run(ENCODER.format(w=w, h=h), tmp)))
    for w, h in [(960, 540), (1920, 1080)]:
        want = compositor.scene_memory(scene) + 3 * w * h + compositor.drawing_memory((w, h))
        rows.append((f"drawing the street at {w}x{h}", want, run(DRAWING.format(scene=str(scene_path), w=w, h=h),
                                                                  tmp)))
    for (w, h), repeat in [((640, 360), 8), ((1280, 720), 32)]:
        count = 90 * repeat
        rows.append((f"a GIF of {count} frames of {w}x{h}", gif.preview_memory((w, h), count, 30),
                     run(PREVIEW.format(scene=str(scene_path), w=w, h=h, repeat=repeat), tmp)))
    for conditions in ("clean", "real"):
        for w, h in [(480, 420), (960, 840)]:
            rows.append((f"drawing a {conditions} clip at {w}x{h}",
                         synth.DRAW_BASE_BYTES + synth.DRAW_BYTES_PER_PIXEL * w * h,
                         run(CLIP.format(w=w, h=h, conditions=conditions), tmp)))
    rows += reading_rows(tmp) + extracting_rows(tmp)
    print(f"memory estimates against peak RSS (limit {memory.gb(memory.MEMORY_LIMIT)})")
    print(f"  {'case':42} {'estimate':>10} {'measured':>10} {'ratio':>6}")
    for name, want, got in rows:
        print(f"  {name:42} {want / 2**20:8.0f} MB {got / 2**20:8.0f} MB {got / want:6.2f}"
              + ("" if got <= want else "  OVER THE ESTIMATE"))


if __name__ == "__main__":
    main()
