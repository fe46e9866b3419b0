"""One-dimensional self-organizing maps that turn training sequences into new motion patterns.

After Aoki, Hasegawa & Nagahashi (2004): a 1-D SOM is a line of ``N`` neurons whose weights live in the
feature space (``d = 5``: theta, l1, l2, dx, dy, normalised per dimension by the caller). Trained on the frames
of a few sequences, the map read along the line is a new motion pattern. Many networks, each trained on its
own random subset of sequences, give many patterns; :func:`train_networks` trains all ``K`` of them with one
compiled (numba) kernel, which cuts them into blocks of consecutive networks, one block a thread, and trains each
block in lockstep. The networks are independent, so the weights are bit for bit the same on any number of threads.

The algorithm (Kohonen's on-line rule), for network ``k`` and step ``t = 0 .. T-1``:

* the initial weights are drawn uniformly within the per-dimension min..max of network ``k``'s own training
  vectors;
* one sample ``x`` is drawn uniformly from network ``k``'s training vectors;
* the winner is ``c = argmin_i ||x - m_i||`` (Euclidean; ties go to the lowest index);
* every neuron moves: ``m_i += alpha(t) * h_ci(t) * (x - m_i)`` with the full Gaussian neighbourhood
  ``h_ci(t) = exp(-|c - i|**2 / (2 * sigma_k(t)**2))`` over the distance ``|c - i|`` on the line.

Schedules (:func:`schedule`, :func:`sigma_schedule`), exponential decays that hit their end values exactly at
the last step, the radius held at a floor::

    alpha(t)   = alpha0 * (alpha_end / alpha0) ** (t / (T - 1))
    sigma_k(t) = max(sigma0_k * sigma_ratio ** (t / (T - 1)), sigma_floor)

so ``alpha`` runs from ``alpha0`` to ``alpha_end`` and ``sigma_k`` (in neurons) from ``sigma0_k`` to
``max(sigma0_k * sigma_ratio, sigma_floor)``; a start at or below the floor trains at the floor throughout. With
``T = 1`` the single step uses the start values (``sigma`` still floored).

The floor (:data:`SIGMA_FLOOR`) is where the line stops being a chain. The criterion: a neuron one place from the
winner still gets at least half of the winner's update, ``h(1) = exp(-1 / (2 sigma**2)) >= 1/2``, so
``sigma_floor = 1 / sqrt(2 ln 2) = 0.8493`` neurons. Why half: write ``e = x - m_c`` for the winner's error and
``g = m_j - m_c`` for the gap to a neighbour ``j = c +- 1``, which gets the share ``rho = h(1)``. One update
makes the gap ``g' = (1 - alpha rho) g - alpha (1 - rho) e``: the neighbour's pull shrinks the gap by
``alpha rho``, and the part of the winner's step that the neighbour does not share tears it by at most ``alpha (1 -
rho) |e|``. So ``|g| <= (1 - rho) / rho * max |e|``, once true, stays true through the winner's updates, and with
``rho >= 1/2`` the factor is at most 1: consecutive neurons stay no farther apart than a neuron is from the
samples it stands for. (A local argument, not a proof of ordering: updates won two or more places away pull with
``h(2) = rho**4`` and less.) Below the floor the factor grows fast (6.4 at ``sigma = 0.5``, ``rho = e**-2``;
about 3,000 at ``sigma = 0.25``, ``rho = e**-8``): the neurons become independent k-means units, and the map read
along the line jumps between them in random order. The floor only acts on starts below ``sigma_floor /
sigma_ratio`` (3.4 neurons at the default ratio 0.25); ``sigma_floor=0`` gives the unfloored schedule.

The neighbourhood covers the whole line. The compiled kernel only takes values of ``alpha * h`` below
1e-300 as zero (they underflow to subnormals, which are slow and move no weight larger than ~1e-284).

All randomness comes from ``np.random.default_rng(seed)``: the initial weights (first) and the ``(K, T)``
sample indices (second) are drawn in numpy and handed to the kernel, which draws nothing, so one seed gives
bit-identical weights. ``train_networks(..., backend="numpy")`` is the plain numpy reference (vectorised across
the ``K`` networks per step) that the tests hold the kernel to; it is also the fallback when numba is missing.

A large ``sigma0`` pulls every map towards the average of its data, so patterns from different subsets look
alike; a small one lets each map follow its own training vectors closely, so patterns differ more.
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np

from . import jit
from .jit import njit, numba, prange

__all__ = [
    "NEIGHBOUR_SHARE",
    "SIGMA_FLOOR",
    "best_matching",
    "quantization_error",
    "schedule",
    "sigma_schedule",
    "train_networks",
]

#: The least share of the winner's update that a neuron one place from it gets, ``h(1)``: at 1/2 the gap between
#: neighbours stays within the winner's distance to its samples (see the module docstring).
NEIGHBOUR_SHARE = 0.5

#: The least neighbourhood radius, in neurons: ``exp(-1 / (2 sigma**2)) = NEIGHBOUR_SHARE`` solved for sigma,
#: ``1 / sqrt(2 ln 2) = 0.8493``.
SIGMA_FLOOR = 1.0 / math.sqrt(2.0 * math.log(1.0 / NEIGHBOUR_SHARE))

#: Neighbourhood values below this are flushed to zero in the kernel: multiplying by subnormal floats is
#: ~100x slower on x86, and a step of 1e-300 * |x - m| changes no weight larger than ~1e-284.
_TINY = 1e-300

_warned_no_numba = False


# --------------------------------------------------------------------------------------------- schedules


def schedule(
    start: float | np.ndarray, end: float | np.ndarray, steps: int, *, floor: float = 0.0
) -> np.ndarray:
    """Exponential decay from ``start`` at step 0 to ``end`` at step ``steps - 1``, held at or above ``floor``.

    ``value(t) = max(start * (end / start) ** (t / (steps - 1)), floor)`` for ``t = 0 .. steps - 1`` (only
    ``max(start, floor)`` when ``steps == 1``). Gives the SOM's ``alpha(t)`` with ``schedule(alpha0, alpha_end,
    T)``; :func:`sigma_schedule` gives ``sigma_k(t)``.

    Parameters
    ----------
    start, end : float or ndarray
        Positive start and end values; arrays broadcast against each other (e.g. ``(K,)`` per network).
    steps : int
        Number of steps ``T >= 1``.
    floor : float
        Least value, ``>= 0``; 0 (the default) leaves the decay as it is.

    Returns
    -------
    ndarray of float64
        Shape ``broadcast(start, end).shape + (steps,)``: ``(T,)`` for scalars, ``(K, T)`` for ``(K,)`` starts.

    Raises
    ------
    ValueError
        If ``start`` or ``end`` is not finite and > 0, ``floor`` not finite and >= 0, or ``steps`` not >= 1.
    """
    steps = _check_int("steps", steps, 1)
    floor = _check_floor("floor", floor)
    start = np.asarray(start, dtype=np.float64)
    end = np.asarray(end, dtype=np.float64)
    decay, which = _decay(start, end, steps)
    return np.maximum(np.broadcast_to(start, which.shape)[..., None] * decay[which], floor)


def _decay(start: np.ndarray, end: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``(end / start) ** (t / (T - 1))`` as one row per distinct ratio: ``decay`` (R, T) and ``which`` (the
    broadcast shape of ``start`` and ``end``, int64), the row of each. Networks drawn with their own ``sigma0``
    share ``sigma_ratio``, so R is 1 or 2 where the table of every network would be (K, T): 16 MB for 200
    networks of 10,000 steps, and 0.1 s of faulting in fresh memory on a shared machine. Raises ValueError unless
    both are finite and > 0."""
    for name, v in (("start", start), ("end", end)):
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(f"schedule {name} must be finite and > 0; got {v!r}")
    frac = np.arange(steps, dtype=np.float64) / max(steps - 1, 1)
    ratio = end / start
    uniq, which = np.unique(ratio, return_inverse=True)
    return uniq[:, None] ** frac, which.reshape(ratio.shape).astype(np.int64)


