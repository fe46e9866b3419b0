"""Test footage from a renderer we did not write: a few short clips rendered by Blender's Cycles, with exact truth.

Each clip is a real leaf scan (``leafusd/data/sprites``, CC0) on a thin alpha-cut card, falling and swinging
along a path of the Andersen-Pesavento-Wang model (:mod:`leafusd.physics`) while it turns about its own axes
(the chord tilts with the model's angle, the leaf rolls about its chord and the fall plane precesses: some
frames are nearly edge-on), 6-20 cm in front of a procedural painted wall, lit by one disk lamp off the camera
axis and an ambient term. Cycles renders it with motion blur (shutter 0.5 of a frame) at 16 samples; sensor noise
is added (seeded) and the frames are encoded with H.264 (crf 21, grain tuning, yuv420p).

The ambient term is in the wall's and the leaf's shaders, seen by camera rays only, instead of a world background:
a world would be occluded by the leaf all around it (a faint contact shadow), and then the leaf would change every
pixel a little. As it is, the leaf changes the picture only on its card and in its shadow, so a frame is rendered
in those regions only, over a plate of the wall rendered once (:func:`regions`, :func:`compose`, which checks the
regions' edges against the plate): a tenth of the cost of whole frames.

The truth is the exact outline: the card's alpha mask is rasterised from the leaf's outline polygon
(:func:`leafusd.synth.leaf_model`), so projecting that polygon through the pose and the camera at each frame's
mid-exposure time gives the leaf's silhouette. A separate Cycles pass renders the leaf alone (no blur, 4x) at
some frames to check that projection against Blender's own. Like ``leafusd synth``, a clip keeps the leaf
``MARGIN_PX`` inside the picture at every instant of every exposure, and its face never turns below
``MIN_FACING`` of face-on (a clip that would break either is refused, not cut). Its shadow may leave the picture.

Runs in the project's venv; Blender runs in its own (``tests/interop/setup_blender.sh``):

    python tests/interop/make_cycles_footage.py [--out tests/data/cycles] [--blender .venv-blender/bin/python]

It does nothing when ``OUT/source.sha256`` already holds :func:`source_hash`. Blender's output is kept in a
cache, clip by clip, keyed by the Blender script's code, the clip's scene and its textures (``--cache``, default
``~/.cache/leafusd/cycles``), so a change to the noise or the encoding, or to one clip, renders nothing or that
clip again.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from leafusd import __version__, synth
from leafusd.features import polygon_features
from leafusd.files import jsonio

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling below, also when imported by path
from cycles_scene import (  # noqa: E402
    DISTANCE,
    FOCAL,
    FPS,
    FRAMES,
    HEIGHT,
    SHUTTER,
    WIDTH,
    _padded,
    _rect,
    design,
    light_spec,
    poses,
    project,
    quaternions,
    regions,
    rotations,
    textures,
)

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
BLENDER_SCRIPT = HERE / "cycles_footage.py"
SCENE_MODULE = HERE / "cycles_scene.py"
SAMPLES, SEED = 16, 20261218
#: A region's edge may differ from the plate by this much (16-bit): a quarter of an 8-bit step. Embree's hits on
#: the wall move by float rounding when the leaf is in the scene; a cut shadow differs by hundreds.
SEAM = 64
# the silhouette pass: its resolution factor, every how many frames, samples a pixel
SIL_SCALE, SIL_EVERY, SIL_SAMPLES = 4, 6, 16
KEYS_PER_FRAME = 8
#: Sensor noise in display units (0-1): read noise and a shot-noise term, sigma² = READ² + SHOT² · value (about
#: 4 levels of 255 on the mid-grey wall: a phone's sensor at 120 fps, high gain).
READ, SHOT = 2.0 / 255, 5.0 / 255
#: x264 at crf 21 with its grain tuning: without it, or with half the noise, the encoder keeps none of the noise
#: on the still wall (its blocks are skipped), which is not what a phone's bitrate does.
X264 = ["-crf", "21", "-tune", "grain", "-preset", "medium", "-threads", "1"]

#: The clips: leaf, fall (APW inertia, release angle, start time, descent m/s), view (fall-plane yaw and its
#: precession, outline orientation, placement jitter), roll about the chord (mean, amplitude, Hz, phase),
#: wall (style, linear RGB, gap behind the leaf's path) and light (angle off the camera axis, its direction in
#: the picture counter-clockwise from +x, distance m, disk diameter m, direct radiance on the wall for albedo 1)
#: and ambient (linear RGB radiance for albedo 1).
CLIPS = [
    {"sprite": 0, "size_m": 0.085, "inertia": 0.9, "theta0": 0.4, "t_start": 70.0, "descent": 0.42,
     "yaw_deg": 2.0, "precession_deg_s": 6.0, "phi_deg": 15.0, "jitter": (-0.3, 0.2),
     "roll": (-10.0, 62.0, 1.3, 0.3), "wall": ("plaster", (0.62, 0.58, 0.50), 0.06),
     "light": (30.0, 135.0, 1.3, 0.30, 0.30), "ambient": (0.21, 0.22, 0.24)},
    {"sprite": 3, "size_m": 0.08, "inertia": 1.0, "theta0": -0.5, "t_start": 82.0, "descent": 0.45,
     "yaw_deg": -8.0, "precession_deg_s": -12.0, "phi_deg": 200.0, "jitter": (0.2, -0.2),
     "roll": (15.0, 72.0, 1.1, -0.6), "wall": ("brick", (0.55, 0.55, 0.57), 0.10),
     "light": (45.0, 60.0, 1.2, 0.15, 0.32), "ambient": (0.22, 0.22, 0.23)},
    {"sprite": 5, "size_m": 0.09, "inertia": 0.95, "theta0": 0.7, "t_start": 65.0, "descent": 0.40,
     "yaw_deg": 6.0, "precession_deg_s": 10.0, "phi_deg": 95.0, "jitter": (0.0, 0.3),
     "roll": (5.0, 76.0, 1.6, 4.0), "wall": ("stucco", (0.50, 0.56, 0.60), 0.15),
     "light": (35.0, 170.0, 1.4, 0.20, 0.30), "ambient": (0.18, 0.19, 0.21)},
    {"sprite": 6, "size_m": 0.08, "inertia": 1.05, "theta0": -0.2, "t_start": 90.0, "descent": 0.44,
     "yaw_deg": -5.0, "precession_deg_s": 25.0, "phi_deg": 300.0, "jitter": (-0.1, -0.3),
     "roll": (-20.0, 66.0, 1.0, 5.5), "wall": ("plaster", (0.66, 0.63, 0.60), 0.20),
     "light": (40.0, 100.0, 1.3, 0.15, 0.34), "ambient": (0.22, 0.21, 0.20)},
]


def sources() -> list[str]:
    """The files the committed clips come from, relative to the repository: the scripts (the parameters live in
    them) and the sprites they use."""
    scripts = [BLENDER_SCRIPT, SCENE_MODULE, Path(__file__).resolve()]
    sprites = [synth.SPRITE_DIR / f"leaf_{i:02d}.png" for i in sorted({c["sprite"] for c in CLIPS})]
    return [p.relative_to(ROOT).as_posix() for p in scripts + sprites]


def source_hash(root: Path = ROOT) -> str:
    """sha256 of the :func:`sources` under ``root``, each with its path."""
    h = hashlib.sha256()
    for rel in sources():
        h.update(rel.encode() + b"\0" + (root / rel).read_bytes() + b"\0")
    return h.hexdigest()


def clip_scene(i: int, c: dict) -> tuple[dict, dict, dict[str, bytes]]:
    """Clip ``i``: its Blender scene entry (texture paths still to fill), its capture record and its textures."""
    name = f"clip_{i:03d}"
    png, extent, outline, card = textures(c["sprite"], c["size_m"] / 2.0)
    m = design(c, name, card)
    keys_t = (np.arange(-KEYS_PER_FRAME // 2, FRAMES * KEYS_PER_FRAME + KEYS_PER_FRAME // 2)) / KEYS_PER_FRAME
    kc, kr = poses(c, m["fall"], m["rate"], m["origin"], keys_t / FPS)
    fc, fr = poses(c, m["fall"], m["rate"], m["origin"], np.arange(FRAMES) / FPS)
    keys = np.c_[keys_t, kc, quaternions(kr)]
    style, rgb, gap = c["wall"]
    lamp = light_spec(c, fc)
    rects = regions(c, m, card, lamp)
    sil_frames = list(range(0, FRAMES, SIL_EVERY))
    mids = project(fc, fr, outline)
    sil_rects = [_rect(mids[f], 2.0) for f in sil_frames]
    scene = {"name": name, "frames": FRAMES, "seed": SEED + i, "samples": SAMPLES, "shutter": SHUTTER,
             "plane_m": extent, "card_m": card.tolist(), "keys": np.round(keys, 9).tolist(),
             "wall": {"style": style, "rgb": list(rgb), "y_m": DISTANCE + gap},
             "light": lamp, "ambient": list(c["ambient"]), "regions": [[_padded(r) for r in f] for f in rects],
             "silhouette": {"frames": sil_frames, "scale": SIL_SCALE, "samples": SIL_SAMPLES,
                            "regions": sil_rects}}
    record = {"name": name, "frames": FRAMES, "inertia": c["inertia"], "theta0_rad": c["theta0"],
              "t_start": c["t_start"], "rate": m["rate"], "yaw_deg": c["yaw_deg"],
              "precession_deg_s": c["precession_deg_s"], "elevation_deg": 0.0, "phi_deg": c["phi_deg"],
              "size_m": c["size_m"], "distance_m": DISTANCE, "shape": f"leaf_{c['sprite']:02d}.png",
              "offset_m": [float(m["origin"][0]), float(m["origin"][2])],
              "cycles": {"roll_deg_hz_phase": list(c["roll"]), "wall": {"style": style, "rgb": list(rgb), "gap_m": gap},
                         "light": lamp, "ambient": list(c["ambient"]), "samples": SAMPLES, "seed": SEED + i,
                         "min_facing": round(float(m["facing"].min()), 4),
                         "nearest_wall_m": round(m["nearest_wall_m"], 4), "size_px": round(m["size_px"], 2),
                         "travel_px": round(m["travel_px"], 2), "regions": rects,
                         "poses": {"centre_m": np.round(fc, 9).tolist(),
                                   "quaternion_wxyz": np.round(quaternions(fr), 9).tolist()}}}
    return scene, record, png


def recorded_outlines(record: dict) -> np.ndarray:
    """A capture.json clip's truth outlines ((n, k, 2) px) from its recorded poses and leaf: what truth.json
    holds, computed again without Blender."""
    sprite = int(record["shape"].removeprefix("leaf_").removesuffix(".png"))
    outline = synth.leaf_model(sprite).outline * record["size_m"] / 2.0
    p = record["cycles"]["poses"]
    return project(np.array(p["centre_m"]), rotations(np.array(p["quaternion_wxyz"])), outline)


def truth_sequence(record: dict) -> dict:
    """The clip's truth, a features ``sequences[]`` entry, made as ``leafusd synth`` makes its own."""
    return synth.truth_sequence(record["name"], record["name"] + ".mp4", recorded_outlines(record), (WIDTH, HEIGHT))


