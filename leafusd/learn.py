"""Pattern generation with many 1-D self-organizing maps (the paper's section 3).

Training data
-------------
Every frame of every sequence is a 5-D sample ``[theta, l1, l2, dx, dy]``. theta is an axis angle (period 180°)
that arrives unwrapped within each sequence; each sequence is first shifted by a multiple of 180° so that its
mean lies in (-90°, 90°], so that sequences that started on different branches are comparable. Each dimension
is then normalised by its mean and standard deviation over all frames; patterns are restored to feature units.

Networks
--------
Network ``k`` trains on the frames of ``subset`` sequences drawn at random without replacement. Its start
radius ``sigma`` (in neurons) is fixed, or drawn uniformly from ``A:B`` per network. The schedules are
:mod:`leafusd.som`'s: ``alpha`` decays exponentially from ``alpha0`` to ``alpha_end``; ``sigma_t`` decays
exponentially from ``sigma`` to ``sigma * sigma_ratio`` at the last step, but never below
:data:`leafusd.som.SIGMA_FLOOR` (0.8493 neurons, where a neuron one place from the winner still gets half of its
update), so that the map stays one chain at every ``sigma``: ``sigma_t = max(sigma * sigma_ratio ** (t / (T - 1)),
SIGMA_FLOOR)``. A start at or below the floor trains at the floor. The document records ``sigma`` and
``sigma_ratio`` as given, and ``sigma_floor``: a constant of the method, not an option.

Continuity
----------
:func:`step_ratios` measures what the floor is for: how far a pattern steps from neuron to neuron against how far
its own training sequences step, resampled to the pattern's length, in the normalised feature space.

Direction and pace
------------------
A 1-D map has no direction of its own. Consecutive frames of a training sequence have best-matching neurons
``c_t`` and ``c_t+1``; every step of at most a quarter of the line votes with its sign (longer steps are where a
periodic motion wraps around the map), and a map whose vote is negative is reversed, so the pattern runs
forward in time as its samples did. The mean step length is also how many neurons the samples advance per
capture frame; its inverse is kept as ``frames_per_neuron``, the pace at which a later stage plays the pattern.
(A falling object's pattern has mean dy > 0 either way; reversing only reorders the neurons.)
"""

from __future__ import annotations

from itertools import chain

import numpy as np

from . import __version__, som
from .errors import InputError, check_range, check_seed
from .features import FEATURES, PATTERN_FEATURES, recentre_theta
from .memory import Need, refuse_over_limit
from .numeric import rounded
from .parallel import check_jobs, cpus
from .records import check_sequences
from .records import pattern_array as pattern_array  # learn.pattern_array, as before

DIMS = PATTERN_FEATURES


def training_bytes(networks: int, neurons: int, steps: int, set_frames: int) -> int:
    """What learning holds at its peak, from peak RSS over the imports' (measured: 33 B a network and step, for
    the tables of sample order and sigma and their temporaries, and 165 B a map value, for the maps, their copies
    and the patterns document's floats, list slots and text), and each network's training rows."""
    return 34 * networks * steps + 8 * networks * set_frames + 170 * networks * neurons * len(DIMS)


#: The least start radius: the patterns document records a network's to 6 decimals (a smaller one would read
#: 0). Any start at or below :data:`leafusd.som.SIGMA_FLOOR` trains at the floor.
MIN_SIGMA = 1e-6
#: The largest: as many neurons as a network may have (:data:`MAX_COUNT`); a radius past the map's length
#: already pulls every neuron alike.
MAX_SIGMA = 1e15


def check_sigma(sigma: float | tuple[float, float]) -> float | tuple[float, float]:
    """``sigma`` as a float, or a (low, high) pair of floats drawn between per network; both ends > 0, low <= high."""
    value: float | tuple[float, float] = (float(sigma[0]), float(sigma[1])) if isinstance(sigma, tuple | list) \
        else float(sigma)
    for end in value if isinstance(value, tuple) else (value,):
        check_range("sigma", end, MIN_SIGMA, MAX_SIGMA, unit=" neurons")
    if isinstance(value, tuple) and value[0] > value[1]:
        raise InputError(f"sigma A:B needs A <= B; got {sigma!r}", parameter="sigma")
    return value


