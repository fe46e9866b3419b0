"""Video and frame-folder I/O. Frames are normalised here, once: RGB, uint8, (t, h, w, 3).

Reading tries OpenCV first and falls back to imageio (its ffmpeg plugin) for what OpenCV cannot open.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..choices import CODECS
from ..errors import InputError
from .jsonio import atomic_path

VIDEO_SUFFIXES = {".avi", ".mp4", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg", ".wmv", ".flv"}
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp"}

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
        p = Path(item)
        if not p.exists():
            if missing is None:
                raise InputError(f"{p}: no such file or folder")
            missing.append(p)
            continue
        if p.is_file():
            out.append(p)
            continue
        entries = sorted(e for e in p.iterdir() if not e.name.startswith("."))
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


def _read_frame_folder(folder: Path) -> Clip:
    files = [e for e in folder.iterdir() if e.suffix.lower() in IMAGE_SUFFIXES and not e.name.startswith(".")]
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
        im = cv2.imread(str(f), cv2.IMREAD_COLOR)
        if im is None:
            raise InputError(f"{f}: not a readable image")
        frames.append(cv2.cvtColor(im, cv2.COLOR_BGR2RGB))
    if frames and any(fr.shape != frames[0].shape for fr in frames):
        raise InputError(f"{folder}: frames differ in size")
    arr = np.stack(frames) if frames else np.zeros((0, 1, 1, 3), np.uint8)
    return Clip(folder.name, arr, None, len(frames))


def _read_with_opencv(path: Path, buffer: np.ndarray | None, rgb: bool, threads: int) -> Clip | None:
    params = [cv2.CAP_PROP_N_THREADS, threads] if threads > 0 else []
    cap = cv2.VideoCapture(str(path), cv2.CAP_ANY, params)
    if not cap.isOpened():
        return None
    fps = cap.get(cv2.CAP_PROP_FPS) or None
    declared = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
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
        if n == len(frames):  # the header under-counted
            frames = np.concatenate([frames, np.empty_like(frames)])
            frames[n] = bgr
        if rgb:
            cv2.cvtColor(frames[n], cv2.COLOR_BGR2RGB, dst=frames[n])
        n += 1
    cap.release()
    return Clip(path.name, frames[:n], fps, declared if declared > 0 else None, "rgb" if rgb else "bgr")


def _read_with_imageio(path: Path) -> Clip | None:
    try:
        import imageio.v3 as iio

        arr = iio.imread(path)
        meta = iio.immeta(path)
    except Exception:
        return None
    arr = np.asarray(arr)
    if arr.ndim == 3:  # a single image is not a clip
        return None
    if arr.ndim != 4:
        return None
    if arr.shape[-1] == 4:
        arr = arr[..., :3]
    return Clip(path.name, np.ascontiguousarray(arr.astype(np.uint8)), meta.get("fps"), None)


def read_clip(
    path: str | os.PathLike, *, buffer: np.ndarray | None = None, rgb: bool = True, threads: int = 0
) -> Clip:
    """Decode a video file or a folder of numbered frames.

    ``rgb=False`` lets OpenCV's frames stay BGR (``Clip.order`` says which), for a consumer that does not care
    about channel order and would rather skip a pass over every frame. ``threads`` caps the decoder's threads
    (0: the decoder's choice).

    ``buffer`` ((n, h, w, 3) uint8), when given and of the frame size, receives the frames (the returned
    ``frames`` is then a view of it); it is outgrown into a new array if the clip is longer.

    Raises
    ------
    InputError
        The path is missing, or neither OpenCV nor imageio can decode it.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file or folder")
    if p.is_dir():
        return _read_frame_folder(p)
    if p.stat().st_size == 0:
        raise InputError(f"{p}: the file is empty")
    clip = _read_with_opencv(p, buffer, rgb, threads)
    if clip is None or len(clip.frames) == 0:
        clip2 = _read_with_imageio(p)
        if clip2 is not None and len(clip2.frames):
            return clip2
    if clip is None:
        raise InputError(f"{p}: not a readable video (neither OpenCV nor imageio can decode it; "
                         "it is not a video, or it is cut short before its index)")
    return clip


def write_video(path: str | os.PathLike, frames: np.ndarray, fps: float, *, codec: str = "h264",
                crf: int | None = None, preset: str = "medium") -> None:
    """Encode ``frames`` ((t, h, w, 3) uint8 RGB) to ``path`` atomically (temporary file, then rename).

    ``crf`` (H.264 only) trades size for quality; the default keeps camera-like sensor grain for the extractor.
    ``preset`` (H.264 only) is x264's speed preset.
    """
    if codec not in CODECS:
        raise InputError(f"codec must be one of {', '.join(CODECS)}; got {codec!r}")
    fourcc, suffix = CODECS[codec]
    t, h, w, _ = frames.shape
    with atomic_path(path, suffix=suffix) as tmp:
        if fourcc is None:
            _write_h264(str(tmp), frames, fps, crf=crf, preset=preset)
            return
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*fourcc), float(fps), (w, h))
        if not writer.isOpened():
            raise InputError(f"{path}: OpenCV cannot write {codec} video here")
        if codec == "mjpg":
            writer.set(cv2.VIDEOWRITER_PROP_QUALITY, 95)
        for fr in frames:
            writer.write(cv2.cvtColor(fr, cv2.COLOR_RGB2BGR))
        writer.release()


def _write_h264(path: str, frames: np.ndarray, fps: float, *, crf: int | None = None,
                preset: str = "medium") -> None:
    try:
        import imageio_ffmpeg
    except ImportError:
        raise InputError("h264 needs imageio-ffmpeg: pip install imageio-ffmpeg") from None
    t, h, w, _ = frames.shape
    writer = imageio_ffmpeg.write_frames(
        path, (w, h), fps=float(fps), codec="libx264", pix_fmt_out="yuv420p", macro_block_size=1,
        output_params=["-crf", str(H264_CRF if crf is None else crf)] + (["-tune", "grain"] if crf is None else [])
        + ["-preset", preset, "-threads", "1"],
        ffmpeg_log_level="error",
    )
    writer.send(None)
    for fr in frames:
        writer.send(np.ascontiguousarray(fr))
    writer.close()
