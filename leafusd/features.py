"""The paper's per-frame features, as pure array functions.

Every function works in image coordinates: x right, y down, in pixels, with the origin at the top-left
corner of the top-left pixel, so the pixel at row ``i``, column ``j`` has its centre at ``(j + 0.5, i + 0.5)``.

The features of one frame are ``cx, cy`` (area centroid), ``theta`` (principal axis from the second central
moments, degrees, counter-clockwise on screen from +x), ``l1, l2`` (sides of the smallest rectangle aligned with
that axis that holds the region, along and across it). ``dx, dy`` are backward differences along a sequence.
"""

from __future__ import annotations

import numpy as np

#: The paper's features of a frame: what a pattern is made of, in this order.
PATTERN_FEATURES = ("theta", "l1", "l2", "dx", "dy")
#: The columns of a sequence: the centroid, then the paper's features.
FEATURES = ("cx", "cy", *PATTERN_FEATURES)
#: What one frame's outline or mask gives before a sequence derives dx and dy from cx and cy.
MEASURED = ("cx", "cy", "theta", "l1", "l2", "elongation")

#: Coverage level whose isoline gives the extents l1, l2 of a soft mask: half coverage. Whatever blurs an edge
#: (pixel area, optics, motion during the exposure, a codec), a symmetric blur leaves the half-coverage point of
#: a straight edge on the edge itself. Convex ends are blunted instead; :func:`end_retreat` corrects them.
EXTENT_LEVEL = 0.5

#: The 10-90% rise of an edge blurred by a Gaussian of σ = 1 (2·Φ⁻¹(0.9)).
RISE_10_90 = 2.5631



