"""Animated GIF previews of rendered frames, with Pillow."""

from __future__ import annotations

import os

import cv2
import numpy as np
from PIL import Image

from .jsonio import atomic_path

#: A preview: frames are scaled down to this width and every other one is kept.
GIF_WIDTH = 480


def write_gif(path: str | os.PathLike, frames: np.ndarray, fps: float) -> None:
    """Frames (n, h, w, 3) uint8 RGB as a looping GIF preview at ``path``, atomically: every other frame, at most
    ``GIF_WIDTH`` wide."""
    step = 2 if len(frames) > 1 else 1
    scale = min(1.0, GIF_WIDTH / frames.shape[2])
    size = (round(frames.shape[2] * scale), round(frames.shape[1] * scale))
    small = [Image.fromarray(cv2.resize(f, size, interpolation=cv2.INTER_AREA)) for f in frames[::step]]
    # one palette for the whole preview and no dithering, and each frame after the first holds only the pixels
    # that changed (the rest is the transparent index, drawn over the frame before): the backdrop costs once
    palette = small[0].quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    indexed = [np.asarray(im.quantize(palette=palette, dither=Image.Dither.NONE)) for im in small]
    pictures = []
    for k, idx in enumerate(indexed):
        data = idx if k == 0 else np.where(idx != indexed[k - 1], idx, 255).astype(np.uint8)
        pic = Image.fromarray(data, mode="P")
        pic.putpalette(palette.getpalette()[: 3 * 255] + [0, 0, 0])
        pictures.append(pic)
    with atomic_path(path) as tmp:
        pictures[0].save(tmp, format="GIF", save_all=True, append_images=pictures[1:], loop=0, disposal=1,
                         transparency=255, duration=round(1000.0 * step / fps), optimize=False)
