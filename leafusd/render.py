"""``leafusd render``: draw an exported file with the reference compositor, to PNG frames, an MP4 or a GIF.

It reads the file with its format's reader (the registry, :mod:`leafusd.exchange`) and draws it with
:mod:`leafusd.compositor`, never the in-memory scene.
"""

from __future__ import annotations

import mmap
import os
from collections.abc import Iterable, Iterator
from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np

from . import exchange, memory
from .compositor import Compositor, drawing_memory, scene_memory
from .errors import InputError
from .files import image, jsonio, publish
from .files.atomic import remove_stale
from .files.kind import check_input
from .memory import Need
from .parallel import check_jobs, ordered_map
from .renderscene import RenderScene
from .text import plural

DEFAULT_HEIGHT = 720


def read_scene(path: str | os.PathLike, *, allow_outside: bool = False) -> RenderScene:
    """Any file of a registered format that reads (see :mod:`leafusd.exchange`) as a RenderScene; it opens nothing
    outside the file's folder unless ``allow_outside``."""
    p = Path(path)
    fmt = exchange.for_path(p)  # an unknown suffix is refused before the file is looked for
    if not check_input(p).is_file():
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


_WORKER: tuple | None = None  # (compositor, ring of slots or PNG folder, frame numbers), inherited by forked workers


def _render_block(block: tuple[int, int, int]) -> None:
    comp, out, numbers = _WORKER
    k, a, b = block
    for n in range(a, b):
        img = comp.render(numbers[n])
        if isinstance(out, Path):
            image.write_png(out / f"frame_{numbers[n]:05d}.png", img)
        else:
            out[k % len(out), n - a] = img


#: Frames a block of the work holds at most: a pool item costs about a millisecond, against some 10 ms to draw a
#: 1280x720 frame, so blocks need not be long.
BLOCK_FRAMES = 16
#: The most bytes of frames a block holds when they are handed over through the ring: 8 MiB (five 960x540 frames,
#: one 1920x1080 frame) keeps the ring at a few frames a worker at every size.
BLOCK_BYTES = 8 * 2**20


