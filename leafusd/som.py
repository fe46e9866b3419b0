"""One-dimensional self-organizing maps that turn training sequences into new motion patterns.

After Aoki, Hasegawa & Nagahashi (2004): a 1-D SOM is a line of ``N`` neurons whose weights live in the
feature space (``d = 5``: theta, l1, l2, dx, dy, normalised per dimension by the caller). Trained on the frames
of a few sequences, the map read along the line is a new motion pattern. Many networks, each trained on its
own random subset of sequences, give many patterns; :func:`train_networks` trains all ``K`` of them in
lockstep with one compiled (numba) kernel.

The algorithm (Kohonen's on-line rule), for network ``k`` and step ``t = 0 .. T-1``:

* the initial weights are drawn uniformly within the per-dimension min..max of network ``k``'s own training
  vectors;
* one sample ``x`` is drawn uniformly from network ``k``'s training vectors;
* the winner is ``c = argmin_i ||x - m_i||`` (Euclidean; ties go to the lowest index);
* every neuron moves: ``m_i += alpha(t) * h_ci(t) * (x - m_i)`` with the full Gaussian neighbourhood
  ``h_ci(t) = exp(-|c - i|**2 / (2 * sigma_k(t)**2))`` over the distance ``|c - i|`` on the line.

Schedules (:func:`schedule`), both exponential decays that hit their end values exactly at the last step::

    alpha(t)   = alpha0 * (alpha_end / alpha0) ** (t / (T - 1))
    sigma_k(t) = sigma0_k * sigma_ratio ** (t / (T - 1))

so ``alpha`` runs from ``alpha0`` to ``alpha_end`` and ``sigma_k`` (in neurons) from ``sigma0_k`` to
``sigma0_k * sigma_ratio``. With ``T = 1`` the single step uses the start values.

All randomness comes from ``np.random.default_rng(seed)``: the initial weights (first) and the ``(K, T)``
sample indices (second) are drawn in numpy and handed to the kernel, which draws nothing, so one seed gives
bit-identical weights. :func:`train_networks_numpy` is the plain numpy reference (vectorised across the ``K``
networks per step) that the tests hold the kernel to; it is also the fallback when numba is missing.

A large ``sigma0`` pulls every map towards the average of its data, so patterns from different subsets look
alike; a small one lets each map follow its own training vectors closely, so patterns differ more.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover - exercised only where numba is missing
    njit = None

__all__ = ["quantization_error", "schedule", "train_networks", "train_networks_numpy"]

#: Neighbourhood values below this are flushed to zero in the kernel: multiplying by subnormal floats is
#: ~100x slower on x86, and a step of 1e-300 * |x - m| changes no weight larger than ~1e-284.
_TINY = 1e-300

_warned_no_numba = False


# --------------------------------------------------------------------------------------------- schedules


def schedule(start: float | np.ndarray, end: float | np.ndarray, steps: int) -> np.ndarray:
    """Exponential decay from ``start`` at step 0 to ``end`` at step ``steps - 1``.

    ``value(t) = start * (end / start) ** (t / (steps - 1))`` for ``t = 0 .. steps - 1`` (only ``start`` when
    ``steps == 1``). Gives the SOM's ``alpha(t)`` with ``schedule(alpha0, alpha_end, T)`` and ``sigma_k(t)``
    with ``schedule(sigma0, sigma0 * sigma_ratio, T)``.

    Parameters
    ----------
    start, end : float or ndarray
        Positive start and end values; arrays broadcast against each other (e.g. ``(K,)`` per network).
    steps : int
        Number of steps ``T >= 1``.

    Returns
    -------
    ndarray of float64
        Shape ``broadcast(start, end).shape + (steps,)``: ``(T,)`` for scalars, ``(K, T)`` for ``(K,)`` starts.
    """
    steps = _check_int("steps", steps, 1)
    start = np.asarray(start, dtype=np.float64)
    end = np.asarray(end, dtype=np.float64)
    for name, v in (("start", start), ("end", end)):
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(f"schedule {name} must be finite and > 0; got {v!r}")
    frac = np.arange(steps, dtype=np.float64) / max(steps - 1, 1)
    return start[..., None] * (end / start)[..., None] ** frac


# --------------------------------------------------------------------------------------------- validation


def _check_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name} must be an integer; got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}; got {value}")
    return int(value)


def _check_positive(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be finite and > 0; got {value!r}")
    return v


def _check_samples(samples: np.ndarray) -> np.ndarray:
    samples = np.asarray(samples)
    if samples.ndim != 2 or samples.shape[0] == 0 or samples.shape[1] == 0:
        raise ValueError(f"samples must be a non-empty (n, d) array; got shape {samples.shape}")
    if not np.issubdtype(samples.dtype, np.number) or np.iscomplexobj(samples):
        raise ValueError(f"samples must be real numbers; got dtype {samples.dtype}")
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    if not np.all(np.isfinite(samples)):
        bad = int(np.argwhere(~np.isfinite(samples))[0, 0])
        raise ValueError(f"samples must be finite; row {bad} has NaN or inf")
    return samples


def _check_sets(sets: list[np.ndarray], n: int) -> list[np.ndarray]:
    if isinstance(sets, np.ndarray) and sets.dtype != object:
        sets = list(sets)  # a 2-D index array: one row per network
    if len(sets) == 0:
        raise ValueError("sets must hold at least one network's index array; got none")
    out = []
    for k, s in enumerate(sets):
        s = np.asarray(s)
        if s.size == 0:
            raise ValueError(f"sets[{k}] is empty: every network needs at least one training vector")
        if s.ndim != 1 or not np.issubdtype(s.dtype, np.integer):
            raise ValueError(f"sets[{k}] must be a 1-D integer array of sample rows; got {s.dtype} {s.shape}")
        lo, hi = int(s.min()), int(s.max())
        if lo < 0 or hi >= n:
            raise ValueError(f"sets[{k}] has index {lo if lo < 0 else hi} out of range for {n} samples")
        out.append(s.astype(np.int64))
    return out


def _check_sigma0(sigma0: float | np.ndarray, k: int) -> np.ndarray:
    s = np.asarray(sigma0, dtype=np.float64)
    if s.ndim == 0:
        s = np.full(k, float(s))
    if s.shape != (k,):
        raise ValueError(f"sigma0 must be a scalar or one value per network, shape ({k},); got {s.shape}")
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(f"sigma0 must be finite and > 0; got {sigma0!r}")
    return s


def _prepare(samples, sets, neurons, steps, alpha0, alpha_end, sigma0, sigma_ratio, seed):
    """Validate, then draw everything random: returns (samples, init weights, sample rows, alpha, sigma)."""
    samples = _check_samples(samples)
    sets = _check_sets(sets, samples.shape[0])
    neurons = _check_int("neurons", neurons, 2)
    steps = _check_int("steps", steps, 1)
    alpha0 = _check_positive("alpha0", alpha0)
    alpha_end = _check_positive("alpha_end", alpha_end)
    sigma_ratio = _check_positive("sigma_ratio", sigma_ratio)
    sig0 = _check_sigma0(sigma0, len(sets))
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an integer; got {seed!r}")

    k, d = len(sets), samples.shape[1]
    rng = np.random.default_rng(seed)
    lo = np.stack([samples[s].min(axis=0) for s in sets])  # (K, d)
    hi = np.stack([samples[s].max(axis=0) for s in sets])
    weights = lo[:, None, :] + rng.random((k, neurons, d)) * (hi - lo)[:, None, :]
    sizes = np.array([len(s) for s in sets], dtype=np.int64)
    local = rng.integers(0, sizes[:, None], size=(k, steps))  # (K, T) positions within each set
    # Map to global sample rows once, so the kernel indexes ``samples`` directly.
    rows = np.empty((k, steps), dtype=np.int64)
    for j, s in enumerate(sets):
        rows[j] = s[local[j]]
    alpha = schedule(alpha0, alpha_end, steps)  # (T,)
    sigma = schedule(sig0, sig0 * sigma_ratio, steps)  # (K, T)
    return samples, np.ascontiguousarray(weights), rows, alpha, np.ascontiguousarray(sigma)


# --------------------------------------------------------------------------------------------- kernels


def _train_numpy(samples, weights, rows, alpha, sigma):
    """Reference trainer, vectorised over the K networks at each step; updates ``weights`` in place."""
    n = weights.shape[1]
    line = np.arange(n, dtype=np.float64)
    for t in range(rows.shape[1]):
        x = samples[rows[:, t]]  # (K, d)
        diff = x[:, None, :] - weights  # (K, N, d)
        c = np.argmin(np.sum(diff * diff, axis=2), axis=1)  # first minimum: ties -> lowest index
        dist = line[None, :] - c[:, None].astype(np.float64)  # (K, N) distance on the line
        h = alpha[t] * np.exp(-(dist * dist) / (2.0 * sigma[:, t, None] ** 2))
        weights += h[:, :, None] * diff
    return weights


if njit is not None:

    @njit(cache=True)
    def _train_kernel(samples, weights, rows, alpha, sigma):  # pragma: no cover - compiled
        """All K networks in lockstep: for t, for k: winner, then Gaussian update. In place, float64."""
        k_nets, n, d = weights.shape
        steps = rows.shape[1]
        g = np.empty(n)  # alpha * h as a function of |c - i|, rebuilt per (t, k)
        for t in range(steps):
            a = alpha[t]
            for k in range(k_nets):
                s = rows[k, t]
                best = np.inf
                c = 0
                for i in range(n):
                    acc = 0.0
                    for j in range(d):
                        diff = samples[s, j] - weights[k, i, j]
                        acc += diff * diff
                    if acc < best:  # strict: ties keep the lowest index
                        best = acc
                        c = i
                sg = sigma[k, t]
                inv = 1.0 / (2.0 * sg * sg)
                # Only offsets that occur on this line from c; stop where h underflows (see _TINY).
                reach = max(c, n - 1 - c)
                cut = reach
                for off in range(reach + 1):
                    v = a * np.exp(-(off * off) * inv)
                    if v < _TINY:
                        cut = off - 1
                        break
                    g[off] = v
                lo = max(c - cut, 0)
                hi = min(c + cut, n - 1)
                for i in range(lo, hi + 1):
                    gi = g[abs(i - c)]
                    for j in range(d):
                        weights[k, i, j] += gi * (samples[s, j] - weights[k, i, j])
        return weights

else:  # pragma: no cover
    _train_kernel = None


def _warn_no_numba() -> None:
    global _warned_no_numba
    if not _warned_no_numba:
        _warned_no_numba = True
        warnings.warn(
            "numba is not installed: leafusd.som trains with the slow numpy implementation "
            "(install the compiled kernel with `pip install numba`)",
            RuntimeWarning,
            stacklevel=3,
        )


# --------------------------------------------------------------------------------------------- public API


_TRAIN_DOC = """

    Parameters
    ----------
    samples : ndarray, shape (n, d), float64
        All training vectors (rows), already normalised per dimension.
    sets : list of ndarray of int
        ``sets[k]`` holds the row indices into ``samples`` of network ``k``'s training vectors (``K`` networks;
        repeats allowed, at least one row each).
    neurons : int
        Neurons per network, ``N >= 2``.
    steps : int
        Training steps per network, ``T >= 1`` (one sample per step).
    alpha0, alpha_end : float
        Learning rate at the first and last step (exponential decay between), both > 0.
    sigma0 : float or ndarray, shape (K,), float64
        Start neighbourhood radius in neurons, one value for all networks or one per network, > 0.
    sigma_ratio : float
        ``sigma`` at the last step over ``sigma0``, > 0.
    seed : int
        Seed of ``np.random.default_rng``; the same seed gives bit-identical weights.

    Returns
    -------
    ndarray, shape (K, N, d), float64
        The trained weights; ``weights[k]`` read along the line is network ``k``'s pattern.

    Raises
    ------
    ValueError
        On a bad option (the message names it), an empty or out-of-range set, or non-finite samples.
