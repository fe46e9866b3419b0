"""Feature extraction from video: background subtraction, one tracked object per frame, the paper's features.

The paper's method, made robust to what a real shoot adds, each stage by construction:

Camera model
    Each frame is modelled as the clip's background, moved by the camera and lit by the frame's light:
    ``B_f(x) = g_f · B(x - s_f)``, with a per-channel gain ``g_f`` and a translation ``s_f``.

    - *Background.* ``B`` is the per-pixel median of up to ``samples`` frames spread over the clip (the object
      covers any pixel in only a few of them), taken of the registered frames when the camera moved.
    - *Shake.* Every frame is registered to the background by phase correlation (sub-pixel). A tripod clip is
      found so on the sampled frames alone (every shift within ``REGISTRATION_TOLERANCE``) and costs nothing
      more. Features are reported in the background's coordinates: the median camera position.
    - *Flicker and exposure drift.* ``g_f`` is the per-channel median of ``frame / B_f`` over a sparse grid of
      pixels: the object covers few of them. Light is multiplicative, and so it stays after a camera's power-law
      encoding, so no offset is fitted. A gain that changes no pixel by half the noise is not applied.

Segmentation
    The moving regions are ``gray(|frame - B_f|)`` above ``NOISE_SIGMAS`` times the robust noise of that
    difference. In colour, a region's pixels that are darker than the wall by a common factor in every channel
    (at most ``SHADOW_DARKEST``, within ``SHADOW_CHROMA`` of each other) are the object's cast shadow
    (Cucchiara et al., IEEE TPAMI 25(10), 2003): a shadow takes light away and keeps the wall's hue and texture,
    while an object brings its own colour. Grey footage has only the luminance ratio, so there a shadow is a
    region darker than the wall by at most ``SHADOW_DARKEST`` and a dark object is taken for one. A shadow as
    dark as the object, or an object of the wall's hue, cannot be told apart in either.

Tracking
    Of several moving regions, the one that continues the track is kept: its position (extrapolated from
    the two frames before), area and colour are predicted, and the region that alone fits is taken. The track
    grows out of the longest run of frames with one region, forwards and backwards, so a hand that lets the
    leaf go or a second leaf that crosses it costs only the frames where the choice is ambiguous.

Measurement
    ``D = gray(|frame - B_f|)`` is linear in the object's coverage of a pixel, so a soft coverage
    ``alpha = (D - d0) / (M - d0)`` follows, with ``d0`` the noise floor and ``M`` the object's contrast nearby.
    Where a shadow touches the object, ``B_f`` is darkened there by the shadow's own ratio, so the object's
    edge is measured against the shadowed wall. Moments are weighted by alpha, the extents come from its
    half-coverage isoline with the measured blur undone (:func:`leafusd.features.alpha_features`), and the
    motion blur (speed times ``exposure``) is taken out of both.

Frames where the object is missing, touches the border (of the frame, the ROI or the mask), cannot be told
from another region, or has merged with something else (its area jumps above ``MERGE_RATIO`` times the clip's
median) are left out, and the clip is split into sequences around them. Nothing is interpolated.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import cv2
import numpy as np

from . import __version__
from .choices import SHADOW_CHROMA
from .errors import InputError, check_choice, check_positive
from .exchange import jsonio, video
from .features import MEASURED, MIN_SEQUENCE, alpha_features, sequence_record
from .parallel import check_jobs, ordered_map

MERGE_RATIO = 1.6
#: A moving region is this many noise sigmas (of the signed grey difference) above the floor: a false pixel
#: in 3 million.
NOISE_SIGMAS = 5.0
#: The darkest cast shadow taken for one: it keeps 40% of the light (real ones take 15-60% away).
SHADOW_DARKEST = 0.4
#: Camera shifts below this (px) are a tripod's: a tenth of the centroid's own precision target.
REGISTRATION_TOLERANCE = 0.1
#: The region that continues the track lies within this many of the object's sizes (per frame since the last
#: one tracked) of where it was predicted. One size: the object cannot move farther than itself off its line
#: from one frame to the next and still be the same, overlapping, blob; a swing's sharpest turn moves a fast
#: leaf about a third of that. Other moving things within it are told apart by the cost (:func:`_cost`).
TRACK_GATE = 1.0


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


# ---------------------------------------------------------------------------------------------- camera model
def _gray32(image: np.ndarray, conversion: int) -> np.ndarray:
    return cv2.cvtColor(image, conversion).astype(np.float32)


def shift_image(image: np.ndarray, shift: np.ndarray, *, interpolation: int = cv2.INTER_CUBIC) -> np.ndarray:
    """``image`` moved by ``shift`` (px): ``out(x) = image(x - shift)``, bicubic, the border reflected."""
    h, w = image.shape[:2]
    m = np.array([[1.0, 0.0, shift[0]], [0.0, 1.0, shift[1]]])
    return cv2.warpAffine(image, m, (w, h), flags=interpolation, borderMode=cv2.BORDER_REFLECT)


class _Level:
    """One scale of :class:`Registration`: the background's most textured pixels, smoothed, with gradients."""

    def __init__(self, background: np.ndarray, *, smooth: float, points: int, scale: float):
        b = cv2.GaussianBlur(background, (0, 0), smooth)
        gx = cv2.Sobel(b, cv2.CV_32F, 1, 0, ksize=3) / 8.0
        gy = cv2.Sobel(b, cv2.CV_32F, 0, 1, ksize=3) / 8.0
        mag = np.hypot(gx, gy)
        m = 4  # keep clear of the border, where a shifted frame has nothing to compare
        mag[:m], mag[-m:], mag[:, :m], mag[:, -m:] = 0, 0, 0, 0
        k = min(points, mag.size // 4)
        ys, xs = np.unravel_index(np.argpartition(mag.ravel(), -k)[-k:], mag.shape)
        self.x, self.y = xs.astype(np.float32), ys.astype(np.float32)
        # the model frame(x + s) = g·b(x) + o, linearised in the step of s: columns -gx, -gy, b, 1
        self.a = np.stack([-gx[ys, xs], -gy[ys, xs], b[ys, xs], np.ones(k, np.float32)], axis=1).astype(np.float64)
        self.smooth, self.scale = smooth, scale
        # the shift's covariance is σ²·(JᵀJ)⁻¹ over the gradients: its worst direction, per unit of noise
        info = self.a[:, :2].T @ self.a[:, :2]
        self.spread = float(np.sqrt(np.linalg.eigvalsh(np.linalg.inv(info + 1e-9 * np.eye(2))).max()))

    def solve(self, frame: np.ndarray, shift: np.ndarray, iterations: int) -> np.ndarray:
        f = cv2.GaussianBlur(frame, (0, 0), self.smooth)
        w = np.ones(len(self.x))
        for _ in range(iterations):
            sx, sy = np.float32(shift[0] / self.scale), np.float32(shift[1] / self.scale)
            fs = cv2.remap(f, (self.x + sx)[None], (self.y + sy)[None], cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REPLICATE)[0].astype(np.float64)
            aw = self.a * w[:, None]
            sol = np.linalg.solve(aw.T @ self.a + 1e-9 * np.eye(4), aw.T @ fs)
            r = fs - self.a @ sol
            # the object, and whatever else moved, is far off the model: it gets no weight next time (the scale is
            # the mean absolute residual of the points kept, 1.2533 of it a Gaussian's sigma)
            a = np.abs(r)
            w = (a < 4.0 * (1.2533 * float(a[w > 0].mean()) + 1e-6)).astype(np.float64)
            step = np.clip(sol[:2] / max(sol[2], 1e-3), -1.0, 1.0) * self.scale
            shift = shift + step
            if np.hypot(*step) < 5e-3:
                break
        return shift


class Registration:
    """Sub-pixel camera translation of frames against a background, robust to gain, offset and the object.

    Gauss-Newton (Lucas-Kanade) on the background's most textured pixels, for the model
    ``frame(x + s) = g·B(x) + o``: a gain and offset ride along, so flicker does not move it, and pixels whose
    residual is beyond 4 robust sigmas (the object, its shadow, anything else that moves) are dropped at
    each iteration. A half-resolution level, smoothed by 1.5 px, brings shifts of a few px within reach of the
    full-resolution one.

    Parameters
    ----------
    background : (h, w) float32
        The background in grey.
    """

    def __init__(self, background: np.ndarray, *, points: int = 5000):
        self.levels = [_Level(cv2.pyrDown(background), smooth=1.5, points=points // 2, scale=2.0),
                       _Level(background, smooth=1.0, points=points, scale=1.0)]

    def precision(self, noise: float) -> float:
        """Standard error (px) of a shift, at ``noise`` DN of sensor noise, in its worst direction.

        Taken with the frame's noise unsmoothed, so an upper bound: the smoothing averages some of it away.
        """
        return noise * self.levels[1].spread

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        """Shift (x, y) in px of ``frame`` ((h, w) float32, grey) against the background."""
        s = self.levels[0].solve(cv2.pyrDown(frame), np.zeros(2), 8)
        return self.levels[1].solve(frame, s, 6)


def camera_shifts(
    frames: np.ndarray, background: np.ndarray, *, conversion: int, samples: int, probes: int = 3
) -> tuple[np.ndarray | None, np.ndarray]:
    """Each frame's camera translation against the background, and the background of the registered frames.

    A wall without texture cannot be registered (nor does shake change its picture): when a shift's standard
    error would exceed ``REGISTRATION_TOLERANCE`` / 2, the result is ``(None, background)``.
    ``probes`` of the sampled frames are registered first: when every shift is within
    ``REGISTRATION_TOLERANCE`` the camera stood still, and the result is ``(None, background)``. Otherwise
    every sampled frame is registered, the background is taken again from them registered, and every frame is
    registered to it. The shifts and the background are then given about the median camera position.

    Returns
    -------
    shifts : (t, 2) float64 px, or None
    background : (h, w, 3) uint8
    """
    idx = sample_indices(len(frames), samples)
    ref = _gray32(background, conversion)
    reg = Registration(ref)
    signed = _gray32(frames[idx[len(idx) // 2]], conversion) - ref
    noise = noise_floor(np.abs(signed), signed)[1]
    if reg.precision(noise) > REGISTRATION_TOLERANCE / 2:
        return None, background
    probe = idx[np.linspace(0, len(idx) - 1, min(probes, len(idx))).round().astype(int)]
    if all(np.abs(reg(_gray32(frames[i], conversion))).max() < REGISTRATION_TOLERANCE for i in probe):
        return None, background
    first = [reg(_gray32(frames[i], conversion)) for i in idx]
    registered = np.stack([shift_image(frames[i], -s) for i, s in zip(idx, first, strict=True)])
    background = median_background(registered, samples=len(idx))
    reg = Registration(_gray32(background, conversion))
    shifts = np.array([reg(_gray32(f, conversion)) for f in frames])
    # the reference was only near the median camera position: move both to it
    middle = np.median(shifts, axis=0)
    return shifts - middle, shift_image(background, middle)


#: Every 16th pixel in both directions: some 800 at 480x420, enough for a gain to 0.1%, few enough to cost
#: little.
_GAIN_GRID = (slice(8, None, 16), slice(8, None, 16))


def frame_gain(frame: np.ndarray, background: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Per-channel gain of ``frame`` against ``background``: the robust mean ratio over a sparse pixel grid.

    The object covers few of the grid's pixels, so the median ratio is the wall's; the mean of the ratios
    within 3 robust sigmas of it then resolves the gain below the integer steps of a ratio of two 8-bit
    values. Pixels darker than 16 in the background are skipped (their ratio is mostly noise), and so are
    those outside ``valid``.

    Returns
    -------
    (3,) float64
    """
    b = background[_GAIN_GRID].astype(np.float32)
    f = frame[_GAIN_GRID].astype(np.float32)
    use = b.min(axis=2) >= 16
    if valid is not None:
        use &= valid[_GAIN_GRID] > 0
    if np.count_nonzero(use) < 30:
        return np.ones(3)
    r = np.ascontiguousarray((f[use] / b[use]).T)  # (3, n)
    med = np.median(r, axis=1, keepdims=True)
    dev = np.abs(r - med)
    spread = 3.0 * 1.4826 * np.median(dev, axis=1, keepdims=True) + 1.0 / b[use].min()
    inside = dev <= spread
    return ((r * inside).sum(axis=1) / np.maximum(inside.sum(axis=1), 1)).astype(np.float64)


def noise_floor(d: np.ndarray, signed: np.ndarray, valid: np.ndarray | None = None) -> tuple[float, float]:
    """The noise of a difference from the background: the median of ``d`` (its floor, which the coverage
    starts above) and the robust sigma (1.4826 MAD) of ``signed``, the grey of the signed difference.

    The signed difference is symmetric about 0 and, in colour, not confined to integers, so its MAD measures
    the noise even when most absolute differences round to 0 (clean colour footage). The object is a small part
    of the picture. The sigma is at least 0.5 DN, a quantisation step's worth.
    """
    sub = (slice(None, None, 2), slice(None, None, 2))
    keep = slice(None) if valid is None else valid[sub] > 0
    med = float(np.median(d[sub][keep]))
    x = signed[sub][keep].ravel()
    mad = float(np.median(np.abs(x - np.median(x))))
    return med, max(1.4826 * mad, 0.5)


# ---------------------------------------------------------------------------------------------- regions
@dataclass
class Region:
    """One moving region of a frame: the object, a hand, a second leaf... with its cast shadow, if any."""

    contour: np.ndarray  # (k, 1, 2) int32, frame pixel coordinates
    area: float  # px
    centre: np.ndarray  # (2,) float64, centroid of the filled contour
    contrast: np.ndarray  # (3,) float64: mean colour less the wall's, over the region
    touches: bool  # the frame's, ROI's or mask's border
    shadow: np.ndarray | None = None  # (h, w) bool over ``shadow_box``: the suppressed cast shadow
    shadow_box: tuple[int, int, int, int] = (0, 0, 0, 0)  # x0, y0, x1, y1


def shadow_pixels(image: np.ndarray, background: np.ndarray, changed: np.ndarray, *, grey: bool,
                  sigma: float, chroma: float = SHADOW_CHROMA) -> np.ndarray:
    """The changed pixels that are the wall in a cast shadow.

    A shadow divides the wall's light by a factor common to every channel: the pixel's ratio to the background
    is at least ``SHADOW_DARKEST`` and below 1, and in colour the channels' log-ratios agree within
    ``chroma`` plus 4 σ of their noise. A 3x3 median makes the mask whole: it drops the odd pixel of an
    object's soft edge that is nearly the wall's colour, and fills the odd noisy one of a faint shadow.

    Parameters
    ----------
    image, background : (h, w, 3) float32
    changed : (h, w) bool
        Pixels that differ from the background beyond the noise.
    sigma : float
        Noise of the difference, DN.

    Returns
    -------
    (h, w) bool
    """
    ratio = (image + 0.5) / (background + 0.5)
    mean = ratio.mean(axis=2)
    shadow = changed & (mean >= SHADOW_DARKEST) & (mean < 1.0)
    if not grey:
        log = np.log(np.maximum(ratio, 1e-3))
        spread = log.max(axis=2) - log.min(axis=2)
        shadow &= spread <= chroma + 4.0 * sigma / (background.min(axis=2) + 0.5)
    return cv2.medianBlur(shadow.astype(np.uint8), 3) > 0


def is_grey(*frames: np.ndarray) -> bool:
    """Whether frames come from a monochrome camera: in every one, every pixel's channels agree within 2 DN
    (a codec's rounding). A colour camera's noise and a coloured object break that even before a neutral
    wall, which is why the frames decide and not the background."""
    return all(int(cv2.absdiff(f[..., i], f[..., j]).max()) <= 2 for f in frames for i, j in ((0, 1), (1, 2)))


class FrameBackground:
    """A frame's background, ``B_f(x) = gain · B(x - shift)``, made for the whole frame or for a crop of it.

    ``fb[y0:y1, x0:x1]`` warps only that crop (the crop of the whole warp, to a rounding), so a clip's
    frames keep their backgrounds without holding a full frame each.
    """

    def __init__(self, background: np.ndarray, shift: np.ndarray | None, gain: np.ndarray | None):
        self.background, self.shift, self.gain = background, shift, gain

    def _lit(self, image: np.ndarray) -> np.ndarray:
        if self.gain is None:
            return image
        return cv2.multiply(image, tuple(float(x) for x in self.gain) + (0.0,), dtype=cv2.CV_8U)

    def whole(self, moved: np.ndarray | None = None) -> np.ndarray:
        """(h, w, 3) uint8; ``moved`` is the background already moved by the shift, when at hand."""
        if moved is None:
            moved = self.background if self.shift is None else shift_image(self.background, self.shift)
        return self._lit(moved)

    def __getitem__(self, key: tuple[slice, slice]) -> np.ndarray:
        ys, xs = key
        if self.shift is None:
            return self._lit(self.background[ys, xs])
        y0, x0 = ys.start or 0, xs.start or 0
        m = np.array([[1.0, 0.0, self.shift[0] - x0], [0.0, 1.0, self.shift[1] - y0]])
        crop = cv2.warpAffine(self.background, m, (xs.stop - x0, ys.stop - y0), flags=cv2.INTER_CUBIC,
                              borderMode=cv2.BORDER_REFLECT)
        return self._lit(crop)


class Segmenter:
    """Per-frame segmentation against a background.

    Parameters
    ----------
    background : (h, w, 3) uint8
    sample_frame : (h, w, 3) uint8
        A frame of the clip, for the noise floor of the difference (lit as ``background``).
    min_area : int
        Regions smaller than this (px) are noise.
    order : "rgb" or "bgr"
        Channel order of the frames and background (the features do not depend on it).
    valid : (h, w) uint8, optional
        Nonzero where the frame shows the wall (``--mask``); the object must not touch the rest.
    grey : bool, optional
        Whether the camera is monochrome (its shadow test has the luminance alone); default: ``is_grey`` of
        the sample frame.
    shadow_chroma : float
        How far a shadow's ratio to the wall may differ between channels, log units (:func:`shadow_pixels`).
    """

    def __init__(self, background: np.ndarray, sample_frame: np.ndarray, *, min_area: int = 40,
                 order: str = "rgb", valid: np.ndarray | None = None, grey: bool | None = None,
                 shadow_chroma: float = SHADOW_CHROMA):
        self._gray = GREY_CONVERSION[order]
        self.min_area = min_area
        self.h, self.w = background.shape[:2]
        self.valid = valid
        self._invalid = None if valid is None else (valid == 0)
        self.grey = is_grey(sample_frame) if grey is None else grey
        self.shadow_chroma = shadow_chroma
        self.d0, self.sigma = self.noise(sample_frame, background)
        self.threshold = self.d0 + NOISE_SIGMAS * self.sigma + 3.0
        self._grow = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))

    def noise(self, frame: np.ndarray, background: np.ndarray) -> tuple[float, float]:
        """Floor and sigma of ``frame``'s difference from ``background`` (:func:`noise_floor`)."""
        signed = self._grey(frame.astype(np.float32) - background.astype(np.float32))
        return noise_floor(self.difference(frame, background), signed, self.valid)

    def _shadow(self, image: np.ndarray, background: np.ndarray, changed: np.ndarray) -> np.ndarray:
        return shadow_pixels(image, background, changed, grey=self.grey, sigma=self.sigma, chroma=self.shadow_chroma)

    def _grey(self, image: np.ndarray) -> np.ndarray:
        """Grey of a float image, its channels summed in R, G, B order whatever their layout, so that both
        layouts give the same bits."""
        r, b = (0, 2) if self._gray == cv2.COLOR_RGB2GRAY else (2, 0)
        return 0.299 * image[..., r] + 0.587 * image[..., 1] + 0.114 * image[..., b]

    def difference(self, frame: np.ndarray, background: np.ndarray) -> np.ndarray:
        """``gray(|frame - background|)``, (h, w) uint8: linear in the object's coverage of each pixel."""
        d = cv2.cvtColor(cv2.absdiff(frame, background), self._gray)
        if self.valid is not None:
            d = cv2.bitwise_and(d, self.valid)
        return d

    def regions(self, frame: np.ndarray, background: np.ndarray) -> list[Region]:
        """The moving regions of ``frame`` of at least ``min_area`` px, each with its shadow taken out."""
        binary = cv2.threshold(self.difference(frame, background), self.threshold, 255, cv2.THRESH_BINARY)[1]
        grown = cv2.dilate(binary, self._grow)  # joins fragments a pixel or two apart
        # External contours are the regions with their holes filled; on a sparse mask they are ~30x cheaper to
        # find than labelled connected components.
        contours = cv2.findContours(grown, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]
        out = []
        for c in contours:
            if _pixel_area(c) < self.min_area:
                continue
            x, y, w, h = cv2.boundingRect(c)
            x0, y0, x1, y1 = max(x - 4, 0), max(y - 4, 0), min(x + w + 4, self.w), min(y + h + 4, self.h)
            img = frame[y0:y1, x0:x1].astype(np.float32)
            bg = background[y0:y1, x0:x1].astype(np.float32)
            inside = np.zeros((y1 - y0, x1 - x0), np.uint8)
            cv2.drawContours(inside, [c - [x0, y0]], -1, 1, thickness=cv2.FILLED)
            moving = (binary[y0:y1, x0:x1] > 0) & (inside > 0)
            changed = (inside > 0) & (self._grey(cv2.absdiff(img, bg)) > self.d0 + 3.0 * self.sigma)
            shadow = self._shadow(img, bg, changed) & moving
            if np.count_nonzero(shadow) < self.min_area:
                out.append(self._region(c, img, bg, (x0, y0, x1, y1), None))
                continue
            # what is left of the region without its shadow, less the shadow's thin rims
            rest = cv2.morphologyEx((moving & ~shadow).astype(np.uint8), cv2.MORPH_OPEN, self._grow)
            rest = cv2.dilate(rest, self._grow)
            for part in cv2.findContours(rest, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]:
                if _pixel_area(part) >= self.min_area:
                    out.append(self._region(part + [x0, y0], img, bg, (x0, y0, x1, y1), shadow))
        return out

    def _region(self, contour: np.ndarray, img: np.ndarray, bg: np.ndarray, box: tuple[int, int, int, int],
                shadow: np.ndarray | None) -> Region:
        x0, y0, x1, y1 = box
        filled = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(filled, [contour - [x0, y0]], -1, 1, thickness=cv2.FILLED)
        m = cv2.moments(filled, binaryImage=True)
        centre = np.array([m["m10"] / m["m00"] + x0 + 0.5, m["m01"] / m["m00"] + y0 + 0.5])
        contrast = (np.array(cv2.mean(img, filled)[:3]) - np.array(cv2.mean(bg, filled)[:3]))
        x, y, w, h = cv2.boundingRect(contour)
        touches = x <= 0 or y <= 0 or x + w >= self.w or y + h >= self.h
        if not touches and self._invalid is not None:
            near = cv2.dilate(filled, self._grow) > 0
            touches = bool(np.any(self._invalid[y0:y1, x0:x1] & near))
        if shadow is not None:
            shadow = shadow & (filled == 0)
        return Region(contour, _pixel_area(contour), centre, contrast, touches, shadow, box)

    def coverage(self, frame: np.ndarray, background: np.ndarray, region: Region, *, smear: float = 0.0
                 ) -> tuple[np.ndarray, tuple[int, int]]:
        """The object's soft coverage around ``region``: a (h, w) float64 crop and its (x, y) origin.

        The object's contrast at a pixel is the largest difference within 3 px plus ``smear`` (the motion blur's
        length, px), so that it reaches past a smeared edge onto the object itself.

        Where the region's shadow touches it, the background is darkened by the shadow's own ratio to the wall
        (spread over the object by normalised convolution), so the edge is measured against the shadowed wall.
        """
        x, y, w, h = cv2.boundingRect(region.contour)
        m = 8 + int(np.ceil(smear))  # room for the soft edge, and for faint parts beyond the threshold
        x0, y0, x1, y1 = max(x - m, 0), max(y - m, 0), min(x + w + m, self.w), min(y + h + m, self.h)
        filled = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(filled, [region.contour - [x0, y0]], -1, 1, thickness=cv2.FILLED)
        band = cv2.dilate(filled, self._grow, iterations=2)
        img = frame[y0:y1, x0:x1].astype(np.float32)
        bg = background[y0:y1, x0:x1].astype(np.float32)
        shadow = None
        own = None if region.shadow is None else self._crop(region, (x0, y0, x1, y1))
        if own is not None and own.any():
            # every shadowed pixel around the object, its soft rim too, not only the region's own
            changed = self._grey(cv2.absdiff(img, bg)) > self.d0 + 3.0 * self.sigma
            shadow = self._shadow(img, bg, changed) & (filled == 0) | own
            bg = bg * _shadow_gain(img, bg, shadow, wall=(band == 0))
        d = self._grey(cv2.absdiff(img, bg)) - self.d0
        if shadow is not None:
            # against the shadowed wall, the region's shadowed pixels that the ratio test missed are no longer
            # the object: only the outline of what still differs is
            still = ((d > self.threshold - self.d0) & (filled > 0)).astype(np.uint8)
            parts = cv2.findContours(cv2.dilate(still, self._grow), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]
            filled = np.zeros_like(filled)
            if parts:
                cv2.drawContours(filled, [max(parts, key=cv2.contourArea)], -1, 1, thickness=cv2.FILLED)
        reach = 7 + 2 * int(np.ceil(smear))
        contrast = np.maximum(cv2.dilate(cv2.blur(d, (3, 3)), np.ones((reach, reach), np.uint8)),
                              self.threshold - self.d0)
        coverage = np.clip(d / contrast, 0.0, 1.0)
        # hysteresis: what joins the region with a quarter of the object's contrast (and beyond the noise) is
        # the object too: a thin tip, smeared by the motion, falls under the threshold in places, and a quarter
        # is half of its half-coverage level; a shadow's rim and a codec's ringing around the object are not
        faint = ((d > 3.0 * self.sigma) & (coverage >= 0.25)) | (filled > 0)
        if shadow is not None:
            faint &= ~shadow | (filled > 0)
        faint = faint.astype(np.uint8)
        n, labels = cv2.connectedComponents(faint, connectivity=8)
        if n > 2:
            joined = np.zeros(n, bool)
            joined[np.unique(labels[filled > 0])] = True
            joined[0] = False
            support = joined[labels].astype(np.uint8)
        else:
            support = faint
        band = cv2.dilate(support, self._grow, iterations=2)
        core = cv2.erode(filled, self._grow, iterations=3)
        alpha = coverage.astype(np.float64)
        alpha[core > 0] = 1.0
        alpha[band == 0] = 0.0
        if shadow is not None:
            alpha[shadow & (filled == 0)] = 0.0
        if self._invalid is not None:
            alpha[self._invalid[y0:y1, x0:x1]] = 0.0
        return alpha, (x0, y0)

    @staticmethod
    def _crop(region: Region, box: tuple[int, int, int, int]) -> np.ndarray:
        """The region's shadow mask over ``box`` (False outside the box it was found in)."""
        x0, y0, x1, y1 = box
        sx0, sy0, sx1, sy1 = region.shadow_box
        out = np.zeros((y1 - y0, x1 - x0), bool)
        ax0, ay0, ax1, ay1 = max(x0, sx0), max(y0, sy0), min(x1, sx1), min(y1, sy1)
        if ax1 > ax0 and ay1 > ay0:
            out[ay0 - y0:ay1 - y0, ax0 - x0:ax1 - x0] = region.shadow[ay0 - sy0:ay1 - sy0, ax0 - sx0:ax1 - sx0]
        return out


def _shadow_gain(img: np.ndarray, bg: np.ndarray, shadow: np.ndarray, *, wall: np.ndarray) -> np.ndarray:
    """Per-pixel, per-channel factor of the wall's light around an object with a cast shadow, (h, w, 3).

    Known on the shadow (its ratio to the background) and on the wall away from the object (1), spread
    over the object and its edge by normalised convolution with a Gaussian of 2 px.
    """
    known = (shadow | wall).astype(np.float32)
    value = np.where(shadow[..., None], (img + 0.5) / (bg + 0.5), 1.0).astype(np.float32)
    num = cv2.GaussianBlur(value * known[..., None], (0, 0), 2.0)
    den = cv2.GaussianBlur(known, (0, 0), 2.0)[..., None]
    gain = np.where(den > 1e-3, num / np.maximum(den, 1e-3), 1.0)
    return np.where(known[..., None] > 0, value, gain).astype(np.float32)


def _pixel_area(contour: np.ndarray) -> float:
    """Pixels in the region a pixel-centre contour encloses (its polygon area plus the half-pixel rim)."""
    return cv2.contourArea(contour) + 0.5 * cv2.arcLength(contour, True) + 1.0


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) of the runs of True in a 1-D bool array."""
    padded = np.r_[False, mask, False].astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


# ---------------------------------------------------------------------------------------------- tracking
def _cost(region: Region, history: list[tuple[int, Region]], frame: int) -> float:
    """How far ``region`` is from what the track predicts at ``frame``, in object sizes (inf: outside the gate).

    The position is extrapolated from the last two picks (held when there is one), the gate widening with
    the frames since; area and colour add their relative differences.
    """
    f1, r1 = history[-1]
    if len(history) >= 2:
        f2, r2 = history[-2]
        pred = r1.centre + (r1.centre - r2.centre) * (frame - f1) / (f1 - f2)
        gate = TRACK_GATE * abs(frame - f1)
    else:
        pred, gate = r1.centre, 2.0 * TRACK_GATE * abs(frame - f1)
    dist = float(np.linalg.norm(region.centre - pred)) / np.sqrt(r1.area)
    if dist > gate:
        return float("inf")
    colour = float(np.linalg.norm(region.contrast - r1.contrast) / (np.linalg.norm(r1.contrast) + 1.0))
    return dist + abs(float(np.log(region.area / r1.area))) + colour


def _near(region: Region, others: list[Region]) -> bool:
    """Whether another region is within reach of touching ``region``: centres closer than their sizes."""
    return any(o is not region and np.linalg.norm(o.centre - region.centre) < np.sqrt(o.area) + np.sqrt(region.area)
               for o in others)


def _grow(candidates: list[list[Region]], seed: int) -> tuple[list[Region | None], list[str]]:
    """The track through ``candidates`` from the single region of frame ``seed``, forwards and backwards.

    A region next to the track's that vanishes while the track's region grows has merged with it: those
    frames are "merged" until the two part again or the region is back to its size before.
    """
    n = len(candidates)
    picks: list[Region | None] = [None] * n
    reasons = ["missing" if not c else "ambiguous" for c in candidates]
    picks[seed], reasons[seed] = candidates[seed][0], "ok"
    for step in (1, -1):
        history = [(seed, candidates[seed][0])]
        sizes = [candidates[seed][0].area]
        last, last_near, merged_from = candidates[seed][0], False, None
        f = seed + step
        while 0 <= f < n:
            cands = candidates[f]
            costs = sorted((_cost(r, history, f), i) for i, r in enumerate(cands))
            fits = [(c, i) for c, i in costs if np.isfinite(c)]
            pick, reseed = None, False
            # the better of two is taken when it is twice as close to the prediction (in the summed relative
            # differences of position, area and colour): each counts as one object size, one e-fold of area or
            # the object's whole contrast
            if len(fits) == 1 or (len(fits) > 1 and fits[1][0] >= 2.0 * fits[0][0]):
                pick = cands[fits[0][1]]
            elif len(fits) > 1:
                reasons[f] = "ambiguous"
            elif cands:
                reasons[f] = "lost"
                typical = float(np.median(sizes))
                if abs(f - history[-1][0]) > 3 and len(cands) == 1 and \
                        1.0 / MERGE_RATIO <= cands[0].area / typical <= MERGE_RATIO:
                    pick, reseed = cands[0], True
            if pick is not None:
                near = _near(pick, cands)
                if merged_from is not None and (near or pick.area <= 1.1 * merged_from):
                    merged_from = None  # parted, or back to its own size
                elif merged_from is None and last_near and not near and pick.area > 1.1 * last.area:
                    merged_from = last.area
                if merged_from is not None:
                    reasons[f] = "merged"
                else:
                    picks[f], reasons[f] = pick, "ok"
                    history = [(f, pick)] if reseed else (history + [(f, pick)])[-2:]
                    sizes.append(pick.area)
                    last, last_near = pick, near
            f += step
    return picks, reasons


def track(candidates: list[list[Region]], *, seeds: int = 4) -> tuple[list[Region | None], list[str]]:
    """One region per frame that continues the track, or None with the reason.

    A track starts in the middle of a run of frames with a single region and grows forwards and backwards.
    A frame's pick is the region within the gate (:func:`_cost`); where two fit and the better is not twice
    as close, the frame is "ambiguous"; where regions move but none continues the track, it is "lost"; where
    another region joined it, it is "merged" (:func:`_grow`). After three lost frames a region of the track's
    size may take it up again. The track is grown from the middle of each of the ``seeds`` longest runs (a
    run may be two objects merged), and the one that follows an object through the most frames is kept,
    completed where it could not choose by the others that agree with it wherever both picked (growing from
    the other side of a crossing, they see it the other way round). Without any frame of a single region,
    nothing tells the objects apart: every frame with regions is "ambiguous".

    Returns
    -------
    picks : list of Region or None
    reasons : list of str, "ok", "missing", "lost", "ambiguous" or "merged"
    """
    runs = _runs(np.array([len(c) == 1 for c in candidates], bool))
    if not runs:
        return [None] * len(candidates), ["missing" if not c else "ambiguous" for c in candidates]
    runs = sorted(runs, key=lambda r: (r[0] - r[1], r[0]))[:seeds]  # longest first, then earliest
    tracks = sorted((_grow(candidates, (a + b) // 2) for a, b in runs), key=lambda t: -t[1].count("ok"))
    picks, reasons = (list(x) for x in tracks[0])
    for other, other_reasons in tracks[1:]:
        # a track from another seed that picked the same regions wherever both picked one follows the same
        # object: where it could choose and the best could not (it came from the other side), it is right
        both = [f for f, r in enumerate(reasons) if r == "ok" and other_reasons[f] == "ok"]
        if both and all(picks[f] is other[f] for f in both):
            for f, r in enumerate(other_reasons):
                if r == "ok" and reasons[f] in ("ambiguous", "lost"):
                    picks[f], reasons[f] = other[f], "ok"
    return picks, reasons


# ---------------------------------------------------------------------------------------------- clips
@dataclass
class ClipResult:
    source: str
    frames: int
    sequences: list[dict] = field(default_factory=list)
    gaps: list[dict] = field(default_factory=list)
    rejected: str | None = None
    overlay: np.ndarray | None = None  # (t, h, w, 3) uint8 RGB, when asked for


#: Why a frame was left out, as `clips[].gaps` and the rejection messages say it.
GAP_REASONS = {
    "missing": "no moving object found",
    "border": "the object touches the border of the picture",
    "ambiguous": "more than one moving object fits the track",
    "lost": "no moving region continues the track",
    "merged": "the region merges with others",
}


def _velocity(centres: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Per-frame velocity (px per frame) of tracked centres: central differences within runs of consecutive
    frames, one-sided at a run's ends, zero for a frame alone."""
    v = np.zeros_like(centres)
    for a, b in _runs(np.isin(np.arange(frames.max() + 1 if len(frames) else 0), frames)):
        sel = np.flatnonzero((frames >= a) & (frames <= b))
        if len(sel) >= 2:
            v[sel] = np.gradient(centres[sel], axis=0)
    return v


def extract_clip(
    clip: video.Clip, *, name: str | None = None, background: str = "median", samples: int = 15,
    min_area: int = 40, exposure: float | None = None, roi: tuple[int, int, int, int] | None = None,
    mask: np.ndarray | None = None, shadow_chroma: float = SHADOW_CHROMA, overlay: bool = False,
) -> ClipResult:
    """Segment and track one decoded clip and split it into sequences of tracked frames.

    Sequence ids are ``name`` (default: the file's stem), with ``#k`` appended when the clip was split.
    ``exposure`` (the shutter's share of the frame interval) sets the motion blur taken out of the features;
    None takes it as 0. ``roi`` (x, y, w, h) and ``mask`` ((h, w), nonzero where the wall is) restrict the
    picture; features stay in the full frame's pixel coordinates. ``overlay`` keeps annotated frames.
    """
    frames = clip.frames
    res = ClipResult(clip.source, len(frames))
    if clip.declared_frames and len(frames) < clip.declared_frames:
        res.rejected = (f"truncated: the stream ends after {len(frames)} of the "
                        f"{clip.declared_frames} frames its header declares")
        return res
    if len(frames) == 0:
        res.rejected = "the video has no frames"
        return res
    if len(frames) < MIN_SEQUENCE:
        res.rejected = f"only {len(frames)} frame; a sequence needs at least {MIN_SEQUENCE}"
        return res
    full_h, full_w = frames.shape[1:3]
    if mask is not None and mask.shape != (full_h, full_w):
        res.rejected = f"the mask is {mask.shape[1]}x{mask.shape[0]}, the video {full_w}x{full_h}"
        return res
    ox, oy = 0, 0
    valid = None if mask is None else np.where(mask >= 128, 255, 0).astype(np.uint8)
    if roi is not None:
        ox, oy, rw, rh = roi
        if ox + rw > full_w or oy + rh > full_h:
            res.rejected = f"the ROI {rw}x{rh}+{ox}+{oy} does not fit in the {full_w}x{full_h} video"
            return res
        view = frames[:, oy:oy + rh, ox:ox + rw]
        valid = None if valid is None else np.ascontiguousarray(valid[oy:oy + rh, ox:ox + rw])
    else:
        view = frames
    if valid is not None and np.count_nonzero(valid) < 16 * 16:
        res.rejected = "the mask leaves fewer than 256 wall pixels " + ("inside the ROI" if roi else "in the picture")
        return res
    conversion = GREY_CONVERSION[clip.order]
    bg = BACKGROUNDS[background](view, samples=samples)
    shifts, bg = camera_shifts(view, bg, conversion=conversion, samples=samples)
    bright = float(np.percentile(bg[::4, ::4], 99))

    def frame_gain_of(k: int, moved: np.ndarray, sigma: float | None) -> np.ndarray | None:
        g = frame_gain(view[k], moved, valid)
        # a gain that moves no pixel by half the noise is not worth a pass over the frame
        return None if sigma is not None and np.all(np.abs(g - 1.0) * bright < 0.5 * sigma) else g

    mid = len(frames) // 2
    moved = bg if shifts is None else shift_image(bg, shifts[mid])
    sample = FrameBackground(bg, None if shifts is None else shifts[mid], frame_gain_of(mid, moved, None))
    grey = is_grey(*(view[i] for i in sample_indices(len(frames), samples)))
    seg = Segmenter(sample.whole(moved), view[mid], min_area=min_area, order=clip.order, valid=valid, grey=grey,
                    shadow_chroma=shadow_chroma)
    backgrounds, candidates = [], []
    for k in range(len(frames)):
        # finding the regions needs no bicubic precision; measuring them (crops of FrameBackground) does
        moved = bg if shifts is None else shift_image(bg, shifts[k], interpolation=cv2.INTER_LINEAR)
        fb = FrameBackground(bg, None if shifts is None else shifts[k], frame_gain_of(k, moved, seg.sigma))
        frame = np.ascontiguousarray(view[k]) if roi is not None else view[k]
        backgrounds.append(fb)  # each frame's background is made again later, only where it is needed
        candidates.append(seg.regions(frame, fb.whole(moved)))
    picks, status = track(candidates)
    status = np.array(status, dtype=object)
    camera = np.zeros((len(frames), 2)) if shifts is None else shifts
    for k, r in enumerate(picks):
        if r is not None and r.touches:
            status[k] = "border"
    kept = np.array([k for k, r in enumerate(picks) if r is not None and status[k] == "ok"], dtype=int)
    centres = np.array([picks[k].centre for k in kept]).reshape(-1, 2) - camera[kept]
    blur = _velocity(centres, kept) * (exposure or 0.0)  # the object's path during each exposure, px
    alphas: dict[int, tuple[np.ndarray, tuple[int, int]]] = {}
    for j, k in enumerate(kept):
        alphas[k] = seg.coverage(np.ascontiguousarray(view[k]), backgrounds[k], picks[k],
                                 smear=float(np.hypot(*blur[j])))
    results: dict[int, dict] = {}
    for j, k in enumerate(kept):
        a, (x0, y0) = alphas[k]
        if not a.any():  # all of the region was its own shadow: nothing of the object is left
            status[k] = "lost"
            del alphas[k]
            continue
        origin = (x0 + ox - camera[k, 0], y0 + oy - camera[k, 1])
        results[k] = alpha_features(a, origin=origin, blur=(float(blur[j, 0]), float(blur[j, 1])))
    if results:
        limit = MERGE_RATIO * np.median([f["area"] for f in results.values()])
        for k, f in list(results.items()):
            if f["area"] > limit:
                status[k] = "merged"
                del results[k]
    ok = status == "ok"
    if overlay:
        res.overlay = draw_overlay(frames, clip.order, picks, results, alphas, camera, (ox, oy), status)
    h, w = full_h, full_w
    runs = [(a, b) for a, b in _runs(ok) if b - a + 1 >= MIN_SEQUENCE]
    short = [(a, b) for a, b in _runs(ok) if b - a + 1 < MIN_SEQUENCE]
    stem = name or Path(clip.source).stem
    for k, (a, b) in enumerate(runs):
        seq_id = stem if len(runs) == 1 and a == 0 and b == len(frames) - 1 else f"{stem}#{k}"
        per = {key: np.array([results[j][key] for j in range(a, b + 1)])
               for key in MEASURED}
        res.sequences.append(sequence_record(seq_id, clip.source, (w, h), np.arange(a, b + 1), per))
    gaps = [(a, b, str(status[a])) for a, b in _runs(~ok)] + [(a, b, "short") for a, b in short]
    for a, b, reason in sorted(gaps):
        # a run of bad frames may mix reasons; split it where the reason changes
        j = a
        while j <= b:
            r = reason if reason == "short" else str(status[j])
            k = j
            while k + 1 <= b and (reason == "short" or str(status[k + 1]) == r):
                k += 1
            res.gaps.append({"start": j, "end": k, "reason": r})
            j = k + 1
    if not res.sequences:
        counts = {r: int((status == r).sum()) for r in GAP_REASONS}
        worst = max(counts, key=counts.get)
        res.rejected = f"{GAP_REASONS[worst]} in {counts[worst]} of {len(frames)} frames; no sequence left"
    return res


# ---------------------------------------------------------------------------------------------- overlay
def draw_overlay(
    frames: np.ndarray, order: str, picks: list[Region | None], features: dict[int, dict],
    alphas: dict[int, tuple[np.ndarray, tuple[int, int]]], camera: np.ndarray, offset: tuple[int, int],
    status: np.ndarray,
) -> np.ndarray:
    """The clip's frames with what was measured drawn on them, (t, h, w, 3) uint8 RGB.

    Green: the outline (the coverage's half-coverage contour). White: the l1 x l2 box along theta. Yellow: the
    principal axis through the centroid, and the centroid's path so far. Blue tint: the suppressed shadow.
    Frames left out are dimmed, with the reason written on them; the path starts again after them.
    """
    out = frames.copy() if order == "rgb" else frames[..., ::-1].copy()
    sub = 4  # drawing in 1/16 px for sub-pixel lines
    path: list[tuple[int, int]] = []
    for k in range(len(out)):
        img = out[k]
        r = picks[k]
        if r is not None and r.shadow is not None and r.shadow.any():
            x0, y0, x1, y1 = r.shadow_box
            ys, xs = np.nonzero(r.shadow)
            ys, xs = ys + y0 + offset[1], xs + x0 + offset[0]
            img[ys, xs] = (0.5 * img[ys, xs] + 0.5 * np.array([40, 90, 255])).astype(np.uint8)
        f = features.get(k)
        label = f"frame {k}" if f is not None else f"frame {k}: left out ({status[k]})"
        if f is None:
            path = []  # the centroid's path starts again after a gap
            cv2.addWeighted(img, 0.6, np.zeros_like(img), 0.4, 0.0, dst=img)
        cv2.putText(img, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        if f is None:
            continue
        shift = camera[k]  # the features' coordinates (the median camera's, full frame) -> this frame's
        a, (x0, y0) = alphas[k]
        cs = cv2.findContours((a >= 0.5).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]
        for c in cs:
            pts = ((c[:, 0, :] + 0.5 + [x0 + offset[0], y0 + offset[1]]) * (1 << sub)).astype(np.int32)
            cv2.polylines(img, [pts], True, (40, 230, 60), 1, cv2.LINE_AA, shift=sub)
        t = np.radians(f["theta"])
        along, across = np.array([np.cos(t), -np.sin(t)]), np.array([np.sin(t), np.cos(t)])
        centre = np.array([f["box_cx"], f["box_cy"]]) + shift
        corners = np.array([centre + sa * f["l1"] / 2 * along + sb * f["l2"] / 2 * across
                            for sa, sb in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
        cv2.polylines(img, [(corners * (1 << sub)).astype(np.int32)], True, (255, 255, 255), 1, cv2.LINE_AA,
                      shift=sub)
        c = np.array([f["cx"], f["cy"]]) + shift
        ends = np.array([c - along * f["l1"] / 2, c + along * f["l1"] / 2])
        cv2.line(img, *[tuple(int(v) for v in p * (1 << sub)) for p in ends], (255, 220, 0), 1, cv2.LINE_AA,
                 shift=sub)
        path.append(tuple(int(v) for v in c * (1 << sub)))
        if len(path) > 1:
            cv2.polylines(img, [np.array(path, np.int32)], False, (255, 220, 0), 1, cv2.LINE_AA, shift=sub)
    return out


def clip_names(paths: list[Path]) -> dict[Path, str]:
    """Sequence-id stems: the file's stem, or ``folder/stem`` where two inputs share a stem."""
    stems = [p.stem if p.is_file() else p.name for p in paths]
    dup = {s for s in stems if stems.count(s) > 1}
    return {p: (f"{p.parent.name}/{s}" if s in dup else s) for p, s in zip(paths, stems, strict=True)}


def _capture_sidecar(paths: list[Path]) -> dict | None:
    for p in paths:
        side = (p if p.is_dir() else p.parent) / "capture.json"
        if side.is_file():
            return jsonio.read(side, "leafusd.capture")
    return None


_BUFFER: list[np.ndarray | None] = [None]  # this process's frame buffer, reused clip after clip


def _extract_path(job: tuple[Path, str, dict, int, Path | None, float | None]
                  ) -> tuple[ClipResult | str, float | None]:
    """Decode and segment one input; returns its result (or why it was rejected) and its frame rate."""
    path, name, options, threads, overlay_dir, fps = job
    try:
        # channel order does not matter to the features, so the frames stay as the decoder gives them
        clip = video.read_clip(path, buffer=_BUFFER[0], rgb=False, threads=threads)
    except InputError as e:
        # the reason is listed under the input's name: what follows it (a frame file's name, then the problem)
        return str(e).removeprefix(f"{path}: ").removeprefix(f"{path}{os.sep}"), None
    if clip.frames.base is not None:
        _BUFFER[0] = clip.frames.base
    res = extract_clip(clip, name=name, overlay=overlay_dir is not None, **options)
    if res.overlay is not None:
        # an overlay is for the eye: a quick encode, without the grain-keeping settings of synthesized footage
        video.write_video(overlay_dir / f"{name.replace('/', '_')}.mp4", res.overlay, fps or clip.fps or 25.0,
                          crf=18, preset="veryfast")
        res.overlay = None
    return res, clip.fps


def read_mask(path: str | Path) -> np.ndarray:
    """A ``--mask`` image: (h, w) uint8, at least 128 where the picture shows the wall (its alpha channel when
    that varies, else its grey level: a JPEG's or an anti-aliased brush's grey edge counts as the half it is
    nearer)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such mask image")
    im = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if im is None:
        raise InputError(f"{p}: not a readable mask image")
    if im.ndim == 3:
        alpha = im[..., 3] if im.shape[2] == 4 else None
        # an alpha channel marks the wall only where it varies; an opaque one says nothing
        varies = alpha is not None and alpha.min() != alpha.max()
        im = alpha if varies else cv2.cvtColor(im[..., :3], cv2.COLOR_BGR2GRAY)
    if im.dtype != np.uint8:  # 16-bit PNGs
        im = (im >> 8).astype(np.uint8) if im.dtype == np.uint16 else np.clip(im, 0, 255).astype(np.uint8)
    if not np.any(im >= 128):
        raise InputError(f"{p}: the mask is dark everywhere; white marks the wall to use")
    return im


def extract(
    inputs: list[str | Path], *, fps: float | None = None, pixel_size: float | None = None,
    background: str = "median", samples: int = 15, min_area: int = 40, exposure: float | None = None,
    roi: tuple[int, int, int, int] | None = None, mask: np.ndarray | None = None,
    shadow_chroma: float = SHADOW_CHROMA, overlay: str | Path | None = None, jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Extract features from videos or frame folders; return a leafusd.features document.

    Inputs that fail (unreadable, truncated, no object...) are listed under ``rejected``; the rest are kept.
    When no input gave a sequence, ``fps`` may be None and the document is not writable.

    ``exposure`` is the shutter's share of the frame interval; when None it comes from a ``capture.json``
    beside the inputs, else it is taken as 0 (no motion blur is taken out). ``roi`` (x, y, w, h) and ``mask``
    (:func:`read_mask`) restrict the picture. ``shadow_chroma`` is how far a shadow's colour may stray from the
    wall's (:func:`shadow_pixels`). ``overlay`` names a folder for one annotated MP4 a clip.

    Raises
    ------
    InputError
        An input path is missing, an option is out of range, no input gave a sequence, or the clips disagree
        on their frame rate.
    """
    check_choice("background", background, BACKGROUNDS)
    check_positive("fps", fps)
    check_positive("pixel_size", pixel_size)
    jobs = check_jobs(jobs)
    if samples < 3:
        raise InputError(f"samples must be at least 3; got {samples}", parameter="samples")
    if min_area < 1:
        raise InputError(f"min_area must be at least 1 px; got {min_area}", parameter="min_area")
    if exposure is not None and not 0.0 <= exposure <= 1.0:
        raise InputError(f"exposure is a share of the frame interval, from 0 to 1; got {exposure}",
                         parameter="exposure")
    if not 0.0 <= shadow_chroma <= 1.0:
        raise InputError(f"shadow_chroma is the shadow's chroma tolerance in log units, from 0 to 1; got "
                         f"{shadow_chroma}", parameter="shadow_chroma")
    if roi is not None and (len(roi) != 4 or min(roi) < 0 or roi[2] < 16 or roi[3] < 16):
        raise InputError(f"roi must be x, y, w, h with w and h at least 16 px; got {roi}", parameter="roi")
    missing: list[Path] = []
    paths = video.list_inputs(inputs, missing=missing)
    side = _capture_sidecar(paths)
    if exposure is None and side is not None:
        exposure = side.get("exposure")
    overlay_dir = None
    if overlay is not None:
        overlay_dir = Path(overlay)
        try:
            overlay_dir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(f"{overlay_dir}: cannot create the overlay folder ({e.strerror})") from None
    doc = {"format": "leafusd.features", "version": 1, "fps": None,
           "generator": f"leafusd extract {__version__}", "sequences": [], "clips": [],
           "rejected": [{"source": str(p), "reason": "no such file or folder"} for p in missing]}
    rates = set()
    names = clip_names(paths)
    options = {"background": background, "samples": samples, "min_area": min_area, "exposure": exposure,
               "roi": roi, "mask": mask, "shadow_chroma": shadow_chroma}
    # With several processes the cores are taken; a decoder's own threads would only contend for them.
    work = [(p, names[p], options, 1 if jobs > 1 else 0, overlay_dir, fps) for p in paths]
    # results come in input order as they are done, so one clip's decoding overlaps another's segmentation on
    # the other core, and a clip's result is folded in here and let go before the last clip is done
    results = ordered_map(_extract_path, work, jobs=jobs, progress=progress)
    for path, (r, clip_fps) in zip(paths, results, strict=True):
        reason = r if isinstance(r, str) else r.rejected
        if reason:
            doc["rejected"].append({"source": str(path), "reason": reason})
        else:
            doc["sequences"].extend(r.sequences)
            doc["clips"].append({"source": r.source, "frames": r.frames,
                                 "sequences": [s["id"] for s in r.sequences], "gaps": r.gaps})
            if clip_fps:
                rates.add(round(float(clip_fps), 3))
    if fps is None:
        if len(rates) > 1:
            raise InputError(f"the clips have different frame rates ({sorted(rates)}); extract them separately")
        fps = rates.pop() if rates else (side["fps"] if side else None)
    if fps is None and doc["sequences"]:
        raise InputError("the frame rate is unknown (frame folders carry none); pass fps=RATE", parameter="fps")
    doc["fps"] = float(fps) if fps else None  # None only when nothing was usable: nothing is written then
    if pixel_size is None and side:
        pixel_size = side["pixel_size"]
    if pixel_size is not None:
        doc["pixel_size"] = float(pixel_size)
    return doc
