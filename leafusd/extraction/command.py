"""The ``extract`` command: many inputs, decoded and segmented clip by clip (in parallel processes), into one
leafusd.features document.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import cv2
import numpy as np

from .. import __version__
from ..choices import SHADOW_CHROMA
from ..errors import InputError, check_choice, check_range
from ..files import image, jsonio, video
from ..files.kind import check_input
from ..memory import Need, fits, largest, total
from ..parallel import check_jobs, ordered_map
from ..text import plural
from .background import BACKGROUNDS
from .clip import OUT_OF_VIEW, ClipResult, extract_clip

#: The fastest capture a features file records (its schema's ``fps`` maximum): far above any camera used on
#: falling objects.
MAX_CAPTURE_FPS = 100_000
#: Metres per capture pixel that the patterns and scenes take (their schemas' ``pixel_size``): a micron to a metre.
PIXEL_SIZE_RANGE = (1e-6, 1.0)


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


#: What extracting a clip holds, besides its decoded frames' 3 bytes a frame pixel: peak RSS over the interpreter's
#: 60 MB, measured on synth's clips of 85 frames at 480x420 to 1920x1680 (median and mog2: 3.7-6.1 B a frame pixel
#: in all) and on 2 frames of 8000x8000 (37 B a pixel: the per-pixel models and their float copies).
EXTRACT_BYTES_PER_FRAME_PIXEL = 1
EXTRACT_BYTES_PER_PIXEL = 40
EXTRACT_BASE_BYTES = 40 * 2**20


def clip_memory(frames: int, size: tuple[int, int], *, processes: int = 1) -> list[Need]:
    """What extracting a clip of ``frames`` frames of ``size`` (width, height) holds at its peak: the decoded
    frames and their per-frame work, and the per-pixel models (background, segmentation) of one frame size; on
    each of ``processes`` worker processes, as each may hold a clip as large at once."""
    pixels = size[0] * size[1]
    on = f" on {processes} processes" if processes > 1 else ""
    return [Need(f"{n.what}{on}", n.bytes * processes, n.grows_with) for n in [
        *video.frames_memory(frames, size),
        Need("the frames' work", frames * pixels * EXTRACT_BYTES_PER_FRAME_PIXEL, "frames"),
        Need("the per-pixel models", EXTRACT_BASE_BYTES + pixels * EXTRACT_BYTES_PER_PIXEL, "size")]]


_BUFFER: list[np.ndarray | None] = [None]  # this process's frame buffer, reused clip after clip


@dataclass(frozen=True)
class _Job:
    """One input of :func:`extract`, as a worker process takes it."""

    path: Path
    name: str  # the sequence-id stem (:func:`clip_names`)
    options: dict  # extract_clip's keyword options
    threads: int  # the decoder's threads (0: its own choice)
    overlay_dir: Path | None
    fps: float | None  # the frame rate given, for the overlay of a frame folder
    processes: int = 1  # how many workers hold a clip at once, each within its share of the memory limit


def _extract_path(job: _Job) -> tuple[ClipResult | str, float | None]:
    """Decode and segment one input; returns its result (or why it was rejected) and its frame rate."""
    path, name, options, threads, overlay_dir, fps = (job.path, job.name, job.options, job.threads,
                                                      job.overlay_dir, job.fps)
    try:
        # channel order does not matter to the features, so the frames stay as the decoder gives them
        clip = video.read_clip(path, buffer=_BUFFER[0], rgb=False, threads=threads,
                               needs=partial(clip_memory, processes=job.processes))
    except InputError as e:
        # the reason is listed under the input's name: what follows it (a frame file's name, then the problem)
        return str(e).removeprefix(f"{path}: ").removeprefix(f"{path}{os.sep}"), None
    if clip.frames.base is not None:
        _BUFFER[0] = clip.frames.base
    res = extract_clip(clip, name=name, overlay=overlay_dir is not None, **options)
    if res.overlay is not None:
        # an overlay is for the eye: a quick encode, without the grain-keeping settings of synthesized footage
        video.write_video(overlay_dir / f"{name.replace('/', '_')}.mp4", res.overlay, fps or clip.fps or 25.0,
                          crf=18, preset="veryfast")
        res.overlay = None
    return res, clip.fps


def report_line(source: str, report: dict, exposure: dict | None = None) -> str:
    """One line of a clip's report (:func:`.clip.clip_report`): the frames in view, tracked, and those in view
    that were dropped, by reason, e.g. ``"clip.mp4: 78 of 82 frames in view, 74 tracked; dropped: 3 ambiguous,
    1 merged"``; the frames out of view are those that ``in view`` leaves out. An ``exposure`` estimated from the
    frames (``clips[].exposure``) is said too: ``"; exposure 0.34 estimated from 43 frames"``, or that the
    frames showed no measurable blur; a given one is not (the user knows it)."""
    dropped = [f"{n} {reason}" for reason, n in report["dropped"].items() if n and reason not in OUT_OF_VIEW]
    line = (f"{source}: {report['in_view']} of {report['frames']} frames in view, {report['tracked']} tracked"
            + (f"; dropped: {', '.join(dropped)}" if dropped else ""))
    if exposure and exposure.get("estimated"):
        line += (f"; exposure {exposure['value']:g} estimated from {plural(exposure['frames'], 'frame')}"
                 if exposure["frames"] else "; exposure 0 estimated (no measurable motion blur)")
    return line


def read_mask(path: str | Path) -> np.ndarray:
    """A ``--mask`` image: (h, w) uint8, at least 128 where the picture shows the wall (its alpha channel when
    that varies, else its grey level: a JPEG's or an anti-aliased brush's grey edge counts as the half it is
    nearer)."""
    p = check_input(path)
    if not p.is_file():
        raise InputError(f"{p}: no such mask image")
    image.check_image_size(p)
    im = image.imread(p)
    if im is None:
        raise InputError(f"{p}: not a readable mask image")
    if im.ndim == 3:
        alpha = im[..., 3] if im.shape[2] == 4 else None
        # an alpha channel marks the wall only where it varies; an opaque one says nothing
        varies = alpha is not None and alpha.min() != alpha.max()
        im = alpha if varies else cv2.cvtColor(im[..., :3], cv2.COLOR_BGR2GRAY)
    if im.dtype != np.uint8:  # 16-bit PNGs
        im = (im >> 8).astype(np.uint8) if im.dtype == np.uint16 else np.clip(im, 0, 255).astype(np.uint8)
    if not np.any(im >= 128):
        raise InputError(f"{p}: the mask is dark everywhere; white marks the wall to use")
    return im


def _check_clip_options(*, samples: int, min_area: int, exposure: float | None, shadow_chroma: float,
                        roi: tuple[int, int, int, int] | None) -> None:
    """Raise InputError for an option of :func:`extract_clip` out of its range."""
    if samples < 3:
        raise InputError(f"samples must be at least 3; got {samples}", parameter="samples")
    if min_area < 1:
        raise InputError(f"min_area must be at least 1 px; got {min_area}", parameter="min_area")
    if exposure is not None and not 0.0 <= exposure <= 1.0:
        raise InputError(f"exposure is a share of the frame interval, from 0 to 1; got {exposure}",
                         parameter="exposure")
    if not 0.0 <= shadow_chroma <= 1.0:
        raise InputError(f"shadow_chroma is the shadow's chroma tolerance in log units, from 0 to 1; got "
                         f"{shadow_chroma}", parameter="shadow_chroma")
    if roi is not None and (len(roi) != 4 or min(roi) < 0 or roi[2] < 16 or roi[3] < 16):
        raise InputError(f"roi must be x, y, w, h with x and y at least 0 and w and h at least 16 px; got {roi}",
                         parameter="roi")


def extract(
    inputs: list[str | Path], *, fps: float | None = None, pixel_size: float | None = None,
    background: str = "median", samples: int = 15, min_area: int = 40, exposure: float | None = None,
    roi: tuple[int, int, int, int] | None = None, mask: np.ndarray | None = None,
    shadow_chroma: float = SHADOW_CHROMA, overlay: str | Path | None = None, jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Extract features from videos or frame folders; return a leafusd.features document.

    Inputs that fail (unreadable, truncated, no object...) are listed under ``rejected``; the rest are kept.
    Each clip's entry (``clips``, or ``rejected`` for a clip read that gave no sequence) carries its ``report``
    (:func:`.clip.clip_report`): its frames in view, tracked, and dropped by reason.
    When no input gave a sequence, ``fps`` may be None and the document is not writable.

    ``exposure`` is the shutter's share of the frame interval; when None it comes from a ``capture.json``
    beside the inputs, else each clip's is estimated from its frames' smear (:mod:`.blur`) and reported as
    ``clips[].exposure`` with ``"estimated": true``. ``roi`` (x, y, w, h) and ``mask``
    (:func:`read_mask`) restrict the picture. ``shadow_chroma`` is how far a shadow's colour may stray from the
    wall's (:func:`.shadow.shadow_pixels`). ``overlay`` names a folder for one annotated MP4 a clip.

    Raises
    ------
    InputError
        An input path is missing, an option is out of range, no input gave a sequence, or the clips disagree
        on their frame rate.
    """
    check_choice("background", background, BACKGROUNDS)
    # the features file's and the patterns' own ranges, checked here, where the options enter (naming them)
    check_range("fps", fps, 0, MAX_CAPTURE_FPS, above=True, unit=" fps")
    check_range("pixel_size", pixel_size, *PIXEL_SIZE_RANGE, unit=" m")
    jobs = check_jobs(jobs)
    _check_clip_options(samples=samples, min_area=min_area, exposure=exposure, shadow_chroma=shadow_chroma,
                        roi=roi)
    missing: list[Path] = []
    paths = video.list_inputs(inputs, missing=missing)
    side = _capture_sidecar(paths)
    if exposure is None and side is not None:
        exposure = side.get("exposure")
    overlay_dir = _overlay_folder(overlay)
    doc = {"format": "leafusd.features", "version": 1, "fps": None,
           "generator": f"leafusd extract {__version__}", "sequences": [], "clips": [],
           "rejected": [{"source": str(p), "reason": "no such file or folder"} for p in missing]}
    names = clip_names(paths)
    options = {"background": background, "samples": samples, "min_area": min_area, "exposure": exposure,
               "roi": roi, "mask": mask, "shadow_chroma": shadow_chroma}
    jobs = _processes_that_fit(paths, jobs)
    # With several processes the cores are taken; a decoder's own threads would only contend for them.
    work = [_Job(p, names[p], options, 1 if jobs > 1 else 0, overlay_dir, fps, min(jobs, len(paths))) for p in paths]
    # results come in input order as they are done, so one clip's decoding overlaps another's segmentation on
    # the other core, and a clip's result is folded in here and let go before the last clip is done
    results = ordered_map(_extract_path, work, jobs=jobs, progress=progress)
    rates = _fold_results(doc, paths, results)
    doc["fps"] = _frame_rate(fps, rates, side, usable=bool(doc["sequences"]))
    if pixel_size is None and side:
        pixel_size = side["pixel_size"]
    if pixel_size is not None:
        doc["pixel_size"] = float(pixel_size)
    return doc


