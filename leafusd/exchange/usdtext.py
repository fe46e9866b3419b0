"""Time samples spelled as USD text (``.usda`` syntax), in bulk: the fast path of the Xform-form export.

USD's text parser reads time samples faster than the Python API can author them one by one (a loop of
``Sdf.Layer.SetTimeSample`` calls, about 2 µs a sample), so the USD writer spells the per-frame samples here and
lets USD parse them. The kernel is compiled with numba; no pxr here.

- float32 values get nine significant digits, which name a float32 uniquely; the float64 scaling errs by far
  less than half a unit of the ninth digit, so each parses (to double, then to float) back to the same float32.
- float64 values get seventeen, and read back within two units in the last place (the scaling's own rounding).
  Magnitudes below 1e-280 are written as 0.
"""

from __future__ import annotations

import math

import numpy as np

from .. import jit
from ..jit import njit

if njit is None:  # pragma: no cover - numba is a dependency
    raise ImportError("the USD export needs numba: pip install numba")

_POW10 = np.array([float(f"1e{k}") for k in range(-300, 301)])  # 10**k at _POW10[k + 300], each correctly rounded
TINY = 1e-280
_DIGIT_PAIRS = np.frombuffer("".join(f"{k:02d}" for k in range(100)).encode(), np.uint8).copy()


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
def _put_float(out: np.ndarray, pos: int, value, digits: int) -> int:
    """Write ``value`` as ``d.ddd…e±x`` with ``digits`` significant digits, trailing zeros dropped; return the
    new end."""
    x = abs(np.float64(value))
    if value < 0 or (value == 0 and np.signbit(value)):
        out[pos] = 45  # '-'
        pos += 1
    if x < TINY:
        out[pos] = 48
        return pos + 1
    e = int(np.floor((math.frexp(x)[1] - 1) * 0.30102999566398120))  # the decade, or one below it
    low, high = 10.0 ** (digits - 1), 10.0 ** digits
    m = np.rint(x * _POW10[300 + digits - 1 - e])
    while m >= high:
        e += 1
        m = np.rint(x * _POW10[300 + digits - 1 - e])
    while m < low:
        e -= 1
        m = np.rint(x * _POW10[300 + digits - 1 - e])
    mantissa = np.int64(m)
    lead = np.int64(low)
    fraction = mantissa % lead
    out[pos] = 48 + mantissa // lead
    pos += 1
    if fraction:
        out[pos] = 46  # '.'
        pos += 1
        width = digits - 1
        while fraction % 100 == 0:
            fraction //= 100
            width -= 2
        if fraction % 10 == 0:
            fraction //= 10
            width -= 1
        k = width
        while k >= 2:  # two digits a division
            pair = fraction % 100
            fraction //= 100
            out[pos + k - 1] = _DIGIT_PAIRS[2 * pair + 1]
            out[pos + k - 2] = _DIGIT_PAIRS[2 * pair]
            k -= 2
        if k:
            out[pos] = 48 + fraction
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
def _frame_samples_kernel(values: np.ndarray, out: np.ndarray, ends: np.ndarray, digits: int) -> None:
    leaves, frames, n = values.shape
    pos = 0
    for i in range(leaves):
        for f in range(frames):
            pos = _put_int(out, pos, f)
            out[pos] = 58  # ':'
            out[pos + 1] = 40  # '('
            pos += 2
            for c in range(n):
                pos = _put_float(out, pos, values[i, f, c], digits)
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
    values : (L, F, n) float32 or float64 (other types are cast to float64), finite

    Returns
    -------
    L strings, each with F entries for frames 0 … F-1
    """
    v = np.asarray(values)
    v = np.ascontiguousarray(v, dtype=np.float32 if v.dtype == np.float32 else np.float64)
    digits = 9 if v.dtype == np.float32 else 17
    if v.ndim != 3:
        raise ValueError(f"frame_samples wants (leaves, frames, components) values, not shape {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError("USD text needs finite values; these hold NaN or infinity")
    leaves, frames, n = v.shape
    out = np.empty(leaves * frames * (len(str(frames)) + 5 + (digits + 8) * n), dtype=np.uint8)
    ends = np.zeros(leaves, dtype=np.int64)
    with jit.first_call(_frame_samples_kernel):
        _frame_samples_kernel(v, out, ends, digits)
    text = out[: ends[-1] if leaves else 0].tobytes().decode("ascii")
    starts = [0, *ends[:-1].tolist()]
    return [text[a:b] for a, b in zip(starts, ends.tolist(), strict=True)]


def float_texts(values: np.ndarray) -> list[str]:
    """Each value of a 1-D float32 or float64 array spelled as in :func:`frame_samples` (for tests)."""
    v = np.asarray(values).reshape(1, -1, 1)
    return [entry.split(":(", 1)[1].rstrip("),") for entry in frame_samples(v)[0].splitlines()]