# ---------------------------------------------------------------------------------------------- rendering
def _code(path: Path) -> bytes:
    """A script's code without its docstrings and comments (what a render depends on), as its AST."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(node, ast.Module | ast.FunctionDef | ast.ClassDef) and body and isinstance(body[0], ast.Expr) \
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree).encode()


def render(scenes: list[dict], pngs: list[dict[str, bytes]], cache: Path, blender: Path) -> list[Path]:
    """Each clip's Blender output folder (plate, regions, silhouettes), from the cache when it has it (keyed by the
    Blender script's code, the clip's scene and its textures), else rendered into it."""
    folders = []
    for scene, png in zip(scenes, pngs, strict=True):
        h = hashlib.sha256(_code(BLENDER_SCRIPT))
        h.update(json.dumps(scene, sort_keys=True).encode())
        for k in sorted(png):
            h.update(hashlib.sha256(png[k]).digest())
        folder = cache / h.hexdigest()[:20]
        folders.append(folder / scene["name"])
        if (folder / "done").is_file():
            print(f"make_cycles_footage: {scene['name']} from the cache {folder}", file=sys.stderr)
            continue
        (folder / "textures").mkdir(parents=True, exist_ok=True)
        paths = {}
        for k, data in png.items():
            paths[k] = str(folder / "textures" / f"{k}.png")
            Path(paths[k]).write_bytes(data)
        spec = {"width": WIDTH, "height": HEIGHT, "fps": FPS, "focal_px": FOCAL,
                "clips": [{**scene, "textures": paths}]}
        (folder / "scene.json").write_text(json.dumps(spec))
        t0 = time.perf_counter()
        r = subprocess.run([str(blender), str(BLENDER_SCRIPT), str(folder / "scene.json"), str(folder)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"Blender failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
        print(f"make_cycles_footage: {scene['name']} rendered in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        (folder / "done").write_text(r.stdout[-2000:])
    return folders


def sensor(frame: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A 16-bit display-referred render ((h, w, 3) BGR) with sensor noise, as 8-bit RGB."""
    v = frame[..., ::-1].astype(np.float32) / 65535.0
    sigma = np.sqrt(READ * READ + SHOT * SHOT * v)
    noisy = v + sigma * rng.standard_normal(v.shape, dtype=np.float32)
    return np.clip(noisy * 255.0 + 0.5, 0, 255).astype(np.uint8)