"""


def train_networks(
    samples: np.ndarray,
    sets: list[np.ndarray],
    *,
    neurons: int,
    steps: int,
    alpha0: float = 0.5,
    alpha_end: float = 0.01,
    sigma0: float | np.ndarray,
    sigma_ratio: float = 0.25,
    seed: int,
) -> np.ndarray:
    samples, weights, rows, alpha, sigma = _prepare(
        samples, sets, neurons, steps, alpha0, alpha_end, sigma0, sigma_ratio, seed
    )
    if _train_kernel is None:
        _warn_no_numba()
        return _train_numpy(samples, weights, rows, alpha, sigma)
    return _train_kernel(samples, weights, rows, alpha, sigma)


train_networks.__doc__ = "Train K 1-D SOMs in lockstep with the compiled (numba) kernel." + _TRAIN_DOC


def train_networks_numpy(
    samples: np.ndarray,
    sets: list[np.ndarray],
    *,
    neurons: int,
    steps: int,
    alpha0: float = 0.5,
    alpha_end: float = 0.01,
    sigma0: float | np.ndarray,
    sigma_ratio: float = 0.25,
    seed: int,
) -> np.ndarray:
    samples, weights, rows, alpha, sigma = _prepare(
        samples, sets, neurons, steps, alpha0, alpha_end, sigma0, sigma_ratio, seed
    )
    return _train_numpy(samples, weights, rows, alpha, sigma)


train_networks_numpy.__doc__ = (
    "Reference implementation of :func:`train_networks` in plain numpy (same draws, same result within "
    "rounding), vectorised across the K networks at each step." + _TRAIN_DOC
)


def quantization_error(weights: np.ndarray, samples: np.ndarray, sets: list[np.ndarray]) -> np.ndarray:
    """Mean distance from each network's training vectors to their best-matching neurons.

    Parameters
    ----------
    weights : ndarray, shape (K, N, d), float64
        Weights of ``K`` networks, e.g. from :func:`train_networks`.
    samples : ndarray, shape (n, d), float64
        All training vectors.
    sets : list of ndarray of int
        ``sets[k]``: row indices of network ``k``'s training vectors, as given to training.

    Returns
    -------
    ndarray, shape (K,), float64
        ``qe[k]`` = mean over ``x`` in network ``k``'s set of ``min_i ||x - m_ki||`` (Euclidean).
    """
    samples = _check_samples(samples)
    sets = _check_sets(sets, samples.shape[0])
    weights = np.asarray(weights, dtype=np.float64)
    if weights.ndim != 3 or weights.shape[0] != len(sets) or weights.shape[2] != samples.shape[1]:
        raise ValueError(
            f"weights must have shape (K={len(sets)}, N, d={samples.shape[1]}); got {weights.shape}"
        )
    qe = np.empty(len(sets))
    for k, s in enumerate(sets):
        diff = samples[s][:, None, :] - weights[k][None, :, :]  # (n_k, N, d); exact, no |a|^2-2ab+|b|^2
        qe[k] = np.sqrt(np.min(np.sum(diff * diff, axis=2), axis=1)).mean()
    return qe
