"""Feature extraction from video: background subtraction, one moving region per frame, the paper's features.

Segmentation
------------
The background of a clip is the per-pixel median of up to ``samples`` frames spread evenly over the clip (the
object covers any pixel in only a few of them). The difference from it, ``D = gray(|I - B|)``, is linear in the
object's coverage of a pixel, so a soft coverage ``alpha = (D - d0) / (M - d0)`` follows, with ``d0`` the noise
floor and ``M`` the object's contrast nearby (a 7x7 maximum of D). Pixels well inside the thresholded, hole-filled
region count as fully covered. Moments are weighted by alpha and the extents come from a sub-pixel isoline of it
(:data:`leafusd.features.EXTENT_LEVEL`), so every feature is sub-pixel. Static marks on the background are part
of the median and vanish from D.

Frames where the object is missing, touches the border, is one of several moving regions, or has merged with
something else (its area jumps above ``MERGE_RATIO`` times the clip's median) are left out, and the clip is split
into sequences around them. Nothing is interpolated.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import cv2
import numpy as np

from . import __version__
from .errors import InputError, check_choice
from .exchange import jsonio, video
from .features import MIN_SEQUENCE, alpha_features, sequence_record

MERGE_RATIO = 1.6
NOISE_SIGMAS = 8.0


def _batcher_pairs(n: int) -> list[tuple[int, int]]:
    """Comparators of Batcher's odd-even merge sort for ``n`` (a power of two) inputs."""
    pairs = []
    p = 1
    while p < n:
        k = p
        while k >= 1:
            for j in range(k % p, n - k, 2 * k):
                for i in range(min(k, n - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p):
                        pairs.append((i + j, i + j + k))
            k //= 2
        p *= 2
    return pairs


@cache
def median_network(k: int) -> tuple[int, int, list[tuple[int, int]]]:
    """A sorting network pruned to the comparators that the median of ``k`` inputs depends on.

    Returns the padded width (a power of two), how many pads are 0 (the others are 255) and the comparators.
    """
    n = 1 << max(k - 1, 1).bit_length()
    zeros = (n - k) // 2
    need, kept = {k // 2 + zeros}, []
    for i, j in reversed(_batcher_pairs(n)):
        if i in need or j in need:
            kept.append((i, j))
            need |= {i, j}
    return n, zeros, kept[::-1]


def median_background(frames: np.ndarray, *, samples: int = 15) -> np.ndarray:
    """Per-pixel median of up to ``samples`` evenly spaced frames.

    A sorting network of whole-frame ``cv2.min`` / ``cv2.max`` gives the exact median about 20 times faster
    than ``np.partition`` along the frame axis (and releases the GIL).

    Parameters
    ----------
    frames : (t, h, w, 3) uint8

    Returns
    -------
    (h, w, 3) uint8
    """
    t = len(frames)
    idx = np.unique(np.linspace(0, t - 1, min(t, samples)).round().astype(int))
    if len(idx) % 2 == 0:  # an odd count has one middle value
        idx = idx[:-1]
    k = len(idx)
    n, zeros, pairs = median_network(k)
    shape = frames.shape[1:]
    a = [np.ascontiguousarray(frames[i]).reshape(shape[0], -1) for i in idx]
    a += [np.zeros_like(a[0])] * zeros + [np.full_like(a[0], 255)] * (n - k - zeros)
    for i, j in pairs:
        a[i], a[j] = cv2.min(a[i], a[j]), cv2.max(a[i], a[j])
    return a[k // 2 + zeros].reshape(shape)


def _opencv_background(factory: Callable[[], object]) -> Callable[..., np.ndarray]:
    def model(frames: np.ndarray, *, samples: int = 15) -> np.ndarray:
        sub = factory()
        for fr in frames:
            sub.apply(fr)
        for fr in frames[::-1]:  # a second pass, backwards, lets the model forget the object's first position
            sub.apply(fr)
        return sub.getBackgroundImage()

    return model


#: Background models. "median" is the default: it measured the most accurate (bench/extract_accuracy.py).
BACKGROUNDS: dict[str, Callable[..., np.ndarray]] = {
    "median": median_background,
    "mog2": _opencv_background(lambda: cv2.createBackgroundSubtractorMOG2(detectShadows=False)),
    "cnt": _opencv_background(lambda: cv2.bgsegm.createBackgroundSubtractorCNT()),
    "gsoc": _opencv_background(lambda: cv2.bgsegm.createBackgroundSubtractorGSOC()),
}


@dataclass
class FrameResult:
    status: str  # "ok", "missing", "border", "several", "merged"
    features: dict | None = None


@dataclass
class ClipResult:
    source: str
    frames: int
    sequences: list[dict] = field(default_factory=list)
    gaps: list[dict] = field(default_factory=list)
    rejected: str | None = None


def noise_floor(d: np.ndarray) -> tuple[float, float]:
    """Median and robust sigma (1.4826 MAD) of a difference image; the object is a small part of it."""
    sample = d[::2, ::2].ravel()
    med = float(np.median(sample))
    mad = float(np.median(np.abs(sample - med)))
    return med, max(1.4826 * mad, 0.5)


class Segmenter:
    """Per-frame segmentation against a fixed background.

    Parameters
    ----------
    background : (h, w, 3) uint8
    sample_frame : (h, w, 3) uint8
        A frame of the clip, for the noise floor of the difference.
    min_area : int
        Regions smaller than this (px) are noise.
    order : "rgb" or "bgr"
        Channel order of the frames and background (the features do not depend on it).
    """

    def __init__(self, background: np.ndarray, sample_frame: np.ndarray, *, min_area: int = 40,
                 order: str = "rgb"):
        self.background = background
        self._gray = {"rgb": cv2.COLOR_RGB2GRAY, "bgr": cv2.COLOR_BGR2GRAY}[order]
        self.min_area = min_area
        self.h, self.w = background.shape[:2]
        self.d0, sigma = noise_floor(self.difference(sample_frame))
        self.threshold = self.d0 + NOISE_SIGMAS * sigma + 3.0
        self._grow = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))

    def difference(self, frame: np.ndarray) -> np.ndarray:
        """``gray(|frame - background|)``, (h, w) uint8: linear in the object's coverage of each pixel."""
        return cv2.cvtColor(cv2.absdiff(frame, self.background), self._gray)

    def __call__(self, frame: np.ndarray) -> FrameResult:
        d = self.difference(frame)
        binary = cv2.threshold(d, self.threshold, 255, cv2.THRESH_BINARY)[1]
        grown = cv2.dilate(binary, self._grow)  # joins fragments a pixel or two apart
        # External contours are the regions with their holes filled; on a sparse mask they are ~30x cheaper to
        # find than labelled connected components.
        contours = cv2.findContours(grown, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]
        big = [c for c in contours if _pixel_area(c) >= self.min_area]
        if not big:
            return FrameResult("missing")
        if len(big) > 1:
            return FrameResult("several")
        x, y, w, h = cv2.boundingRect(big[0])
        if x <= 0 or y <= 0 or x + w >= self.w or y + h >= self.h:
            return FrameResult("border")
        m = 3  # room for the soft edge
        x0, y0, x1, y1 = max(x - m, 0), max(y - m, 0), min(x + w + m, self.w), min(y + h + m, self.h)
        filled = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(filled, [big[0] - [x0, y0]], -1, 1, thickness=cv2.FILLED)
        core = cv2.erode(filled, self._grow, iterations=3)
        band = cv2.dilate(filled, self._grow)
        dr = d[y0:y1, x0:x1].astype(np.float32) - self.d0
        contrast = np.maximum(cv2.dilate(dr, np.ones((7, 7), np.uint8)), self.threshold - self.d0)
        alpha = np.clip(dr / contrast, 0.0, 1.0)
        alpha[core > 0] = 1.0
        alpha[band == 0] = 0.0
        return FrameResult("ok", alpha_features(alpha, origin=(float(x0), float(y0))))


def _pixel_area(contour: np.ndarray) -> float:
    """Pixels in the region a pixel-centre contour encloses (its polygon area plus the half-pixel rim)."""
    return cv2.contourArea(contour) + 0.5 * cv2.arcLength(contour, True) + 1.0


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) of the runs of True in a 1-D bool array."""
    padded = np.r_[False, mask, False].astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def extract_clip(
    clip: video.Clip, *, name: str | None = None, background: str = "median", samples: int = 15,
    min_area: int = 40,
) -> ClipResult:
    """Segment one decoded clip and split it into sequences of tracked frames.

    Sequence ids are ``name`` (default: the file's stem), with ``#k`` appended when the clip was split.
    """
    frames = clip.frames
    res = ClipResult(clip.source, len(frames))
    if clip.declared_frames and len(frames) < clip.declared_frames:
        res.rejected = (f"truncated: the stream ends after {len(frames)} of the "
                        f"{clip.declared_frames} frames its header declares")
        return res
    if len(frames) == 0:
        res.rejected = "the video has no frames"
        return res
    if len(frames) < MIN_SEQUENCE:
        res.rejected = f"only {len(frames)} frame; a sequence needs at least {MIN_SEQUENCE}"
        return res
    bg = BACKGROUNDS[background](frames, samples=samples)
    seg = Segmenter(bg, frames[len(frames) // 2], min_area=min_area, order=clip.order)
    results = [seg(f) for f in frames]
    status = np.array([r.status for r in results], dtype=object)
    ok = status == "ok"
    if ok.any():
        areas = np.array([r.features["area"] for r in results if r.status == "ok"])
        limit = MERGE_RATIO * np.median(areas)
        for r in results:
            if r.status == "ok" and r.features["area"] > limit:
                r.status = "merged"
        status = np.array([r.status for r in results], dtype=object)
        ok = status == "ok"
    h, w = frames.shape[1:3]
    runs = [(a, b) for a, b in _runs(ok) if b - a + 1 >= MIN_SEQUENCE]
    short = [(a, b) for a, b in _runs(ok) if b - a + 1 < MIN_SEQUENCE]
    stem = name or Path(clip.source).stem
    for k, (a, b) in enumerate(runs):
        seq_id = stem if len(runs) == 1 and a == 0 and b == len(frames) - 1 else f"{stem}#{k}"
        per = {key: np.array([results[j].features[key] for j in range(a, b + 1)])
               for key in ("cx", "cy", "theta", "l1", "l2", "elongation")}
        res.sequences.append(sequence_record(seq_id, clip.source, (w, h), np.arange(a, b + 1), per))
    gaps = [(a, b, str(status[a])) for a, b in _runs(~ok)] + [(a, b, "short") for a, b in short]
    for a, b, reason in sorted(gaps):
        # a run of bad frames may mix reasons; split it where the reason changes
        j = a
        while j <= b:
            r = reason if reason == "short" else str(status[j])
            k = j
            while k + 1 <= b and (reason == "short" or str(status[k + 1]) == r):
                k += 1
            res.gaps.append({"start": j, "end": k, "reason": r})
            j = k + 1
    if not res.sequences:
        counts = {r: int((status == r).sum()) for r in ("missing", "several", "border", "merged")}
        worst = max(counts, key=counts.get)
        words = {"missing": "no moving object found", "several": "more than one moving object",
                 "border": "the object touches the frame border", "merged": "the region merges with others"}
        res.rejected = f"{words[worst]} in {counts[worst]} of {len(frames)} frames; no sequence left"
    return res


def clip_names(paths: list[Path]) -> dict[Path, str]:
    """Sequence-id stems: the file's stem, or ``folder/stem`` where two inputs share a stem."""
    stems = [p.stem if p.is_file() else p.name for p in paths]
    dup = {s for s in stems if stems.count(s) > 1}
    return {p: (f"{p.parent.name}/{s}" if s in dup else s) for p, s in zip(paths, stems, strict=True)}


def _capture_sidecar(paths: list[Path]) -> dict | None:
    for p in paths:
        side = (p if p.is_dir() else p.parent) / "capture.json"
        if side.is_file():
            return jsonio.read(side, "leafusd.capture")
    return None


_BUFFER: list[np.ndarray | None] = [None]  # this process's frame buffer, reused clip after clip


def _extract_path(job: tuple[Path, str, dict, int]) -> tuple[ClipResult | str, float | None]:
    """Decode and segment one input; returns its result (or why it was rejected) and its frame rate."""
    path, name, options, threads = job
    try:
        # channel order does not matter to the features, so the frames stay as the decoder gives them
        clip = video.read_clip(path, buffer=_BUFFER[0], rgb=False, threads=threads)
    except InputError as e:
        return str(e).split(": ", 1)[-1], None
    if clip.frames.base is not None:
        _BUFFER[0] = clip.frames.base
    return extract_clip(clip, name=name, **options), clip.fps


def _results(jobs: list[tuple[Path, str, dict, int]], workers: int) -> Iterator[tuple[ClipResult | str, float | None]]:
    """Results in input order; with ``workers > 1`` clips are decoded and segmented in parallel processes, so
    one clip's decoding overlaps another's segmentation on the other core."""
    if workers <= 1 or len(jobs) <= 1:
        yield from map(_extract_path, jobs)
        return
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        yield from pool.map(_extract_path, jobs)


def extract(
    inputs: list[str | Path], *, fps: float | None = None, pixel_size: float | None = None,
    background: str = "median", samples: int = 15, min_area: int = 40, jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Extract features from videos or frame folders; return a leafusd.features document.

    Inputs that fail (unreadable, truncated, no object...) are listed under ``rejected``; the rest are kept.
    When no input gives a sequence, ``fps`` may be None and the document is not writable.

    Raises
    ------
    InputError
        An input path is missing, no input gave a sequence, or the clips disagree on their frame rate.
    """
    check_choice("--background", background, BACKGROUNDS)
    if samples < 3:
        raise InputError(f"--samples must be at least 3; got {samples}")
    paths = video.list_inputs(inputs)
    side = _capture_sidecar(paths)
    doc = {"format": "leafusd.features", "version": 1, "fps": None,
           "generator": f"leafusd extract {__version__}", "sequences": [], "clips": [], "rejected": []}
    rates = set()
    names = clip_names(paths)
    options = {"background": background, "samples": samples, "min_area": min_area}
    # With several processes the cores are taken; a decoder's own threads would only contend for them.
    work = [(p, names[p], options, 1 if jobs > 1 else 0) for p in paths]
    for n, (path, (r, clip_fps)) in enumerate(zip(paths, _results(work, jobs), strict=True), 1):
        reason = r if isinstance(r, str) else r.rejected
        if reason:
            doc["rejected"].append({"source": str(path), "reason": reason})
        else:
            doc["sequences"].extend(r.sequences)
            doc["clips"].append({"source": r.source, "frames": r.frames,
                                 "sequences": [s["id"] for s in r.sequences], "gaps": r.gaps})
            if clip_fps:
                rates.add(round(float(clip_fps), 3))
        if progress:
            progress(n, len(paths))
    if fps is None:
        if len(rates) > 1:
            raise InputError(f"the clips have different frame rates ({sorted(rates)}); extract them separately")
        fps = rates.pop() if rates else (side["fps"] if side else None)
    if fps is None and doc["sequences"]:
        raise InputError("the frame rate is unknown (frame folders carry none); pass --fps")
    doc["fps"] = float(fps) if fps else None  # None only when nothing was usable: nothing is written then
    if pixel_size is None and side:
        pixel_size = side["pixel_size"]
    if pixel_size is not None:
        doc["pixel_size"] = float(pixel_size)
    return doc
