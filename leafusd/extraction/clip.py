"""One clip, end to end: checked, cropped, its camera modelled, segmented, tracked, measured and split.

Measurement
    Moments are weighted by the object's soft coverage (:meth:`.segment.Segmenter.coverage`), the extents come
    from its half-coverage isoline with the measured blur undone (:func:`leafusd.features.alpha_features`), and
    the motion blur (speed times ``exposure``) is taken out of both.

Frames where the object is missing, touches the border (of the frame, the ROI or the mask), cannot be told
from another region, or has merged with something else (its area jumps above ``MERGE_RATIO`` times the clip's
median) are left out, and the clip is split into sequences around them. Nothing is interpolated. Each frame left
out has one reason of :data:`GAP_REASONS`, and :func:`clip_report` counts them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..choices import SHADOW_CHROMA
from ..features import MEASURED, alpha_features
from ..files import video
from ..records import MIN_SEQUENCE, sequence_record
from . import blur as motion_blur
from .background import BACKGROUNDS, GREY_CONVERSION, sample_indices
from .camera import FrameBackground, camera_shifts, frame_gain, is_grey, shift_image
from .overlay import draw_overlay
from .segment import Region, Segmenter, steady_shadows
from .track import MERGE_RATIO, _runs, track


@dataclass
class ClipResult:
    source: str
    frames: int
    sequences: list[dict] = field(default_factory=list)
    gaps: list[dict] = field(default_factory=list)
    rejected: str | None = None
    exposure: dict | None = None  # the exposure used: {"value", "estimated", "frames"} (clips[].exposure)
    overlay: np.ndarray | None = None  # (t, h, w, 3) uint8 RGB, when asked for
    report: dict | None = None  # clip_report's counts; None for a clip _check_clip refused


#: Why a frame was left out, as ``clips[].gaps``, ``clips[].report.dropped`` and the rejection messages say it
#: (each description reads before "in n of t frames"). A frame has exactly one reason:
#:
#: - "missing": nothing moves in the frame, while something moves before it and after it (the object hidden,
#:   or too faint to be found); a clip where nothing ever moves is "missing" throughout.
#: - "border": the region tracked touches the border of the picture (the frame's, the ``--roi``'s or the
#:   ``--mask``'s): part of the object is out of view, so its outline is cut.
#: - "ambiguous": two or more moving regions fit the track and the better is not twice as close.
#: - "lost": regions move, but none of them continues the track.
#: - "merged": the tracked region has grown into another one (:func:`.track._grow_track`), or its area is above
#:   ``MERGE_RATIO`` times the clip's median.
#: - "outside": nothing moves, before the first frame where anything moves or after the last: the object has
#:   not come into the picture yet, or has left it.
#: - "shadow-only": a region was tracked, but all of it was its own cast shadow (:mod:`.shadow`): nothing of
#:   the object was left to measure; or all that moves in the frame was taken for cast shadow (the object out
#:   of sight, its shadow in view).
#: - "short": tracked and measured, but in a run of fewer than ``MIN_SEQUENCE`` frames, too short for a
#:   sequence.
#:
#: "border" and "outside" are the frames out of view (:data:`OUT_OF_VIEW`). The first five are as older versions
#: wrote them, except that "missing" frames before or after everything that moves are now "outside", and
#: all-shadow frames, once "lost", are "shadow-only" (:func:`_measure` and :func:`_track` say so).
GAP_REASONS = {
    "missing": "no moving object found",
    "border": "the object touches the border of the picture",
    "ambiguous": "more than one moving object fits the track",
    "lost": "no moving region continues the track",
    "merged": "the region merges with others",
    "outside": "the object is out of the picture (nothing moves before it comes in or after it leaves)",
    "shadow-only": "the region found is all its own cast shadow",
    "short": f"the object's tracked runs are too short for a sequence (under {MIN_SEQUENCE} frames)",
}
#: The reasons of frames where the object is out of view; ``report["in_view"]`` counts the others.
OUT_OF_VIEW = ("border", "outside")


def _velocity(centres: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Per-frame velocity (px per frame) of tracked centres: central differences within runs of consecutive
    frames, one-sided at a run's ends, zero for a frame alone."""
    v = np.zeros_like(centres)
    for a, b in _runs(np.isin(np.arange(frames.max() + 1 if len(frames) else 0), frames)):
        sel = np.flatnonzero((frames >= a) & (frames <= b))
        if len(sel) >= 2:
            v[sel] = np.gradient(centres[sel], axis=0)
    return v