class Radii(NamedTuple):
    """The neighbourhood radius of each sigma group at every step, as :func:`sigma_schedule` gives it, in
    factors: ``sigma_u(t) = max(start[u] * decay[decay_of[u], t], floor)``. The kernel multiplies them out as it
    trains, with the same two operations, so no (U, T) table is made."""

    start: np.ndarray  #: (U,) float64, each group's sigma0
    decay: np.ndarray  #: (R, T) float64, ``sigma_ratio ** (t / (T - 1))``, one row per distinct ratio
    decay_of: np.ndarray  #: (U,) int64, each group's row of ``decay``
    floor: float

    def table(self) -> np.ndarray:
        """(U, T) float64, ``sigma_schedule(start, T, ...)`` bit for bit."""
        return np.maximum(self.start[:, None] * self.decay[self.decay_of], self.floor)


def sigma_schedule(
    sigma0: float | np.ndarray, steps: int, *, sigma_ratio: float = 0.25, sigma_floor: float = SIGMA_FLOOR
) -> np.ndarray:
    """The neighbourhood radius at every step: ``max(sigma0 * sigma_ratio ** (t / (T - 1)), sigma_floor)``.

    The schedule that :func:`train_networks` trains with, on either backend; the floor keeps a
    neuron's neighbours pulled along with it at every start radius (see the module docstring).

    Parameters
    ----------
    sigma0 : float or ndarray, shape (K,), float64
        Start radius in neurons, > 0.
    steps : int
        Number of steps ``T >= 1``.
    sigma_ratio : float
        Radius at the last step over ``sigma0`` before the floor, > 0.
    sigma_floor : float
        Least radius in neurons, ``>= 0`` (:data:`SIGMA_FLOOR` by default; 0 for the unfloored decay).

    Returns
    -------
    ndarray of float64
        Shape ``(T,)`` for a scalar ``sigma0``, ``(K, T)`` for ``(K,)``.
    """
    return _radii(sigma0, steps, sigma_ratio=sigma_ratio, sigma_floor=sigma_floor).table().reshape(
        np.shape(sigma0) + (steps,))


