"""Time samples spelled as USD text (``.usda`` syntax), in bulk: the fast path of the Xform-form export.

USD's text parser reads time samples faster than the Python API can author them one by one (a loop of
``Sdf.Layer.SetTimeSample`` calls, about 2 µs a sample), so the USD writer spells the per-frame samples here and
lets USD parse them. The spelling is exact: nine significant digits name a float32 uniquely, and the float64
scaling errs by far less than half a unit of the ninth digit, so each number parses (to double, then to float)
back to the same float32. The kernel is compiled with numba; no pxr here.
"""

from __future__ import annotations

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency
    raise ImportError("the USD export needs numba: pip install numba") from None

_POW10 = 10.0 ** np.arange(-60, 61)  # 10**k at _POW10[k + 60]


@njit(cache=True)
def _put_int(out: np.ndarray, pos: int, value: int) -> int:
    """Write a non-negative integer's decimal digits at ``pos``; return the position after them."""
    digits = 1
    rest = value // 10
    while rest:
        digits += 1
        rest //= 10
    for k in range(digits - 1, -1, -1):
        out[pos + k] = 48 + value % 10
        value //= 10
    return pos + digits


@njit(cache=True)
def _put_float(out: np.ndarray, pos: int, value: np.float32) -> int:
    """Write a float32 as the shortest of ``d.dddddddde±x`` with trailing zeros dropped; return the new end."""
    x = abs(np.float64(value))
    if value < 0 or (value == 0 and np.signbit(value)):
        out[pos] = 45  # '-'
        pos += 1
    if x == 0:
        out[pos] = 48
        return pos + 1
    e = int(np.floor(np.log10(x)))
    m = np.rint(x * _POW10[68 - e])
    while m >= 1e9:  # log10 may land one decade off next to a power of ten
        e += 1
        m = np.rint(x * _POW10[68 - e])
    while m < 1e8:
        e -= 1
        m = np.rint(x * _POW10[68 - e])
    mantissa = np.int64(m)
    fraction = mantissa % 100000000
    out[pos] = 48 + mantissa // 100000000
    pos += 1
    if fraction:
        out[pos] = 46  # '.'
        pos += 1
        width = 8
        while fraction % 10 == 0:
            fraction //= 10
            width -= 1
        for k in range(width - 1, -1, -1):
            out[pos + k] = 48 + fraction % 10
            fraction //= 10
        pos += width
    if e:
        out[pos] = 101  # 'e'
        pos += 1
        if e < 0:
            out[pos] = 45
            pos += 1
        pos = _put_int(out, pos, abs(e))
    return pos


@njit(cache=True)
def _frame_samples_kernel(values: np.ndarray, out: np.ndarray, ends: np.ndarray) -> None:
    leaves, frames, n = values.shape
    pos = 0
    for i in range(leaves):
        for f in range(frames):
            pos = _put_int(out, pos, f)
            out[pos] = 58  # ':'
            out[pos + 1] = 40  # '('
            pos += 2
            for c in range(n):
                pos = _put_float(out, pos, values[i, f, c])
                out[pos] = 44 if c < n - 1 else 41  # ',' or ')'
                pos += 1
            out[pos] = 44
            out[pos + 1] = 10  # ',\n'
            pos += 2
        ends[i] = pos


def frame_samples(values: np.ndarray) -> list[str]:
    """The entries ``0:(a,b,c),`` ``1:(...),`` … of a time-sample dictionary, one text per row.

    Parameters
    ----------
    values : (L, F, n) float, finite; cast to float32, the precision the texts keep exactly

    Returns
    -------
    L strings, each with F entries for frames 0 … F-1
    """
    v = np.ascontiguousarray(values, dtype=np.float32)
    if v.ndim != 3:
        raise ValueError(f"frame_samples wants (leaves, frames, components) values, not shape {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError("USD text needs finite values; these hold NaN or infinity")
    leaves, frames, n = v.shape
    out = np.empty(leaves * frames * (len(str(frames)) + 5 + 16 * n), dtype=np.uint8)
    ends = np.zeros(leaves, dtype=np.int64)
    _frame_samples_kernel(v, out, ends)
    text = out[: ends[-1] if leaves else 0].tobytes().decode("ascii")
    starts = [0, *ends[:-1].tolist()]
    return [text[a:b] for a, b in zip(starts, ends.tolist(), strict=True)]


def float_texts(values: np.ndarray) -> list[str]:
    """Each float32 of a 1-D array spelled as in :func:`frame_samples` (for tests and small values)."""
    v = np.asarray(values, dtype=np.float32).reshape(1, -1, 1)
    return [entry.split(":(", 1)[1].rstrip("),") for entry in frame_samples(v)[0].splitlines()]
