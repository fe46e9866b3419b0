"""Motion blur from the frames themselves: the shutter's share of the frame interval (the exposure) of a clip
whose camera did not record it.

During an exposure e the object moves by ``L = e·|v|`` (v: its velocity, px per frame), so the difference from
the background, ``D = gray(|frame − B_f|)``, is the object's unsmeared difference convolved with a box of
length L along v. On each line along v, a box of length L turns every step of the object's profile into a ramp
of width L (whatever the edge's orientation: the box acts on each such line on its own). The ramp's
equivalent width, ``P² / ∫(dD/ds)² ds`` for a rise of height P, is exactly L for a box, and the edge's own
width ``W0`` (optics, the pixel, the codec, edges met obliquely) adds to it, roughly in quadrature:
``W² ≈ W0² + e²·|v|²``. W0 is the clip's own and is not known, so e² is the slope of W² against |v|² over the
clip's frames (slow frames give W0, fast ones the slope), fitted robustly (Theil-Sen: the weighted median of
the pairwise slopes).

The estimate works on the raw difference normalised by each line's own peak, not on the soft coverage
(:meth:`.segment.Segmenter.coverage` normalises by a local maximum within a few px, which squeezes a long
smear ramp to a few px).
"""

from __future__ import annotations

import cv2
import numpy as np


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


def line_widths(lines: np.ndarray, *, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Each line's equivalent edge width along it, and its peak.

    A line's rises and falls have the equivalent width ``P·∫|D'| / ∫D'²`` (``P`` its peak): for a ramp of
    height P and width W, ``∫|D'| = P`` and ``∫D'² = P²/W``. The noise's share of ``∫D'²`` (``2σ²`` a pixel
    of the object, the difference of two neighbours) is taken off. Lines whose peak is within 8 σ of the noise
    (a false peak in 10¹⁵) are left out: their width would be the noise's.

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
    g = np.diff(r, axis=1)
    rise = np.abs(g).sum(axis=1)
    energy = (g * g).sum(axis=1) - 2.0 * sigma * sigma * np.count_nonzero(r > 0, axis=1)
    ok = energy > 0
    return peak[ok] * rise[ok] / energy[ok], peak[ok]


def weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    """The weighted median of ``x`` (n,) with weights ``w`` (n,) ≥ 0; NaN when there is no weight."""
    x, w = np.asarray(x, np.float64), np.asarray(w, np.float64)
    if not len(x) or w.sum() <= 0:
        return float("nan")
    i = np.argsort(x, kind="stable")
    c = np.cumsum(w[i])
    return float(x[i][np.searchsorted(c, 0.5 * c[-1])])


def frame_width(diff: np.ndarray, *, velocity: tuple[float, float], sigma: float) -> float:
    """The equivalent width (px) of a frame's edges along its motion: the median of its lines' widths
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


def clip_exposure(widths: np.ndarray, speeds: np.ndarray) -> tuple[float, int]:
    """The clip's exposure from its frames' edge widths along the motion and their speeds.

    ``W² = W0² + e²·|v|²`` over the frames; e² is the weighted median of the slopes of every pair of frames
    (weighted by how far apart their squared speeds are, so near-equal speeds, whose slope is the noise's, count
    little). The frames are measurable together when the smear that e gives the fastest frame stands out of
    the width's noise (1.4826 MAD of the fit's residuals); otherwise the blur is not measurable and 0 comes out.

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
    if len(w) < 3:
        return 0.0, 0
    y, x = w * w, s * s
    i, j = np.triu_indices(len(x), 1)
    dx = x[j] - x[i]
    sel = dx != 0
    if not sel.any():
        return 0.0, 0
    slope = max(weighted_median((y[j] - y[i])[sel] / dx[sel], np.abs(dx[sel])), 0.0)
    w0 = np.sqrt(max(float(np.median(y - slope * x)), 0.0))
    noise = 1.4826 * float(np.median(np.abs(np.sqrt(np.maximum(y - slope * x, 0.0)) - w0)))
    e = float(np.sqrt(slope))
    if np.sqrt(w0 * w0 + slope * s.max() ** 2) - w0 <= noise:
        return 0.0, 0
    return min(e, 1.0), int(len(w))