def encode(path: Path, frames: Iterator[np.ndarray]) -> None:
    """(h, w, 3) uint8 RGB frames -> an H.264 (yuv420p) file, with imageio-ffmpeg's ffmpeg and ``X264``."""
    import imageio_ffmpeg

    tmp = path.with_name(f".{path.name}.tmp.mp4")
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-f", "rawvideo", "-vcodec", "rawvideo",
           "-s", f"{WIDTH}x{HEIGHT}", "-pix_fmt", "rgb24", "-r", f"{FPS:g}", "-i", "-", "-an", "-vcodec", "libx264",
           "-pix_fmt", "yuv420p", *X264, str(tmp)]
    with subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE) as p:
        for frame in frames:
            p.stdin.write(np.ascontiguousarray(frame).tobytes())
        p.stdin.close()
        err = p.stderr.read().decode(errors="replace")
    if p.returncode != 0:
        raise RuntimeError(f"{path}: ffmpeg failed: {err.strip()}")
    tmp.replace(path)


def compose(folder: Path, rects: list[list[int]], f: int) -> np.ndarray:
    """Frame ``f`` of a clip's Blender output: the plate, with each region where the leaf reaches replaced by that
    region's render ((h, w, 3) uint16 BGR).

    Raises
    ------
    RuntimeError
        A render differs from the plate along the edge of the regions' union: the leaf or its shadow reaches
        past it, and the frame would show a seam.
    """
    plate = cv2.imread(str(folder / "plate.png"), cv2.IMREAD_UNCHANGED)
    frame = plate.copy()
    inside = np.zeros(plate.shape[:2], bool)
    for x0, y0, x1, y1 in rects:
        inside[y0:y1, x0:x1] = True
    # the union's own pixels next to a pixel outside it (the frame's border is no seam)
    outside = np.pad(~inside, 1, constant_values=False)
    edge = inside & (outside[:-2, 1:-1] | outside[2:, 1:-1] | outside[1:-1, :-2] | outside[1:-1, 2:])
    for k, (x0, y0, x1, y1) in enumerate(rects):
        part = cv2.imread(str(folder / f"beauty_{f:04d}_{k}.png"), cv2.IMREAD_UNCHANGED)
        frame[y0:y1, x0:x1] = part[y0:y1, x0:x1]
        ring = np.zeros_like(edge)
        ring[y0:y1, x0:x1] = edge[y0:y1, x0:x1]
        diff = np.abs(part.astype(np.int32) - plate)[ring]
        if diff.size and diff.max() > SEAM:
            raise RuntimeError(f"{folder.name} frame {f}: region {k} {rects[k]} differs from the plate on the "
                               f"regions' edge by up to {diff.max()}/65535: the leaf reaches past it")
    return frame


