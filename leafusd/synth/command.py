"""The command: ``synthesize`` writes clips, truth.json and capture.json, each clip drawn and encoded in a worker
process; and what a clip of a size holds while it is drawn, refused over the memory limit before anything starts."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .. import __version__, memory
from ..errors import InputError, check_choice, check_seed
from ..files import atomic, jsonio, publish, video
from ..memory import Need
from ..parallel import check_jobs, ordered_map
from . import appearance
from .camera import Camera, frame_camera
from .conditions import CLEAN, Conditions, condition_rng, make_conditions
from .design import design_clip
from .draw import draw_clip
from .models import object_model
from .params import KINDS, MAX_FPS, MIN_FPS
from .truth import truth_document, truth_sequence

#: The smallest frame side: a clip's margins and a leaf of the smallest size must fit.
MIN_SIDE = 64
#: The largest: 4096 px (4K) a side; a clip of such frames already holds about 4 GB while it is drawn.
MAX_SIDE = 4096


#: What drawing a clip holds at its peak, bytes a frame pixel (the plate, the light, the frame being drawn in
#: float32, the noise) over ``DRAW_BASE_BYTES`` (the clip's design, its polygons, and what the first clip of a
#: process loads: the physics' and the conditions' modules), besides its encoder: peak RSS measured at 480x420 to
#: 2048x1792, 90-96 a pixel with no condition and 134-144 with every one, and 54-65 MiB over that at 480x420 (72-95
#: MB in all: `bench/memory_estimates.py` measures it again).
DRAW_BYTES_PER_PIXEL = 160
DRAW_BASE_BYTES = 80 * 2**20


def synth_memory(size: tuple[int, int], *, codec: str = "h264", jobs: int = 1) -> list[Need]:
    """What ``jobs`` processes drawing and encoding clips of ``size`` (width, height) with ``codec`` hold at their
    peak: each draws one clip, a frame at a time, into its own encoder."""
    pixels = int(size[0]) * int(size[1])
    grows = "jobs" if jobs > 1 else "size"
    return [Need(f"drawing on {jobs} process{'es' if jobs > 1 else ''}",
                 jobs * (DRAW_BASE_BYTES + DRAW_BYTES_PER_PIXEL * pixels), grows),
            Need(f"{jobs} {codec} encoder{'s' if jobs > 1 else ''}", jobs * video.encoder_memory(size, codec), grows)]


#: What the run keeps of each clip until truth.json and capture.json are written: its truth sequence and its
#: parameters (23 KB measured for a clip of 90 frames, the most a clip has), its job, and their JSON text.
CLIP_RECORD_BYTES = 64 * 2**10


def _refuse_oversized(size: tuple[int, int], *, codec: str, jobs: int, where: str | Path, clips: int = 1) -> int:
    """Bytes :func:`synth_memory` and the ``clips``' records add up to, or an InputError naming ``where`` with the
    figure and the option that brings it under the limit: fewer ``clips`` when their records alone pass it, else
    :func:`leafusd.memory.advice_to_fit`'s fewer ``jobs`` or a smaller ``size``."""
    records = Need(f"{clips} clips' truth and parameters", clips * CLIP_RECORD_BYTES, "clips")
    memory.refuse_over_limit([records], what=f"{where}: {clips} clips", remedy=(
        f"use fewer clips=N (at most {memory.MEMORY_LIMIT // CLIP_RECORD_BYTES:,})", "clips"))

    def needs(j: int, _frames: int, wh: tuple[int, int]) -> list[Need]:
        return [*synth_memory(wh, codec=codec, jobs=j), records]

    return memory.refuse_over_limit(
        needs(jobs, 0, size), what=f"{where}: clips of {size[0]}x{size[1]}, {jobs} at a time,",
        remedy=memory.advice_to_fit(needs, jobs=jobs, size=size, min_side=MIN_SIDE,
                                    otherwise=("use a smaller size=WxH", "size")))