@dataclass
class _View:
    """The part of a clip that is measured: its frames cropped to the ROI, and the mask over them."""

    frames: np.ndarray  # (t, h, w, 3) uint8, a view of the clip's frames
    valid: np.ndarray | None  # (h, w) uint8, 255 where the mask shows the wall
    origin: tuple[int, int]  # the crop's (x, y) in the full frame
    size: tuple[int, int]  # the full frame's (w, h)
    cropped: bool  # an ROI was given: its frames are not contiguous

    def frame(self, k: int) -> np.ndarray:
        """Frame ``k``, (h, w, 3) uint8, contiguous."""
        return np.ascontiguousarray(self.frames[k]) if self.cropped else self.frames[k]


@dataclass
class _Camera:
    """The clip's camera model (:mod:`.camera`): its background, the camera's shifts, the frames' gains."""

    background: np.ndarray  # (h, w, 3) uint8, at the median camera position
    shifts: np.ndarray | None  # (t, 2) float64 px; None for a camera that stood still
    bright: float  # the background's 99th percentile, DN

    def positions(self, t: int) -> np.ndarray:
        """(t, 2) float64: each frame's shift, zero for a camera that stood still."""
        return np.zeros((t, 2)) if self.shifts is None else self.shifts

    def frame_background(self, view: _View, k: int, *, sigma: float | None, interpolation: int
                         ) -> tuple[FrameBackground, np.ndarray]:
        """Frame ``k``'s background and the background moved by its shift (``interpolation``), (h, w, 3) uint8.

        A gain that moves no pixel by half the noise ``sigma`` is not worth a pass over the frame: it is None.
        """
        shift = None if self.shifts is None else self.shifts[k]
        moved = self.background if shift is None else shift_image(self.background, shift,
                                                                  interpolation=interpolation)
        g = frame_gain(view.frames[k], moved, view.valid)
        if sigma is not None and np.all(np.abs(g - 1.0) * self.bright < 0.5 * sigma):
            g = None
        return FrameBackground(self.background, shift, g), moved


def _crop(roi: tuple[int, int, int, int] | None) -> tuple[slice, slice]:
    """The rows and columns of the ROI (x, y, w, h), all of them without one."""
    if roi is None:
        return slice(None), slice(None)
    ox, oy, rw, rh = roi
    return slice(oy, oy + rh), slice(ox, ox + rw)


#: The least side of a frame (px) that extraction measures: the wall models and the object's outline need a
#: neighbourhood around each pixel (the least wall a mask may leave is MIN_SIDE x MIN_SIDE as well).
MIN_SIDE = 16


def _check_clip(clip: video.Clip, *, roi: tuple[int, int, int, int] | None, mask: np.ndarray | None) -> str | None:
    """Why the clip cannot be measured at all (truncated, too short, a mask or ROI that does not fit it), or
    None."""
    frames = clip.frames
    if clip.declared_frames and len(frames) < clip.declared_frames:
        return (f"truncated: the stream ends after {len(frames)} of the "
                f"{clip.declared_frames} frames its header declares")
    if len(frames) == 0:
        return "the video has no frames"
    if len(frames) < MIN_SEQUENCE:
        return f"only {len(frames)} frame; a sequence needs at least {MIN_SEQUENCE}"
    full_h, full_w = frames.shape[1:3]
    if min(full_h, full_w) < MIN_SIDE:
        return f"the frames are {full_w}x{full_h} px; extraction needs at least {MIN_SIDE} px a side"
    if mask is not None and mask.shape != (full_h, full_w):
        return f"the mask is {mask.shape[1]}x{mask.shape[0]}, the video {full_w}x{full_h}"
    if roi is not None:
        ox, oy, rw, rh = roi
        if ox + rw > full_w or oy + rh > full_h:
            return f"the ROI {rw}x{rh}+{ox}+{oy} does not fit in the {full_w}x{full_h} video"
    if mask is not None and np.count_nonzero(mask[_crop(roi)] >= 128) < 16 * 16:
        return "the mask leaves fewer than 256 wall pixels " + ("inside the ROI" if roi else "in the picture")
    return None


