"""The cast-shadow test: which changed pixels are the wall in the object's shadow, and the shadow's light.

A cast shadow divides the wall's light and keeps what the wall has. Where the wall has texture, that texture is
seen through the shadow and replaced by an object (:func:`texture_cue`: local correlation with the background,
its threshold from the noise), and it decides. Elsewhere a shadow's pixels are darker than the wall by a common
factor in every channel (at most ``SHADOW_DARKEST``, within ``SHADOW_CHROMA`` of each other; Cucchiara et al.,
IEEE TPAMI 25(10), 2003), while an object brings its own colour. Grey footage on a smooth wall has only the
luminance ratio: a region of nothing but such pixels is then kept as the object unless it keeps a steady
offset from another (:func:`leafusd.extraction.segment.steady_shadows`), so a dark object does not vanish.

Array functions only: images in, masks and gains out.
"""

from __future__ import annotations

from statistics import NormalDist

import cv2
import numpy as np

from ..choices import SHADOW_CHROMA

#: The darkest cast shadow taken for one: it keeps 40% of the light (real ones take 15-60% away).
SHADOW_DARKEST = 0.4


#: The texture cue's window, px: 25 pixels, so that a correlation's sampling noise (Fisher's 1/sqrt(n - 5)) is
#: 0.22, and small enough to fit inside a shadow's crescent beside the object, and its ratio nearly linear across
#: it.
TEXTURE_WINDOW = 5

#: Wider windows that judge where the texture window cannot (:func:`texture_cue`): 49 and 81 pixels, whose
#: correlations' sampling sigmas are 0.15 and 0.11.
TEXTURE_WIDER = (7, 9)

#: A correlation this many of its sampling sigmas from what a hypothesis predicts rejects it: one pixel in 740.
TEXTURE_SIGMAS = 3.0

#: Rec. 601 luma weights, in the channel order of the images given (reverse them for BGR).
LUMA = (0.299, 0.587, 0.114)