def clip_frames(
    i: int, *, seed: int = 0, fps: float = 125.0, size: tuple[int, int] = (480, 420), kind: str = "leaf",
    conditions: Conditions = CLEAN,
) -> tuple[np.ndarray, np.ndarray, dict, dict]:
    """Design and render clip ``i`` of ``seed`` without writing it.

    Returns
    -------
    frames : (n, h, w, 3) uint8 RGB; outlines : (n, k, 2) truth outlines, px; params : the clip's capture.json
    entry (with its ``conditions``); the truth sequence (a features ``sequences[]`` entry)
    """
    check_choice("kind", kind, KINDS)
    appearance.check_texture(conditions.texture, kind)
    drawing, outlines, params, seq = clip_drawing(i, seed, kind, frame_camera(size), fps, conditions,
                                                  video.CODECS["h264"][1])
    frames = np.empty((len(outlines), size[1], size[0], 3), np.uint8)
    for f, frame in enumerate(drawing):
        frames[f] = frame
    return frames, outlines, params(), seq


def clip_drawing(i: int, seed: int, kind: str, cam: Camera, fps: float, cond: Conditions,
                 suffix: str) -> tuple[Iterator[np.ndarray], np.ndarray, Callable[[], dict], dict]:
    """Clip ``i`` of ``seed`` designed, its frames still to draw: (frames iterator, outlines, params(), truth
    sequence), where ``params()`` gives the capture.json entry once the frames have all been drawn and ``suffix``
    is its video file's."""
    rng = np.random.default_rng([seed, i])
    name = f"clip_{i:03d}"
    model = object_model(kind, rng)
    p, fall = design_clip(name, kind, model, cam, fps, rng)
    frames, outlines, drawn = draw_clip(p, fall, model, kind, cam, fps, rng, cond,
                                        lambda key: condition_rng(seed, i, key))

    def params() -> dict:
        return {**asdict(p), "offset_m": list(p.offset_m), "conditions": drawn}

    return frames, outlines, params, truth_sequence(name, name + suffix, outlines, (cam.width, cam.height))


@dataclass(frozen=True)
class ClipJob:
    """One worker's clip: clip ``index`` of ``seed``, drawn by ``cam`` at ``fps`` and encoded with ``codec``
    into the folder ``out``."""

    out: Path
    index: int
    seed: int
    kind: str
    cam: Camera
    fps: float
    codec: str
    conditions: Conditions


def _make_clip(job: ClipJob) -> tuple[dict, dict]:
    """Design and render a job's clip, each frame encoded as it is drawn; returns its truth sequence and its
    parameters."""
    suffix = video.CODECS[job.codec][1]
    frames, _, params, seq = clip_drawing(job.index, job.seed, job.kind, job.cam, job.fps, job.conditions, suffix)
    video.write_video(job.out / seq["source"], frames, job.fps, codec=job.codec)
    return seq, params()


def _is_footage(path: str) -> bool:
    """Whether ``path`` (in an output folder, relative) is footage: what synth writes, and a new run replaces."""
    return "/" not in path and (path.startswith("clip_") or path in ("truth.json", "capture.json"))


def _prepare_folder(out: Path, *, force: bool) -> None:
    """Refuse a folder that holds footage unless ``force``, and remove the temporaries that a killed run (of an
    earlier version, which wrote in place) left beside it."""
    footage = publish.held(out, ["clip_*", "truth.json", "capture.json"], files_only=True)
    publish.refuse_filled(out, footage, force=force, what="footage", remedy="pass force=True to overwrite it")
    if not out.is_dir():
        return
    stems = {m.group(1) for e in out.iterdir() if (m := re.match(r"\.(clip_\d{3,})\.", e.name))}
    for suffix in {s for _, s in video.CODECS.values()}:
        atomic.remove_stale([out / f"{stem}{suffix}" for stem in stems], suffix=suffix)
    atomic.remove_stale([out / "truth.json", out / "capture.json"])


