"""Animated GIF previews of rendered frames, with Pillow."""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Iterable, Iterator

import cv2
import numpy as np
from PIL import Image

from ..errors import InputError
from .atomic import atomic_path, remove_stale

#: A preview: frames are scaled down to this width and every other one is kept (see :func:`frame_step`).
GIF_WIDTH = 480
#: The longest a GIF shows one picture: its delay is 16 bits of centiseconds.
MAX_DELAY_MS = 65535 * 10
#: The longest one frame of a preview may stay: half of :data:`MAX_DELAY_MS`, so that a still run, which Pillow
#: shows as one picture, can be split between two frames' worth.
MAX_FRAME_MS = MAX_DELAY_MS // 2
#: The least delay a preview gives a picture, in centiseconds: browsers show shorter ones (0 and 1) at 10.
MIN_DELAY_CS = 2
#: What Pillow holds of each frame it has been given until it writes the file (it writes them all at the end),
#: bytes a pixel of the scaled-down frame: its indexed copy (1) and its objects; 1.11 measured over 360 to 1440
#: kept frames (`bench/memory_estimates.py`). The scaled frame being made is dropped once it is indexed.
GIF_BYTES_PER_KEPT_PIXEL = 1.25


def preview_size(size: tuple[int, int]) -> tuple[int, int]:
    """The (width, height) of a preview of frames of ``size`` (width, height): at most ``GIF_WIDTH`` wide."""
    scale = min(1.0, GIF_WIDTH / size[0])
    return round(size[0] * scale), round(size[1] * scale)


def frame_step(count: int, fps: float) -> int:
    """A preview of ``count`` frames at ``fps`` keeps one frame in this many: every other one (the only one, of
    one), or one in more at over 100 fps, so that each picture stays the :data:`MIN_DELAY_CS` browsers honour."""
    if count <= 1:
        return 1
    return max(2, math.ceil(MIN_DELAY_CS * fps / 100.0 - 1e-9))


def kept_frames(count: int, fps: float) -> int:
    """How many of ``count`` frames at ``fps`` a preview keeps (see :func:`frame_step`)."""
    return -(-count // frame_step(count, fps))


def preview_memory(size: tuple[int, int], count: int, fps: float) -> int:
    """Bytes a preview of ``count`` frames of ``size`` holds at its peak: Pillow's copy of every kept frame."""
    w, h = preview_size(size)
    kept = kept_frames(count, fps)
    return math.ceil(kept * w * h * GIF_BYTES_PER_KEPT_PIXEL) + 3 * w * h  # and the frame being scaled


def write_gif(path: str | os.PathLike, frames: np.ndarray | Iterable[np.ndarray], fps: float) -> None:
    """Frames (an array (n, h, w, 3), or any iterable of (h, w, 3), uint8 RGB) as a looping GIF preview at
    ``path``, atomically: every other frame (:func:`frame_step`), at most ``GIF_WIDTH`` wide, played at ``fps``
    (:class:`_Clock`). Each frame is scaled down and indexed as it comes, so the full-size frames are never held
    together (:func:`preview_memory` is what is)."""
    frames = iter(frames)
    first = next(frames, None)
    if first is None:
        raise ValueError(f"{path}: no frames to write")
    second = next(frames, None)
    step = frame_step(1 if second is None else 2, fps)
    longest = math.ceil(100.0 * step / fps)  # cs: the longest delay _Clock gives
    if longest * 10 > MAX_FRAME_MS:
        raise InputError(f"{path}: a preview GIF shows a frame for at most {MAX_FRAME_MS / 1000:g} s; at {fps:g} "
                         f"fps each of its frames would stay {step / fps:g} s")
    size = preview_size((first.shape[1], first.shape[0]))
    everything = itertools.chain([first], [] if second is None else [second], frames)
    del first, second
    kept = (Image.fromarray(cv2.resize(f, size, interpolation=cv2.INTER_AREA))
            for f in itertools.islice(everything, 0, None, step))
    pictures = _pictures(kept, _Clock(step, fps), MAX_DELAY_MS // (10 * longest))
    head = next(pictures)
    remove_stale([path])
    with atomic_path(path, hold=True) as tmp:
        # Pillow takes the rest of the frames from the generator as it goes, each with its own info["duration"]
        head.save(tmp, format="GIF", save_all=True, append_images=pictures, loop=0, disposal=1,
                  transparency=255, optimize=False)


class _Clock:
    """Each kept picture's delay, in milliseconds of whole centiseconds (a GIF's unit), one picture at a time.

    Picture ``i`` stands for the time from frame ``i * step`` to frame ``(i + 1) * step``, each end rounded to a
    centisecond, so the delays add up to the clip's length: at 30 fps every other frame is 7, 6, 7, 7, 6, 7, ... cs,
    where one delay of 6 would play the clip 11% fast, and one of 7 5% slow.
    """

    def __init__(self, step: int, fps: float):
        self.step, self.fps, self.shown, self.end = step, fps, 0, 0

    def next_ms(self) -> int:
        self.shown += 1
        end = round(100.0 * self.step * self.shown / self.fps)
        delay, self.end = end - self.end, end
        return 10 * delay


def _pictures(small: Iterator[Image.Image], clock: _Clock, longest: int) -> Iterator[Image.Image]:
    # one palette for the whole preview (the first frame's) and no dithering, and each frame after the first holds
    # only the pixels that changed (the rest is the transparent index, drawn over the frame before): the backdrop
    # costs once
    first = next(small)
    palette = first.quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    colours = palette.getpalette()[: 3 * 255] + [0, 0, 0]
    before, still = None, 0
    for im in itertools.chain([first], small):
        idx = np.asarray(im.quantize(palette=palette, dither=Image.Dither.NONE))
        changed = None if before is None else idx != before
        data = idx if changed is None else np.where(changed, idx, 255).astype(np.uint8)
        # Pillow shows a run of unchanged frames as one picture whose delay is their sum; past 16 bits of delay
        # the run is broken by the whole frame, which draws the same picture
        still = still + 1 if changed is not None and not changed.any() else 1
        if still > longest:
            data, still = idx, 1
        before = idx
        pic = Image.fromarray(data, mode="P")
        pic.putpalette(colours)
        pic.info["duration"] = clock.next_ms()
        yield pic
