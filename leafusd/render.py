"""``leafusd render``: draw an exported file with the reference compositor, to PNG frames, an MP4 or a GIF.

It reads the file with its format's reader (the registry, :mod:`leafusd.exchange`) and draws it with
:mod:`leafusd.compositor`, never the in-memory scene.
"""

from __future__ import annotations

import mmap
import os
from pathlib import Path

import numpy as np

from . import exchange
from .compositor import Compositor
from .errors import InputError
from .exchange import image, jsonio
from .parallel import check_jobs, ordered_map
from .renderscene import RenderScene

DEFAULT_HEIGHT = 720


def read_scene(path: str | os.PathLike, *, allow_outside: bool = False) -> RenderScene:
    """Any file of a registered format that reads (see :mod:`leafusd.exchange`) as a RenderScene; it opens nothing
    outside the file's folder unless ``allow_outside``."""
    p = Path(path)
    fmt = exchange.for_path(p)  # an unknown suffix is refused before the file is looked for
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    return fmt.read(p, allow_outside=allow_outside)


def default_size(scene: RenderScene) -> tuple[int, int]:
    """``DEFAULT_HEIGHT`` px high at the camera's aspect, the width even (as H.264 needs)."""
    return round(DEFAULT_HEIGHT * scene.camera.aspect / 2) * 2, DEFAULT_HEIGHT


def frame_range(frames: range | slice | None, count: int) -> range:
    """The frames to draw of a file of ``count`` frames: all for None; a slice's open end is the last frame.
    Refused unless it is a non-empty run of frames inside the animation."""
    if frames is None:
        return range(count)
    if not isinstance(frames, range | slice):
        raise TypeError(f"frames must be a range or a slice of frame numbers, not {type(frames).__name__}")
    if isinstance(frames, slice):
        if frames.step not in (None, 1):
            raise InputError(f"frames: a run of consecutive frames, not every {frames.step}th", parameter="frames")
        start = 0 if frames.start is None else frames.start
        frames = range(start, count if frames.stop is None else frames.stop)
    if frames.step != 1 or not 0 <= frames.start < frames.stop <= count:
        raise InputError(f"frames {frames.start}:{frames.stop}: outside the animation, which has frames 0 to "
                         f"{count - 1}", parameter="frames")
    return frames


_WORKER: tuple | None = None  # (compositor, output array or PNG folder, frame numbers), inherited by forked workers


def _render_block(block: tuple[int, int]) -> None:
    comp, out, numbers = _WORKER
    for n in range(*block):
        img = comp.render(numbers[n])
        if isinstance(out, Path):
            image.write_png(out / f"frame_{numbers[n]:05d}.png", img)
        else:
            out[n] = img


