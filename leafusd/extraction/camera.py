"""The camera model: each frame is the clip's background, moved by the camera and lit by the frame's light.

``B_f(x) = g_f · B(x - s_f)``, with a per-channel gain ``g_f`` and a translation ``s_f``; ``B`` is the
background (:mod:`.background`).

- *Shake.* Every frame is registered to the background, sub-pixel (:class:`Registration`). A tripod clip is
  found so on the sampled frames alone (every shift within ``REGISTRATION_TOLERANCE``) and costs nothing
  more. Features are reported in the background's coordinates: the median camera position.
- *Flicker and exposure drift.* ``g_f`` is the per-channel median of ``frame / B_f`` over a sparse grid of
  pixels: the object covers few of them. Light is multiplicative, and so it stays after a camera's power-law
  encoding, so no offset is fitted. A gain that changes no pixel by half the noise is not applied.
"""

from __future__ import annotations

import cv2
import numpy as np

from .background import median_background, sample_indices

#: Camera shifts below this (px) are a tripod's: a tenth of the centroid's own precision target.
REGISTRATION_TOLERANCE = 0.1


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