def _view(clip: video.Clip, *, roi: tuple[int, int, int, int] | None, mask: np.ndarray | None) -> _View:
    """The clip's frames and mask cropped to the ROI (a clip :func:`_check_clip` passed)."""
    full_h, full_w = clip.frames.shape[1:3]
    valid = None if mask is None else np.where(mask >= 128, 255, 0).astype(np.uint8)
    if roi is None:
        return _View(clip.frames, valid, (0, 0), (full_w, full_h), False)
    ys, xs = _crop(roi)
    valid = None if valid is None else np.ascontiguousarray(valid[ys, xs])
    return _View(clip.frames[:, ys, xs], valid, (roi[0], roi[1]), (full_w, full_h), True)


def _camera_model(view: _View, *, order: str, background: str, samples: int) -> _Camera:
    """The background (of the registered frames when the camera moved), the camera's shifts and the light."""
    bg = BACKGROUNDS[background](view.frames, samples=samples)
    shifts, bg = camera_shifts(view.frames, bg, conversion=GREY_CONVERSION[order], samples=samples)
    return _Camera(bg, shifts, float(np.percentile(bg[::4, ::4], 99)))


def _segmenter(view: _View, camera: _Camera, *, order: str, samples: int, min_area: int,
               shadow_chroma: float) -> Segmenter:
    """The clip's segmenter: its noise measured on the middle frame against that frame's background."""
    t = len(view.frames)
    mid = t // 2
    sample, moved = camera.frame_background(view, mid, sigma=None, interpolation=cv2.INTER_CUBIC)
    grey = is_grey(*(view.frames[i] for i in sample_indices(t, samples)))
    return Segmenter(sample.whole(moved), view.frames[mid], min_area=min_area, order=order, valid=view.valid,
                     grey=grey, shadow_chroma=shadow_chroma)


def _segment_frames(view: _View, camera: _Camera, seg: Segmenter
                    ) -> tuple[list[FrameBackground], list[list[Region]], np.ndarray]:
    """Each frame's background, its moving regions and how many regions of it were all cast shadow, (t,) int."""
    backgrounds, candidates, shadows = [], [], np.zeros(len(view.frames), int)
    for k in range(len(view.frames)):
        # finding the regions needs no bicubic precision; measuring them (crops of FrameBackground) does
        fb, moved = camera.frame_background(view, k, sigma=seg.sigma, interpolation=cv2.INTER_LINEAR)
        backgrounds.append(fb)  # each frame's background is made again later, only where it is needed
        found: list[np.ndarray] = []
        candidates.append(seg.regions(view.frame(k), fb.whole(moved), shadows=found))
        shadows[k] = len(found)
    return backgrounds, candidates, shadows


def _track(candidates: list[list[Region]], shadows: np.ndarray | None = None
           ) -> tuple[list[Region | None], np.ndarray]:
    """The track's region in each frame, and each frame's status ("ok" or why it is left out), (t,) object.

    A frame where nothing but cast shadows moves (``shadows``, (t,) int: the regions :meth:`Segmenter.regions`
    found all shadow; and those :func:`steady_shadows` takes out) is "shadow-only": the object's shadow is in
    view, the object is not."""
    kept = steady_shadows(candidates)
    picks, status = track(kept)
    status = np.array(status, dtype=object)
    removed = np.array([len(c) - len(k) for c, k in zip(candidates, kept, strict=True)], int)
    if shadows is not None:
        removed = removed + shadows
    status[(status == "missing") & (removed > 0)] = "shadow-only"
    for k, r in enumerate(picks):
        if r is not None and r.touches:
            status[k] = "border"
    return picks, status