def _run_blocks(comp: Compositor, out, numbers: list[int], jobs: int, progress) -> None:
    """Render ``numbers`` into ``out`` (an array, or a folder of PNGs) in blocks, on ``jobs`` forked processes."""
    global _WORKER
    step = max(1, min(16, -(-len(numbers) // (2 * jobs))))
    blocks = [(a, min(a + step, len(numbers))) for a in range(0, len(numbers), step)]
    _WORKER = (comp, out, numbers)
    try:
        # fork: the workers inherit _WORKER, and with it the shared map the frames are written into; progress
        # counts frames
        for _ in ordered_map(_render_block, blocks, jobs=jobs, progress=progress, weights=[b - a for a, b in blocks],
                             context="fork"):
            pass
    finally:
        _WORKER = None


def render_frames(scene: RenderScene, frames: range | list[int], size: tuple[int, int], *,
                  background: np.ndarray | None = None, jobs: int = 1, progress=None) -> np.ndarray:
    """Frames of ``scene``: (n, h, w, 3) uint8 RGB. ``jobs`` > 1 renders blocks of frames in forked processes,
    straight into shared memory."""
    jobs = check_jobs(jobs)
    comp = Compositor(scene, size, background=background)
    numbers = list(frames)
    shape = (len(numbers), size[1], size[0], 3)
    if jobs <= 1 or len(numbers) < 2:
        out = np.empty(shape, np.uint8)
        _run_blocks(comp, out, numbers, 1, progress)
        return out
    shared = mmap.mmap(-1, max(int(np.prod(shape)), 1))  # anonymous and shared: the workers write into it
    out = np.frombuffer(shared, np.uint8).reshape(shape)
    _run_blocks(comp, out, numbers, jobs, progress)
    return out


def render_folder(scene: RenderScene, frames: range | list[int], size: tuple[int, int], folder: Path, *,
                  background: np.ndarray | None = None, jobs: int = 1, progress=None) -> list[str]:
    """Frames of ``scene`` as ``folder/frame_NNNNN.png`` (0-based frame numbers); ``jobs`` processes render and
    encode them."""
    jobs = check_jobs(jobs)
    folder.mkdir(parents=True, exist_ok=True)
    numbers = list(frames)
    _run_blocks(Compositor(scene, size, background=background), folder, numbers, jobs, progress)
    return [str(folder / f"frame_{f:05d}.png") for f in numbers]


def output_kind(out: str | os.PathLike) -> str:
    """"folder", ".mp4" or ".gif" for an OUT path; anything else is refused before any frame is drawn."""
    suffix = Path(out).suffix.lower()
    if not suffix:
        return "folder"
    if suffix not in (".mp4", ".gif"):
        raise InputError(f"{out}: write frames to a folder, an .mp4 or a .gif")
    return suffix


def write_frames(out: str | os.PathLike, frames: np.ndarray, fps: float) -> list[str]:
    """Rendered frames as an .mp4 (H.264) or a .gif preview (see :func:`leafusd.exchange.gif.write_gif`)."""
    out = Path(out)
    suffix = output_kind(out)
    if suffix == ".mp4":
        from .exchange import video

        if frames.shape[1] % 2 or frames.shape[2] % 2:
            raise InputError(f"{out}: H.264 needs an even width and height, not {frames.shape[2]}x{frames.shape[1]}")
        video.write_video(out, frames, fps, codec="h264", crf=18)
        return [str(out)]
    if suffix == ".gif":
        from .exchange import gif

        gif.write_gif(out, frames, fps)
        return [str(out)]
    raise InputError(f"{out}: write_frames writes an .mp4 or a .gif; frames for a folder go to render_folder")


def reference_frames(frames: range, count: int = 4) -> list[int]:
    """A few frames spread over a range, for reference renders."""
    if len(frames) <= count:
        return list(frames)
    return sorted({frames[round(k * (len(frames) - 1) / (count - 1))] for k in range(count)})


def write_reference(ref_dir: str | os.PathLike, scene: RenderScene, source: Path, frames: list[int],
                    size: tuple[int, int], *, background: np.ndarray | None = None) -> dict:
    """Reference renders of ``frames`` and their manifest (``leafusd.reference``) in ``ref_dir``."""
    ref = Path(ref_dir)
    images = render_frames(scene, frames, size, background=background)
    files = []
    for img, f in zip(images, frames, strict=True):
        image.write_png(ref / f"frame_{f:05d}.png", img)
        files.append(f"frame_{f:05d}.png")
    manifest = {"format": "leafusd.reference", "version": 1, "name": scene.name, "source": source.name,
                "frames": [int(f) for f in frames], "size": [int(size[0]), int(size[1])], "files": files,
                "generator": "leafusd render"}
    jsonio.write(ref / "manifest.json", manifest, "leafusd.reference")
    return manifest


def render(path: str | os.PathLike, out: str | os.PathLike | None, *, frames: range | slice | None = None,
           size: tuple[int, int] | None = None, background: str | os.PathLike | None = None, jobs: int = 1,
           reference_out: str | os.PathLike | None = None, allow_outside: bool = False, progress=None) -> dict:
    """Render ``path`` to ``out`` (and, with ``reference_out``, a reference set). Returns a summary.

    ``frames`` is a range of 0-based frames, or a slice whose open end is the animation's end (default all);
    ``size`` is (width, height) in px (default :func:`default_size`).
    """
    if reference_out is not None and background is not None:
        raise InputError("a reference set renders what the file shows, so that `leafusd validate` can compare; "
                         "it takes no background=IMAGE", parameter="background")
    check_jobs(jobs)
    kind = output_kind(out) if out is not None else None
    scene = read_scene(path, allow_outside=allow_outside)
    chosen = frame_range(frames, scene.frames)
    if size is not None and not (isinstance(size, tuple | list) and len(size) == 2
                                 and all(isinstance(v, int) for v in size)):
        raise TypeError(f"size must be (width, height) in px, two ints; got {size!r}")
    wh = default_size(scene) if size is None else (int(size[0]), int(size[1]))
    plate = image.read_rgb(background) if background else None
    summary = {"file": str(path), "name": scene.name, "frames": [chosen.start, chosen.stop - 1], "size": list(wh),
               "cards": len(scene.cards), "default_camera": scene.camera.default, "outputs": []}
    if kind == "folder":
        summary["outputs"] = render_folder(scene, chosen, wh, Path(out), background=plate, jobs=jobs,
                                           progress=progress)
    elif kind is not None:
        images = render_frames(scene, chosen, wh, background=plate, jobs=jobs, progress=progress)
        summary["outputs"] = write_frames(out, images, scene.fps)
    if reference_out is not None:
        manifest = write_reference(reference_out, scene, Path(path), reference_frames(chosen), wh, background=plate)
        summary["reference"] = {"folder": str(reference_out), "frames": manifest["frames"]}
    return summary
