"""The paper's per-frame features, as pure array functions.

Every function works in image coordinates: x right, y down, in pixels, with the origin at the top-left
corner of the top-left pixel, so the pixel at row ``i``, column ``j`` has its centre at ``(j + 0.5, i + 0.5)``.

The features of one frame are ``cx, cy`` (area centroid), ``theta`` (principal axis from the second central
moments, degrees, counter-clockwise on screen from +x), ``l1, l2`` (sides of the smallest rectangle aligned with
that axis that holds the region, along and across it). ``dx, dy`` are backward differences along a sequence.
"""

from __future__ import annotations

import numpy as np

FEATURES = ("cx", "cy", "theta", "l1", "l2", "dx", "dy")

#: Frames per sequence below which a run of tracked frames is not kept (dx needs two).
MIN_SEQUENCE = 2

#: Coverage level whose isoline gives the extents l1, l2 of a soft mask. Below 0.5 because pixel area and
#: motion blur blunt a convex tip: the 0.5 isoline falls short of the tip by 0.3-0.5 px, while a straight edge
#: moves out by only 0.5 - level. The value is calibrated on synthesized footage (bench/extract_accuracy.py).
EXTENT_LEVEL = 0.33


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
    coverage saturates within one pixel of the edge. On a blurred edge both agree.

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


def alpha_features(alpha: np.ndarray, *, origin: tuple[float, float] = (0.0, 0.0)) -> dict[str, float]:
    """Features of one frame from a soft coverage mask.

    Moments weight each pixel by its coverage; the extents come from sub-pixel edge points
    (:func:`edge_points`), so they do not depend on the pixel grid.

    Parameters
    ----------
    alpha : (h, w) float
        Coverage of the object in [0, 1], zero outside the object's neighbourhood.
    origin : (x, y)
        Image position of the top-left corner of ``alpha`` (it is usually a crop).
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
    theta = principal_angle(mu20, mu11, mu02)
    pts = edge_points(a, EXTENT_LEVEL)
    l1, l2 = axis_extents(pts, theta) if len(pts) else (0.0, 0.0)
    return {
        "cx": float(cx + origin[0]), "cy": float(cy + origin[1]), "theta": theta,
        "l1": l1, "l2": l2, "area": float(m00), "elongation": elongation(mu20, mu11, mu02),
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


def sequence_record(
    seq_id: str, source: str, frame_size: tuple[int, int], frames: np.ndarray, per_frame: dict
) -> dict:
    """Assemble one ``sequences[]`` entry of a features document from per-frame arrays.

    ``per_frame`` holds ``cx, cy, theta, l1, l2`` (and optionally ``elongation``) arrays of one sequence, in
    frame order; theta is unwrapped here and ``dx, dy`` are derived. Values are rounded to 1e-4 px (or
    degree), far below any measurement error.
    """
    cx, cy = np.asarray(per_frame["cx"]), np.asarray(per_frame["cy"])
    cols = {
        "cx": cx, "cy": cy, "theta": unwrap_theta(per_frame["theta"]),
        "l1": np.asarray(per_frame["l1"]), "l2": np.asarray(per_frame["l2"]),
        "dx": backward_difference(cx), "dy": backward_difference(cy),
    }
    rec = {"id": seq_id, "source": source, "frame_size": [int(frame_size[0]), int(frame_size[1])],
           "frames": [int(f) for f in frames]}
    for k in FEATURES:
        rec[k] = [round(float(x), 4) for x in cols[k]]
    if "elongation" in per_frame:
        rec["elongation"] = [round(float(min(x, 1e6)), 4) for x in per_frame["elongation"]]
    return rec