def synthesize(
    out_dir: str | Path, *, clips: int = 70, seed: int = 0, fps: float = 125.0, size: tuple[int, int] = (480, 420),
    kind: str = "leaf", codec: str = "h264", jobs: int = 1, progress: Callable[[int, int], None] | None = None,
    conditions: Conditions | str = "clean", force: bool = False,
) -> dict:
    """Write ``clips`` video clips, ``truth.json`` and ``capture.json`` into ``out_dir``.

    A folder that already holds footage (``clip_*`` files, truth.json, capture.json) is refused unless ``force``.
    The footage is written into a staging folder and replaces the old footage whole, in one step
    (:func:`leafusd.files.publish.publishing`): no stale clip is left beside a new truth.json, and a failure or a
    kill leaves the folder as it was. The folder's other files stay.

    Clip ``i`` depends only on ``(seed, i)``: the same seed gives the same clips whatever their count.

    ``conditions`` are the run's :class:`Conditions` (which says what each does): :func:`make_conditions` gives a
    preset with any condition overridden, and a preset's name stands for the preset itself ("clean": none; "real":
    colour, shadow, flicker 0.06, shake 1 px, exposure 0.5; "hard": real's shadow, flicker, shake and exposure, and
    every clip draws its own camera (colour or grey), texture, tone, wall and light, see
    :func:`appearance.mix_draw`). No condition changes the motion or the truth: each draws from its own generator.

    Returns
    -------
    The truth document (leafusd.features).
    """
    check_choice("kind", kind, KINDS)
    check_choice("codec", codec, video.CODECS)
    cond = make_conditions(conditions) if isinstance(conditions, str) else conditions
    appearance.check_texture(cond.texture, kind)
    if clips < 1:
        raise InputError(f"clips must be at least 1; got {clips}", parameter="clips")
    jobs = check_jobs(jobs)
    _check_frames(fps, size, codec)
    check_seed(seed)
    _refuse_oversized(size, codec=codec, jobs=min(jobs, clips), where=out_dir, clips=clips)
    out = Path(out_dir)
    _prepare_folder(out, force=force)
    cam = frame_camera(size)
    with publish.publishing(out, replaces=_is_footage) as staging:
        work = [ClipJob(staging, i, seed, kind, cam, fps, codec, cond) for i in range(clips)]
        results = list(ordered_map(_make_clip, work, jobs=jobs, progress=progress))
        sequences = [r[0] for r in results]
        params = [r[1] for r in results]
        truth = truth_document(sequences, fps, kind, cam, f"leafusd synth {__version__}")
        jsonio.write(staging / "truth.json", truth, "leafusd.features")
        capture = {"format": "leafusd.capture", "version": 1, "fps": fps, "frame_size": [cam.width, cam.height],
                   "pixel_size": truth["pixel_size"], "kind": kind, "seed": seed, "codec": codec,
                   "generator": f"leafusd synth {__version__}", "exposure": cond.exposure,
                   "conditions": cond.record(), "clips": params}
        jsonio.write(staging / "capture.json", capture, "leafusd.capture")
    return truth


def _check_frames(fps: float, size: tuple[int, int], codec: str) -> None:
    """Refuse a frame rate no clip can have and a frame size out of bounds or odd for H.264."""
    if not (np.isfinite(fps) and fps >= MIN_FPS):
        raise InputError(f"fps must be a number of at least {MIN_FPS:g} (the shortest clip then gets the two frames "
                         f"its truth needs); got {fps}", parameter="fps")
    if fps > MAX_FPS:  # refused at once: past it, each clip's design tries its 320 views for about 25 s in vain
        raise InputError(f"fps must be at most {MAX_FPS:g}, a scene's highest frame rate; got {fps:g}",
                         parameter="fps")
    width, height = size
    if width < MIN_SIDE or height < MIN_SIDE:
        raise InputError(f"size must be at least {MIN_SIDE}x{MIN_SIDE} px; got {width}x{height}", parameter="size")
    if width > MAX_SIDE or height > MAX_SIDE:
        raise InputError(f"size must be at most {MAX_SIDE}x{MAX_SIDE} px; got {width}x{height}", parameter="size")
    if codec == "h264" and (width % 2 or height % 2):
        raise InputError(f"size {width}x{height}: H.264 (4:2:0) needs an even width and height; use an even size or "
                         "the lossless ffv1 codec", parameter="size")