def _plan(count: int, size: tuple[int, int], jobs: int, *, ring: bool) -> tuple[int, int, int]:
    """(frames a block, workers, slots of the ring) for drawing ``count`` frames of ``size`` on ``jobs``
    processes: two blocks a worker at least, a block at most ``BLOCK_FRAMES`` (and ``BLOCK_BYTES`` when it goes
    through the ring), and two slots a worker, so that one can wait while the other is drawn."""
    step = max(1, min(BLOCK_FRAMES, -(-count // (2 * jobs))))
    if ring:
        step = max(1, min(step, BLOCK_BYTES // (3 * size[0] * size[1])))
    workers = min(jobs, -(-count // step)) if jobs > 1 else 1
    return step, workers, 2 * workers if workers > 1 else 0


def iter_frames(scene: RenderScene, frames: range | list[int], size: tuple[int, int], *,
                background: np.ndarray | None = None, jobs: int = 1, progress=None) -> Iterator[np.ndarray]:
    """The frames of ``scene``, in order, each (h, w, 3) uint8 RGB and the caller's to keep, as they are drawn.

    ``jobs`` > 1 draws blocks of frames in forked processes into a ring of shared slots, at most two blocks a
    worker ahead of the caller: what is held is a few frames a worker, whatever the frame count
    (:func:`render_memory`). ``progress(done, total)`` counts frames.
    """
    jobs = check_jobs(jobs)
    comp = Compositor(scene, size, background=background)
    numbers = list(frames)
    step, workers, slots = _plan(len(numbers), size, jobs, ring=True)
    if workers <= 1:
        for n, f in enumerate(numbers):
            img = comp.render(f)
            if progress:
                progress(n + 1, len(numbers))
            yield img
        return
    ring = _shared((slots, step, size[1], size[0], 3))
    for block in _in_slots(comp, numbers, ring, workers, progress):
        for img in block:
            yield img.copy()  # the slot is drawn into again once the caller asks for the block after it


def _shared(shape: tuple[int, ...]) -> np.ndarray:
    """A uint8 array of ``shape`` in anonymous shared memory, which forked workers write into."""
    size = int(np.prod(shape))
    return np.frombuffer(mmap.mmap(-1, max(size, 1)), np.uint8)[:size].reshape(shape)


def _in_slots(comp: Compositor, numbers: list[int], ring: np.ndarray, workers: int, progress) -> Iterator[np.ndarray]:
    """Blocks of frames, in order, drawn by ``workers`` forked processes into ``ring`` (slots, frames a block, h, w,
    3): each block as a view of its slot, valid until the caller asks for the block ``len(ring)`` after it. A ring
    of a slot a block holds every frame."""
    global _WORKER
    slots, step = ring.shape[:2]
    blocks = [(k, a, min(a + step, len(numbers))) for k, a in enumerate(range(0, len(numbers), step))]
    _WORKER = (comp, ring, numbers)
    # fork: the workers inherit _WORKER, and with it the shared slots; block k goes into slot k % slots, which
    # ordered_map hands over only once the block before it in that slot has been taken
    done = ordered_map(_render_block, blocks, jobs=workers, progress=progress,
                       weights=[b - a for _, a, b in blocks], context="fork", ahead=slots)
    try:
        for (k, a, b), _ in zip(blocks, done, strict=True):
            yield ring[k % slots, : b - a]
    finally:
        done.close()  # a caller that stops early (an encoder that failed) stops the pool now, not when collected
        _WORKER = None


def render_frames(scene: RenderScene, frames: range | list[int], size: tuple[int, int], *,
                  background: np.ndarray | None = None, jobs: int = 1, progress=None) -> np.ndarray:
    """Frames of ``scene``, all in memory: (n, h, w, 3) uint8 RGB (see :func:`iter_frames`, which holds only a few).
    ``jobs`` > 1 renders blocks of frames in forked processes, straight into shared memory. Refused (InputError)
    before anything is drawn when the frames would pass the memory limit."""
    jobs = check_jobs(jobs)
    numbers = list(frames)
    refuse_oversized_render(scene, len(numbers), size, kind="array", jobs=jobs, background=background,
                             what=f"{len(numbers)} frames of {size[0]}x{size[1]} in memory")
    comp = Compositor(scene, size, background=background)
    step, workers, _ = _plan(len(numbers), size, jobs, ring=False)
    if workers <= 1:
        out = np.empty((len(numbers), size[1], size[0], 3), np.uint8)
        for n, f in enumerate(numbers):
            out[n] = comp.render(f)
            if progress:
                progress(n + 1, len(numbers))
        return out
    ring = _shared((-(-len(numbers) // step), step, size[1], size[0], 3))
    for _ in _in_slots(comp, numbers, ring, workers, progress):
        pass
    return ring.reshape(-1, size[1], size[0], 3)[: len(numbers)]


def render_folder(scene: RenderScene, frames: range | list[int], size: tuple[int, int], folder: Path, *,
                  background: np.ndarray | None = None, jobs: int = 1, progress=None) -> list[str]:
    """Frames of ``scene`` as ``folder/frame_NNNNN.png`` (0-based frame numbers); ``jobs`` processes render and
    encode them. The frames are drawn into a staging folder and replace every ``frame_*.png`` the folder held in
    one step (:func:`leafusd.files.publish.publishing`): a failure or a kill leaves it as it was, and the folder's
    other files stay."""
    global _WORKER
    jobs = check_jobs(jobs)
    numbers = list(frames)
    files = [folder / f"frame_{f:05d}.png" for f in numbers]
    remove_stale(files)  # what a killed render of an earlier version left beside its frames
    step, workers, _ = _plan(len(numbers), size, jobs, ring=False)
    blocks = [(k, a, min(a + step, len(numbers))) for k, a in enumerate(range(0, len(numbers), step))]
    with publish.publishing(folder, replaces=_is_frame) as staging:
        _WORKER = (Compositor(scene, size, background=background), staging, numbers)
        try:
            for _ in ordered_map(_render_block, blocks, jobs=workers, progress=progress,
                                 weights=[b - a for _, a, b in blocks], context="fork"):
                pass
        finally:
            _WORKER = None
    return [str(f) for f in files]


#: What a folder of frames holds of a render's: the frames, which a new render replaces all of.
FRAME_FILES = "frame_*.png"


def _is_frame(path: str) -> bool:
    return fnmatchcase(path, FRAME_FILES) and "/" not in path


def refuse_filled_frames(folder: str | os.PathLike, *, force: bool, what: str = "frame") -> None:
    """Refuse a ``folder`` that holds an earlier render's frames (``frame_*.png``) unless ``force``
    (:func:`leafusd.files.publish.refuse_filled`); with it, the new frames replace them all."""
    names = publish.held(folder, [FRAME_FILES])
    publish.refuse_filled(folder, names, force=force, what=plural(len(names), what))


def output_kind(out: str | os.PathLike) -> str:
    """"folder", ".mp4" or ".gif" for an OUT path; anything else is refused before any frame is drawn."""
    suffix = Path(out).suffix.lower()
    if not suffix:
        return "folder"
    if suffix not in (".mp4", ".gif"):
        raise InputError(f"{out}: write frames to a folder, an .mp4 or a .gif")
    return suffix


def check_output(out: str | os.PathLike, size: tuple[int, int], fps: float) -> str:
    """The kind of ``out`` (:func:`output_kind`), refused before any frame is drawn when it cannot take frames of
    ``size`` at ``fps``."""
    kind = output_kind(out)
    if kind == ".mp4":
        from .files import video

        if size[0] % 2 or size[1] % 2:
            raise InputError(f"{out}: H.264 needs an even width and height, not {size[0]}x{size[1]}; use an even "
                             "size=WxH", parameter="size")
        video.check_fps(fps, out)
    return kind


def write_frames(out: str | os.PathLike, frames: np.ndarray | Iterable[np.ndarray], fps: float) -> list[str]:
    """Rendered frames (an array, or an iterable of frames as :func:`iter_frames` gives them, each encoded as it
    comes) as an .mp4 (H.264) or a .gif preview (see :func:`leafusd.files.gif.write_gif`)."""
    out = Path(out)
    suffix = output_kind(out)
    if suffix == ".mp4":
        from .files import video

        video.write_video(out, frames, fps, codec="h264", crf=18)
        return [str(out)]
    if suffix == ".gif":
        from .files import gif

        gif.write_gif(out, frames, fps)
        return [str(out)]
    raise InputError(f"{out}: write_frames writes an .mp4 or a .gif; frames for a folder go to render_folder")


# ---------------------------------------------------------------------------------------------- memory
def render_memory(scene: RenderScene, count: int, size: tuple[int, int], *, kind: str, jobs: int = 1,
                  background: np.ndarray | None = None) -> list[Need]:
    """What rendering ``count`` frames of ``scene`` at ``size`` (width, height) to an output of ``kind``
    ("folder", ".mp4", ".gif", or "array" for :func:`render_frames`) on ``jobs`` processes holds at its peak,
    besides the scene the reader built."""
    from .files import gif, video

    pixels = int(size[0]) * int(size[1])
    streamed = kind in (".mp4", ".gif")  # through the ring; an array is drawn into in place, a folder by its workers
    step, workers, slots = _plan(count, size, check_jobs(jobs), ring=streamed)
    needs = [Need("the cards' matrices stacked for drawing", scene_memory(scene)),
             Need("the backdrop", 3 * pixels, "size"),
             Need(f"drawing on {workers} process{'es' if workers > 1 else ''}", workers * drawing_memory(size),
                  "jobs" if workers > 1 else "size")]
    if background is not None:
        needs.append(Need("the background image", background.nbytes))
    if kind == "folder":
        needs.append(Need("encoding the PNG files", workers * 2 * 3 * pixels, "jobs" if workers > 1 else "size"))
    elif streamed and slots:
        needs.append(Need(f"the frames handed over by {workers} workers", slots * step * 3 * pixels, "jobs"))
    if kind == ".mp4":
        needs.append(Need("the H.264 encoder", video.encoder_memory(size, "h264"), "size"))
    elif kind == ".gif":
        needs.append(Need(f"the GIF's {gif.kept_frames(count, scene.fps)} scaled-down frames",
                          gif.preview_memory(size, count, scene.fps), "frames"))
    elif kind == "array":
        needs.append(Need(f"the {count} frames", count * 3 * pixels, "frames"))
    return needs


def refuse_oversized_render(scene: RenderScene, count: int, size: tuple[int, int], *, kind: str, jobs: int = 1,
                            background: np.ndarray | None = None, what: str) -> int:
    """Bytes :func:`render_memory` adds up to, or an InputError naming the figure and the option that brings it
    under the limit (:func:`leafusd.memory.advice_to_fit`: fewer ``jobs``, else fewer ``frames`` when they are
    most of it, else a smaller ``size``)."""
    jobs = check_jobs(jobs)

    def needs(j: int, c: int, wh: tuple[int, int]) -> list[Need]:
        return render_memory(scene, c, wh, kind=kind, jobs=j, background=background)

    cards = (f"no smaller size, frames or jobs bring it under: the file's {len(scene.cards)} cards over "
             f"{scene.frames} frames take most of it")
    return memory.refuse_over_limit(needs(jobs, count, size), what=what, remedy=memory.advice_to_fit(
        needs, jobs=jobs, size=size, frames=count, otherwise=(cards, None)))


def reference_frames(frames: range, count: int = 4) -> list[int]:
    """A few frames spread over a range, for reference renders."""
    if len(frames) <= count:
        return list(frames)
    return sorted({frames[round(k * (len(frames) - 1) / (count - 1))] for k in range(count)})


def write_reference(ref_dir: str | os.PathLike, scene: RenderScene, source: Path, frames: list[int],
                    size: tuple[int, int], *, background: np.ndarray | None = None, keep_frames: bool = False) -> dict:
    """Reference renders of ``frames`` and their manifest (``leafusd.reference``) in ``ref_dir``; each frame is
    written as it is drawn, into a staging folder that replaces the folder's earlier reference set (its manifest,
    and every ``frame_*.png`` unless ``keep_frames``: a render's own frames in the same folder) in one step."""
    ref = Path(ref_dir)
    files = [f"frame_{f:05d}.png" for f in frames]
    remove_stale([ref / f for f in files] + [ref / "manifest.json"])
    manifest = {"format": "leafusd.reference", "version": 1, "name": scene.name, "source": source.name,
                "frames": [int(f) for f in frames], "size": [int(size[0]), int(size[1])], "files": files,
                "generator": "leafusd render"}
    with publish.publishing(ref, replaces=lambda p: p == "manifest.json" or (_is_frame(p) and not keep_frames)
                            ) as staging:
        for img, name in zip(iter_frames(scene, frames, size, background=background), files, strict=True):
            image.write_png(staging / name, img)
        jsonio.write(staging / "manifest.json", manifest, "leafusd.reference")
    return manifest


def render(path: str | os.PathLike, out: str | os.PathLike | None, *, frames: range | slice | None = None,
           size: tuple[int, int] | None = None, background: str | os.PathLike | None = None, jobs: int = 1,
           reference_out: str | os.PathLike | None = None, allow_outside: bool = False, force: bool = False,
           progress=None) -> dict:
    """Render ``path`` to ``out`` (and, with ``reference_out``, a reference set). Returns a summary.

    ``frames`` is a range of 0-based frames, or a slice whose open end is the animation's end (default all);
    ``size`` is (width, height) in px (default :func:`default_size`). A folder (``out`` or ``reference_out``) that
    holds an earlier render's frames is refused unless ``force``; with it, the new frames replace them all, in one
    step (:func:`render_folder`).
    """
    if reference_out is not None and background is not None:
        raise InputError("a reference set renders what the file shows, so that `leafusd validate` can compare; "
                         "it takes no background=IMAGE", parameter="background")
    check_jobs(jobs)
    kind = output_kind(out) if out is not None else None
    if kind == "folder":
        refuse_filled_frames(out, force=force)
    if reference_out is not None:
        refuse_filled_frames(reference_out, force=force, what="reference frame")
    scene = read_scene(path, allow_outside=allow_outside)
    chosen = frame_range(frames, scene.frames)
    if size is not None and not (isinstance(size, tuple | list) and len(size) == 2
                                 and all(isinstance(v, int) for v in size)):
        raise TypeError(f"size must be (width, height) in px, two ints; got {size!r}")
    wh = default_size(scene) if size is None else (int(size[0]), int(size[1]))
    if out is not None:
        check_output(out, wh, scene.fps)
    plate = image.read_rgb(background) if background else None
    # before anything is drawn: what the output and the reference set will hold
    if kind is not None:
        refuse_oversized_render(scene, len(chosen), wh, kind=kind, jobs=jobs, background=plate,
                                 what=f"{out}: {len(chosen)} frames at {wh[0]}x{wh[1]}")
    if reference_out is not None:
        refuse_oversized_render(scene, len(reference_frames(chosen)), wh, kind="folder", background=plate,
                                 what=f"{reference_out}: reference frames at {wh[0]}x{wh[1]}")
    summary = {"file": str(path), "name": scene.name, "frames": [chosen.start, chosen.stop - 1], "size": list(wh),
               "cards": len(scene.cards), "default_camera": scene.camera.default, "outputs": []}
    if kind == "folder":
        summary["outputs"] = render_folder(scene, chosen, wh, Path(out), background=plate, jobs=jobs,
                                           progress=progress)
    elif kind is not None:  # each frame goes to the encoder as it is drawn
        summary["outputs"] = write_frames(out, iter_frames(scene, chosen, wh, background=plate, jobs=jobs,
                                                           progress=progress), scene.fps)
    if reference_out is not None:
        shared = kind == "folder" and Path(reference_out).resolve() == Path(out).resolve()
        manifest = write_reference(reference_out, scene, Path(path), reference_frames(chosen), wh, background=plate,
                                   keep_frames=shared)
        summary["reference"] = {"folder": str(reference_out), "frames": manifest["frames"]}
    return summary
