"""Numeric helpers of the foundation layer: what the core needs and NumPy does not give in one call."""

from __future__ import annotations

import numpy as np


def rounded(values: np.ndarray, ndigits: int) -> list[float]:
    """``[round(float(v), ndigits) for v in values]``, vectorised, the same floats bit for bit.

    :func:`numpy.round` scales, rounds to an integer and divides back, which is Python's correctly rounded
    result except where the scaled value lands within a rounding error of a half: those few are rounded by
    Python. Infinities and NaN are returned as they are, as Python's ``round`` returns them.

    Parameters
    ----------
    values : array_like of float, any shape (flattened)
    ndigits : int, 0 to 15, the decimals kept

    Returns
    -------
    list of float
    """
    x = np.asarray(values, dtype=np.float64).ravel()
    scale = 10.0**ndigits
    with np.errstate(over="ignore", invalid="ignore"):  # what overflows is rounded by Python below
        scaled = x * scale
        out = np.round(x, ndigits)
        near_half = np.abs(np.abs(scaled - np.floor(scaled)) - 0.5) <= 4 * np.spacing(np.abs(scaled))
    result = out.tolist()
    for i in np.flatnonzero(near_half | (np.abs(scaled) >= 2.0**52)):
        result[i] = round(float(x[i]), ndigits)
    return result