def check_features(doc: dict, source: str = "features") -> None:
    """Checks a features document beyond its schema: :func:`~leafusd.records.check_sequences` (unique ids,
    consecutive frames, equal lengths, finite values), and something to learn from: sizes (l1, l2) above 0 and
    sequences of two frames or more.

    Raises
    ------
    InputError
        Naming ``source``, the sequence and the problem (the first broken sequence, in file order).
    """
    _columns(doc, source)


def _columns(doc: dict, source: str) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """:func:`check_features`, and each feature of every sequence end to end, converted once.

    Returns
    -------
    columns : dict of feature name -> (n,) float64
        ``FEATURES`` and ``frames`` over all sequences in file order (n frames in all).
    lengths : (S,) int64
        The frames of each sequence.
    """
    sequences = doc["sequences"]
    if not sequences:
        raise InputError(f"{source}: holds no sequences; nothing to learn from")
    ids = [s["id"] for s in sequences]
    lengths = np.array([len(s["frames"]) for s in sequences], dtype=np.int64)
    keys = ("frames", *FEATURES)
    same = all(len(s[k]) == n for s, n in zip(sequences, lengths.tolist(), strict=True) for k in FEATURES) and \
        all(len(s["elongation"]) == n for s, n in zip(sequences, lengths.tolist(), strict=True) if "elongation" in s)
    columns: dict[str, np.ndarray] = {}
    # The whole file at once; only if something is wrong, the sequences one by one below, for the message. Each
    # check of that loop has its whole-file form here: one missing here would let its problem through.
    if same and lengths.min() >= 2 and len(set(ids)) == len(ids):
        total = int(lengths.sum())
        columns = {k: np.fromiter(chain.from_iterable(s[k] for s in sequences), dtype=np.float64, count=total)
                   for k in keys}
        elongation = np.fromiter(chain.from_iterable(s.get("elongation", ()) for s in sequences), dtype=np.float64)
        start = np.cumsum(lengths) - lengths
        step = np.diff(columns["frames"])
        step[start[1:] - 1] = 1  # where one sequence ends and the next begins
        finite = all(np.isfinite(v).all() for v in columns.values()) and np.isfinite(elongation).all()
        exact = finite and np.abs(columns["frames"]).max() < 2**53  # frame numbers that float64 holds exactly
        sized = finite and columns["l1"].min() > 0 and columns["l2"].min() > 0
        if exact and sized and np.all(step == 1):
            return columns, lengths
    check_sequences(doc, source)  # something is wrong: the first broken sequence, in the order of the checks
    for s in sequences:
        n = len(s["frames"])
        for k in ("l1", "l2"):  # a tracked region is at least a pixel long and wide
            if n and min(s[k]) <= 0:
                raise InputError(f"{source}: sequence {s['id']!r}: {k} holds {min(s[k]):g} at frame "
                                 f"{s['frames'][int(np.argmin(s[k]))]}; the object's length and width are above 0")
        if n < 2:
            raise InputError(f"{source}: sequence {s['id']!r} has {n} frame; a sequence needs at least 2")
    # nothing is wrong but frame numbers beyond float64's exact integers, which the loop found consecutive
    return columns, lengths