def polygon_moments(poly: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """Area, centroid and second central moments of a simple polygon.

    Parameters
    ----------
    poly : (n, 2) float
        Vertices in order (either orientation), x right, y down.

    Returns
    -------
    area, cx, cy, mu20, mu11, mu02 : float
        ``mu20 = ∫(x-cx)² dA``, ``mu11 = ∫(x-cx)(y-cy) dA``, ``mu02 = ∫(y-cy)² dA``.
    """
    p = np.asarray(poly, dtype=np.float64)
    x0, y0 = p.mean(axis=0)  # shift for numerical stability
    x, y = p[:, 0] - x0, p[:, 1] - y0
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = cross.sum() / 2.0
    if abs(a) < 1e-12:
        raise ValueError("degenerate polygon (zero area)")
    cx = ((x + xn) * cross).sum() / (6.0 * a)
    cy = ((y + yn) * cross).sum() / (6.0 * a)
    m20 = ((x * x + x * xn + xn * xn) * cross).sum() / 12.0
    m02 = ((y * y + y * yn + yn * yn) * cross).sum() / 12.0
    m11 = ((x * yn + 2 * x * y + 2 * xn * yn + xn * y) * cross).sum() / 24.0
    if a < 0:  # clockwise: every integral changes sign
        a, m20, m02, m11 = -a, -m20, -m02, -m11
    mu20 = m20 - a * cx * cx
    mu02 = m02 - a * cy * cy
    mu11 = m11 - a * cx * cy
    return float(a), float(cx + x0), float(cy + y0), float(mu20), float(mu11), float(mu02)


def principal_angle(mu20: float, mu11: float, mu02: float) -> float:
    """Angle of the principal axis in degrees, counter-clockwise on screen from +x, in (-90, 90].

    The image y axis points down, so a counter-clockwise angle on screen uses -y.
    """
    theta = 0.5 * np.degrees(np.arctan2(-2.0 * mu11, mu20 - mu02))
    return float(90.0 if theta <= -90.0 else theta)


def elongation(mu20: float, mu11: float, mu02: float) -> float:
    """Ratio of the principal second moments, λ1/λ2 ≥ 1 (1 for a disc: the axis is then undefined)."""
    half_trace = 0.5 * (mu20 + mu02)
    root = np.hypot(0.5 * (mu20 - mu02), mu11)
    lo = half_trace - root
    return float(np.inf if lo <= 0 else (half_trace + root) / lo)


def axis_extents(points: np.ndarray, theta: float) -> tuple[float, float]:
    """Sides of the smallest rectangle aligned with the axis ``theta`` (degrees) that holds ``points``.

    Parameters
    ----------
    points : (n, 2) float
        x right, y down.

    Returns
    -------
    l1, l2 : float
        Extent along the axis and across it.
    """
    t = np.radians(theta)
    along = np.array([np.cos(t), -np.sin(t)])  # screen direction of a CCW angle, in y-down coordinates
    across = np.array([np.sin(t), np.cos(t)])
    p = np.asarray(points, dtype=np.float64)
    a, c = p @ along, p @ across
    return float(a.max() - a.min()), float(c.max() - c.min())


def polygon_features(poly: np.ndarray) -> dict[str, float]:
    """Features of one frame from an exact outline: ``cx, cy, theta, l1, l2, area, elongation``."""
    area, cx, cy, mu20, mu11, mu02 = polygon_moments(poly)
    theta = principal_angle(mu20, mu11, mu02)
    l1, l2 = axis_extents(poly, theta)
    return {
        "cx": cx, "cy": cy, "theta": theta, "l1": l1, "l2": l2,
        "area": area, "elongation": elongation(mu20, mu11, mu02),
    }


def edge_points(alpha: np.ndarray, level: float = 0.5) -> np.ndarray:
    """Sub-pixel points of the ``level`` isoline of a coverage mask, one per pair of 4-neighbours across it.

    Between pixel centres ``c0 < c1`` with coverages ``a0 >= level > a1`` the point lies at
    ``c0 + a0 + a1 - level`` (mirrored when the object is on the other side). For a sharp straight edge at
    ``e`` the pixels' coverage is ``clip(e - x + 0.5, 0, 1)`` and that point is ``e + 0.5 - level`` exactly
    (the edge itself at level 0.5), where linear interpolation between the centres is not exact, because
    coverage saturates within one pixel of the edge. It is meant for sharp masks: :func:`restore_edges` makes
    a blurred mask sharp first.

    Parameters
    ----------
    alpha : (h, w) float
        Coverage in [0, 1]. Pixel centres are at ``(j + 0.5, i + 0.5)``.

    Returns
    -------
    points : (n, 2) float64, x and y of each edge point
    """
    a = np.asarray(alpha, dtype=np.float64)
    out = []
    for axis in (1, 0):
        a0 = a[:, :-1] if axis == 1 else a[:-1, :]
        a1 = a[:, 1:] if axis == 1 else a[1:, :]
        i, j = np.nonzero((a0 >= level) != (a1 >= level))
        s = a0[i, j] + a1[i, j]
        c0 = (j if axis == 1 else i) + 0.5
        t = np.where(a0[i, j] > a1[i, j], s - level, 1.0 + level - s)  # offset from c0, in [0, 1]
        if axis == 1:
            out.append(np.stack([c0 + t, i + 0.5], axis=1))
        else:
            out.append(np.stack([j + 0.5, c0 + t], axis=1))
    return np.concatenate(out, axis=0)


def outline_length(alpha: np.ndarray, level: float = 0.5) -> float:
    """Length (px) of the ``level`` isoline of a coverage mask, from its crossings of 4-neighbour pairs.

    A line whose unit normal is n crosses |n_x| horizontal and |n_y| vertical pairs per px of its length, so
    each crossing stands for 1 / (|n_x| + |n_y|) px, with n the coverage's gradient there (averaged over the
    pair).
    """
    a = np.asarray(alpha, dtype=np.float64)
    gy, gx = np.gradient(a)
    total = 0.0
    for axis in (1, 0):
        a0 = a[:, :-1] if axis == 1 else a[:-1, :]
        a1 = a[:, 1:] if axis == 1 else a[1:, :]
        i, j = np.nonzero((a0 >= level) != (a1 >= level))
        i1, j1 = (i, j + 1) if axis == 1 else (i + 1, j)
        nx = np.abs(gx[i, j] + gx[i1, j1])
        ny = np.abs(gy[i, j] + gy[i1, j1])
        norm = np.hypot(nx, ny)
        total += float(np.where(norm > 0, norm / np.maximum(nx + ny, 1e-12), np.pi / 4).sum())
    return total


def edge_width(alpha: np.ndarray) -> float:
    """Blur of a soft mask's edges, as the σ of the Gaussian edge with the same 10-90% rise, in px.

    The pixels with coverage between 0.1 and 0.9 form a band along the outline whose mean width is the rise;
    the outline's length is that of its half-coverage isoline (:func:`outline_length`). Noise seldom crosses
    0.1 or 0.9 of the object's contrast, so the estimate needs no noise model. A pixel-sharp edge (a linear
    ramp one pixel wide) gives 0.8 / 2.563 = 0.31 px, close to the 0.29 px standard deviation of a pixel's area.

    Parameters
    ----------
    alpha : (h, w) float
    """
    length = outline_length(alpha)
    if length <= 0:
        return 0.0
    band = np.count_nonzero((alpha > 0.1) & (alpha < 0.9))
    return float(band / length / RISE_10_90)


def smear_variance(alpha: np.ndarray, blur: tuple[float, float], *, turn: float = 0.0,
                   centre: tuple[float, float] = (0.0, 0.0)) -> float:
    """The variance (px²) that a box of displacement ``blur`` adds across the edges of a mask, on average over
    its outline: ``(b·n)²/12`` at each half-coverage crossing of unit normal n, weighted by the length it stands
    for (as in :func:`outline_length`), so that it is what the motion adds to the mean rise that
    :func:`edge_width` measures. An edge along the motion is not smeared across at all, one across it by the
    whole box; the average over all directions, L²/24, holds only for an outline whose normals are spread evenly.
    With ``turn`` (radians during the exposure, from x towards y) about ``centre`` (x, y in the mask's pixel
    coordinates, centres at j + 0.5), the box at a point p is ``blur + turn·(−(p_y − c_y), p_x − c_x)``.
    """
    a = np.asarray(alpha, dtype=np.float64)
    bx, by = float(blur[0]), float(blur[1])
    gy, gx = np.gradient(a)
    total, weight = 0.0, 0.0
    for axis in (1, 0):
        a0 = a[:, :-1] if axis == 1 else a[:-1, :]
        a1 = a[:, 1:] if axis == 1 else a[1:, :]
        i, j = np.nonzero((a0 >= 0.5) != (a1 >= 0.5))
        i1, j1 = (i, j + 1) if axis == 1 else (i + 1, j)
        nx, ny = gx[i, j] + gx[i1, j1], gy[i, j] + gy[i1, j1]
        norm = np.hypot(nx, ny)
        ok = norm > 0
        nx, ny, norm = nx[ok] / norm[ok], ny[ok] / norm[ok], norm[ok]
        w = 1.0 / np.maximum(np.abs(nx) + np.abs(ny), 1e-12)
        px = np.where(axis == 1, j + 1.0, j + 0.5)[ok] - centre[0]  # the crossing, between the pair's centres
        py = np.where(axis == 1, i + 0.5, i + 1.0)[ok] - centre[1]
        total += float((w * ((bx - turn * py) * nx + (by + turn * px) * ny) ** 2).sum())
        weight += float(w.sum())
    if weight <= 0:
        return (bx * bx + by * by) / 24.0
    return total / weight / 12.0


#: Variance of a pixel's own box (1/12 px²): the blur that every sampled edge has.
PIXEL_VARIANCE = 1.0 / 12.0
#: Iterations of the edge restoration. After k of them a spatial frequency whose blur passes a share G of it is
#: restored to 1 - (1 - G)^k: 10 bring back 90% wherever the blur keeps a fifth, which is the detail of a tip a
#: blur's width across; finer detail than that is the noise's, which more iterations would only raise.
RESTORE_ITERATIONS = 10


def motion_kernel(blur: tuple[float, float]) -> np.ndarray | None:
    """A box along the displacement ``blur`` (px) during the exposure, as a normalised (k, k) float32 kernel;
    None below half a pixel, where it would not change a mask."""
    bx, by = float(blur[0]), float(blur[1])
    length = float(np.hypot(bx, by))
    if length < 0.5:
        return None
    r = int(np.ceil(length / 2.0)) + 1
    k = np.zeros((2 * r + 1, 2 * r + 1), np.float64)
    t = (np.arange(64) + 0.5) / 64 - 0.5
    x, y = r + t * bx, r + t * by  # kernel centre at (r, r), splatted bilinearly
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    for dx, dy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        np.add.at(k, (y0 + dy, x0 + dx), w)
    return (k / k.sum()).astype(np.float32)


def restore_edges(
    alpha: np.ndarray, *, sigma: float, blur: tuple[float, float] = (0.0, 0.0),
    iterations: int = RESTORE_ITERATIONS,
) -> np.ndarray:
    """Undo the blur of a coverage mask beyond the pixel's own box, so that its half-coverage isoline is the
    outline's, at tips too.

    The observed mask is the object's pixel coverage convolved with a point-spread function: a Gaussian of
    the measured edge blur less the pixel's box (σg² = σ² - 1/12, σ from :func:`edge_width` with the motion
    taken out), then a box of length |blur| along the motion. A symmetric blur leaves the half point of a
    straight edge in place, but it rounds a tip, whose half-coverage point then falls short of it (by
    0.674·σg / tan β at a wedge of half-angle β; by σg²/2R at an end of radius R). The restoration is the
    projected Landweber (van Cittert) iteration

        f ← clip(f + (alpha − PSF * f), 0, 1),    f₀ = alpha,

    which converges to a coverage in [0, 1] whose blur is the observed mask; the clip keeps it a coverage and
    stops the noise from growing. A straight edge is a fixed point of every step, since its blur is its own
    antisymmetric residual's zero; a tip is pushed back out to where its blurred image says it was.

    Parameters
    ----------
    alpha : (h, w) float
    sigma : float
        Blur of the edges (px), the pixel's box included.
    blur : (bx, by)
        The object's displacement during the exposure, px.

    Returns
    -------
    (h, w) float32; ``alpha`` itself when there is nothing to undo.
    """
    import cv2  # here, not at the top: learn uses this module but no OpenCV, and starts faster without it

    gauss = float(np.sqrt(max(sigma * sigma - PIXEL_VARIANCE, 0.0)))
    kernel = motion_kernel(blur)
    if gauss < 0.2 and kernel is None:
        return alpha

    def psf(f: np.ndarray) -> np.ndarray:
        g = cv2.GaussianBlur(f, (0, 0), gauss, borderType=cv2.BORDER_CONSTANT) if gauss >= 0.2 else f
        return cv2.filter2D(g, -1, kernel, borderType=cv2.BORDER_CONSTANT) if kernel is not None else g

    observed = np.asarray(alpha, np.float32)
    f = observed.copy()
    for _ in range(iterations):
        f = np.clip(f + (observed - psf(f)), 0.0, 1.0)
    return f


def end_retreat(curvature, sigma_across):
    """How far blur moves the half-coverage isoline of a convex end inwards: ``κ·σ⊥² / 2`` px.

    Derivation: near its end, write the outline as x = κ·y²/2 (x along the end's normal, into the object,
    y across), and blur it with a Gaussian of σ∥ along x and σ⊥ across. The coverage at the end point is the
    chance that the point, moved by the blur (X, Y), lands inside:

        c(0) = P(X > κ·Y²/2) = E[1 - Φ(κ·Y² / (2σ∥))] ≈ 1/2 - φ(0)·κ·σ⊥² / (2σ∥),

    to first order in κ. Along x the coverage rises at φ(0)/σ∥ per px, so the half-coverage point lies
    δ = κ·σ⊥² / 2 inside the end, whatever σ∥ (blur along the normal moves a straight edge's half point not at
    all). A straight edge (κ = 0) keeps its place; a disc of radius R shrinks by σ²/2R. The first order fails at a
    point sharper than the blur, whose isoline is rounded to a curvature of about 1/σ⊥ anyway, so κ is capped
    there (at most σ⊥/2).

    Parameters
    ----------
    curvature, sigma_across : float or array
        κ in 1/px (≥ 0 for a convex end) and σ⊥ in px.
    """
    k = np.clip(curvature, 0.0, 1.0 / np.maximum(sigma_across, 1e-9))
    return 0.5 * k * np.square(sigma_across)


def end_curvature(along: np.ndarray, across: np.ndarray, *, depth: float) -> float:
    """Curvature (1/px, convex > 0) of a point set at its largest ``along``, from a parabola fitted to the
    points within ``depth`` px of that end; 0 when fewer than 5 points are there or the end is not convex."""
    sel = along >= along.max() - depth
    if np.count_nonzero(sel) < 5:
        return 0.0
    q = across[sel] - across[sel].mean()
    v = np.stack([q * q, q, np.ones_like(q)], axis=1)  # least squares along = c2·q² + c1·q + c0
    try:
        c2 = np.linalg.solve(v.T @ v, v.T @ along[sel])[0]
    except np.linalg.LinAlgError:  # every point at one q: no parabola
        return 0.0
    return float(max(-2.0 * c2, 0.0))


def corrected_extents(points: np.ndarray, theta: float, *, sigma: float) -> tuple[float, float, np.ndarray]:
    """Extents of half-coverage edge points along and across ``theta``, each end corrected for its blunting.

    At each of the four ends the curvature comes from the points (:func:`end_curvature`) and the correction from
    :func:`end_retreat`, for an isotropic blur ``sigma``.

    Parameters
    ----------
    points : (n, 2) float
        Half-coverage edge points, x right, y down.
    sigma : float
        Blur of the edges that is left, px (after :func:`restore_edges`, the pixel's own box).

    Returns
    -------
    l1, l2 : float
    centre : (2,) float64, the rectangle's centre (x, y)
    """
    t = np.radians(theta)
    along = np.array([np.cos(t), -np.sin(t)])
    across = np.array([np.sin(t), np.cos(t)])
    p = np.asarray(points, dtype=np.float64)
    depth = 1.0 + 2.0 * sigma  # the end's rounding by the blur, and a pixel
    out, mid = [], []
    for u, w in ((along, across), (across, along)):
        s, q = p @ u, p @ w
        hi, lo = (float(end_retreat(end_curvature(v, q, depth=depth), sigma)) for v in (s, -s))
        out.append(float(s.max() - s.min() + hi + lo))
        mid.append(0.5 * (s.max() + hi + s.min() - lo))
    return out[0], out[1], mid[0] * along + mid[1] * across


#: Islands of a restored mask smaller than this (px) are noise that the restoration lifted over half
#: coverage: the smallest part of an outline that the pixel grid shows as a shape is 2x2.
MIN_ISLAND = 4


def _without_specks(alpha: np.ndarray) -> np.ndarray:
    """``alpha`` with its islands above half coverage of fewer than ``MIN_ISLAND`` px set to 0."""
    import cv2  # see restore_edges

    n, labels, stats, _ = cv2.connectedComponentsWithStats((alpha >= EXTENT_LEVEL).astype(np.uint8), connectivity=8)
    small = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < MIN_ISLAND)
    small = small[small > 0]
    if not len(small):
        return alpha
    return np.where(np.isin(labels, small), 0.0, alpha)