def _window_correlation(i: np.ndarray, b: np.ndarray, mean_level: float, *, sigma: float, window: int,
                        own_noise: float = 0.0) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Per pixel, over the ``window`` x ``window`` neighbourhood centred on it: Fisher's z of the detrended
    correlation of frame ``i`` and background ``b`` (grey, their ``mean_level`` taken off), the z that a shadow
    over the wall's texture predicts (:func:`texture_cue`), the z's sampling sigma and the Bonferroni factor k'
    for the n windows a pixel lies in. ``own_noise`` (a variance, DN²) is taken off the background's variance
    before the prediction: the share of it that is the background's own noise, which the frame does not share."""
    n, half = window * window, window // 2
    ramp, ones = np.arange(-half, half + 1, dtype=np.float64), np.ones(window)
    sxx = window * float(ramp @ ramp)

    def box(a: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(a, -1, (window, window), normalize=False, borderType=cv2.BORDER_REFLECT)

    def trends(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (cv2.sepFilter2D(a, -1, ramp, ones, borderType=cv2.BORDER_REFLECT),
                cv2.sepFilter2D(a, -1, ones, ramp, borderType=cv2.BORDER_REFLECT))

    si, sb = box(i), box(b)
    (ix, iy), (bx, by) = trends(i), trends(b)
    cii = box(i * i) - si * si / n - (ix * ix + iy * iy) / sxx
    cbb = box(b * b) - sb * sb / n - (bx * bx + by * by) / sxx
    cib = box(i * b) - si * sb / n - (ix * bx + iy * by) / sxx
    s2 = np.maximum(cbb / (n - 3) - own_noise, 0.0)
    r = np.clip((si / n + mean_level) / np.maximum(sb / n + mean_level, 1.0), 0.0, 1.0)
    rho = r * np.sqrt(s2) / np.sqrt(r * r * s2 + sigma * sigma)
    se = 1.0 / np.sqrt(n - 5)
    # a pixel lies in n windows: each must reject an object n times as surely for the pixel to (Bonferroni)
    strict = NormalDist().inv_cdf(1.0 - NormalDist().cdf(-TEXTURE_SIGMAS) / n)
    z0 = np.arctanh(np.minimum(rho, 0.9999))
    z = np.arctanh(np.clip(cib / np.sqrt(np.maximum(cii * cbb, 1e-12)), -0.9999, 0.9999))
    return z, z0, se, strict


def texture_cue(image: np.ndarray, background: np.ndarray, *, sigma: float, weights: tuple[float, float, float] = LUMA,
                window: int = TEXTURE_WINDOW, changed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Where the wall's own texture is seen through a change, and where it can be judged at all.

    A cast shadow divides the wall's light, ``frame ≈ r(x)·B(x)`` with ``r`` smooth, so the wall's grain,
    mortar lines and paint survive under it; an object replaces them with its own (Sanin, Sanderson & Lovell,
    Pattern Recognition 45(4), 2012: small-region correlation with the background was among the most robust
    cues). Over a ``window`` x ``window`` neighbourhood (n pixels), the partial correlation of frame and
    background, their local means and linear trends taken out (so a penumbra's ramp of ``r`` does not count), is
    compared with what each hypothesis predicts:

    - *wall under shadow*: with ``s²`` the background's detrended local variance and ``σ`` the noise of the
      difference, ``ρ = r·s / sqrt(r²s² + σ²)`` (all of ``σ`` put on the frame: the lower bound);
    - *an object*: its picture is independent of the wall's texture, ``ρ = 0``.

    Fisher's ``z = atanh(ρ̂)`` is normal with sigma ``1/sqrt(n - 5)`` (two trend terms besides the mean). A
    window is the wall's when its ``z`` is within ``TEXTURE_SIGMAS`` of the shadow's prediction and beyond ``k'``
    of the object's, ``k'`` the Bonferroni bound for the n windows a pixel lies in (3.9 sigmas for 25), and every
    pixel of such a window is *wall*: a window across a shadow's edge, or across the object's beside it, sees the
    edge, and those wholly inside the shadow decide. A pixel is *informative* where the two predictions lie at
    least ``TEXTURE_SIGMAS + k'`` apart: where the wall's texture is not well above the noise, texture says
    nothing, and the pixel is not judged by it.

    A faint texture (a grain a little above the noise) is too weak for the window to judge, but not for a wider
    one: the sampling sigma falls as 1/sqrt(n). Given the ``changed`` pixels, where ``window`` cannot judge, the
    wider windows of :data:`TEXTURE_WIDER` that lie wholly among them can say *object*, for their centre pixel
    only: where the predictions lie far enough apart (the shadow's from the background's variance less the half
    of the noise that may be the background's own) and the correlation is within ``k'`` of 0, the object's. A
    window that reaches the unchanged wall across a shadow's sharp edge is decorrelated by the step in the light,
    so it is not asked. They never say *wall*: a wide window rarely fits inside a shadow's crescent, and a wall's
    correlation over many pixels falls short of the prediction (the codec softens the grain), so a wide window
    that sees the wall says neither, and the ratio decides.

    Parameters
    ----------
    image, background : (h, w, 3) float32
    sigma : float
        Noise of the grey difference, DN.
    weights : 3 floats
        The grey's weights, in the images' channel order (those of ``sigma``).
    changed : (h, w) bool, optional
        The pixels that differ from the background beyond the noise; without them, no wider window is asked.

    Returns
    -------
    informative, wall : (h, w) bool
    """
    w = np.asarray(weights, np.float64)
    mean_level = float(np.mean(background))  # taken off first: the sums of squares keep their precision
    i = (image.astype(np.float64) @ w) - mean_level
    b = (background.astype(np.float64) @ w) - mean_level
    z, z0, se, strict = _window_correlation(i, b, mean_level, sigma=sigma, window=window)
    informative = z0 >= (TEXTURE_SIGMAS + strict) * se
    seen = informative & (z >= z0 - TEXTURE_SIGMAS * se) & (z >= strict * se)
    wall = cv2.dilate(seen.astype(np.uint8), np.ones((window, window), np.uint8)) > 0
    undecided = ~(informative | wall) if changed is not None else np.zeros_like(informative)
    # a background no noisier than a frame holds at most half of the difference's noise variance: taken off, the
    # prediction is a lower bound that the background's own noise (uncorrelated with the frame) cannot inflate
    bg_noise = 0.5 * sigma * sigma
    for wide in TEXTURE_WIDER:
        if not undecided.any() or min(i.shape) < wide:
            break
        z, z0, se, strict = _window_correlation(i, b, mean_level, sigma=sigma, window=wide, own_noise=bg_noise)
        # only windows wholly among the changed pixels: one that reaches the lit wall across a shadow's sharp edge
        # is decorrelated by the step in the light
        inside = cv2.erode(changed.astype(np.uint8), np.ones((wide, wide), np.uint8), borderType=cv2.BORDER_REPLICATE)
        an_object = undecided & (inside > 0) & (z0 >= (TEXTURE_SIGMAS + strict) * se) & (np.abs(z) <= strict * se)
        informative |= an_object
        undecided &= ~an_object
    return informative | wall, wall


def shadow_pixels(image: np.ndarray, background: np.ndarray, changed: np.ndarray, *, grey: bool,
                  sigma: float, chroma: float = SHADOW_CHROMA, texture: tuple[np.ndarray, np.ndarray] | None = None,
                  weights: tuple[float, float, float] = LUMA) -> np.ndarray:
    """The changed pixels that may be the wall in a cast shadow.

    A shadow divides the wall's light: the pixel's ratio to the background is at least ``SHADOW_DARKEST`` and
    below 1. Where the wall has texture enough to judge by (:func:`texture_cue`), the texture decides: a pixel
    that does not show the wall's texture is an object, whatever its ratio, and one that does is a shadow even
    when its channels' ratios differ (a shadow is lit by the room's other light, rarely of the lamp's colour).
    Elsewhere, in colour, the channels' log-ratios must agree within ``chroma`` plus 4 σ of their noise; grey
    footage has only the ratio, and a dark object there passes: :meth:`Segmenter.regions` keeps a region that
    is nothing but such pixels. A 3x3 median makes the mask whole: it drops the odd pixel of an object's soft
    edge that is nearly the wall's colour, and fills the odd noisy one of a faint shadow.

    Parameters
    ----------
    image, background : (h, w, 3) float32
    changed : (h, w) bool
        Pixels that differ from the background beyond the noise.
    sigma : float
        Noise of the difference, DN.
    texture : (informative, wall) of :func:`texture_cue`, optional
        Computed here when not given.
    weights : 3 floats
        The grey's weights in the images' channel order (:func:`texture_cue`).

    Returns
    -------
    (h, w) bool
    """
    ratio = (image + 0.5) / (background + 0.5)
    mean = ratio.mean(axis=2)
    shadow = changed & (mean >= SHADOW_DARKEST) & (mean < 1.0)
    informative, wall = texture_cue(image, background, sigma=sigma, weights=weights, changed=changed) \
        if texture is None else texture
    shadow &= wall | ~informative
    if not grey:
        log = np.log(np.maximum(ratio, 1e-3))
        spread = log.max(axis=2) - log.min(axis=2)
        shadow &= (spread <= chroma + 4.0 * sigma / (background.min(axis=2) + 0.5)) | wall
    # the median must not give back what the texture said is an object
    return (cv2.medianBlur(shadow.astype(np.uint8), 3) > 0) & (wall | ~informative)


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


def unjudged_pieces(shadow: np.ndarray, judged_object: np.ndarray, ratio: np.ndarray, *,
                    texture: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """``shadow`` less its pieces that texture could not judge and that continue the object beside them.

    Where the wall under a dark object has no texture to go by (a smooth patch), that part of the object passes
    the ratio test; next to it, the texture said "object" (``judged_object``). A piece of ``shadow`` that texture
    did not confirm, touches the judged object, and whose median ratio to the wall lies within the 5th-95th
    percentiles of the judged object's ratio beside it (its pixels a window clear of its edge, within two windows
    of the piece), is the object: a shadow beside an object is lit by another ratio than the object's own. A
    piece that texture confirmed (:func:`wall_seen` with a window's pixels: most of the judged pixels half a
    window inside it show the wall's texture) stays a shadow: a blotched object's ratios span a shadow's.

    Parameters
    ----------
    shadow, judged_object : (h, w) bool
    ratio : (h, w) float
        The grey frame over the grey background.
    texture : (informative, wall) of :func:`texture_cue`, optional
        Without it, no piece counts as confirmed.

    Returns
    -------
    (h, w) bool
    """
    if not judged_object.any() or not shadow.any():
        return shadow
    # the judged object's own pixels, clear of the windows that straddle its edge (a thin shadow's are among them);
    # the edge is that of the judged object with its holes narrower than a window closed: the texture leaves one
    # wherever the wall under the object is smooth over a window, and those are no edge
    square = np.ones((TEXTURE_WINDOW, TEXTURE_WINDOW), np.uint8)
    closed = cv2.morphologyEx(judged_object.astype(np.uint8), cv2.MORPH_CLOSE, square)
    core = (cv2.erode(closed, square) > 0) & judged_object
    n, labels = cv2.connectedComponents(shadow.astype(np.uint8), connectivity=8)
    out = shadow.copy()
    ring = np.ones((3 + 2 * TEXTURE_WINDOW, 3 + 2 * TEXTURE_WINDOW), np.uint8)
    for j in range(1, n):
        piece = labels == j
        grown = cv2.dilate(piece.astype(np.uint8), ring) > 0
        near = grown & core
        if not (cv2.dilate(piece.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0)[judged_object].any():
            continue
        if np.count_nonzero(near) < 9:
            continue
        # its pixels half a window inside it: the windows on the unchanged wall beside the object mark its rim
        inner = cv2.erode(piece.astype(np.uint8), square) > 0
        if texture is not None and wall_seen(inner, texture, min_area=TEXTURE_WINDOW * TEXTURE_WINDOW):
            continue
        lo, hi = np.percentile(ratio[near], [5, 95])
        if lo <= float(np.median(ratio[piece])) <= hi:
            out[piece] = False
    return out


def wall_seen(shadow: np.ndarray, texture: tuple[np.ndarray, np.ndarray], *, min_area: int) -> bool:
    """Whether the texture says that ``shadow`` ((h, w) bool) is the wall under a shadow: at least ``min_area`` of
    its pixels can be judged by texture (:func:`texture_cue`), and most of those show the wall's."""
    informative, wall = texture
    judged = np.count_nonzero(shadow & informative)
    return judged >= min_area and 2 * np.count_nonzero(shadow & wall) > judged


#: Offsets along an edge's normal at which its profile is sampled, px: 2 px either side of the boundary pixel
#: reach the half-contrast point of a penumbra whose threshold crossing lies up to a sigma or two off it.
EDGE_PROFILE = np.arange(-2.5, 2.51, 0.5)


def wall_normals(wall: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The outward normal's field about ``wall`` ((h, w) bool): the gradient of the mask smoothed by 1.5 px,
    (x, y) components, (h, w) float32 each, unnormalised."""
    soft = cv2.GaussianBlur(wall.astype(np.float32), (0, 0), 1.5)
    return cv2.Sobel(soft, cv2.CV_32F, 1, 0), cv2.Sobel(soft, cv2.CV_32F, 0, 1)


def edge_steepness(ratio: np.ndarray, piece: np.ndarray, wall: np.ndarray, *, exclude: np.ndarray,
                   normals: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """How sharply ``piece`` gives way to the wall: per outer boundary pixel, the steepest fall of its
    normalised contrast along the outward normal, per px, and the normal's orientation.

    A step blurred by a Gaussian of sigma ``s`` falls by at most ``1 / (s·sqrt(2π))`` of its contrast per px:
    the steepness is the inverse of the edge's width, whatever the contrast. The contrast is ``ratio - 1`` over
    the piece's level (its 90th percentile away from 1), so a dark piece and a light one compare. Only the piece's
    pixels 4-adjacent to the wall and at least 3 px from ``exclude`` count: there the profile (its samples, 2.5 px
    either way) crosses nothing but the wall's edge.

    Parameters
    ----------
    ratio : (h, w) float32
        The grey frame over the grey background.
    piece, wall, exclude : (h, w) bool
        The piece; the pixels that did not change (the wall); the other moving pixels (the object's other parts).
    normals : :func:`wall_normals` of ``wall``, optional
        Computed here when not given.

    Returns
    -------
    steepness, orientation : (n,) float64
        Per px; the normal's angle modulo π, rad (a motion blurs the edges across it, whichever side).
    """
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    near = cv2.dilate(exclude.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    edge = piece & (cv2.dilate(wall.astype(np.uint8), cross) > 0) & ~near
    ys, xs = np.nonzero(edge)
    away = ratio[piece] - 1.0
    level = float(np.percentile(away, 90) if np.median(away) > 0 else np.percentile(away, 10)) if len(away) else 0.0
    if len(xs) == 0 or abs(level) < 1e-3:
        return np.zeros(0), np.zeros(0)
    a = ((ratio - 1.0) / level).astype(np.float32)
    gx, gy = wall_normals(wall) if normals is None else normals
    nx, ny = gx[ys, xs], gy[ys, xs]
    norm = np.hypot(nx, ny)
    ok = norm > 1e-6
    nx, ny, xs, ys = nx[ok] / norm[ok], ny[ok] / norm[ok], xs[ok], ys[ok]
    t = EDGE_PROFILE.astype(np.float32)
    mx = (xs[:, None] + t[None, :] * nx[:, None]).astype(np.float32)
    my = (ys[:, None] + t[None, :] * ny[:, None]).astype(np.float32)
    prof = cv2.remap(a, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
    steep = np.max(prof[:, :-2] - prof[:, 2:], axis=1)  # fall over 1 px (two 0.5 px steps), outwards
    return steep, np.mod(np.arctan2(ny, nx), np.pi).astype(np.float64)


#: Orientation bins of the edge comparison: a motion's smear widens the edges across it and not those along it,
#: so an edge is compared with the object's own of the same orientation, within 30°.
EDGE_BINS = 6


def _robust_error(x: np.ndarray) -> float:
    """Standard error of the median of ``x``: 1.2533 times the robust sigma (MAD) over the square root of the
    independent samples, a third of them (neighbouring boundary pixels share their 3-px profiles' pixels)."""
    return 1.2533 * 1.4826 * float(np.median(np.abs(x - np.median(x)))) / np.sqrt(max(len(x) / 3.0, 1.0))


def edge_pieces(shadow: np.ndarray, parts: np.ndarray, wall: np.ndarray, ratio: np.ndarray, *,
                min_edge: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """The pieces of ``shadow`` that touch the object, judged by their edge against the wall: as sharp as the
    object's own (the object), or more gradual (a cast shadow).

    Where the wall has no texture, a dark stripe or blotch at an object's edge passes the shadow's ratio test and
    lies outside the hull of its lit parts. What still tells it from a cast shadow is its edge: the shadow's edge
    on the wall is blurred by the light's size on top of the camera's blur (its penumbra), the object's own by the
    camera's alone, and that is what the object's lit parts show (:func:`edge_steepness`). Each edge pixel's
    log-steepness is taken relative to the median of the object's own edge pixels of its orientation
    (:data:`EDGE_BINS`: the motion's smear is the same for the object and its shadow, and differs with the edge's
    orientation). A piece that touches the object (``parts``) is a shadow when the median of its relative
    log-steepness is below 0 by more than ``TEXTURE_SIGMAS`` of the combined standard errors of its and the
    object's, and the object otherwise. A piece with fewer than ``min_edge`` edge pixels to compare (two
    independent profiles), or an object with none, is in neither: the ratio's verdict stands. A shadow as sharp
    as the object (a small light, the object close to the wall) is the object here: nothing in a flat grey picture
    tells them apart.

    Parameters
    ----------
    shadow, parts, wall : (h, w) bool
        The shadow-like pixels, the object's other moving pixels, those that did not change.
    ratio : (h, w) float32
        The grey frame over the grey background.

    Returns
    -------
    sharp, soft : (h, w) bool
        The pieces judged the object, and those judged a shadow.
    """
    sharp, soft = np.zeros_like(shadow), np.zeros_like(shadow)
    if not shadow.any() or not parts.any():
        return sharp, soft
    normals = wall_normals(wall)
    own, angle = edge_steepness(ratio, parts, wall, exclude=shadow, normals=normals)
    own_bin = np.minimum((angle / np.pi * EDGE_BINS).astype(int), EDGE_BINS - 1)
    ref = np.full(EDGE_BINS, np.nan)
    for b in range(EDGE_BINS):
        if np.count_nonzero(own_bin == b) >= 3:  # a median of three is one independent profile's
            ref[b] = np.median(np.log(np.maximum(own[own_bin == b], 1e-3)))
    rel_own = np.log(np.maximum(own, 1e-3)) - ref[own_bin]
    rel_own = rel_own[np.isfinite(rel_own)]
    if len(rel_own) < min_edge:
        return sharp, soft
    se_own = _robust_error(rel_own)
    touching = cv2.dilate(parts.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    n, labels, stats, _ = cv2.connectedComponentsWithStats(shadow.astype(np.uint8), connectivity=8)
    for j in range(1, n):
        if stats[j, cv2.CC_STAT_AREA] < min_edge:  # too small to have min_edge edge pixels
            continue
        piece = labels == j
        if not touching[piece].any():
            continue
        q, a = edge_steepness(ratio, piece, wall, exclude=parts | (shadow & ~piece), normals=normals)
        rel = np.log(np.maximum(q, 1e-3)) - ref[np.minimum((a / np.pi * EDGE_BINS).astype(int), EDGE_BINS - 1)]
        rel = rel[np.isfinite(rel)]
        if len(rel) < min_edge:
            continue
        gradual = np.median(rel) < -TEXTURE_SIGMAS * np.hypot(se_own, _robust_error(rel))
        (soft if gradual else sharp)[piece] = True
    return sharp, soft