def _estimate_exposure(view: _View, seg: Segmenter, backgrounds: list[FrameBackground], picks: list[Region | None],
                       kept: np.ndarray, velocity: np.ndarray) -> dict:
    """The clip's exposure from its frames' smear (:mod:`.blur`), on crops of the tracked regions."""
    lengths, owns = np.full(len(kept), np.nan), np.full(len(kept), np.nan)
    for j, k in enumerate(kept):
        r = picks[k]
        x, y, w, h = cv2.boundingRect(r.contour)
        m = 8 + int(np.ceil(np.hypot(*velocity[j])))  # room for a smear as long as a frame's whole motion
        x0, y0, x1, y1 = max(x - m, 0), max(y - m, 0), min(x + w + m, seg.w), min(y + h + m, seg.h)
        img = view.frames[k][y0:y1, x0:x1].astype(np.float32)
        d = seg.excess(img, backgrounds[k][y0:y1, x0:x1].astype(np.float32))
        inside = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(inside, [r.contour - [x0, y0]], -1, 1, thickness=cv2.FILLED)
        shadow = None if r.shadow is None else r.shadow_over((x0, y0, x1, y1))
        obj = motion_blur.object_difference(d, inside, sigma=seg.sigma, shadow=shadow)
        lengths[j], owns[j] = motion_blur.frame_smear(obj, velocity=tuple(velocity[j]), sigma=seg.sigma)
    e, n = motion_blur.clip_exposure(lengths, np.hypot(velocity[:, 0], velocity[:, 1]), owns)
    return {"value": e, "estimated": True, "frames": n}


def _measure(view: _View, seg: Segmenter, backgrounds: list[FrameBackground], picks: list[Region | None],
             status: np.ndarray, camera: np.ndarray, exposure: float | None
             ) -> tuple[dict[int, dict], dict[int, tuple[np.ndarray, tuple[int, int]]], dict]:
    """Features of each tracked frame, the coverage they came from and the exposure used (estimated from the
    frames when ``exposure`` is None); ``status`` is updated for frames that were all shadow ("shadow-only") or
    merged.

    Returns
    -------
    results : dict of frame -> alpha_features dict, full-frame coordinates at the median camera position
    alphas : dict of frame -> ((h, w) float64 coverage, (x, y) origin in the view)
    exposure : dict, ``{"value", "estimated", "frames"}``
    """
    ox, oy = view.origin
    kept = np.array([k for k, r in enumerate(picks) if r is not None and status[k] == "ok"], dtype=int)
    centres = np.array([picks[k].centre for k in kept]).reshape(-1, 2) - camera[kept]
    velocity = _velocity(centres, kept)
    if exposure is None:
        used = _estimate_exposure(view, seg, backgrounds, picks, kept, velocity)
    else:
        used = {"value": float(exposure), "estimated": False}
    blur = velocity * used["value"]  # the object's path during each exposure, px
    alphas: dict[int, tuple[np.ndarray, tuple[int, int]]] = {}
    for j, k in enumerate(kept):
        alphas[k] = seg.coverage(np.ascontiguousarray(view.frames[k]), backgrounds[k], picks[k],
                                 smear=float(np.hypot(*blur[j])))
    results: dict[int, dict] = {}
    for j, k in enumerate(kept):
        a, (x0, y0) = alphas[k]
        if not a.any():  # all of the region was its own shadow: nothing of the object is left
            status[k] = "shadow-only"
            del alphas[k]
            continue
        origin = (x0 + ox - camera[k, 0], y0 + oy - camera[k, 1])
        results[k] = alpha_features(a, origin=origin, blur=(float(blur[j, 0]), float(blur[j, 1])))
    _drop_merged(results, status)
    return results, alphas, used


