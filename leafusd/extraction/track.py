"""Tracking: of several moving regions a frame, the one that continues the track.

Its position (extrapolated from the two frames before), area and colour are predicted, and the region that
alone fits is taken; where the object came in pieces, they are joined first. The track grows out of the longest
run of frames with one region that moves with its neighbours, forwards and backwards, so a hand that lets the
leaf go or a second leaf that crosses it costs only the frames where the choice is ambiguous.
"""

from __future__ import annotations

import cv2
import numpy as np

from .segment import Region, join_pieces, piece_gap

#: A tracked region that grows above this many times the object's size has merged with something else; a
#: region that takes a lost track up again is within this factor of the track's size.
MERGE_RATIO = 1.6
#: The region that continues the track lies within this many of the object's sizes (per frame since the last
#: one tracked) of where it was predicted. One size: the object cannot move farther than itself off its line
#: from one frame to the next and still be the same, overlapping, blob; a swing's sharpest turn moves a fast
#: leaf about a third of that. Other moving things within it are told apart by the cost (:func:`_cost`).
TRACK_GATE = 1.0


def _of_its_size(area: float, typical: float) -> bool:
    """Whether a region of ``area`` is the object of ``typical`` area: within ``MERGE_RATIO`` either way."""
    return 1.0 / MERGE_RATIO <= area / typical <= MERGE_RATIO


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) of the runs of True in a 1-D bool array."""
    padded = np.r_[False, mask, False].astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _steady_runs(candidates: list[list[Region]]) -> list[tuple[int, int]]:
    """Inclusive (start, end) of the runs of frames with a single region that moves with its neighbours.

    A run of frames with one region each is cut where that region jumps from one frame to the next by more
    than ``TRACK_GATE`` of its size, or its area changes by more than ``MERGE_RATIO``: there it is another
    object (the object hidden while a still blob shows elsewhere), and a track seeded across the cut would
    follow the wrong one.
    """
    out = []
    for a, b in _runs(np.array([len(c) == 1 for c in candidates], bool)):
        start = a
        for f in range(a + 1, b + 1):
            r0, r1 = candidates[f - 1][0], candidates[f][0]
            jump = float(np.linalg.norm(r1.centre - r0.centre)) / np.sqrt(r0.area)
            if jump > TRACK_GATE or not _of_its_size(r1.area, r0.area):
                out.append((start, f - 1))
                start = f
        out.append((start, b))
    return out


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


def _pieces(cands: list[Region], fits: list[tuple[float, int]], history: list[tuple[int, Region]], frame: int,
            typical: float) -> tuple[Region | None, float, set[int]]:
    """The object in pieces: the regions within the gate that, joined, fit the track better than the best alone.

    An object seen edge-on (a sliver that breaks) or matching the wall in part comes as several regions, each
    moving with the track (each is within the gate of its prediction). Starting from the best fit, a region is
    joined when it lies closer than the object's size (the square root of ``typical``, its median area) to the
    pieces so far, the pieces joined are no larger than ``MERGE_RATIO`` times the object, and their cost
    (:func:`_cost`) is lower than without it. A second object is a whole object's size: joined to this one, it is
    too large.

    Returns
    -------
    joined : Region or None (no piece joined), its cost, and the indices in ``cands`` of its pieces
    """
    group, cost = [cands[fits[0][1]]], fits[0][0]
    used = {fits[0][1]}
    for _, i in fits[1:]:
        r = cands[i]
        if min(piece_gap(r, g) for g in group) >= np.sqrt(typical):
            continue
        joined = join_pieces(group + [r])
        c = _cost(joined, history, frame)
        if joined.area <= MERGE_RATIO * typical and c < cost:
            group, cost = group + [r], c
            used.add(i)
    return (join_pieces(group) if len(group) > 1 else None), cost, used


def _grow_track(candidates: list[list[Region]], seed: int, start: Region | None = None
                ) -> tuple[list[Region | None], list[str]]:
    """The track through ``candidates`` from the single region of frame ``seed`` (or ``start``, the pieces of
    that frame joined), forwards and backwards.

    A region next to the track's that vanishes while the track's region steps above its own area trend by at
    least half that region (:func:`_joined`) has merged with it: those frames are "merged" until the two part
    again or the area follows the trend again (within its band, :func:`_area_trend`).
    """
    n = len(candidates)
    picks: list[Region | None] = [None] * n
    reasons = ["missing" if not c else "ambiguous" for c in candidates]
    first = candidates[seed][0] if start is None else start
    picks[seed], reasons[seed] = first, "ok"
    for step in (1, -1):
        history = [(seed, first)]
        sizes = [first.area]
        trend = [(seed, float(np.log(first.area)))]
        last_parts: list[float] = []  # areas of the regions next to the last region tracked
        merged, seen = False, seed
        f = seed + step
        while 0 <= f < n:
            cands = candidates[f]
            pick, reseed, others = _choose(cands, history, sizes, f, reasons, resumed=abs(f - seen) > 1)
            if pick is not None:
                seen = f
                parts = [o.area for o in others if o is not pick and _near_one(pick, o)]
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
            reasons: list[str], *, resumed: bool) -> tuple[Region | None, bool, list[Region]]:
    """The region of frame ``f`` that continues the track, whether it takes a lost track up again (reseed), and
    the frame's regions with the object's pieces joined into one (:func:`_pieces`); ``reasons[f]`` says why there
    is none ("ambiguous" or "lost"). ``resumed``: the track comes back after frames without it, and only a region
    of its size may take it up (a merge is with it)."""
    costs = sorted((_cost(r, history, f), i) for i, r in enumerate(cands))
    fits = [(c, i) for c, i in costs if np.isfinite(c)]
    typical = float(np.median(sizes))
    if resumed:
        fits = [(c, i) for c, i in fits if _of_its_size(cands[i].area, typical)]
    others, joined = cands, None
    if len(fits) > 1:  # the object's own pieces are one region
        joined, cost, used = _pieces(cands, fits, history, f, typical)
        if joined is not None:
            fits = sorted([(cost, -1)] + [(c, i) for c, i in fits if i not in used])
            others = [joined] + [r for i, r in enumerate(cands) if i not in used]
    # the better of two is taken when it is twice as close to the prediction (in the summed relative
    # differences of position, area and colour): each counts as one object size, one e-fold of area or
    # the object's whole contrast
    if len(fits) == 1 or (len(fits) > 1 and fits[1][0] >= 2.0 * fits[0][0]):
        return (joined if fits[0][1] < 0 else cands[fits[0][1]]), False, others
    if len(fits) > 1:
        reasons[f] = "ambiguous"
    elif cands:
        reasons[f] = "lost"
        if abs(f - history[-1][0]) > 3 and len(cands) == 1 and _of_its_size(cands[0].area, typical):
            return cands[0], True, others
    return None, False, others


def _one_cluster(regions: list[Region]) -> bool:
    """Whether ``regions`` are linked, each to another, by gaps smaller than their joint size (the square root
    of their summed area): the pieces of one object, if it is the only thing that moves."""
    size = np.sqrt(sum(r.area for r in regions))
    linked, todo = {0}, [0]
    while todo:
        i = todo.pop()
        for j, r in enumerate(regions):
            if j not in linked and piece_gap(regions[i], r) < size:
                linked.add(j)
                todo.append(j)
    return len(linked) == len(regions)


def _merged_run(candidates: list[list[Region]], a: int, b: int) -> bool:
    """Whether the single region of frames ``a``-``b`` is two objects merged: at either end of the run, it is
    above ``MERGE_RATIO`` times every region of the next frame beyond, which holds several."""
    for f, g in ((a, a - 1), (b, b + 1)):
        if 0 <= g < len(candidates) and len(candidates[g]) > 1 and \
                candidates[f][0].area > MERGE_RATIO * max(r.area for r in candidates[g]):
            return True
    return False


def _followed(picks: list[Region | None], reasons: list[str]) -> int:
    """The frames a track follows one object through: those picked, less those whose area is above
    ``MERGE_RATIO`` times the track's median (merged with something, as the measurement will find them)."""
    areas = np.array([p.area for p, r in zip(picks, reasons, strict=True) if r == "ok"])
    return int(np.count_nonzero(areas <= MERGE_RATIO * np.median(areas))) if len(areas) else 0


