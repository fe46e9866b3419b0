"""Motion blur from the frames themselves: the shutter's share of the frame interval (the exposure) of a clip
whose camera did not record it.

During an exposure e the object moves by ``L = e·|v|`` (v: its velocity, px per frame), so the difference from
the background, ``D = gray(|frame − B_f|)``, is the object's unsmeared difference convolved with a box of
length L along v. On each line along v, a box of length L turns every step of the object's profile into a ramp
of width L (whatever the edge's orientation: the box acts on each such line on its own), convolved with the
edge's own spread (optics, the pixel, the codec: many small blurs, near a Gaussian), stretched by how obliquely
the line meets the edge. A rise's width is twice the span between its quartile levels (:func:`line_widths`):
the interquartile range of its spread, which the object's own shading and texture along its plateau do not
widen. For a box of length L on a Gaussian edge of width ``W0`` it is :func:`smeared_width`, L plus little once
L passes W0. W0 is not known and differs from frame to frame (the lines meet the outline at other angles as the
motion turns), so each frame measures it itself: across the motion the box only reaches an edge as far as the
edge is oblique to the line, and the same object's edges in the same frame show their own width there
(:func:`frame_smear`). The clip's exposure is the median of the frames' L/|v| (:func:`clip_exposure`).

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
#: How many standard errors apart a set of lines' rise and fall widths must be for one side to be the object's
#: own shading (:func:`narrower_side`): beyond it a difference as large happens by chance 3 times in 1000.
SIDES_APART = 3.0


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


def _row_medians(values: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """The median of each row of ``values`` (m, n) over its ``chosen`` (m, n) entries; NaN for a row with none
    (as ``np.nanmedian`` of the rest set to NaN, whose masked path is 20 times slower)."""
    ordered = np.sort(np.where(chosen, values, np.inf), axis=1)
    count = chosen.sum(axis=1)
    rows = np.arange(len(values))
    lo, hi = np.maximum((count - 1) // 2, 0), np.maximum(count // 2, 0)
    with np.errstate(invalid="ignore"):
        out = 0.5 * (ordered[rows, lo] + ordered[rows, np.minimum(hi, values.shape[1] - 1)])
    return np.where(count > 0, out, np.nan)


def _slope(position: np.ndarray) -> np.ndarray:
    """How far an edge's crossing moves from one line to the next (px per line): the centred difference of
    ``position`` (m,) over the lines beside it, one-sided where a neighbour has none; NaN where neither has."""
    p = np.asarray(position, np.float64)
    nxt, prv = np.full_like(p, np.nan), np.full_like(p, np.nan)
    nxt[:-1], prv[1:] = p[1:] - p[:-1], p[1:] - p[:-1]
    both = np.isfinite(nxt) & np.isfinite(prv)
    return np.where(both, 0.5 * (nxt + prv), np.where(np.isfinite(nxt), nxt, prv))


def line_widths(lines: np.ndarray, *, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each line's edge width along it, its peak, how obliquely it crosses the edges, and its span.

    A line's rise (its first from the left) and fall (its last) are each as wide as twice the span between
    their quartile levels (:data:`RISE_LEVELS`): exactly W for a ramp of width W, and for a box of length L
    convolved with an edge of its own width, L once L is more than twice that width. The line's width is the
    mean of its rise's and fall's, or the narrower side's where the lines' rises and falls differ
    (:func:`narrower_side`). A line that meets an edge at an angle φ to its normal sees the edge's own width
    stretched by ``sec φ = √(1 + t²)``, t the edge's shift from this line to the next (lines are 1 px apart; the
    smear along the lines shifts every line alike, so t is the edge's own); the line's obliquity is that of the
    side its width is taken from, or the mean of its rise's and fall's sec φ (1 for an edge no neighbouring line
    meets). Lines whose peak is within 8 σ of the noise (a false peak in 10¹⁵) are left out: their width would be
    the noise's. The span is the distance from the rise's middle to the fall's: an object's chord c smeared by a
    box L is a trapezoid whose ramps are min(c, L) wide and whose span is max(c, L), so a chord shorter than the
    smear shows L as its span.

    Parameters
    ----------
    lines : (m, n) float
        Profiles along the motion (rows of :func:`aligned`), zero off the object, 1 px apart.
    sigma : float
        The difference's noise, DN.

    Returns
    -------
    widths, peaks, obliquity, spans : (k,) float64, for the k lines kept
    """
    r = np.asarray(lines, np.float32)
    peak = cv2.blur(r, (3, 1)).max(axis=1)  # a 3-px mean: one noisy pixel is not the peak
    keep = peak > 8.0 * sigma
    # the height the edges rise to: the object's typical level along the line, not its peak, which a textured
    # object's brightest patch sets: the median of what is above the upper quartile level of the height, from the
    # peak down to where that holds (a fixed point: the plateau's level, a line all ramp's 4/5 of its top)
    height = peak.astype(np.float64)
    if keep.any():
        rk = r[keep].astype(np.float64)
        hk = height[keep]
        for _ in range(HEIGHT_STEPS):
            hk = _row_medians(rk, rk >= RISE_LEVELS[1] * hk[:, None])
        height[keep] = hk
    low, high = RISE_LEVELS
    rise_lo, fall_lo = _crossings(r.astype(np.float64), low * height)
    rise_hi, fall_hi = _crossings(r.astype(np.float64), high * height)
    rise, fall = (rise_hi - rise_lo) / (high - low), (fall_lo - fall_hi) / (high - low)
    ok = keep & np.isfinite(rise) & np.isfinite(fall) & (rise > 0) & (fall > 0)
    # the edges' shifts from line to line, over the lines kept (a line of noise has no edge to follow)
    rise_mid, fall_mid = (np.where(ok, 0.5 * (a + b), np.nan) for a, b in ((rise_lo, rise_hi), (fall_lo, fall_hi)))
    rise_sec, fall_sec = (np.nan_to_num(np.sqrt(1.0 + _slope(m) ** 2), nan=1.0)[ok] for m in (rise_mid, fall_mid))
    rise, fall, peak = rise[ok], fall[ok], peak[ok].astype(np.float64)
    side = narrower_side(rise, fall, peak * peak)
    if side == "rise":
        width, sec = rise, rise_sec
    elif side == "fall":
        width, sec = fall, fall_sec
    else:
        width, sec = 0.5 * (rise + fall), 0.5 * (rise_sec + fall_sec)
    return width, peak, sec, (fall_mid - rise_mid)[ok]