def _drop_merged(results: dict[int, dict], status: np.ndarray) -> None:
    """Frames where the measured area steps up by more than ``MERGE_RATIO`` off its own local trend and later
    steps down again by as much have merged with something for those frames: out.

    A tumbling leaf's area changes smoothly with its tilt, however far it swings over the clip; another object
    that joins the region adds its area from one frame to the next, and takes it away when it leaves. A step is
    the change in log area from one measured frame to the next less the local slope (the median of the two
    steps either side, per frame). Frames from an up-step to the next down-step are the merge. A step up that
    never comes down, or a step down with none before it, marks the frames on its high side only where they are
    fewer than the rest and larger than its median by ``MERGE_RATIO`` (:func:`_unmatched_merge`). Either way a
    merged frame's area is above ``MERGE_RATIO`` times the median of the frames alone.
    """
    frames = np.array(sorted(results), dtype=int)
    if len(frames) < 3:
        return
    loga = np.log([results[k]["area"] for k in frames])
    rate = np.diff(loga) / np.diff(frames)  # log area per frame between measured frames
    jump = float(np.log(MERGE_RATIO))
    steps = np.zeros(len(rate))
    for i in range(len(rate)):
        side = np.r_[rate[max(i - 2, 0):i], rate[i + 1:i + 3]]
        steps[i] = (rate[i] - (np.median(side) if len(side) else 0.0)) * (frames[i + 1] - frames[i])
    merged = np.zeros(len(frames), bool)
    start = None
    for i, s in enumerate(steps):
        if s > jump and start is None:
            start = i + 1  # the first frame after the step up
        elif s < -jump:
            # the frames since the step up; a step down with none before it closes a merge that the clip begins
            # with, when those frames are the fewer (the object alone is what most frames show, as it is
            # for a step up that never comes down, below)
            if start is not None:
                merged[start:i + 1] = True
            elif _unmatched_merge(loga, slice(0, i + 1), jump):
                merged[:i + 1] = True
            start = None
    if start is not None and _unmatched_merge(loga, slice(start, None), jump):
        merged[start:] = True
    if merged.any() and not merged.all():
        # and what joined it makes the region too large for the object: over MERGE_RATIO times its median alone
        # (a fast tumble at a low frame rate steps by as much from a sliver, but stays within its own size)
        merged &= loga > np.median(loga[~merged]) + jump
    for k in frames[merged]:
        status[k] = "merged"
        del results[k]


def _unmatched_merge(loga: np.ndarray, high: slice, jump: float) -> bool:
    """Whether the frames ``high`` on the high side of a step that the clip's end (or start) leaves unmatched
    are a merge: they are the fewer, and their median area is above ``jump`` (log ``MERGE_RATIO``) over the
    median of the rest, as an object and what joined it are. A leaf that turns face-on in its last frames out
    of a sliver steps up by as much, but stays within that of its own typical size."""
    inside = np.zeros(len(loga), bool)
    inside[high] = True
    rest = loga[~inside]
    return bool(inside.sum() < len(rest) and np.median(loga[inside]) - np.median(rest) > jump)


def _mark_outside(status: np.ndarray) -> None:
    """Mark "missing" frames before the first frame where anything moves, or after the last, "outside" (the
    object has not come in yet, or has left); in place. Where nothing moves at all, the frames stay
    "missing"."""
    moving = np.flatnonzero(status != "missing")
    if len(moving):
        k = np.arange(len(status))
        status[(status == "missing") & ((k < moving[0]) | (k > moving[-1]))] = "outside"


def frame_reasons(status: np.ndarray) -> np.ndarray:
    """Each frame's reason, (t,) object: ``status`` ("ok" or a reason of :data:`GAP_REASONS`), with the frames of
    a tracked run shorter than ``MIN_SEQUENCE`` "short"."""
    reasons = status.copy()
    for a, b in _runs(status == "ok"):
        if b - a + 1 < MIN_SEQUENCE:
            reasons[a:b + 1] = "short"
    return reasons


def clip_report(reasons: np.ndarray) -> dict:
    """The clip's report: its frames, those in view, those tracked (in sequences) and those dropped by reason.

    Parameters
    ----------
    reasons : (t,) object
        Each frame's reason (:func:`frame_reasons`): "ok" or one of :data:`GAP_REASONS`.

    Returns
    -------
    dict
        ``{"frames": t, "in_view": n, "tracked": n, "dropped": {reason: n for each of GAP_REASONS}}``;
        ``tracked + sum(dropped) == frames`` and ``in_view == frames -`` the :data:`OUT_OF_VIEW` frames.

    Raises
    ------
    ValueError
        A reason that is not in :data:`GAP_REASONS` (a new one must be defined there).
    """
    unknown = set(map(str, reasons)) - set(GAP_REASONS) - {"ok"}
    if unknown:
        raise ValueError(f"frame reasons {sorted(unknown)} are not defined in GAP_REASONS")
    t = len(reasons)
    dropped = {r: int(np.count_nonzero(reasons == r)) for r in GAP_REASONS}
    return {"frames": t, "in_view": t - sum(dropped[r] for r in OUT_OF_VIEW),
            "tracked": int(np.count_nonzero(reasons == "ok")), "dropped": dropped}