def training_matrix(doc: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Samples of every frame and where they came from.

    Returns
    -------
    samples : (n, 5) float64
        theta (re-centred per sequence), l1, l2, dx, dy.
    sequence : (n,) int
        Index of each row's sequence.
    time : (n,) float64
        Each row's time within its sequence, 0 at the first frame and 1 at the last.
    rest : (2,) float64
        The objects' rest size in px: the 95th percentile of l1 and of l2 over all frames (near face-on).
    """
    lengths = np.array([len(s["theta"]) for s in doc["sequences"]], dtype=np.int64)
    total = int(lengths.sum())
    columns = {k: np.fromiter(chain.from_iterable(s[k] for s in doc["sequences"]), dtype=np.float64, count=total)
               for k in PATTERN_FEATURES}
    return _training_matrix(columns, lengths)


def _training_matrix(columns: dict[str, np.ndarray], lengths: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`training_matrix` from the columns of :func:`_columns`."""
    n = int(lengths.sum())
    ends = np.cumsum(lengths)
    starts = ends - lengths
    theta = columns["theta"].copy()
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):  # each sequence by its own mean
        theta[a:b] = recentre_theta(theta[a:b])
    samples = np.empty((n, len(PATTERN_FEATURES)), dtype=np.float64)
    samples[:, 0] = theta
    for j, k in enumerate(PATTERN_FEATURES[1:], start=1):
        samples[:, j] = columns[k]
    seq = np.repeat(np.arange(len(lengths)), lengths)
    # np.linspace(0, 1, m) per sequence: i * (1 / (m - 1)), the last exactly 1
    local = np.arange(n) - np.repeat(starts, lengths)
    time = local * np.repeat(1.0 / np.maximum(lengths - 1, 1), lengths)
    time[ends[lengths > 1] - 1] = 1.0
    rest = np.percentile(samples[:, 1:3], 95, axis=0)
    return samples, seq, time, rest


def bmu_steps(weights: np.ndarray, samples: np.ndarray, seq: np.ndarray) -> np.ndarray:
    """Steps of the best-matching neuron between consecutive frames of the same sequence.

    Parameters
    ----------
    weights : (N, d) float64, one map
    samples : (m, d) float64, its training frames in time order within each sequence
    seq : (m,) int, the sequence of each frame
    """
    return _steps(som.best_matching(weights, samples)[0], seq)


def _steps(bmu: np.ndarray, seq: np.ndarray) -> np.ndarray:
    same = seq[1:] == seq[:-1]
    return np.diff(bmu)[same]


