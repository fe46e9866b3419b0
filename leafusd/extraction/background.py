"""The clip's background: the per-pixel median of frames spread over it, or one of OpenCV's subtractors.

``B`` is the per-pixel median of up to ``samples`` frames spread over the clip (the object covers any pixel in
only a few of them), taken of the registered frames when the camera moved (:mod:`.camera`).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import cv2
import numpy as np


def _batcher_pairs(n: int) -> list[tuple[int, int]]:
    """Comparators of Batcher's odd-even merge sort for ``n`` (a power of two) inputs."""
    pairs = []
    p = 1
    while p < n:
        k = p
        while k >= 1:
            for j in range(k % p, n - k, 2 * k):
                for i in range(min(k, n - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p):
                        pairs.append((i + j, i + j + k))
            k //= 2
        p *= 2
    return pairs


@cache
def median_network(k: int) -> tuple[int, int, list[tuple[int, int]]]:
    """A sorting network pruned to the comparators that the median of ``k`` inputs depends on.

    Returns the padded width (a power of two), how many pads are 0 (the others are 255) and the comparators.
    """
    n = 1 << max(k - 1, 1).bit_length()
    zeros = (n - k) // 2
    need, kept = {k // 2 + zeros}, []
    for i, j in reversed(_batcher_pairs(n)):
        if i in need or j in need:
            kept.append((i, j))
            need |= {i, j}
    return n, zeros, kept[::-1]


def median_background(frames: np.ndarray, *, samples: int = 15) -> np.ndarray:
    """Per-pixel median of up to ``samples`` evenly spaced frames.

    A sorting network of whole-frame ``cv2.min`` / ``cv2.max`` gives the exact median about 20 times faster
    than ``np.partition`` along the frame axis (and releases the GIL).

    Parameters
    ----------
    frames : (t, h, w, 3) uint8

    Returns
    -------
    (h, w, 3) uint8
    """
    idx = sample_indices(len(frames), samples)
    k = len(idx)
    n, zeros, pairs = median_network(k)
    shape = frames.shape[1:]
    a = [np.ascontiguousarray(frames[i]).reshape(shape[0], -1) for i in idx]
    a += [np.zeros_like(a[0])] * zeros + [np.full_like(a[0], 255)] * (n - k - zeros)
    for i, j in pairs:
        a[i], a[j] = cv2.min(a[i], a[j]), cv2.max(a[i], a[j])
    return a[k // 2 + zeros].reshape(shape)


def _opencv_background(factory: Callable[[], object]) -> Callable[..., np.ndarray]:
    def model(frames: np.ndarray, *, samples: int = 15) -> np.ndarray:
        sub = factory()
        for fr in frames:
            sub.apply(fr)
        for fr in frames[::-1]:  # a second pass, backwards, lets the model forget the object's first position
            sub.apply(fr)
        bg = sub.getBackgroundImage()
        return cv2.cvtColor(bg, cv2.COLOR_GRAY2BGR) if bg.ndim == 2 else bg  # CNT keeps grey

    return model


#: Background models. "median" is the default: it measured the most accurate (bench/extract_accuracy.py).
BACKGROUNDS: dict[str, Callable[..., np.ndarray]] = {
    "median": median_background,
    "mog2": _opencv_background(lambda: cv2.createBackgroundSubtractorMOG2(detectShadows=False)),
    "cnt": _opencv_background(lambda: cv2.bgsegm.createBackgroundSubtractorCNT()),
    "gsoc": _opencv_background(lambda: cv2.bgsegm.createBackgroundSubtractorGSOC()),
}


#: OpenCV's grey conversion for each channel order a clip may have.
GREY_CONVERSION = {"rgb": cv2.COLOR_RGB2GRAY, "bgr": cv2.COLOR_BGR2GRAY}


def sample_indices(t: int, samples: int) -> np.ndarray:
    """The frames a background takes: up to ``samples`` evenly spaced, an odd count (one middle value)."""
    idx = np.unique(np.linspace(0, t - 1, min(t, samples)).round().astype(int))
    return idx[:-1] if len(idx) % 2 == 0 else idx