def track(candidates: list[list[Region]], *, seeds: int = 4) -> tuple[list[Region | None], list[str]]:
    """One region per frame that continues the track, or None with the reason.

    A track starts in the middle of a run of frames with a single region that moves with its neighbours
    (:func:`_steady_runs`) and grows forwards and backwards. A frame's pick is the region within the gate
    (:func:`_cost`); where two fit and the better is not twice as close, the frame is "ambiguous"; where regions
    move but none continues the track, it is "lost"; where another region joined it, it is "merged"
    (:func:`_grow_track`). After three lost frames a region of the track's size may take it up again. The track
    is grown from the middle of each of the ``seeds`` longest runs (those of two objects merged,
    :func:`_merged_run`, last); the one seeded in one object that follows an object through the most frames
    (:func:`_followed`) is kept, completed where it could not choose by the others that agree with it wherever
    both picked (growing from the other side of a crossing, they see it the other way round). A frame's regions
    that are the object's pieces are joined (:func:`_pieces`). Without any frame of a single region, the seeds are
    the frames whose regions are linked into one (:func:`_one_cluster`); without those either, nothing tells the
    objects apart: every frame with regions is "ambiguous".

    Returns
    -------
    picks : list of Region or None
    reasons : list of str, "ok", "missing", "lost", "ambiguous" or "merged"
    """
    runs, starts = _steady_runs(candidates), {}
    if not runs:
        # no frame of a single region: the object may come in pieces in every frame; seed where they join
        grouped = [[join_pieces(c)] if len(c) > 1 and _one_cluster(c) else c for c in candidates]
        runs = _steady_runs(grouped)
        starts = {(a + b) // 2: grouped[(a + b) // 2][0] for a, b in runs}
    if not runs:
        return [None] * len(candidates), ["missing" if not c else "ambiguous" for c in candidates]
    # runs of one object first (not of two merged), then the longest, then the earliest; a track seeded in one
    # object is kept before one seeded in two merged, then the one that follows an object through more frames
    merged = {r: _merged_run(candidates, *r) for r in runs}
    runs = sorted(runs, key=lambda r: (merged[r], r[0] - r[1], r[0]))[:seeds]
    grown = [(merged[(a, b)], _grow_track(candidates, (a + b) // 2, starts.get((a + b) // 2))) for a, b in runs]
    tracks = [t for _, t in sorted(grown, key=lambda m_t: (m_t[0], -_followed(*m_t[1])))]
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