def orient(weights: np.ndarray, samples: np.ndarray, seq: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Point a map forward in time, and measure how fast its samples move along it.

    Consecutive frames of a training sequence have best-matching neurons ``c_t, c_t+1``. Steps of at most a
    quarter of the line (longer ones are the jump back where a periodic motion wraps around the map) vote for
    a direction with their sign; if the vote is negative the map is reversed.

    Returns
    -------
    weights : (N, d), forward in time
    direction : float in [-1, 1], the vote after orientation (1: every step runs forward)
    frames_per_neuron : float, capture frames the samples spend per neuron (1 / the mean step length)
    """
    return _orient(weights, bmu_steps(weights, samples, seq))


def _orient(weights: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, float, float]:
    """:func:`orient` from the best-matching neuron's steps."""
    local = steps[np.abs(steps) <= max(1, weights.shape[0] // 4)]
    moving = local[local != 0]
    vote = float(np.mean(np.sign(moving))) if moving.size else 0.0
    rate = float(np.mean(np.abs(local))) if local.size else 0.0
    per_neuron = 1.0 / rate if rate > 0 else 1.0
    if vote < 0:
        return weights[::-1].copy(), -vote, per_neuron
    return weights, vote, per_neuron


def learn(
    features: dict, *, networks: int = 50, neurons: int = 70, sigma: float | tuple[float, float] = (3.0, 15.0),
    alpha0: float = 0.5, alpha_end: float = 0.01, sigma_ratio: float = 0.25, steps: int = 10_000,
    subset: int = 3, seed: int = 0, source: str = "features", jobs: int | None = None,
) -> dict:
    """Train ``networks`` 1-D SOMs on random subsets of the sequences; return a leafusd.patterns document.

    ``jobs`` is the threads that train the networks (default: every CPU this process may use; at most that
    many). The document is byte for byte the same whatever it is.

    The steps: the options and the features checked, the samples normalised (:func:`_normalised`), each network's
    sequences and start radius drawn (:func:`_draw_networks`), the maps trained (:func:`leafusd.som.train_networks`)
    and pointed forward in time (:func:`_oriented`), and the patterns written out (:func:`_pattern_records`).

    Raises
    ------
    InputError
        A bad option (named), or a features document that cannot be learned from.
    """
    threads = cpus() if jobs is None else check_jobs(jobs)
    columns, lengths = _columns(features, source)
    sigma = _check_options(networks=networks, neurons=neurons, steps=steps, subset=subset, alpha0=alpha0,
                           alpha_end=alpha_end, sigma_ratio=sigma_ratio, sigma=sigma, seed=seed)
    count = len(features["sequences"])
    if subset > count:
        raise InputError(f"subset {subset} is larger than the {count} sequences in {source}", parameter="subset")
    what = f"{networks} networks of {neurons} neurons over {steps} steps"
    refuse_over_limit([Need(what, training_bytes(networks, neurons, steps, subset * int(lengths.max())))],
                      what=what, remedy=("use fewer networks, neurons or steps", "networks"))
    samples, seq, _, rest = _training_matrix(columns, lengths)
    del columns
    norm, mean, std = _normalised(samples, features, seq, lengths, source)
    del samples
    rng = np.random.default_rng([seed, 1])  # the SOM kernel draws from its own stream, seeded below
    chosen, sets, sigmas = _draw_networks(rng, lengths, networks=networks, subset=subset, sigma=sigma)
    weights = som.train_networks(norm, sets, neurons=neurons, steps=steps, alpha0=alpha0, alpha_end=alpha_end,
                                 sigma0=sigmas, sigma_ratio=sigma_ratio, seed=seed, threads=threads)
    oriented, measures = _oriented(weights, norm, sets, seq)
    # every pattern's columns, (K, d, N) in document order, rounded in one call
    values = rounded((oriented * std + mean).transpose(0, 2, 1), 4)
    ids = [s["id"] for s in features["sequences"]]
    first = features["sequences"][0]
    doc = {
        "format": "leafusd.patterns", "version": 1, "fps": features["fps"], "frame_size": first["frame_size"],
        "rest_size": [round(float(rest[0]), 4), round(float(rest[1]), 4)],
        "generator": f"leafusd learn {__version__}",
        "training": {"source": source, "networks": networks, "neurons": neurons,
                     "sigma": list(sigma) if isinstance(sigma, tuple) else sigma, "sigma_ratio": sigma_ratio,
                     "sigma_floor": round(float(som.SIGMA_FLOOR), 6), "alpha0": alpha0, "alpha_end": alpha_end,
                     "steps": steps, "subset": subset, "seed": seed,
                     "mean": rounded(mean, 6), "std": rounded(std, 6)},
        "patterns": _pattern_records(values, measures, neurons=neurons, sigmas=sigmas,
                                     sources=[[ids[i] for i in c] for c in chosen]),
    }
    if "pixel_size" in features:
        doc["pixel_size"] = features["pixel_size"]
    return doc


#: The most networks, neurons, steps or sequences a subset that :func:`learn` takes: far past what memory holds
#: (the budget refuses first, with its figure), and low enough that the estimates stay within a float.
MAX_COUNT = 10**15
#: The least learning rate: below it a step moves a neuron by less than float64 resolves in a unit feature.
MIN_ALPHA = 1e-12


def _check_options(*, networks: int, neurons: int, steps: int, subset: int, alpha0: float, alpha_end: float,
                   sigma_ratio: float, sigma: float | tuple[float, float], seed: int) -> float | tuple[float, float]:
    """:func:`learn`'s options known to make sense (an InputError names the first that does not); ``sigma`` as
    :func:`check_sigma` returns it."""
    for name, value, low in (("networks", networks, 1), ("neurons", neurons, 2), ("steps", steps, 1),
                             ("subset", subset, 1)):
        if not isinstance(value, int | np.integer) or value < low:
            raise InputError(f"{name} must be an integer >= {low}; got {value!r}", parameter=name)
        if value > MAX_COUNT:  # before any size is worked out from it (a 400-digit count overflows a float)
            shown = str(value) if len(str(value)) <= 24 else f"{str(value)[:12]}... ({len(str(value))} digits)"
            raise InputError(f"{name} must be an integer from {low} to {MAX_COUNT:,}; got {shown}", parameter=name)
    for name, value in (("alpha0", alpha0), ("alpha_end", alpha_end), ("sigma_ratio", sigma_ratio)):
        if not (np.isfinite(value) and value > 0):
            raise InputError(f"{name} must be > 0; got {value!r}", parameter=name)
    for name, value in (("alpha0", alpha0), ("alpha_end", alpha_end)):
        if not MIN_ALPHA <= value <= 1:  # a step past the sample (over 1) diverges; below MIN_ALPHA nothing moves
            raise InputError(f"{name} is a learning rate from {MIN_ALPHA:g} to 1; got {value!r}", parameter=name)
    sigma = check_sigma(sigma)
    check_seed(seed)
    return sigma


def _normalised(samples: np.ndarray, features: dict, seq: np.ndarray, lengths: np.ndarray, source: str
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The samples (n, 5) float64 by their mean and standard deviation over all frames (each (5,) float64,
    returned after them; a constant feature keeps a standard deviation of 1). An InputError names the sequence
    and frame of a value too large for its feature's spread to be summed in float64."""
    with np.errstate(over="ignore", invalid="ignore"):
        mean, std = samples.mean(axis=0), samples.std(axis=0)
    for k in np.flatnonzero(~np.isfinite(mean) | ~np.isfinite(std)):  # beyond what float64 can square and sum
        row = int(np.argmax(np.abs(samples[:, k])))
        s = features["sequences"][seq[row]]
        first = int(np.cumsum(lengths)[seq[row]] - lengths[seq[row]])
        raise InputError(f"{source}: sequence {s['id']!r}: {PATTERN_FEATURES[k]} holds {samples[row, k]:g} at frame "
                         f"{s['frames'][row - first]}, too large to learn from (the values' spread overflows a float)")
    std[std == 0] = 1.0  # a constant feature stays constant
    return (samples - mean) / std, mean, std


def _draw_networks(rng: np.random.Generator, lengths: np.ndarray, *, networks: int, subset: int,
                   sigma: float | tuple[float, float]) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """Each network's ``subset`` sequences (sorted indices), its training rows (their frames, in file order) and
    its start radius (``sigma``, or drawn between its ends), drawn from ``rng`` in that order."""
    chosen = [np.sort(rng.choice(len(lengths), size=subset, replace=False)) for _ in range(networks)]
    starts = np.cumsum(lengths) - lengths
    sets = [np.concatenate([np.arange(starts[i], starts[i] + lengths[i]) for i in c]) for c in chosen]
    sigmas = (np.full(networks, sigma) if isinstance(sigma, float)
              else rng.uniform(sigma[0], sigma[1], networks))
    return chosen, sets, sigmas


def _oriented(weights: np.ndarray, norm: np.ndarray, sets: list[np.ndarray], seq: np.ndarray
              ) -> tuple[np.ndarray, list[tuple[float, float, float]]]:
    """Every map (K, N, d) pointed forward in time (:func:`orient`), and for each its quantization error, its
    direction vote and its pace (frames per neuron), from one best-matching pass over its training rows."""
    oriented = np.empty_like(weights)
    measures = []
    for k in range(len(weights)):
        bmu, dist2 = som.best_matching(weights[k], norm, sets[k])  # once, for the error and the direction
        qe = np.sqrt(dist2).sum() / len(dist2)  # som.quantization_error
        oriented[k], direction, per_neuron = _orient(weights[k], _steps(bmu, seq[sets[k]]))
        measures.append((qe, direction, per_neuron))
    return oriented, measures


def _pattern_records(values: list[float], measures: list[tuple[float, float, float]], *, neurons: int,
                     sigmas: np.ndarray, sources: list[list[str]]) -> list[dict]:
    """The documents' ``patterns[]``: each map's columns, cut from ``values`` (its K x d x N values, rounded, in
    document order), with its radius, training sequences and :func:`_oriented` measures."""
    patterns = []
    for k, (qe, direction, per_neuron) in enumerate(measures):
        rec = {"id": f"pattern_{k:04d}", "sigma": round(float(sigmas[k]), 6), "neurons": neurons,
               "sources": sources[k], "quantization_error": round(float(qe), 6),
               "direction": round(direction, 6), "frames_per_neuron": round(per_neuron, 6)}
        for j, name in enumerate(DIMS):
            start = (k * len(DIMS) + j) * neurons
            rec[name] = values[start : start + neurons]
        patterns.append(rec)
    return patterns




# ---------------------------------------------------------------------------------------------- the σ claim
def sigma_metrics(patterns: list[np.ndarray], training: list[np.ndarray], scale: np.ndarray,
                  centre: np.ndarray) -> dict[str, float]:
    """The metrics behind the paper's claim about sigma, in normalised feature units (per-dimension std).

    Parameters
    ----------
    patterns : list of (N, 5) float64, oriented patterns of equal length
    training : list of (m, 5) float64, each pattern's own training frames
    scale, centre : (5,) float64, the normalisation (the samples' std and mean)

    Returns
    -------
    spread
        Mean over pairs of patterns of their mean neuron-by-neuron distance: how much the generated motions
        differ from each other, frame by frame.
    to_average
        Mean distance of the patterns' neurons from the samples' average feature vector.
    follow
        Mean distance from each pattern's neurons to the nearest frame of its own training sequences: how
        closely a pattern follows (parts of) individual samples.
    """
    p = [(x - centre) / scale for x in patterns]
    t = [(x - centre) / scale for x in training]
    pairs = [np.linalg.norm(p[i] - p[j], axis=1).mean() for i in range(len(p)) for j in range(i + 1, len(p))]
    follow = [np.sqrt(((a[:, None] - b[None]) ** 2).sum(axis=2)).min(axis=1).mean() for a, b in zip(p, t, strict=True)]
    return {"spread": float(np.mean(pairs)) if pairs else 0.0,
            "to_average": float(np.mean([np.linalg.norm(x, axis=1).mean() for x in p])),
            "follow": float(np.mean(follow))}


# ---------------------------------------------------------------------------------------------- continuity
def mean_step(values: np.ndarray) -> float:
    """Mean norm of the difference between consecutive rows.

    Parameters
    ----------
    values : (n, d) float64, n >= 2, e.g. a pattern's neurons in normalised feature units

    Returns
    -------
    float, ``mean_i ||values[i + 1] - values[i]||``
    """
    return float(np.linalg.norm(np.diff(values, axis=0), axis=1).mean())


def resample(values: np.ndarray, length: int) -> np.ndarray:
    """A sequence linearly resampled to ``length`` evenly spaced points from its first row to its last.

    Parameters
    ----------
    values : (n, d) float64, n >= 2
    length : int >= 2

    Returns
    -------
    (length, d) float64
    """
    old = np.linspace(0.0, 1.0, len(values))
    new = np.linspace(0.0, 1.0, length)
    return np.stack([np.interp(new, old, values[:, j]) for j in range(values.shape[1])], axis=1)


def step_ratios(patterns: dict, features: dict) -> np.ndarray:
    """How far each pattern steps from neuron to neuron, against its own training sequences.

    In the learner's normalised feature space (``training.mean`` and ``training.std`` of the patterns document;
    theta re-centred per sequence as in training), a pattern's mean step (:func:`mean_step` over its neurons) is
    divided by the mean, over its ``sources``, of each source sequence's mean step once resampled to the
    pattern's length (:func:`resample`). About 1 (or less: the map smooths) is a pattern that moves like its
    samples; a map that fell apart into units in random order steps several times as far.

    Parameters
    ----------
    patterns : dict
        A leafusd.patterns document.
    features : dict
        The leafusd.features document it was learned from (at least the sequences its patterns name).

    Returns
    -------
    ndarray, shape (K,), float64
        One ratio per pattern, in document order.
    """
    mean = np.asarray(patterns["training"]["mean"], dtype=np.float64)
    std = np.asarray(patterns["training"]["std"], dtype=np.float64)
    by_id = {s["id"]: s for s in features["sequences"]}
    out = np.empty(len(patterns["patterns"]))
    for k, p in enumerate(patterns["patterns"]):
        pattern = (pattern_array(p) - mean) / std
        own = [(resample(training_matrix({"sequences": [by_id[i]]})[0], len(pattern)) - mean) / std
               for i in p["sources"]]
        out[k] = mean_step(pattern) / np.mean([mean_step(s) for s in own])
    return out
