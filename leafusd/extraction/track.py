"""Tracking: of several moving regions a frame, the one that continues the track.

Its position (extrapolated from the two frames before), area and colour are predicted, and the region that
alone fits is taken. The track grows out of the longest run of frames with one region, forwards and backwards,
so a hand that lets the leaf go or a second leaf that crosses it costs only the frames where the choice is
ambiguous.
"""

from __future__ import annotations

import numpy as np

from .segment import Region

#: A tracked region that grows above this many times the object's size has merged with something else; a
#: region that takes a lost track up again is within this factor of the track's size.
MERGE_RATIO = 1.6
#: The region that continues the track lies within this many of the object's sizes (per frame since the last
#: one tracked) of where it was predicted. One size: the object cannot move farther than itself off its line
#: from one frame to the next and still be the same, overlapping, blob; a swing's sharpest turn moves a fast
#: leaf about a third of that. Other moving things within it are told apart by the cost (:func:`_cost`).
TRACK_GATE = 1.0


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) of the runs of True in a 1-D bool array."""
    padded = np.r_[False, mask, False].astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _cost(region: Region, history: list[tuple[int, Region]], frame: int) -> float:
    """How far ``region`` is from what the track predicts at ``frame``, in object sizes (inf: outside the gate).

    The position is extrapolated from the last two picks (held when there is one), the gate widening with
    the frames since; area and colour add their relative differences.
    """
    f1, r1 = history[-1]
    if len(history) >= 2:
        f2, r2 = history[-2]
        pred = r1.centre + (r1.centre - r2.centre) * (frame - f1) / (f1 - f2)
        gate = TRACK_GATE * abs(frame - f1)
    else:
        pred, gate = r1.centre, 2.0 * TRACK_GATE * abs(frame - f1)
    dist = float(np.linalg.norm(region.centre - pred)) / np.sqrt(r1.area)
    if dist > gate:
        return float("inf")
    colour = float(np.linalg.norm(region.contrast - r1.contrast) / (np.linalg.norm(r1.contrast) + 1.0))
    return dist + abs(float(np.log(region.area / r1.area))) + colour


def _near(region: Region, others: list[Region]) -> bool:
    """Whether another region is within reach of touching ``region``: centres closer than their sizes."""
    return any(o is not region and np.linalg.norm(o.centre - region.centre) < np.sqrt(o.area) + np.sqrt(region.area)
               for o in others)


def _grow_track(candidates: list[list[Region]], seed: int) -> tuple[list[Region | None], list[str]]:
    """The track through ``candidates`` from the single region of frame ``seed``, forwards and backwards.

    A region next to the track's that vanishes while the track's region grows has merged with it: those
    frames are "merged" until the two part again or the region is back to its size before.
    """
    n = len(candidates)
    picks: list[Region | None] = [None] * n
    reasons = ["missing" if not c else "ambiguous" for c in candidates]
    picks[seed], reasons[seed] = candidates[seed][0], "ok"
    for step in (1, -1):
        history = [(seed, candidates[seed][0])]
        sizes = [candidates[seed][0].area]
        last, last_near, merged_from = candidates[seed][0], False, None
        f = seed + step
        while 0 <= f < n:
            cands = candidates[f]
            costs = sorted((_cost(r, history, f), i) for i, r in enumerate(cands))
            fits = [(c, i) for c, i in costs if np.isfinite(c)]
            pick, reseed = None, False
            # the better of two is taken when it is twice as close to the prediction (in the summed relative
            # differences of position, area and colour): each counts as one object size, one e-fold of area or
            # the object's whole contrast
            if len(fits) == 1 or (len(fits) > 1 and fits[1][0] >= 2.0 * fits[0][0]):
                pick = cands[fits[0][1]]
            elif len(fits) > 1:
                reasons[f] = "ambiguous"
            elif cands:
                reasons[f] = "lost"
                typical = float(np.median(sizes))
                if abs(f - history[-1][0]) > 3 and len(cands) == 1 and \
                        1.0 / MERGE_RATIO <= cands[0].area / typical <= MERGE_RATIO:
                    pick, reseed = cands[0], True
            if pick is not None:
                near = _near(pick, cands)
                if merged_from is not None and (near or pick.area <= 1.1 * merged_from):
                    merged_from = None  # parted, or back to its own size
                elif merged_from is None and last_near and not near and pick.area > 1.1 * last.area:
                    merged_from = last.area
                if merged_from is not None:
                    reasons[f] = "merged"
                else:
                    picks[f], reasons[f] = pick, "ok"
                    history = [(f, pick)] if reseed else (history + [(f, pick)])[-2:]
                    sizes.append(pick.area)
                    last, last_near = pick, near
            f += step
    return picks, reasons


def track(candidates: list[list[Region]], *, seeds: int = 4) -> tuple[list[Region | None], list[str]]:
    """One region per frame that continues the track, or None with the reason.

    A track starts in the middle of a run of frames with a single region and grows forwards and backwards.
    A frame's pick is the region within the gate (:func:`_cost`); where two fit and the better is not twice
    as close, the frame is "ambiguous"; where regions move but none continues the track, it is "lost"; where
    another region joined it, it is "merged" (:func:`_grow_track`). After three lost frames a region of the
    track's size may take it up again. The track is grown from the middle of each of the ``seeds`` longest runs (a
    run may be two objects merged), and the one that follows an object through the most frames is kept,
    completed where it could not choose by the others that agree with it wherever both picked (growing from
    the other side of a crossing, they see it the other way round). Without any frame of a single region,
    nothing tells the objects apart: every frame with regions is "ambiguous".

    Returns
    -------
    picks : list of Region or None
    reasons : list of str, "ok", "missing", "lost", "ambiguous" or "merged"
    """
    runs = _runs(np.array([len(c) == 1 for c in candidates], bool))
    if not runs:
        return [None] * len(candidates), ["missing" if not c else "ambiguous" for c in candidates]
    runs = sorted(runs, key=lambda r: (r[0] - r[1], r[0]))[:seeds]  # longest first, then earliest
    tracks = sorted((_grow_track(candidates, (a + b) // 2) for a, b in runs), key=lambda t: -t[1].count("ok"))
    picks, reasons = (list(x) for x in tracks[0])
    for other, other_reasons in tracks[1:]:
        # a track from another seed that picked the same regions wherever both picked one follows the same
        # object: where it could choose and the best could not (it came from the other side), it is right
        both = [f for f, r in enumerate(reasons) if r == "ok" and other_reasons[f] == "ok"]
        if both and all(picks[f] is other[f] for f in both):
            for f, r in enumerate(other_reasons):
                if r == "ok" and reasons[f] in ("ambiguous", "lost"):
                    picks[f], reasons[f] = other[f], "ok"
    return picks, reasons
