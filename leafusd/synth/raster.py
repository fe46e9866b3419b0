"""The rasteriser: the exact area coverage of polygons on a pixel grid (anti-aliased), averaged over the
exposure's sub-samples (motion blur), and the crops it is pasted through."""

from __future__ import annotations

import numpy as np

SUPERSAMPLE = 16  # strips per pixel row in the coverage rasteriser


def polygon_coverage(poly: np.ndarray, w: int, h: int, *, rows: int = SUPERSAMPLE) -> np.ndarray:
    """Fraction of each pixel's area inside a polygon (even-odd rule), for a (h, w) grid at the origin.

    Each pixel row is cut into ``rows`` strips; a strip's mid-line crosses the polygon in intervals whose
    overlap with every pixel column is exact. The midpoint rule is exact for straight edges, so the only error
    is in strips that hold a vertex. (OpenCV's fillPoly includes both boundary rows and columns, which biases
    the area outward by half a sample: not usable for ground truth.)

    Parameters
    ----------
    poly : (k, 2) float, image px relative to the grid's top-left corner
    """
    p = np.asarray(poly, dtype=np.float64)
    a, b = p, np.roll(p, -1, axis=0)
    ys = (np.arange(h * rows) + 0.5) / rows
    lo, hi = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
    # crossings of every strip mid-line with every edge (half-open in y, so a vertex counts once)
    hit = (ys[None, :] >= lo[:, None]) & (ys[None, :] < hi[:, None])
    e, r = np.nonzero(hit)
    t = (ys[r] - a[e, 1]) / (b[e, 1] - a[e, 1])
    x = a[e, 0] + t * (b[e, 0] - a[e, 0])
    order = np.lexsort((x, r))
    r, x = r[order], x[order]
    row = r // rows
    sign = np.where(np.arange(len(x)) % 2 == 0, -1.0, 1.0)  # each interval adds R(xb - j) - R(xa - j)
    # R(x - j) = clip(x - j, 0, 1) is 1 left of floor(x), frac(x) at floor(x) and 0 right of it: three steps
    # in a difference array along the row, summed up by one cumsum
    x = np.clip(x, 0.0, float(w))
    fl = np.floor(x).astype(np.int64)
    frac = x - fl
    steps = np.zeros((h, w + 2), np.float64)
    np.add.at(steps, (row, np.zeros_like(fl)), sign)
    np.add.at(steps, (row, fl), sign * (frac - 1.0))
    np.add.at(steps, (row, fl + 1), -sign * frac)
    out = np.cumsum(steps, axis=1)[:, :w]
    return out / rows


def coverage(polys: np.ndarray, x0: int, y0: int, w: int, h: int) -> np.ndarray:
    """Mean coverage of (n, k, 2) polygons over a (h, w) crop at (x0, y0): anti-aliased and motion-blurred.

    Returns
    -------
    (h, w) float32 in [0, 1]
    """
    acc = np.zeros((h, w), np.float64)
    for poly in polys:
        acc += polygon_coverage(np.asarray(poly) - [x0, y0], w, h)
    return (acc / len(polys)).astype(np.float32)


def crop_box(polys: np.ndarray, pad: int) -> tuple[int, int, int, int]:
    """The whole-pixel box (x0, y0, x1, y1) around polygons (..., k, 2), ``pad`` px wider on every side."""
    pts = polys.reshape(-1, 2)
    lo = np.floor(pts.min(axis=0)).astype(int) - pad
    hi = np.ceil(pts.max(axis=0)).astype(int) + pad
    return int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])


def paste_region(x0: int, y0: int, x1: int, y1: int, w: int, h: int) -> tuple[slice, slice, slice, slice] | None:
    """Image slices and crop slices of the part of crop [x0, x1) x [y0, y1) inside a (h, w) image."""
    xa, ya, xb, yb = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if xa >= xb or ya >= yb:
        return None
    return slice(ya, yb), slice(xa, xb), slice(ya - y0, yb - y0), slice(xa - x0, xb - x0)
