"""Video and frame-folder I/O. Frames are normalised here, once: RGB, uint8, (t, h, w, 3).

Reading tries OpenCV first and falls back to imageio (its ffmpeg plugin) for what OpenCV cannot open.
"""

from __future__ import annotations

import logging
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np

from .. import children
from ..choices import CODECS
from ..errors import InputError
from ..memory import MEMORY_LIMIT, Need, fits, largest, refuse_over_limit
from .atomic import atomic_path, no_space, remove_stale
from .image import MAX_SIDE, check_image_size, imread
from .kind import check_input

VIDEO_SUFFIXES = {".avi", ".mp4", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg", ".wmv", ".flv"}
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp"}
#: Where ffmpeg's own messages go (at DEBUG, which ``--debug`` shows), instead of the terminal.
FFMPEG_LOG = logging.getLogger("leafusd.ffmpeg")

H264_CRF = 10


@dataclass
class Clip:
    """Decoded frames of one input.

    frames : (t, h, w, 3) uint8, RGB (``order`` says otherwise only when ``read_clip(..., rgb=False)``)
    """

    source: str
    frames: np.ndarray
    fps: float | None
    declared_frames: int | None  # what the container header claims, when it says
    order: str = "rgb"  # channel order of ``frames``: "rgb", or "bgr" when the caller asked for raw frames


def _frame_number(name: str) -> int | None:
    m = re.search(r"(\d+)(?!.*\d)", Path(name).stem)
    return int(m.group(1)) if m else None


def list_inputs(inputs: list[str | os.PathLike], *, missing: list[Path] | None = None) -> list[Path]:
    """Expand the INPUT arguments of ``extract``: video files, folders of videos, folders of frames.

    A folder that holds image files is one clip (its numbered frames); a folder that holds videos gives each
    video. Hidden files and folders (a killed writer's ``.name.XXXX.mp4``) are skipped. A path that does not
    exist is added to ``missing`` when a list is given (so one mistyped name does not lose a batch), else it raises
    :class:`InputError`.
    """
    out: list[Path] = []
    for item in inputs:
        p = check_input(item, want="file or folder")
        if not p.exists():
            if missing is None:
                raise InputError(f"{p}: no such file or folder")
            missing.append(p)
            continue
        if p.is_file():
            out.append(p)
            continue
        entries = sorted(check_input(e, want="file or folder") for e in p.iterdir() if not e.name.startswith("."))
        images = [e for e in entries if e.suffix.lower() in IMAGE_SUFFIXES]
        videos = [e for e in entries if e.suffix.lower() in VIDEO_SUFFIXES]
        subdirs = [e for e in entries if e.is_dir() and any(
            c.suffix.lower() in IMAGE_SUFFIXES for c in e.iterdir())]
        if images and not videos:
            out.append(p)
        else:
            out.extend(videos + subdirs)
        if not (images or videos or subdirs):
            raise InputError(f"{p}: folder holds no videos and no image frames")
    return out


#: What a clip of ``frames`` frames of ``size`` (width, height) holds while it is used, as its reader's caller says
#: (:func:`read_clip`'s ``needs``); by default its decoded frames alone.
ClipNeeds = Callable[[int, tuple[int, int]], list[Need]]


def frames_memory(frames: int, size: tuple[int, int]) -> list[Need]:
    """The decoded frames of a clip: (frames, height, width, 3) uint8."""
    return [Need("the decoded frames", frames * size[0] * size[1] * 3, "frames")]


def refuse_oversized_clip(where: str | os.PathLike, frames: int, size: tuple[int, int],
                          needs: ClipNeeds = frames_memory) -> None:
    """Refuse (InputError naming ``where``, with the figure) a clip of ``frames`` frames of ``size`` (width,
    height) whose frames are over ``MAX_SIDE`` px a side, or whose ``needs(frames, size)`` would pass the memory
    limit: before its frames are decoded."""
    width, height = size
    if max(width, height) > MAX_SIDE:
        raise InputError(f"{where}: the frames are {width}x{height} px; leafusd reads frames up to {MAX_SIDE} px a "
                         "side")
    most = _most_frames(size, needs)
    # a phone's 4K clip of a whole fall is the common case: half its size keeps the motion and holds 4x the frames
    half = (max(1, width // 2), max(1, height // 2))
    at_half = _most_frames(half, needs)
    scale = (f", or scale it down ({_SCALE_HALF}): at {half[0]}x{half[1]}, {_frames(at_half)} fit"
             if at_half > most else "")
    advice = (f"at {width}x{height} leafusd holds at most {_frames(most)} at once; cut the clip into shorter ones"
              f"{scale}" if most else f"leafusd cannot hold a frame of {width}x{height}{scale}")
    refuse_over_limit(needs(frames, size), what=f"{where}: {frames:,} frames of {width}x{height}",
                      remedy=(advice, None))


def _frames(count: int) -> str:
    return f"{count:,} frame" + ("" if count == 1 else "s")


#: The ffmpeg filter that halves a video's width and height (an even height, as H.264 needs).
_SCALE_HALF = "ffmpeg -i IN -vf scale=iw/2:-2 OUT"


def _most_frames(size: tuple[int, int], needs: ClipNeeds) -> int:
    return largest(lambda n: fits(needs(n, size)), 1, MEMORY_LIMIT) or 0


def _frame_files(folder: Path) -> list[Path]:
    """The image files of a frame folder, hidden ones (a writer's temporaries) left out."""
    return [e for e in folder.iterdir() if e.suffix.lower() in IMAGE_SUFFIXES and not e.name.startswith(".")]


def _read_frame_folder(folder: Path, needs: ClipNeeds) -> Clip:
    files = _frame_files(folder)
    numbered = [(n, e) for e in files if (n := _frame_number(e.name)) is not None]
    if len(numbered) != len(files):
        raise InputError(f"{folder}: every frame file needs a number in its name (e.g. frame_0001.png)")
    numbered.sort()
    numbers = [n for n, _ in numbered]
    if numbers and numbers != list(range(numbers[0], numbers[0] + len(numbers))):
        gaps = sorted(set(range(numbers[0], numbers[-1] + 1)) - set(numbers))
        what = f"frames {gaps[:5]} are missing" if gaps else "two files share a frame number"
        raise InputError(f"{folder}: the numbered frames are not consecutive ({what}); dx, dy would be wrong")
    frames = []
    for _, f in numbered:
        check_image_size(check_input(f))
        im = imread(f, cv2.IMREAD_COLOR)
        if im is None:
            raise InputError(f"{f}: not a readable image")
        if not frames:  # the first frame's size stands for every frame's (they must agree)
            refuse_oversized_clip(folder, len(numbered), (im.shape[1], im.shape[0]), needs)
        frames.append(cv2.cvtColor(im, cv2.COLOR_BGR2RGB))
    if frames and any(fr.shape != frames[0].shape for fr in frames):
        raise InputError(f"{folder}: frames differ in size")
    arr = np.stack(frames) if frames else np.zeros((0, 1, 1, 3), np.uint8)
    return Clip(folder.name, arr, None, len(frames))


def declared_clip(path: str | os.PathLike) -> tuple[int, tuple[int, int]] | None:
    """The frame count and size (width, height) that a video's header or a frame folder declares, read without
    decoding a frame (a folder: its numbered image files and the first one's header); None when they cannot be
    told so (the reader then checks as it decodes)."""
    p = Path(path)
    try:
        if p.is_dir():
            from PIL import Image

            files = sorted(e for e in _frame_files(p) if e.is_file())
            if not files:
                return None
            with Image.open(files[0]) as im:
                return len(files), im.size
        if not p.is_file():
            return None
        quiet_opencv_ffmpeg()
        cap = cv2.VideoCapture(str(p))
        try:
            if not cap.isOpened():
                return None
            frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            size = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        finally:
            cap.release()
    except (OSError, ValueError):
        return None
    return (max(frames, 1), size) if min(size) > 0 else None


def quiet_opencv_ffmpeg() -> None:
    """Keep the messages of OpenCV's own FFmpeg ("moov atom not found") off the terminal, where they would come
    before leafusd's message about the same file: FFmpeg takes its level from this variable when OpenCV first opens
    a video (-8 is quiet). With the ``leafusd.ffmpeg`` logger at DEBUG (``--debug``) OpenCV keeps its default, which
    prints FFmpeg's errors on stderr (a level set here would print them on stdout); a value the user set is kept."""
    if not FFMPEG_LOG.isEnabledFor(logging.DEBUG):
        os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


def _read_with_opencv(path: Path, buffer: np.ndarray | None, rgb: bool, threads: int,
                      needs: ClipNeeds = frames_memory) -> Clip | None:
    quiet_opencv_ffmpeg()
    params = [cv2.CAP_PROP_N_THREADS, threads] if threads > 0 else []
    cap = cv2.VideoCapture(str(path), cv2.CAP_ANY, params)
    if not cap.isOpened():
        return None
    fps = cap.get(cv2.CAP_PROP_FPS) or None
    declared = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    try:  # from the header, before a frame is decoded: the frames it claims, or one when it claims none
        refuse_oversized_clip(path, max(declared, 1), (w, h), needs)
    except InputError:
        cap.release()
        raise
    # Decode straight into one array, converting in place; reusing the caller's array spares the page faults
    # of fresh memory, which cost more than the decoding of a small frame.
    if buffer is not None and buffer.shape[1:] == (h, w, 3) and buffer.dtype == np.uint8:
        frames = buffer
    else:
        frames = np.empty((max(declared, 1), h, w, 3), np.uint8)
    spare = np.empty((h, w, 3), np.uint8)
    n = 0
    while True:
        ok, bgr = cap.read(frames[n] if n < len(frames) else spare)
        if not ok:
            break
        if bgr.shape != (h, w, 3):
            cap.release()
            raise InputError(f"{path}: frame {n} is {bgr.shape[1]}x{bgr.shape[0]}, not {w}x{h}")
        if n == len(frames):  # the header under-counted: twice the frames, or as many as the limit lets
            grown = max(n + 1, min(2 * n, _most_frames((w, h), needs)))
            try:
                refuse_oversized_clip(path, grown, (w, h), needs)
            except InputError:
                cap.release()
                raise
            frames = np.concatenate([frames, np.empty((grown - n, h, w, 3), np.uint8)])
            frames[n] = bgr
        if rgb:
            cv2.cvtColor(frames[n], cv2.COLOR_BGR2RGB, dst=frames[n])
        n += 1
    cap.release()
    return Clip(path.name, frames[:n], fps, declared if declared > 0 else None, "rgb" if rgb else "bgr")


def _read_with_imageio(path: Path, needs: ClipNeeds = frames_memory) -> Clip | None:
    """A clip that OpenCV cannot decode, read frame by frame through imageio, checked against ``needs`` as it
    grows (its header may declare nothing): at the 1st, 2nd, 4th, ... frame, for twice the frames held, as they
    are held once in the list and once stacked. None when imageio cannot read it or it is a single image."""
    frames: list[np.ndarray] = []
    try:
        import imageio.v3 as iio

        fps = iio.immeta(path).get("fps")
        for k, frame in enumerate(iio.imiter(path)):
            frame = np.asarray(frame)
            if frame.ndim != 3 or frame.shape[-1] not in (3, 4):
                return None
            if k & (k - 1) == 0:  # k is 0 or a power of two
                refuse_oversized_clip(path, 2 * max(k, 1), (frame.shape[1], frame.shape[0]), needs)
            if frames and frame.shape != frames[0].shape:
                return None
            frames.append(frame[..., :3].astype(np.uint8, copy=False))
    except InputError:
        raise
    except Exception:
        return None
    if len(frames) < 2:  # a single image is not a clip
        return None
    return Clip(path.name, np.stack(frames), fps, None)


def read_clip(
    path: str | os.PathLike, *, buffer: np.ndarray | None = None, rgb: bool = True, threads: int = 0,
    needs: ClipNeeds = frames_memory,
) -> Clip:
    """Decode a video file or a folder of numbered frames.

    ``rgb=False`` lets OpenCV's frames stay BGR (``Clip.order`` says which), for a consumer that does not care
    about channel order and would rather skip a pass over every frame. ``threads`` caps the decoder's threads
    (0: the decoder's choice).

    ``buffer`` ((n, h, w, 3) uint8), when given and of the frame size, receives the frames (the returned
    ``frames`` is then a view of it); it is outgrown into a new array if the clip is longer.

    ``needs(frames, size)`` is what the caller holds in all while it uses a clip of that many frames of that size
    (width, height), its decoded frames included (:func:`frames_memory`, the default: the frames alone). A clip
    whose needs would pass the memory limit is refused with the figure, from the header's size and frame count
    before a frame is decoded (and again if the header under-counted, or from a frame folder's first frame), as
    are frames over ``MAX_SIDE`` px a side.

    Raises
    ------
    InputError
        The path is missing, or neither OpenCV nor imageio can decode it.
    """
    p = check_input(path, want="file or folder")
    if not p.exists():
        raise InputError(f"{p}: no such file or folder")
    if p.is_dir():
        return _read_frame_folder(p, needs)
    if p.stat().st_size == 0:
        raise InputError(f"{p}: the file is empty")
    clip = _read_with_opencv(p, buffer, rgb, threads, needs)
    if clip is None or len(clip.frames) == 0:
        clip2 = _read_with_imageio(p, needs)
        if clip2 is not None and len(clip2.frames):
            return clip2
    if clip is None:
        raise InputError(f"{p}: not a readable video (neither OpenCV nor imageio can decode it; "
                         "it is not a video, or it is cut short before its index)")
    return clip


#: The slowest frame rate a video is written at: ffmpeg takes the rate as a fraction whose denominator is at most
#: 10**6, so a slower one would come out as 0 fps.
MIN_FPS = 1e-6


def check_fps(fps: float, where: str | os.PathLike) -> float:
    """``fps`` as a float, refused (naming ``where``) unless it is a frame rate a video can carry: finite and at
    least ``MIN_FPS``."""
    fps = float(fps)
    if not (math.isfinite(fps) and fps >= MIN_FPS):
        raise InputError(f"{where}: a video needs a frame rate of at least {MIN_FPS:g} fps, not {fps:g}")
    return fps


#: What ffmpeg holds while libx264 encodes (preset medium, one thread: the 40-frame look-ahead, the B- and
#: reference frames, the raw frames queued at its input): this many bytes a pixel over ``H264_BASE_BYTES``. Peak
#: RSS measured on frames of noise (the most it holds; smooth frames take a fifth less) at 640x360, 1280x720,
#: 1920x1080 and 3840x2160: at most 93, 246, 479 and 1857 MiB, each under this estimate (107, 260, 515, 1891);
#: `bench/memory_estimates.py` measures it again.
H264_BYTES_PER_PIXEL = 232
H264_BASE_BYTES = 56 * 2**20
#: OpenCV's FFV1 and MJPG writers, in this process: a frame in BGR and the encoder's own planes and slices.
OPENCV_BYTES_PER_PIXEL = 12


def encoder_memory(size: tuple[int, int], codec: str) -> int:
    """Bytes that encoding frames of ``size`` (width, height) with ``codec`` holds, whatever the frame count."""
    if codec not in CODECS:
        raise InputError(f"codec must be one of {', '.join(CODECS)}; got {codec!r}", parameter="codec")
    pixels = int(size[0]) * int(size[1])
    if CODECS[codec][0] is None:
        return H264_BASE_BYTES + H264_BYTES_PER_PIXEL * pixels
    return OPENCV_BYTES_PER_PIXEL * pixels


class VideoWriter:
    """Frames, one at a time as they are drawn, to a video file: each ``write(frame)`` takes (h, w, 3) uint8 RGB
    of the writer's ``size`` (width, height) and passes it on to the encoder; nothing is kept.

    Use it as a context manager. The file appears at ``path`` only when the block ends without an error: it is
    written to a hidden temporary file beside it (locked while it is written, see
    :func:`~leafusd.files.atomic.atomic_path`), which is renamed into place. On an error, on Ctrl-C, or when
    leafusd is killed, the encoder is stopped and no finished or growing file is left (a killed run's temporary
    file is removed by the next run that writes ``path``, :func:`~leafusd.files.atomic.remove_stale`).

    H.264 is encoded by ffmpeg (imageio-ffmpeg's binary) in a child process that dies with this one; its own
    messages are logged to the ``leafusd.ffmpeg`` logger at DEBUG (``--debug`` shows them), and when it fails the
    error names ``path`` and gives the last line of what it said. FFV1 and MJPG go through OpenCV, in this process.

    ``crf`` (H.264 only) trades size for quality; the default (``H264_CRF``, with x264's grain tuning) keeps
    camera-like sensor grain for the extractor. ``preset`` (H.264 only) is x264's speed preset.
    """

    def __init__(self, path: str | os.PathLike, size: tuple[int, int], fps: float, *, codec: str = "h264",
                 crf: int | None = None, preset: str = "medium"):
        if codec not in CODECS:
            raise InputError(f"codec must be one of {', '.join(CODECS)}; got {codec!r}", parameter="codec")
        self.path, self.codec = Path(path), codec
        self.size = (int(size[0]), int(size[1]))
        self.fps = check_fps(fps, self.path)
        if codec == "h264" and (self.size[0] % 2 or self.size[1] % 2):
            raise InputError(f"{self.path}: H.264 needs an even width and height, not {self.size[0]}x{self.size[1]}")
        self.crf, self.preset = crf, preset
        self.frames = 0
        self._scope = None
        self._encoder: _FFmpeg | _OpenCV | None = None

    def __enter__(self) -> VideoWriter:
        suffix = CODECS[self.codec][1]
        remove_stale([self.path], suffix=suffix)  # what a killed run left: nobody holds it
        self._scope = atomic_path(self.path, suffix=suffix, hold=True)
        tmp = self._scope.__enter__()
        try:
            if CODECS[self.codec][0] is None:
                self._encoder = _FFmpeg(tmp, self.path, self.size, self.fps, _h264_options(self.crf, self.preset))
            else:
                self._encoder = _OpenCV(tmp, self.path, self.size, self.fps, self.codec)
        except BaseException:
            self._scope.__exit__(*sys.exc_info())
            raise
        return self

    def write(self, frame: np.ndarray) -> None:
        """Encode one frame: (h, w, 3) uint8 RGB of the writer's size."""
        if self._encoder is None:
            raise RuntimeError("VideoWriter.write outside its with-block")
        if frame.shape != (self.size[1], self.size[0], 3) or frame.dtype != np.uint8:
            raise ValueError(f"a frame of {self.size[0]}x{self.size[1]} RGB uint8 was expected, not {frame.shape} "
                             f"{frame.dtype}")
        self._encoder.write(np.ascontiguousarray(frame))
        self.frames += 1

    def __exit__(self, kind, error, trace) -> bool:
        encoder, self._encoder = self._encoder, None
        try:
            if error is None:
                encoder.finish()  # may raise: then the temporary file goes, as for any other error
            else:
                encoder.stop()
        except BaseException:
            self._scope.__exit__(*sys.exc_info())
            raise
        return bool(self._scope.__exit__(kind, error, trace))


def _h264_options(crf: int | None, preset: str) -> list[str]:
    grain = ["-tune", "grain"] if crf is None else []
    return ["-crf", str(H264_CRF if crf is None else crf)] + grain + ["-preset", preset, "-threads", "1"]


class _FFmpeg:
    """libx264 through ffmpeg: raw RGB frames on its stdin; what it prints goes to an unnamed file, read back when
    it ends."""

    def __init__(self, tmp: Path, target: Path, size: tuple[int, int], fps: float, options: list[str]):
        try:
            import imageio_ffmpeg
        except ImportError:
            raise InputError("h264 needs imageio-ffmpeg: pip install imageio-ffmpeg") from None
        self.target = target
        try:
            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except RuntimeError as e:  # neither its own binary nor one on the PATH runs
            raise InputError(f"{target}: no ffmpeg to encode H.264 with ({e})") from None
        # the command imageio-ffmpeg's write_frames built (the same bytes come out), with ffmpeg's messages kept
        # for the log and for the error instead of printed; -v warning when the log shows them
        level = "warning" if FFMPEG_LOG.isEnabledFor(logging.DEBUG) else "error"
        self.command = [exe, "-y", "-f", "rawvideo", "-vcodec", "rawvideo",
                        "-s", f"{size[0]}x{size[1]}", "-pix_fmt", "rgb24", "-r", str(Fraction(fps).limit_denominator()),
                        "-i", "-", "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-v", level, *options, str(tmp)]
        self.log = tempfile.TemporaryFile()
        self.said: list[str] = []
        try:
            # restore_signals=False: ffmpeg keeps Python's SIGXFSZ ignored, so a file-size limit is an error it
            # reports ("File too large"), not a silent death
            self.process = subprocess.Popen(self.command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                            stderr=self.log, preexec_fn=children.preexec(), restore_signals=False)
        except OSError as e:
            self.log.close()
            raise InputError(f"{target}: cannot start ffmpeg ({e.strerror or e})") from None

    def write(self, frame: np.ndarray) -> None:
        try:
            self.process.stdin.write(memoryview(frame).cast("B"))
        except OSError:  # a broken pipe: ffmpeg has stopped, and what it said is the error
            raise self.failure(self._end() or 1) from None

    def finish(self) -> None:
        code = self._end()
        if code != 0:
            raise self.failure(code)

    def stop(self) -> None:
        self.process.kill()
        self._end()

    def _end(self) -> int:
        """Close ffmpeg's input, wait for it and log what it said (once); its exit code."""
        try:
            self.process.stdin.close()
        except OSError:
            pass
        code = self.process.wait()
        if not self.log.closed:
            self.log.seek(0)
            self.said = [line.strip() for line in self.log.read().decode("utf-8", "replace").splitlines()
                         if line.strip()]
            self.log.close()
            for line in self.said:
                FFMPEG_LOG.debug("%s: %s", self.target, line)
        return code

    def failure(self, code: int) -> InputError:
        # the last thing ffmpeg said, without the "[out#0/mp4 @ 0x55e5...]" of the part that said it
        last = re.sub(r"^(\[[^\]]* @ 0x[0-9a-f]+\]\s*)+", "", self.said[-1]) if self.said else ""
        if "No space left on device" in last:
            return no_space(self.target)  # naming the mount, as every writer's full device does
        how = f"was killed ({signal.Signals(-code).name})" if code < 0 else "failed"
        return InputError(f"{self.target}: the encoder (ffmpeg) {how} while writing it" + (f": {last}" if last else ""))


class _OpenCV:
    def __init__(self, tmp: Path, target: Path, size: tuple[int, int], fps: float, codec: str):
        quiet_opencv_ffmpeg()
        self.writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*CODECS[codec][0]), float(fps), size)
        if not self.writer.isOpened():
            raise InputError(f"{target}: OpenCV cannot write {codec} video here")
        if codec == "mjpg":
            self.writer.set(cv2.VIDEOWRITER_PROP_QUALITY, 95)

    def write(self, frame: np.ndarray) -> None:
        self.writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))

    def finish(self) -> None:
        self.writer.release()

    stop = finish


def write_video(path: str | os.PathLike, frames: np.ndarray | Iterable[np.ndarray], fps: float, *,
                codec: str = "h264", crf: int | None = None, preset: str = "medium") -> int:
    """Encode ``frames`` (an array (t, h, w, 3) or any iterable of (h, w, 3), uint8 RGB) to ``path``, atomically,
    taking each frame as it comes (see :class:`VideoWriter`, which also says what ``crf`` and ``preset`` do).
    Returns the frames written.

    The encoder starts once the first frame is there, so a process pool that draws the frames is already running
    and does not inherit it.
    """
    if codec not in CODECS:
        raise InputError(f"codec must be one of {', '.join(CODECS)}; got {codec!r}", parameter="codec")
    frames = iter(frames)
    first = next(frames, None)
    if first is None:
        raise InputError(f"{path}: no frames to write")
    with VideoWriter(path, (first.shape[1], first.shape[0]), fps, codec=codec, crf=crf, preset=preset) as out:
        out.write(first)
        del first
        for frame in frames:
            out.write(frame)
    return out.frames