def alpha_features(
    alpha: np.ndarray, *, origin: tuple[float, float] = (0.0, 0.0), blur: tuple[float, float] = (0.0, 0.0),
) -> dict[str, float]:
    """Features of one frame from a soft coverage mask.

    Moments weight each pixel by its coverage (less the motion blur's share of the second moments). The
    extents come from sub-pixel half-coverage edge points (:func:`edge_points`), so they do not depend on the
    pixel grid, of the mask with its measured blur undone (:func:`edge_width`, :func:`restore_edges`), and
    each end is corrected for what the pixel's own box still blunts (:func:`corrected_extents`).

    Parameters
    ----------
    alpha : (h, w) float
        Coverage of the object in [0, 1], zero outside the object's neighbourhood.
    origin : (x, y)
        Image position of the top-left corner of ``alpha`` (it is usually a crop).
    blur : (bx, by)
        The object's displacement during the exposure, px: motion blur, taken out of the edge blur.
    """
    a = np.asarray(alpha, dtype=np.float64)
    h, w = a.shape
    ys = np.arange(h, dtype=np.float64) + 0.5
    xs = np.arange(w, dtype=np.float64) + 0.5
    m00 = a.sum()
    if m00 <= 0:
        raise ValueError("empty mask")
    row, col = a.sum(axis=1), a.sum(axis=0)
    cx, cy = (col @ xs) / m00, (row @ ys) / m00
    dxs, dys = xs - cx, ys - cy
    mu20 = col @ (dxs * dxs)
    mu02 = row @ (dys * dys)
    mu11 = dys @ a @ dxs
    bx, by = float(blur[0]), float(blur[1])
    if bx or by:
        # a box blur of length L along b adds area·b bᵀ/12 to the second moments: taken off, as θ is measured
        mu20, mu11, mu02 = mu20 - m00 * bx * bx / 12.0, mu11 - m00 * bx * by / 12.0, mu02 - m00 * by * by / 12.0
    theta = principal_angle(mu20, mu11, mu02)
    raw = edge_points(a, EXTENT_LEVEL)
    sigma = edge_width(a)
    # the motion's box adds (b·n)²/12 to the variance across an edge of normal n: as much as this outline has
    # (L²/24 only for normals spread evenly; a leaf moving across its axis is smeared across most of its outline)
    smear = smear_variance(a, (bx, by)) if bx or by else 0.0
    sigma = float(np.sqrt(max(sigma * sigma - smear, PIXEL_VARIANCE)))
    sharp = restore_edges(a, sigma=sigma, blur=(bx, by))
    pts = raw if sharp is a else edge_points(_without_specks(sharp), EXTENT_LEVEL)
    # what is left is the pixel's own box, at the sharpest ends
    if len(pts):
        l1, l2, box = corrected_extents(pts, theta, sigma=float(np.sqrt(PIXEL_VARIANCE)))
    else:
        l1, l2, box = 0.0, 0.0, np.array([cx, cy])
    return {
        "cx": float(cx + origin[0]), "cy": float(cy + origin[1]), "theta": theta,
        "l1": l1, "l2": l2, "area": float(m00), "elongation": elongation(mu20, mu11, mu02),
        "edge_sigma": sigma, "box_cx": float(box[0] + origin[0]), "box_cy": float(box[1] + origin[1]),
    }