def _mask_measures(a: np.ndarray, theta: float) -> dict[str, float]:
    """Centroid, area (px²) and extents along ``theta`` (half-coverage edge points) of a SIL_SCALE x coverage
    mask, in frame px."""
    from leafusd.features import axis_extents, edge_points

    ys, xs = np.mgrid[0:a.shape[0], 0:a.shape[1]]
    m00 = a.sum()
    l1, l2 = axis_extents(edge_points(a, 0.5) / SIL_SCALE, theta)
    return {"cx": (a * (xs + 0.5)).sum() / m00 / SIL_SCALE, "cy": (a * (ys + 0.5)).sum() / m00 / SIL_SCALE,
            "area": m00 / SIL_SCALE**2, "l1": l1, "l2": l2}


def silhouette_check(folder: Path, outlines: np.ndarray, frames: list[int]) -> dict:
    """Largest differences between Blender's own silhouette pass (the leaf alone, no blur, box-filtered at
    SIL_SCALE x) and the projected truth outline's exact coverage on the same grid, measured alike: centroid,
    area, extents along the truth's axis, and ``mismatch``, the coverage that differs, as a share of the area.
    (Against the polygon's own extents the mask's would be short at sharp lobe tips, where the half-coverage
    isoline retreats from the vertex by a good part of a pixel.)"""
    worst = {"cx": 0.0, "cy": 0.0, "l1": 0.0, "l2": 0.0, "area_ratio": 0.0, "mismatch": 0.0}
    for f in frames:
        a = cv2.imread(str(folder / f"sil_{f:04d}.png"), cv2.IMREAD_UNCHANGED)[..., 3].astype(np.float64) / 65535.0
        ys, xs = np.nonzero(a > 0)
        y0, y1, x0, x1 = max(ys.min() - 4, 0), ys.max() + 5, max(xs.min() - 4, 0), xs.max() + 5
        a = a[y0:y1, x0:x1]
        exact = synth.polygon_coverage(outlines[f] * SIL_SCALE - [x0, y0], x1 - x0, y1 - y0)
        theta = polygon_features(outlines[f])["theta"]
        got, want = _mask_measures(a, theta), _mask_measures(exact, theta)
        diffs = {k: got[k] - want[k] for k in ("cx", "cy", "l1", "l2")}
        diffs["area_ratio"] = got["area"] / want["area"] - 1.0
        diffs["mismatch"] = np.abs(a - exact).sum() / exact.sum()
        worst = {k: max(worst[k], abs(float(v))) for k, v in diffs.items()}
    return {"frames": frames, "scale": SIL_SCALE, **{k: round(v, 5) for k, v in worst.items()}}


