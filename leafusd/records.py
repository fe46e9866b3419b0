"""leafusd's feature and pattern documents as records: what is checked beyond their schemas, how one sequence's
record is assembled from per-frame arrays, and how a pattern is paced from neurons to capture frames.

The per-frame maths that fills them is :mod:`leafusd.features`'.
"""

from __future__ import annotations

import os
from collections import Counter

import numpy as np

from .errors import InputError
from .features import FEATURES, PATTERN_FEATURES, backward_difference, recentre_theta, unwrap_theta
from .numeric import rounded

#: Frames per sequence below which a run of tracked frames is not kept (dx needs two).
MIN_SEQUENCE = 2
#: The capture frames a pattern may span at its pace, (neurons - 1) x ``frames_per_neuron``: 10 s at 1000 fps. A
#: fall crosses a camera's view in seconds (the sample patterns span 35 to 116 frames at 125 fps), and the time and
#: memory of the join search (``scene.prepare_patterns``) grow with it.
MAX_PATTERN_FRAMES = 10_000
#: The fewest capture frames a paced pattern may span (a join cross-fades over its frames; see ``scene``).
MIN_PATTERN_FRAMES = 4


def check_sequences(doc: dict, source: str | os.PathLike) -> dict:
    """A features document beyond its schema, as every command that reads one needs it: unique sequence ids,
    consecutive frames, and every per-frame column (``FEATURES``, and ``elongation`` when given) as long as the
    frames and finite. The error names ``source`` and the sequence."""
    ids = Counter(s["id"] for s in doc["sequences"])
    if twice := sorted(i for i, k in ids.items() if k > 1):
        raise InputError(f"{source}: sequence ids must be unique; {', '.join(map(repr, twice[:5]))} appear twice")
    for s in doc["sequences"]:
        n = len(s["frames"])
        if n and list(s["frames"]) != list(range(s["frames"][0], s["frames"][0] + n)):
            raise InputError(f"{source}: sequence {s['id']!r}: its frames are not consecutive, so dx and dy between "
                             "them are not one frame's motion")
        for k in (*FEATURES, "elongation"):
            if k not in s:  # the schema requires the others
                continue
            if len(s[k]) != n:
                raise InputError(f"{source}: sequence {s['id']!r}: {k} has {len(s[k])} values for {n} frames")
            if not np.all(np.isfinite(s[k])):
                raise InputError(f"{source}: sequence {s['id']!r}: {k} holds NaN or inf")
    return doc


def pattern_array(pattern: dict) -> np.ndarray:
    """(N, 5) float64 of one pattern (or sequence): its ``PATTERN_FEATURES`` as columns. Refused (InputError naming
    the pattern and the feature) when the columns differ in length."""
    columns = [np.asarray(pattern[k], dtype=np.float64) for k in PATTERN_FEATURES]
    if len({len(c) for c in columns}) > 1:
        lengths = ", ".join(f"{k} {len(c)}" for k, c in zip(PATTERN_FEATURES, columns, strict=True))
        raise InputError(f"{pattern.get('id', 'a pattern')}: its features differ in length ({lengths})")
    return np.stack(columns, axis=1)


#: Gaussian smoothing (capture frames) of a paced pattern. Neurons are unevenly spaced along a map, so at a constant
#: pace some steps are abrupt; one frame of smoothing brings them to the smoothness of the samples.
PACE_SMOOTHING = 1.0


def paced(pattern: dict) -> np.ndarray:
    """A pattern resampled from neurons to capture frames at its ``frames_per_neuron`` pace. (n, 5) float64."""
    a = pattern_array(pattern)
    a[:, 0] = recentre_theta(a[:, 0])
    per_neuron = float(pattern.get("frames_per_neuron", 1.0))
    pos = np.arange(0.0, len(a) - 1 + 1e-9, 1.0 / per_neuron)
    grid = np.arange(len(a))
    out = np.stack([np.interp(pos, grid, a[:, j]) for j in range(5)], axis=1)
    from scipy.ndimage import gaussian_filter1d  # here: scipy.ndimage takes 0.2 s to import

    return gaussian_filter1d(out, PACE_SMOOTHING, axis=0, mode="nearest") if PACE_SMOOTHING else out


def paced_length(neurons: int, frames_per_neuron: float) -> int:
    """The capture frames a pattern of ``neurons`` spans when played at ``frames_per_neuron`` (what
    :func:`paced` makes of it), without making it."""
    return len(np.arange(0.0, neurons - 1 + 1e-9, 1.0 / frames_per_neuron))


def check_patterns(doc: dict, source: str | os.PathLike) -> dict:
    """A patterns (or features) document whose every pattern's feature columns have one length, whose every
    pattern spans ``MIN_PATTERN_FRAMES`` to ``MAX_PATTERN_FRAMES`` capture frames at its pace, and whose patterns
    fall (mean dy > 0, as ``scene.build_tracks`` needs); the error names ``source``, the pattern and the figures."""
    for pattern in doc.get("patterns", doc.get("sequences", [])):
        try:
            n = len(pattern_array(pattern))
        except InputError as e:
            raise InputError(f"{source}: {e}") from None
        if "patterns" not in doc:
            continue  # a sequence has no pace
        name, pace = pattern.get("id", "a pattern"), float(pattern.get("frames_per_neuron", 1.0))
        if (n - 1) * pace > MAX_PATTERN_FRAMES:  # before any array of that length is made
            raise InputError(f"{source}: {name}: {n} neurons at frames_per_neuron {pace:g} span {(n - 1) * pace:.6g} "
                             f"capture frames; leafusd plays patterns of up to {MAX_PATTERN_FRAMES} (10 s at 1000 "
                             "fps)")
        if (frames := paced_length(n, pace)) < MIN_PATTERN_FRAMES:
            raise InputError(f"{source}: {name}: {n} neurons at frames_per_neuron {pace:g} span {frames} capture "
                             f"frames; every pattern must span at least {MIN_PATTERN_FRAMES}")
    if doc.get("patterns") and np.mean([paced(p)[:, 4].mean() for p in doc["patterns"]]) <= 0:
        raise InputError(f"{source}: these patterns do not fall (mean dy <= 0), so no chain of them can fill a shot "
                         "or reach the ground")
    return doc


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
        rec[k] = rounded(cols[k], 4)
    if "elongation" in per_frame:
        rec["elongation"] = rounded(np.minimum(np.asarray(per_frame["elongation"], dtype=np.float64), 1e6), 4)
    return rec