def unwrap_theta(theta: np.ndarray) -> np.ndarray:
    """Unwrap axis angles (period 180°) so that consecutive values differ by less than 90°.

    Parameters
    ----------
    theta : (n,) float, degrees

    Returns
    -------
    (n,) float64, degrees; the first value is kept.
    """
    t = np.asarray(theta, dtype=np.float64)
    if t.size == 0:
        return t.copy()
    steps = np.diff(t)
    steps = (steps + 90.0) % 180.0 - 90.0  # into [-90, 90)
    return np.concatenate([t[:1], t[0] + np.cumsum(steps)])


def recentre_theta(theta: np.ndarray) -> np.ndarray:
    """Shift an unwrapped theta sequence by a multiple of 180° so that its mean lies in (-90°, 90°].

    theta is an axis angle; sequences unwrapped from different starting branches become comparable.
    """
    t = np.asarray(theta, dtype=np.float64)
    return t - 180.0 * np.ceil((t.mean() - 90.0) / 180.0)


def backward_difference(v: np.ndarray) -> np.ndarray:
    """``d[k] = v[k] - v[k-1]``; the first value copies the second. Needs at least two values."""
    v = np.asarray(v, dtype=np.float64)
    if v.size < 2:
        raise ValueError("a backward difference needs at least two values")
    d = np.empty_like(v)
    d[1:] = np.diff(v)
    d[0] = d[1]
    return d
