"""Image files: sprites and plates. Arrays are RGB(A), uint8, (h, w, c), normalised here once."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from .jsonio import atomic_write_bytes


def _to_rgba(im: np.ndarray | None, where: str) -> np.ndarray:
    """An OpenCV-decoded image (BGR, BGRA, grey; 8 or 16 bit) as (h, w, 4) uint8 RGBA."""
    if im is None or im.ndim not in (2, 3):
        raise InputError(f"{where}: not an image (OpenCV cannot decode it)")
    if im.dtype == np.uint16:
        im = (im // 257).astype(np.uint8)
    if im.ndim == 2:
        im = cv2.cvtColor(im, cv2.COLOR_GRAY2BGRA)
    elif im.shape[2] == 3:
        im = cv2.cvtColor(im, cv2.COLOR_BGR2BGRA)
    return cv2.cvtColor(im, cv2.COLOR_BGRA2RGBA)


def read_rgba(path: str | os.PathLike) -> np.ndarray:
    """Read an image as (h, w, 4) uint8 RGBA (opaque alpha when the file has none).

    Raises
    ------
    InputError
        The file is missing or is not an image OpenCV can decode.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such image file")
    return _to_rgba(cv2.imread(str(p), cv2.IMREAD_UNCHANGED), str(p))


def decode_rgba(data: bytes, where: str) -> np.ndarray:
    """Decode image bytes (PNG, JPEG, ...) as (h, w, 4) uint8 RGBA; ``where`` names them in an error."""
    if not data:
        raise InputError(f"{where}: no image data")
    return _to_rgba(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED), where)


def read_rgb(path: str | os.PathLike) -> np.ndarray:
    """Read an image as (h, w, 3) uint8 RGB."""
    return read_rgba(path)[..., :3].copy()


def write_png(path: str | os.PathLike, image: np.ndarray, *, compression: int = 1) -> None:
    """Write (h, w, 3|4) uint8 RGB(A) as PNG, atomically. ``compression`` 0-9: 1 is fast (rendered frames), 9 is
    smallest (textures that ship in assets)."""
    p = Path(path)
    code = cv2.COLOR_RGBA2BGRA if image.shape[-1] == 4 else cv2.COLOR_RGB2BGR
    ok, data = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image), code),
                            [cv2.IMWRITE_PNG_COMPRESSION, compression])
    if not ok:
        raise InputError(f"{p}: could not encode PNG")
    atomic_write_bytes(p, data.tobytes())