def _radii(sigma0: float | np.ndarray, steps: int, *, sigma_ratio: float, sigma_floor: float) -> Radii:
    """:func:`sigma_schedule` in factors, for each of ``sigma0`` (flattened)."""
    sigma_ratio = _check_positive("sigma_ratio", sigma_ratio)
    sigma_floor = _check_floor("sigma_floor", sigma_floor)
    steps = _check_int("steps", steps, 1)
    start = np.atleast_1d(np.asarray(sigma0, dtype=np.float64)).ravel()
    with np.errstate(over="ignore", under="ignore"):
        end = start * sigma_ratio
    decay, which = _decay(start, end, steps)
    return Radii(start, decay, which, sigma_floor)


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


def _check_floor(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be finite and >= 0; got {value!r}")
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
    bad = ~np.isfinite(s) | (s <= 0)
    if bad.any():
        j = int(np.argmax(bad))
        where = "" if np.ndim(sigma0) == 0 else f" (network {j})"
        raise ValueError(f"sigma0 must be finite and > 0; got {s[j]}{where}")
    return s


def _prepare(samples, sets, neurons, steps, alpha0, alpha_end, sigma0, sigma_ratio, seed, *, sigma_floor=SIGMA_FLOOR):
    """Validate, then draw everything random (init weights first, then sample indices) in numpy.

    Returns ``samples`` (n, d), initial ``weights`` (K, N, d), ``rows`` (T, K) int64 global sample rows per
    step, ``alpha`` (T,), ``radii`` (:class:`Radii`): the (floored) sigma schedule of each distinct ``sigma0``,
    and ``group`` (K,) int64: which of those each network follows.
    """
    samples = _check_samples(samples)
    sets = _check_sets(sets, samples.shape[0])
    neurons = _check_int("neurons", neurons, 2)
    steps = _check_int("steps", steps, 1)
    alpha0 = _check_positive("alpha0", alpha0)
    alpha_end = _check_positive("alpha_end", alpha_end)
    sigma_ratio = _check_positive("sigma_ratio", sigma_ratio)
    sigma_floor = _check_floor("sigma_floor", sigma_floor)
    sig0 = _check_sigma0(sigma0, len(sets))
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an integer; got {seed!r}")

    k, d = len(sets), samples.shape[1]
    rng = np.random.default_rng(seed)
    lo = np.stack([samples[s].min(axis=0) for s in sets])  # (K, d)
    hi = np.stack([samples[s].max(axis=0) for s in sets])
    weights = lo[:, None, :] + rng.random((k, neurons, d)) * (hi - lo)[:, None, :]
    # Global sample rows, step-major: the kernel walks them t by t and indexes ``samples`` directly. Each
    # network's T positions within its set are drawn in turn: the stream of one (K, T) draw with per-network
    # bounds, without its 8 K T bytes.
    rows = np.empty((steps, k), dtype=np.int64)
    for j, s in enumerate(sets):
        rows[:, j] = s[rng.integers(0, len(s), size=steps)]
    alpha = schedule(alpha0, alpha_end, steps)  # (T,)
    # Networks that share a sigma0 share the neighbourhood table at every step: compute it once per step.
    uniq, group = np.unique(sig0, return_inverse=True)
    # Both trainers read these factors, so the kernel and the reference share the floored schedule.
    radii = _radii(uniq, steps, sigma_ratio=sigma_ratio, sigma_floor=sigma_floor)
    return samples, weights, rows, alpha, radii, group.astype(np.int64)


# --------------------------------------------------------------------------------------------- kernels


def _train_numpy(samples, weights, rows, alpha, radii, group, threads=None):
    """Reference trainer, vectorised over the K networks at each step, on one thread whatever ``threads``;
    updates ``weights`` in place."""
    n = weights.shape[1]
    line = np.arange(n, dtype=np.float64)
    inv = 1.0 / (2.0 * radii.table()[group] ** 2)  # (K, T), the same expression as the kernel's
    for t in range(rows.shape[0]):
        x = samples[rows[t]]  # (K, d)
        diff = x[:, None, :] - weights  # (K, N, d)
        c = np.argmin(np.sum(diff * diff, axis=2), axis=1)  # first minimum: ties -> lowest index
        dist = line[None, :] - c[:, None]  # (K, N) distance on the line
        h = alpha[t] * np.exp(-(dist * dist) * inv[:, t, None])
        weights += h[:, :, None] * diff
    return weights


def kernel_needs_compile() -> bool:
    """Whether training will first compile the SOM kernel (numba's cache is cold: about 20 s, once)."""
    return njit is not None and jit.cache_is_cold(_train_kernel)


def _train_compiled(samples, weights, rows, alpha, radii, group, threads=None):
    """Run the numba kernel on the neuron-minor layout (K, d, N), so its inner loops run along the line: the K
    networks in ``threads`` blocks of consecutive networks, one block a thread."""
    jit.start()  # before numba's thread count is read: it launches the threads
    w_t = np.ascontiguousarray(weights.transpose(0, 2, 1))
    k_nets = w_t.shape[0]
    # no more threads than numba started (NUMBA_NUM_THREADS) or than there are networks
    threads = min(numba.get_num_threads() if threads is None else threads, numba.config.NUMBA_NUM_THREADS, k_nets)
    bounds = np.arange(threads + 1, dtype=np.int64) * k_nets // threads  # block sizes differ by at most one
    before = numba.get_num_threads()
    with jit.kernel_lock, jit.first_call(_train_kernel):
        numba.set_num_threads(threads)
        try:
            _train_kernel(samples, w_t, rows, alpha, radii.start, radii.decay, radii.decay_of, radii.floor, group,
                          bounds)
        finally:
            numba.set_num_threads(before)  # the count is the calling thread's setting: leave it as it was
    return np.ascontiguousarray(w_t.transpose(0, 2, 1))


if njit is not None:

    @njit(cache=True, inline="always")
    def _argmin(row, n):  # pragma: no cover - compiled
        """First index of the minimum: four independent lanes, so the compare chain is not one long dependency."""
        b0 = row[0]
        b1 = b0
        b2 = b0
        b3 = b0
        c0 = 0
        c1 = 0
        c2 = 0
        c3 = 0
        m = n - n % 4
        for i in range(0, m, 4):
            v = row[i]
            if v < b0:
                b0 = v
                c0 = i
            v = row[i + 1]
            if v < b1:
                b1 = v
                c1 = i + 1
            v = row[i + 2]
            if v < b2:
                b2 = v
                c2 = i + 2
            v = row[i + 3]
            if v < b3:
                b3 = v
                c3 = i + 3
        for i in range(m, n):
            v = row[i]
            if v < b0:
                b0 = v
                c0 = i
        # Each lane holds its own first minimum; merge by value, ties to the lower index.
        if b1 < b0 or (b1 == b0 and c1 < c0):
            b0 = b1
            c0 = c1
        if b2 < b0 or (b2 == b0 and c2 < c0):
            b0 = b2
            c0 = c2
        if b3 < b0 or (b3 == b0 and c3 < c0):
            c0 = c3
        return c0

    @njit(cache=True, inline="always")
    def _flushed(v):  # pragma: no cover - compiled
        return v if v > _TINY else 0.0  # subnormal products are very slow and change nothing

    @njit(cache=True, inline="always")
    def _fill_table(tab, n, a, q):  # pragma: no cover - compiled
        """``tab[n - 1 + o] = tab[n - 1 - o] = a * q**(o**2)`` for o = 0 .. n-1, by the exact recurrence
        h(o + 4) = h(o) * q**(8o + 16) in four interleaved lanes (o = 4m, 4m + 1, 4m + 2, 4m + 3), whose ratios
        step by q**32. Four independent chains of multiplies, not one: with per-network radii (learn draws one for
        each network) the table is built K times a step, and one chain of 2N dependent multiplies cost more
        than the training's update. Agrees with ``a * exp(-o**2 / (2 sigma**2))`` to ~1e-14 relative."""
        q2 = q * q
        q4 = q2 * q2
        q8 = q4 * q4
        q16 = _flushed(q8 * q8)
        q32 = _flushed(q16 * q16)
        v0 = a
        v1 = _flushed(a * q)
        v2 = _flushed(a * q4)
        v3 = _flushed(a * q8 * q)
        r0 = q16
        r1 = _flushed(q16 * q8)
        r2 = q32
        r3 = _flushed(q32 * q8)
        for m in range(0, n, 4):
            tab[n - 1 + m] = v0
            tab[n - 1 - m] = v0
            if m + 1 < n:
                tab[n + m] = v1
                tab[n - 2 - m] = v1
            if m + 2 < n:
                tab[n + 1 + m] = v2
                tab[n - 3 - m] = v2
            if m + 3 < n:
                tab[n + 2 + m] = v3
                tab[n - 4 - m] = v3
            v0 = _flushed(v0 * r0)
            v1 = _flushed(v1 * r1)
            v2 = _flushed(v2 * r2)
            v3 = _flushed(v3 * r3)
            r0 = _flushed(r0 * q32)
            r1 = _flushed(r1 * q32)
            r2 = _flushed(r2 * q32)
            r3 = _flushed(r3 * q32)

    @njit(cache=True, inline="always")
    def _step(samples, w_t, rows, dist2, table, k, k0, t, last):  # pragma: no cover - compiled
        """Network k's step t: its winner (from the distances to this step's sample), its update with the
        neighbourhood ``table``, and its distances to the next step's sample, in one sweep."""
        _, d, n = w_t.shape
        acc = dist2[k - k0]
        c = _argmin(acc, n)
        h = table[n - 1 - c : 2 * n - 1 - c]
        s = rows[t, k]
        if last:
            for j in range(d):
                xj = samples[s, j]
                row = w_t[k, j]
                for i in range(n):
                    row[i] += h[i] * (xj - row[i])
        else:
            s_next = rows[t + 1, k]
            for i in range(n):
                acc[i] = 0.0
            for j in range(d):
                xj = samples[s, j]
                xn = samples[s_next, j]
                row = w_t[k, j]
                for i in range(n):
                    m = row[i] + h[i] * (xj - row[i])
                    row[i] = m
                    diff = xn - m
                    acc[i] += diff * diff

    @njit(cache=True)
    def _train_block(samples, w_t, rows, alpha, sig0, decay, decay_of, floor, group, block
                     ):  # pragma: no cover - compiled
        """Networks ``k0 .. k1 - 1`` of ``block = (k0, k1)`` in lockstep (for t: for k: winner, update), in place
        on ``w_t`` (K, d, N), float64; sigma group ``u``'s radius at step t is
        ``max(sig0[u] * decay[decay_of[u], t], floor)`` (:class:`Radii`).

        ``table[N - 1 + o] = alpha(t) * exp(-o**2 / (2 sigma_u(t)**2))`` for o = -(N-1) .. N-1, built once per
        step for each sigma group ``u`` the block's networks follow, and used at once by the networks of that
        group (so one table, in the first-level cache, serves them all: with a radius for each network, K tables
        a step had been written and read back from the second level), so network k's neighbourhood around winner c
        is the contiguous slice starting at N - 1 - c (:func:`_step`). The table is filled by multiplies instead
        of N calls to exp (:func:`_fill_table`). The pass that updates network k also
        accumulates its squared distances to the sample of step t + 1 (the same arithmetic as a separate pass,
        one sweep over the weights instead of two). No fastmath: reassociation would break run-to-run and
        kernel-to-reference agreement, and the loops vectorise without it.

        A network's arithmetic reads nothing of another network's, and a table's values depend only on the step
        and the radius, so how the networks are cut into blocks changes no bit of the result.
        """
        k0, k1 = block
        _, d, n = w_t.shape
        steps = rows.shape[0]
        # the block's networks in order of their sigma group: order[first[g]:first[g + 1]] follow group groups[g]
        order = np.argsort(group[k0:k1], kind="mergesort") + k0
        first = np.zeros(k1 - k0 + 1, dtype=np.int64)
        groups = np.empty(k1 - k0, dtype=np.int64)
        used = 0
        for r in range(k1 - k0):
            if r == 0 or group[order[r]] != group[order[r - 1]]:
                groups[used] = group[order[r]]
                first[used] = r
                used += 1
        first[used] = k1 - k0
        table = np.zeros(2 * n - 1)  # one group's at a time: it stays in the first-level cache
        dist2 = np.zeros((k1 - k0, n))
        for k in range(k0, k1):
            s = rows[0, k]
            acc = dist2[k - k0]
            for j in range(d):
                xj = samples[s, j]
                row = w_t[k, j]
                for i in range(n):
                    diff = xj - row[i]
                    acc[i] += diff * diff
        for t in range(steps):
            a = alpha[t]
            last = t == steps - 1
            for g in range(used):
                u = groups[g]
                sg = max(sig0[u] * decay[decay_of[u], t], floor)
                _fill_table(table, n, a, np.exp(-1.0 / (2.0 * sg * sg)))
                for r in range(first[g], first[g + 1]):
                    _step(samples, w_t, rows, dist2, table, order[r], k0, t, last)

    @njit(cache=True, parallel=True)
    def _train_kernel(samples, w_t, rows, alpha, sig0, decay, decay_of, floor, group, bounds
                      ):  # pragma: no cover - compiled
        """:func:`_train_block` on each block of networks ``bounds[b] .. bounds[b + 1] - 1``, the blocks on
        numba's threads (as many as :func:`numba.get_num_threads` when called); in place on ``w_t``."""
        for b in prange(bounds.shape[0] - 1):
            _train_block(samples, w_t, rows, alpha, sig0, decay, decay_of, floor, group, (bounds[b], bounds[b + 1]))
        return w_t

    @njit(cache=True)
    def _best_matching_kernel(w_t, samples, rows, bmu, dist2):  # pragma: no cover - compiled
        """For each row r: the neuron nearest to ``samples[rows[r]]`` (first on ties) and its squared distance.
        ``w_t`` is (d, N), so the inner loop runs along the line and vectorises; each distance is still summed
        over the dimensions in order, as numpy's ``np.sum(diff * diff, axis=-1)`` sums it."""
        d, n = w_t.shape
        acc = np.empty(n)
        for r in range(rows.shape[0]):
            s = rows[r]
            for i in range(n):
                acc[i] = 0.0
            for j in range(d):
                xj = samples[s, j]
                row = w_t[j]
                for i in range(n):
                    diff = xj - row[i]
                    acc[i] += diff * diff
            c = _argmin(acc, n)
            bmu[r] = c
            dist2[r] = acc[c]

else:  # pragma: no cover
    _train_block = None
    _train_kernel = None
    _best_matching_kernel = None


#: The trainers :func:`train_networks` runs, by its ``backend``; each takes what :func:`_prepare` returns.
BACKENDS = {"numba": _train_compiled, "numpy": _train_numpy}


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
    sigma_floor: float = SIGMA_FLOOR,
    seed: int,
    threads: int | None = None,
    backend: str = "numba",
) -> np.ndarray:
    """Train K 1-D SOMs, with the compiled (numba) kernel, the networks spread over threads, or the numpy reference.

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
        ``sigma`` at the last step over ``sigma0``, before the floor, > 0.
    sigma_floor : float
        Least ``sigma`` in neurons, ``>= 0``: :data:`SIGMA_FLOOR` (0.8493, where a neighbour still gets half the
        winner's update) by default; 0 gives the unfloored schedule. See :func:`sigma_schedule`.
    seed : int
        Seed of ``np.random.default_rng``; the same seed gives bit-identical weights, whatever ``threads``.
    threads : int, optional
        Threads to train on, >= 1 (default: :func:`numba.get_num_threads`, all CPUs unless set otherwise). Each
        thread trains a block of consecutive networks; never more than numba's ``NUMBA_NUM_THREADS`` nor the
        networks. The numpy backend trains on one.
    backend : {"numba", "numpy"}
        The trainer (:data:`BACKENDS`): numba's compiled kernel, or the plain numpy reference, vectorised across
        the K networks, about 15x slower, whose weights agree with the kernel's to rounding (about 1e-15). Both
        make the same random draws and train the same algorithm. Without numba, ``"numba"`` falls back to numpy.

    Returns
    -------
    ndarray, shape (K, N, d), float64
        The trained weights; ``weights[k]`` read along the line is network ``k``'s pattern.

    Raises
    ------
    ValueError
        On a bad option (the message names it, and for ``backend`` the choices), an empty or out-of-range set,
        or non-finite samples.

    Warns
    -----
    RuntimeWarning
        Once per process when numba is missing and the numpy implementation is used instead.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}; got {backend!r}")
    prepared = _prepare(samples, sets, neurons, steps, alpha0, alpha_end, sigma0, sigma_ratio, seed,
                        sigma_floor=sigma_floor)
    if threads is not None:
        threads = _check_int("threads", threads, 1)
    if backend == "numba" and _train_kernel is None:
        _warn_no_numba()
        backend = "numpy"
    return BACKENDS[backend](*prepared, threads=threads)


def best_matching(weights: np.ndarray, samples: np.ndarray, rows: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The best-matching neuron of each sample and its squared distance, for one map.

    The distance is computed directly, ``sum_j (x_j - m_ij)**2`` (not as ``|x|^2 - 2 x.m + |m|^2``, which loses
    digits), with ties to the lowest index. Compiled, it needs no temporary of shape (m, N, d): a map trained on
    600,000 frames is matched in about 0.1 s.

    Parameters
    ----------
    weights : ndarray, shape (N, d), float64
        One map's neurons.
    samples : ndarray, shape (n, d), float64
        Training vectors.
    rows : ndarray, shape (m,), int, optional
        The rows of ``samples`` to match (default: all of them, m = n).

    Returns
    -------
    bmu : ndarray, shape (m,), int64
        Index of each row's best-matching neuron.
    dist2 : ndarray, shape (m,), float64
        Its squared Euclidean distance.
    """
    samples = _check_samples(samples)
    weights = np.ascontiguousarray(weights, dtype=np.float64)
    if weights.ndim != 2 or weights.shape[1] != samples.shape[1] or weights.shape[0] == 0:
        raise ValueError(f"weights must have shape (N, d={samples.shape[1]}); got {weights.shape}")
    rows = np.arange(samples.shape[0]) if rows is None else _check_sets([rows], samples.shape[0])[0]
    bmu = np.empty(rows.shape[0], dtype=np.int64)
    dist2 = np.empty(rows.shape[0], dtype=np.float64)
    if _best_matching_kernel is not None:
        with jit.first_call(_best_matching_kernel):
            _best_matching_kernel(np.ascontiguousarray(weights.T), samples, rows, bmu, dist2)
        return bmu, dist2
    chunk = max(1, 2**22 // weights.size)  # rows per block: bounds the (rows, N, d) temporary
    for start in range(0, rows.shape[0], chunk):
        diff = samples[rows[start : start + chunk], None, :] - weights[None, :, :]
        d2 = np.sum(diff * diff, axis=2)
        bmu[start : start + chunk] = np.argmin(d2, axis=1)
        dist2[start : start + chunk] = np.min(d2, axis=1)
    return bmu, dist2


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
        raise ValueError(f"weights must have shape (K={len(sets)}, N, d={samples.shape[1]}); got {weights.shape}")
    # one sum a set (older versions summed in blocks of 2**22 / (N d) rows: sets as large differ in the last digits)
    return np.array([np.sqrt(best_matching(weights[k], samples, s)[1]).sum() / len(s) for k, s in enumerate(sets)])
