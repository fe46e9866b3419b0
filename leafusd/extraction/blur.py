"""Motion blur from the frames themselves: the shutter's share of the frame interval (the exposure) of a clip
whose camera did not record it.

During an exposure e the object moves by ``L = e·|v|`` (v: its velocity, px per frame), so the difference from
the background, ``D = gray(|frame − B_f|)``, is the object's unsmeared difference convolved with a box of
length L along v. On each line along v, a box of length L turns every step of the object's profile into a ramp
of width L (whatever the edge's orientation: the box acts on each such line on its own), convolved with the
edge's own spread (optics, the pixel, the codec, edges met obliquely: many small blurs, near a Gaussian). A
rise's width is twice the span between its quartile levels (:func:`line_widths`): the interquartile range of
its spread, which the object's own shading and texture along its plateau do not widen. For a box of length L
on a Gaussian edge of width ``W0`` it is :func:`smeared_width`, L plus little once L passes W0. W0 is the
clip's own and is not known, so e and W0 are fitted together over the clip's frames (slow frames give W0,
fast ones e), by least absolute deviations: frames whose region merged with something else move it little.

The estimate works on the raw difference normalised by each line's own level, not on the soft coverage
(:meth:`.segment.Segmenter.coverage` normalises by a local maximum within a few px, which squeezes a long
smear ramp to a few px).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.special import ndtr


def object_difference(diff: np.ndarray, inside: np.ndarray, *, sigma: float,
                      shadow: np.ndarray | None = None) -> np.ndarray:
    """The object's part of a difference crop: ``diff`` where it joins the region ``inside`` above 3 σ of the
    noise (a smeared edge's faint ramp falls below the region's threshold), grown by 2 px, and 0 elsewhere, in
    the region's cast shadow and below 0.

    Parameters
    ----------
    diff : (h, w) float
        ``gray(|frame − B_f|)`` less the noise floor, DN.
    inside : (h, w) uint8
        Nonzero inside the region's contour.
    sigma : float
        The difference's noise, DN.
    shadow : (h, w) bool, optional
        The region's shadow.

    Returns
    -------
    (h, w) float32
    """
    faint = ((diff > 3.0 * sigma) | (inside > 0)).astype(np.uint8)
    if shadow is not None:
        faint[shadow & (inside == 0)] = 0
    n, labels = cv2.connectedComponents(faint, connectivity=8)
    joined = np.zeros(n, bool)
    joined[np.unique(labels[inside > 0])] = True
    joined[0] = False
    near = cv2.dilate(joined[labels].astype(np.uint8), np.ones((3, 3), np.uint8), iterations=2)
    out = np.where(near > 0, np.maximum(diff, 0.0), 0.0).astype(np.float32)
    if shadow is not None:
        out[shadow & (inside == 0)] = 0.0
    return out


def aligned(diff: np.ndarray, direction: tuple[float, float]) -> np.ndarray:
    """``diff`` rotated so that ``direction`` points along +x: its rows are lines along the motion.

    Parameters
    ----------
    diff : (h, w) float
        The object's difference from the background, zero away from it.
    direction : (dx, dy)
        The motion, image px (x right, y down); its length does not matter.

    Returns
    -------
    (n, n) float32, n the crop's diagonal (nothing is cut off), zero outside the rotated crop.
    """
    h, w = diff.shape
    n = int(np.ceil(np.hypot(h, w))) + 2
    m = cv2.getRotationMatrix2D((w / 2.0, h / 2.0), float(np.degrees(np.arctan2(direction[1], direction[0]))), 1.0)
    m[:, 2] += (n / 2.0 - w / 2.0, n / 2.0 - h / 2.0)
    return cv2.warpAffine(np.asarray(diff, np.float32), m, (n, n), flags=cv2.INTER_LINEAR, borderValue=0.0)


#: The levels of a rise whose span measures its width: the quartiles of its height. For a ramp of width W they are
#: W/2 apart. Unlike an equivalent width (the rise over its squared slope) the span does not grow with the object's
#: own ups and downs along its plateau (its shading, texture, veins, the noise), which add to a line's total rise.
RISE_LEVELS = (0.25, 0.75)
#: Steps towards a line's level (:func:`line_widths`): each takes a quarter of the way from the peak less.
HEIGHT_STEPS = 4


def _crossings(lines: np.ndarray, level: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where each row of ``lines`` (m, n) first rises to ``level`` (m,) from the left and last falls from it on
    the right, px, linearly interpolated between pixels; NaN where the row starts or ends above it."""
    above = lines >= level[:, None]
    n = lines.shape[1]
    rows = np.arange(len(lines))
    first = np.argmax(above, axis=1)
    last = n - 1 - np.argmax(above[:, ::-1], axis=1)
    out = []
    for i, j in ((first, first - 1), (last, last + 1)):  # the pixel at or above the level, the one below it
        ok = (j >= 0) & (j < n)
        j = np.clip(j, 0, n - 1)
        lo, hi = lines[rows, j], lines[rows, i]
        x = j + (level - lo) / np.where(hi > lo, hi - lo, 1.0) * (i - j)
        out.append(np.where(ok, x, np.nan))
    return out[0], out[1]