def _processes_that_fit(paths: list[Path], jobs: int) -> int:
    """The most worker processes, up to ``jobs``, that may each hold the largest clip (as its header declares) at
    once within the memory limit, and at least one. The features do not depend on how many run; a clip that one
    process cannot hold is refused by its reader, with the figure."""
    jobs = min(jobs, len(paths))
    if jobs <= 1:
        return max(jobs, 1)
    declared = [d for p in paths if (d := video.declared_clip(p)) is not None]
    if not declared:
        return jobs
    biggest = max(declared, key=lambda d: total(clip_memory(*d)))
    return largest(lambda k: fits(clip_memory(*biggest, processes=k)), 1, jobs) or 1


def _overlay_folder(overlay: str | Path | None) -> Path | None:
    """The folder for the overlays, created, or None without ``overlay``."""
    if overlay is None:
        return None
    overlay_dir = Path(overlay)
    try:
        overlay_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{overlay_dir}: cannot create the overlay folder ({e.strerror})") from None
    return overlay_dir


def _fold_results(doc: dict, paths: list[Path],
                  results: Iterable[tuple[ClipResult | str, float | None]]) -> set[float]:
    """Add each input's sequences and clip entry, or its rejection, to ``doc``, in input order; returns the
    frame rates the clips gave (rounded to 3 decimals)."""
    rates = set()
    for path, (r, clip_fps) in zip(paths, results, strict=True):
        reason = r if isinstance(r, str) else r.rejected
        if reason:
            entry = {"source": str(path), "reason": reason}
            if not isinstance(r, str) and r.report is not None:
                entry["report"] = r.report  # why a clip that was read gave nothing, frame by frame
            doc["rejected"].append(entry)
        else:
            doc["sequences"].extend(r.sequences)
            doc["clips"].append({"source": r.source, "frames": r.frames,
                                 "sequences": [s["id"] for s in r.sequences], "gaps": r.gaps,
                                 "exposure": r.exposure, "report": r.report})
            if clip_fps:
                rates.add(round(float(clip_fps), 3))
    return rates


def _frame_rate(fps: float | None, rates: set[float], side: dict | None, *, usable: bool) -> float | None:
    """The document's frame rate: ``fps`` as given, else the clips' one rate, else the capture sidecar's; None
    only when nothing was usable (nothing is written then)."""
    if fps is None:
        if len(rates) > 1:
            raise InputError(f"the clips have different frame rates ({sorted(rates)}); extract them separately")
        fps = rates.pop() if rates else (side["fps"] if side else None)
    if fps is None and usable:
        raise InputError("the frame rate is unknown (frame folders carry none); pass fps=RATE", parameter="fps")
    return float(fps) if fps else None