def _median_and_error(x: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """The weighted median of ``x`` (n,) with weights ``w`` (n,) and its standard error: the normal's
    ``√(π/2)·σ/√n``, σ as 1.4826 weighted MADs and n the weights' effective count ``(Σw)² / Σw²``."""
    m = weighted_median(x, w)
    spread = 1.4826 * weighted_median(np.abs(x - m), w)
    count = float(w.sum()) ** 2 / float((w * w).sum())
    return m, float(np.sqrt(np.pi / 2.0) * spread / np.sqrt(count))


def narrower_side(rise: np.ndarray, fall: np.ndarray, weights: np.ndarray) -> str | None:
    """Which of a set of lines' sides has edges narrower than the other's beyond the noise: "rise", "fall", or
    None when the two are alike.

    The smear's box is centred on the object, so it widens every line's rise and fall alike; the object's own
    shading near its rim (a leaf's margin darker on one side, a shadowed fold) widens the edges of one side,
    which would pass for smear. The sides differ when their weighted medians do by more than
    :data:`SIDES_APART` standard errors.

    Parameters
    ----------
    rise, fall : (n,) float
        Each line's rise and fall widths, px.
    weights : (n,) float ≥ 0

    Returns
    -------
    "rise", "fall" or None
    """
    if len(rise) < 2 or weights.sum() <= 0:
        return None
    (m_rise, e_rise), (m_fall, e_fall) = _median_and_error(rise, weights), _median_and_error(fall, weights)
    if abs(m_rise - m_fall) <= SIDES_APART * np.hypot(e_rise, e_fall):
        return None
    return "rise" if m_rise < m_fall else "fall"


def weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    """The weighted median of ``x`` (n,) with weights ``w`` (n,) ≥ 0; NaN when there is no weight."""
    x, w = np.asarray(x, np.float64), np.asarray(w, np.float64)
    if not len(x) or w.sum() <= 0:
        return float("nan")
    i = np.argsort(x, kind="stable")
    c = np.cumsum(w[i])
    return float(x[i][np.searchsorted(c, 0.5 * c[-1])])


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


def _fit(sets: list[tuple[np.ndarray, ...]], length_max: float, width_max: float) -> tuple[float, float]:
    """The smear L in [0, length_max] and the edges' own width W0 in (0, width_max] of least total absolute
    deviation over the lines along the motion, ``smeared_width(L, W0·sec φ)``, and across it,
    ``smeared_width(L·tan ψ, W0·sec ψ)``. ``sets`` holds each one's (widths, weights, sec, spans), the weights
    summing to 1 in each. A line along the motion may instead be a chord shorter than L, whose span is L
    (:func:`line_widths`): its deviation is the smaller of the two. Coarse to fine: 10ths of the ranges, then
    100ths about the best."""
    length, own, l_step, w_step = 0.5 * length_max, 0.5 * width_max, 0.1 * length_max, 0.1 * width_max
    for _ in range(2):
        lengths = np.clip(length + l_step * np.arange(-5, 6), 0.0, length_max)
        owns = np.clip(own + w_step * np.arange(-5, 6), 0.01 * width_max, width_max)
        cost = np.zeros((len(lengths), len(owns)))
        for k, (widths, weights, sec, spans) in enumerate(sets):
            stretch = np.ones_like(sec) if k == 0 else np.sqrt(np.maximum(sec * sec - 1.0, 0.0))
            model = smeared_width(lengths[:, None, None] * stretch[None, None, :],
                                  owns[None, :, None] * sec[None, None, :])
            deviation = np.abs(model - widths)
            if k == 0:
                deviation = np.minimum(deviation, np.abs(spans[None, None, :] - lengths[:, None, None]))
            cost += (deviation * weights).sum(axis=2)
        i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
        length, own, l_step, w_step = float(lengths[i]), float(owns[j]), l_step / 10.0, w_step / 10.0
    return length, own


def frame_smear(diff: np.ndarray, *, velocity: tuple[float, float], sigma: float) -> tuple[float, float]:
    """A frame's smear along its motion (px) and its edges' own width (px), from its edges' widths along the
    motion against across it.

    Along the motion every line's edges are the object's own, stretched by how obliquely the line meets them
    (``sec φ``, :func:`line_widths`), and smeared by the whole box L: ``smeared_width(L, W0·sec φ)``. Across
    the motion a line meets an edge at ψ to its normal, and the box projects onto that normal as ``L·sin ψ``,
    which the line sees stretched by ``sec ψ``: ``smeared_width(L·tan ψ, W0·sec ψ)``, the edge's own width where
    the line meets it square. Both are measured in the same frame on the same object, so the object's own edge
    profile (optics, codec, shading near its rim) and the lines' obliquity are the same unknown W0 in both; L and
    W0 are those of least absolute deviation over both sets of lines (weighted by their peak squared, the two
    sets alike). NaN for an object that does not move or shows no line above the noise either way.

    Parameters
    ----------
    diff : (h, w) float
        The object's difference from the background less its floor, zero away from the object.
    velocity : (vx, vy)
        px per frame.
    sigma : float
        The difference's noise, DN.

    Returns
    -------
    length, own : float, px
    """
    speed = float(np.hypot(*velocity))
    if speed <= 0:
        return float("nan"), float("nan")
    sets = []
    for direction in (velocity, (-velocity[1], velocity[0])):
        widths, peaks, sec, spans = line_widths(aligned(diff, direction), sigma=sigma)
        if not len(widths) or not np.any(peaks > 0):
            return float("nan"), float("nan")
        sets.append((widths, peaks * peaks / float((peaks * peaks).sum()), sec, spans))
    # the exposure is at most the frame interval, and no edge's own width is wider than the widest line's
    return _fit(sets, speed, float(max(sets[0][0].max(), sets[1][0].max())))


def clip_exposure(lengths: np.ndarray, speeds: np.ndarray, owns: np.ndarray | None = None) -> tuple[float, int]:
    """The clip's exposure from its frames' smears (:func:`frame_smear`) and their speeds.

    Each frame's smear is ``e·|v|``: e is the median of ``L/|v|`` over the frames weighted by |v| (a faster
    frame's smear stands farther out of its edges' own width). The frames are measurable together when the smear
    that e gives the fastest frame stands out of the smears' noise (1.4826 MAD of ``L − e·|v|``) and is longer
    than the edges' own width (the median of ``owns``: a shorter box widens a Gaussian edge by under a third,
    which the lines' obliquity and the outline's curvature also do, and trades against W0 in the fit);
    otherwise the blur is not measurable and 0 comes out.

    Parameters
    ----------
    lengths : (n,) float
        :func:`frame_smear`'s smear of each frame, px (NaN where it has none).
    speeds : (n,) float
        |v| of each frame, px per frame.
    owns : (n,) float, optional
        :func:`frame_smear`'s own edge width of each frame, px; without it only the smears' noise is checked.

    Returns
    -------
    exposure : float in [0, 1]
    frames : int
        How many frames the estimate came from (0 when it is not measurable).
    """
    length, s = np.asarray(lengths, np.float64), np.asarray(speeds, np.float64)
    own = np.zeros_like(length) if owns is None else np.asarray(owns, np.float64)
    ok = np.isfinite(length) & np.isfinite(s) & (s > 0) & np.isfinite(own)
    length, s, own = length[ok], s[ok], own[ok]
    if len(length) < 3:
        return 0.0, 0
    e = min(max(weighted_median(length / s, s), 0.0), 1.0)
    residual = length - e * s
    noise = 1.4826 * float(np.median(np.abs(residual - np.median(residual))))
    w0 = float(np.median(own))
    if e * s.max() <= max(noise, w0):
        return 0.0, 0
    return round(e, 3), int(len(length))