def line_widths(lines: np.ndarray, *, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Each line's edge width along it, and its peak.

    A line's rise (its first from the left) and fall (its last) are each as wide as twice the span between
    their quartile levels (:data:`RISE_LEVELS`): exactly W for a ramp of width W, and for a box of length L
    convolved with an edge of its own width, L once L is more than twice that width. The line's width is the
    mean of its rise's and fall's. Lines whose peak is within 8 σ of the noise (a false peak in 10¹⁵) are left
    out: their width would be the noise's.

    Parameters
    ----------
    lines : (m, n) float
        Profiles along the motion (rows of :func:`aligned`), zero off the object.
    sigma : float
        The difference's noise, DN.

    Returns
    -------
    widths, peaks : (k,) float64, for the k lines kept
    """
    r = np.asarray(lines, np.float32)
    peak = cv2.blur(r, (3, 1)).max(axis=1)  # a 3-px mean: one noisy pixel is not the peak
    keep = peak > 8.0 * sigma
    r, peak = r[keep].astype(np.float64), peak[keep].astype(np.float64)
    # the height the edges rise to: the object's typical level along the line, not its peak, which a textured
    # object's brightest patch sets: the median of what is above the upper quartile level of the height, from the
    # peak down to where that holds (a fixed point: the plateau's level, a line all ramp's 4/5 of its top)
    height = peak
    for _ in range(HEIGHT_STEPS if len(r) else 0):
        height = np.nanmedian(np.where(r >= RISE_LEVELS[1] * height[:, None], r, np.nan), axis=1)
    low, high = RISE_LEVELS
    rise_lo, fall_lo = _crossings(r, low * height)
    rise_hi, fall_hi = _crossings(r, high * height)
    width = ((rise_hi - rise_lo) + (fall_lo - fall_hi)) / (high - low) / 2.0
    ok = np.isfinite(width) & (width > 0)
    return width[ok], peak[ok]


def weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    """The weighted median of ``x`` (n,) with weights ``w`` (n,) ≥ 0; NaN when there is no weight."""
    x, w = np.asarray(x, np.float64), np.asarray(w, np.float64)
    if not len(x) or w.sum() <= 0:
        return float("nan")
    i = np.argsort(x, kind="stable")
    c = np.cumsum(w[i])
    return float(x[i][np.searchsorted(c, 0.5 * c[-1])])


def frame_width(diff: np.ndarray, *, velocity: tuple[float, float], sigma: float) -> float:
    """The width (px) of a frame's edges along its motion: the median of its lines' widths
    (:func:`line_widths`) weighted by their peak squared, so that lines that reach the object's full contrast
    count most; NaN for an object that does not move or shows no line above the noise.

    Parameters
    ----------
    diff : (h, w) float
        The object's difference from the background less its floor, zero away from the object.
    velocity : (vx, vy)
        px per frame.
    sigma : float
        The difference's noise, DN.
    """
    if np.hypot(*velocity) <= 0:
        return float("nan")
    widths, peaks = line_widths(aligned(diff, velocity), sigma=sigma)
    return weighted_median(widths, peaks * peaks)


#: Interquartile range of the standard normal: a Gaussian edge of sigma s has the width 2·IQR·s (:func:`line_widths`).
NORMAL_IQR = 1.3489795003921634


def _smear_quartile_span(ratio: np.ndarray) -> np.ndarray:
    """The interquartile range of U(0, t) + N(0, 1) for each t in ``ratio`` (n,) ≥ 0, by bisection on its CDF
    ``(G(x) − G(x − t)) / t``, ``G(z) = z·Φ(z) + φ(z)`` (the normal CDF's integral)."""
    t = np.maximum(np.asarray(ratio, np.float64), 1e-9)[:, None]

    def cdf(x):
        g = lambda z: z * ndtr(z) + np.exp(-0.5 * z * z) / np.sqrt(2.0 * np.pi)  # noqa: E731
        return (g(x) - g(x - t)) / t

    spans = []
    for q in (0.25, 0.75):
        lo, hi = np.full_like(t, -8.0), t + 8.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            below = cdf(mid) < q
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        spans.append(0.5 * (lo + hi))
    return (spans[1] - spans[0])[:, 0]


#: :func:`smeared_width`'s table: the width over W0 against L over W0, up to where it is L's alone.
_RATIOS = np.concatenate([np.linspace(0.0, 4.0, 161), np.linspace(4.05, 40.0, 720)])
_WIDTHS = 2.0 * _smear_quartile_span(_RATIOS * 2.0 * NORMAL_IQR) / (2.0 * NORMAL_IQR)


def smeared_width(length: np.ndarray | float, own: np.ndarray | float) -> np.ndarray:
    """The width (:func:`line_widths`) of a Gaussian edge of width ``own`` (px) smeared by a box of ``length`` px:
    ``own`` at rest, ``length`` plus little once the box is longer than twice ``own`` (any shapes, broadcast;
    float64)."""
    length, own = np.broadcast_arrays(np.asarray(length, np.float64), np.asarray(own, np.float64))
    t = length / np.maximum(own, 1e-9)
    inside = np.interp(t, _RATIOS, _WIDTHS)
    return own * np.where(t <= _RATIOS[-1], inside, t)


def clip_exposure(widths: np.ndarray, speeds: np.ndarray) -> tuple[float, int]:
    """The clip's exposure from its frames' edge widths along the motion and their speeds.

    ``W = smeared_width(e·|v|, W0)`` over the frames; e and W0 are those of least total absolute deviation, found
    in steps of 0.05 and 5% of the widest width, then of 0.005 and 0.5% about the best. The frames are measurable
    together when the smear that e gives the fastest frame stands out of the width's noise (1.4826 MAD of the
    fit's residuals); otherwise the blur is not measurable and 0 comes out.

    Parameters
    ----------
    widths : (n,) float
        :func:`frame_width` of each frame, px (NaN where it has none).
    speeds : (n,) float
        |v| of each frame, px per frame.

    Returns
    -------
    exposure : float in [0, 1]
    frames : int
        How many frames the estimate came from (0 when it is not measurable).
    """
    w, s = np.asarray(widths, np.float64), np.asarray(speeds, np.float64)
    ok = np.isfinite(w) & np.isfinite(s)
    w, s = w[ok], s[ok]
    if len(w) < 3 or not np.any(s != s[0]):
        return 0.0, 0
    # coarse to fine: steps of 0.05 and 5% of the widest, then 0.005 and 0.5% about the best
    e, w0, e_step, w_step = 0.5, 0.5 * w.max(), 0.05, 0.05 * w.max()
    for span in (10, 10):
        exposures = np.clip(e + e_step * np.arange(-span, span + 1), 0.0, 1.0)
        own = np.clip(w0 + w_step * np.arange(-span, span + 1), 0.01 * w.max(), w.max())
        model = smeared_width(exposures[:, None, None] * s[None, None, :], own[None, :, None])  # (e, W0, frame)
        i, j = np.unravel_index(int(np.argmin(np.abs(model - w).sum(axis=2))), model.shape[:2])
        e, w0, e_step, w_step = float(exposures[i]), float(own[j]), e_step / 10.0, w_step / 10.0
    residual = w - smeared_width(e * s, w0)
    noise = 1.4826 * float(np.median(np.abs(residual - np.median(residual))))
    if float(smeared_width(e * s.max(), w0)) - w0 <= noise:
        return 0.0, 0
    return round(e, 3), int(len(w))