def _sequences_and_gaps(res: ClipResult, reasons: np.ndarray, results: dict[int, dict], *, stem: str,
                        size: tuple[int, int]) -> None:
    """Split the clip into sequences of the runs of "ok" frames in ``reasons`` (:func:`frame_reasons`: each at
    least ``MIN_SEQUENCE`` long), list the gaps and count the frames (:func:`clip_report`), in ``res``.

    A sequence is named ``stem``, ``stem#k`` when the clip was split; each gap is one reason's run of frames.
    """
    t = len(reasons)
    runs = _runs(reasons == "ok")
    for k, (a, b) in enumerate(runs):
        seq_id = stem if len(runs) == 1 and a == 0 and b == t - 1 else f"{stem}#{k}"
        per = {key: np.array([results[j][key] for j in range(a, b + 1)])
               for key in MEASURED}
        res.sequences.append(sequence_record(seq_id, res.source, size, np.arange(a, b + 1), per))
    for a, b in _runs(reasons != "ok"):
        # a run of frames left out may mix reasons; split it where the reason changes
        j = a
        while j <= b:
            k = j
            while k + 1 <= b and reasons[k + 1] == reasons[j]:
                k += 1
            res.gaps.append({"start": j, "end": k, "reason": str(reasons[j])})
            j = k + 1
    res.report = clip_report(reasons)
    if not res.sequences:
        counts = res.report["dropped"]
        worst = max(counts, key=counts.get)
        res.rejected = f"{GAP_REASONS[worst]} in {counts[worst]} of {t} frames; no sequence left"


def extract_clip(
    clip: video.Clip, *, name: str | None = None, background: str = "median", samples: int = 15,
    min_area: int = 40, exposure: float | None = None, roi: tuple[int, int, int, int] | None = None,
    mask: np.ndarray | None = None, shadow_chroma: float = SHADOW_CHROMA, overlay: bool = False,
) -> ClipResult:
    """Segment and track one decoded clip and split it into sequences of tracked frames.

    Sequence ids are ``name`` (default: the file's stem), with ``#k`` appended when the clip was split.
    ``exposure`` (the shutter's share of the frame interval) sets the motion blur taken out of the features;
    None estimates it from the frames' smear (:mod:`.blur`). ``roi`` (x, y, w, h) and ``mask`` ((h, w),
    nonzero where the wall is) restrict the picture; features stay in the full frame's pixel coordinates.
    ``overlay`` keeps annotated frames.
    """
    res = ClipResult(clip.source, len(clip.frames))
    res.rejected = _check_clip(clip, roi=roi, mask=mask)
    if res.rejected:
        return res
    view = _view(clip, roi=roi, mask=mask)
    cam = _camera_model(view, order=clip.order, background=background, samples=samples)
    seg = _segmenter(view, cam, order=clip.order, samples=samples, min_area=min_area, shadow_chroma=shadow_chroma)
    backgrounds, candidates, shadows = _segment_frames(view, cam, seg)
    picks, status = _track(candidates, shadows)
    _mark_outside(status)
    camera = cam.positions(len(clip.frames))
    results, alphas, res.exposure = _measure(view, seg, backgrounds, picks, status, camera, exposure)
    reasons = frame_reasons(status)
    if overlay:
        res.overlay = draw_overlay(clip.frames, clip.order, picks, results, alphas, camera, view.origin, reasons,
                                   candidates=candidates)
    _sequences_and_gaps(res, reasons, results, stem=name or Path(clip.source).stem, size=view.size)
    return res