# ---------------------------------------------------------------------------------------------- the footage
def write_footage(out: Path, folders: list[Path], records: list[dict], digest: str) -> None:
    """Noise, encode and write the clips, truth.json, capture.json and source.sha256 into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    sequences = []
    for i, rec in enumerate(records):
        rng = np.random.default_rng([SEED, i])
        rects = rec["cycles"]["regions"]
        frames = (sensor(compose(folders[i], rects[f], f), rng) for f in range(rec["frames"]))
        encode(out / f"{rec['name']}.mp4", frames)
        seq = truth_sequence(rec)
        rec["cycles"]["silhouette_check"] = silhouette_check(folders[i], recorded_outlines(rec),
                                                             list(range(0, rec["frames"], SIL_EVERY)))
        sequences.append(seq)
    cam = synth.Camera(FOCAL, WIDTH, HEIGHT, 0.0)
    generator = f"tests/interop/make_cycles_footage.py (Blender Cycles), leafusd {__version__}"
    truth = synth.truth_document(sequences, FPS, "leaf", cam, generator)
    jsonio.write(out / "truth.json", truth, "leafusd.features")
    capture = {"format": "leafusd.capture", "version": 1, "fps": FPS, "frame_size": [WIDTH, HEIGHT],
               "pixel_size": truth["pixel_size"], "kind": "leaf", "seed": SEED, "codec": "h264",
               "generator": generator, "exposure": SHUTTER, "clips": records}
    jsonio.write(out / "capture.json", capture, "leafusd.capture")
    (out / "source.sha256").write_text(digest + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "tests" / "data" / "cycles")
    ap.add_argument("--blender", type=Path, default=ROOT / ".venv-blender" / "bin" / "python")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "leafusd" / "cycles")
    ap.add_argument("--force", action="store_true", help="write the footage even when its hash is current")
    ap.add_argument("--preview", help="render only these frames (e.g. 0,30) of every clip into OUT/preview and "
                    "stop: a quick look, nothing cached or written")
    args = ap.parse_args(argv)
    digest = source_hash()
    stamp = args.out / "source.sha256"
    if not args.force and stamp.is_file() and stamp.read_text().split()[0] == digest:
        print(f"make_cycles_footage: {args.out} is up to date ({digest[:12]})", file=sys.stderr)
        return 0
    scenes, records, pngs = [], [], []
    for i, c in enumerate(CLIPS):
        scene, record, png = clip_scene(i, c)
        scenes.append(scene)
        records.append(record)
        pngs.append(png)
    if args.preview:
        frames = [int(f) for f in args.preview.split(",")]
        scenes = [{**s, "preview": frames} for s in scenes]
        folders = render(scenes, pngs, args.out / "preview", args.blender)
        for rec, folder in zip(records, folders, strict=True):
            for f in frames:
                img = compose(folder, rec["cycles"]["regions"][f], f)
                cv2.imwrite(str(args.out / "preview" / f"{rec['name']}_{f:04d}.png"),
                            sensor(img, np.random.default_rng(f))[..., ::-1])
        return 0
    folders = render(scenes, pngs, args.cache, args.blender)
    write_footage(args.out, folders, records, digest)
    print(f"make_cycles_footage: wrote {len(records)} clips into {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
