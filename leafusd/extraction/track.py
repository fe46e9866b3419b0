"""Tracking: of several moving regions a frame, the one that continues the track.

Its position (extrapolated from the two frames before), area and colour are predicted, and the region that
alone fits is taken. The track grows out of the longest run of frames with one region, forwards and backwards,
so a hand that lets the leaf go or a second leaf that crosses it costs only the frames where the choice is
ambiguous.
"""

from __future__ import annotations

import cv2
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


def _near_one(region: Region, other: Region) -> bool:
    """Whether ``other`` is within reach of touching ``region``: centres closer than their sizes."""
    return bool(np.linalg.norm(other.centre - region.centre) < np.sqrt(other.area) + np.sqrt(region.area))


#: The track's own areas that predict the next one (:func:`_area_trend`): the fewest for a median of slopes that
#: one bad frame (a piece lost to the wall, a sliver) cannot move.
TREND_FRAMES = 5


def _area_trend(trend: list[tuple[int, float]], frame: int, outline: float) -> tuple[float, float]:
    """The log area that the track's last areas predict at ``frame``, and how far above it a region still follows.

    ``trend`` holds (frame, log area) of the frames tracked, the prediction is their robust line (median of the
    pairwise slopes, median intercept) over the last :data:`TREND_FRAMES`, and the band is three robust
    standard deviations of their residuals, at least ``outline`` (the log area that half a pixel all round the
    outline makes). A tumbling leaf's area follows that line from frame to frame; a merge steps off it.
    """
    f = np.array([t[0] for t in trend[-TREND_FRAMES:]], float)
    a = np.array([t[1] for t in trend[-TREND_FRAMES:]], float)
    slopes = [(a[j] - a[i]) / (f[j] - f[i]) for i in range(len(f)) for j in range(i + 1, len(f))]
    slope = float(np.median(slopes)) if slopes else 0.0
    base = float(np.median(a - slope * f))
    scatter = 1.4826 * float(np.median(np.abs(a - slope * f - base)))
    return base + slope * frame, max(3.0 * scatter, outline)


def _outline_band(region: Region) -> float:
    """The log area that half a pixel all round ``region``'s outline makes: the least change that is not the
    outline's own pixels."""
    return 0.5 * float(cv2.arcLength(region.contour, True)) / max(region.area, 1.0)


def _joined(pick: Region, trend: list[tuple[int, float]], frame: int, parts: list[float]) -> bool:
    """Whether ``pick`` holds some of the regions next to the track in the frame before (areas ``parts``) that are
    gone now: its area is above the track's own trend by more than the band, nearer the trend plus the smallest
    of them than the trend alone, and no more than the trend plus all of them (within the band). A step larger
    than everything that could have joined is the object's own area coming back (a piece lost to the wall or to
    its shadow in the frames before), not a merge.
    """
    if not parts:
        return False
    pred, band = _area_trend(trend, frame, _outline_band(pick))
    excess = pick.area - np.exp(pred)
    room = np.expm1(band) * np.exp(pred)  # the band, in px
    return bool(np.log(pick.area) - pred > band and 0.5 * min(parts) < excess <= sum(parts) + room)


def _grow_track(candidates: list[list[Region]], seed: int) -> tuple[list[Region | None], list[str]]:
    """The track through ``candidates`` from the single region of frame ``seed``, forwards and backwards.

    A region next to the track's that vanishes while the track's region steps above its own area trend by at
    least half that region (:func:`_joined`) has merged with it: those frames are "merged" until the two part
    again or the area follows the trend again (within its band, :func:`_area_trend`).
    """
    n = len(candidates)
    picks: list[Region | None] = [None] * n
    reasons = ["missing" if not c else "ambiguous" for c in candidates]
    picks[seed], reasons[seed] = candidates[seed][0], "ok"
    for step in (1, -1):
        history = [(seed, candidates[seed][0])]
        sizes = [candidates[seed][0].area]
        trend = [(seed, float(np.log(candidates[seed][0].area)))]
        last_parts: list[float] = []  # areas of the regions next to the last region tracked
        merged = False
        f = seed + step
        while 0 <= f < n:
            cands = candidates[f]
            pick, reseed = _choose(cands, history, sizes, f, reasons)
            if pick is not None:
                parts = [o.area for o in cands if o is not pick and _near_one(pick, o)]
                if merged:
                    pred, band = _area_trend(trend, f, _outline_band(pick))
                    # parted again, or back on the trend (or at the size before): the other is out of the region
                    merged = not parts and np.log(pick.area) > max(pred, trend[-1][1]) + band
                elif not parts:
                    merged = _joined(pick, trend, f, last_parts)
                if merged:
                    reasons[f] = "merged"
                else:
                    picks[f], reasons[f] = pick, "ok"
                    history = [(f, pick)] if reseed else (history + [(f, pick)])[-2:]
                    sizes.append(pick.area)
                    trend.append((f, float(np.log(pick.area))))
                    last_parts = parts
            f += step
    return picks, reasons


def _choose(cands: list[Region], history: list[tuple[int, Region]], sizes: list[float], f: int,
            reasons: list[str]) -> tuple[Region | None, bool]:
    """The region of frame ``f`` that continues the track, and whether it takes a lost track up again (reseed);
    ``reasons[f]`` says why there is none ("ambiguous" or "lost")."""
    costs = sorted((_cost(r, history, f), i) for i, r in enumerate(cands))
    fits = [(c, i) for c, i in costs if np.isfinite(c)]
    # the better of two is taken when it is twice as close to the prediction (in the summed relative
    # differences of position, area and colour): each counts as one object size, one e-fold of area or
    # the object's whole contrast
    if len(fits) == 1 or (len(fits) > 1 and fits[1][0] >= 2.0 * fits[0][0]):
        return cands[fits[0][1]], False
    if len(fits) > 1:
        reasons[f] = "ambiguous"
    elif cands:
        reasons[f] = "lost"
        typical = float(np.median(sizes))
        if abs(f - history[-1][0]) > 3 and len(cands) == 1 and \
                1.0 / MERGE_RATIO <= cands[0].area / typical <= MERGE_RATIO:
            return cands[0], True
    return None, False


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
