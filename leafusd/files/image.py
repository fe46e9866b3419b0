"""Image files: sprites and plates. Arrays are RGB(A), uint8, (h, w, c), normalised here once."""

from __future__ import annotations

import io
import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from .atomic import atomic_write_bytes
from .kind import check_input
from .stderr import held_stderr

log = logging.getLogger("leafusd.image")


@contextmanager
def decoder_lines_to_log(where: str) -> Iterator[None]:
    """What the C decoders print on the process's stderr meanwhile (libpng's ``libpng warning: iCCP: ...``),
    sent to the debug log (``--debug`` shows it) instead of the terminal: leafusd's own message says what matters.
    """
    with held_stderr() as held:
        yield
    for line in held.text.splitlines():
        log.debug("%s: %s", where, line)


def imread(path: str | os.PathLike, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray | None:
    """``cv2.imread``, its decoder's lines to the debug log (:func:`decoder_lines_to_log`)."""
    with decoder_lines_to_log(str(path)):
        return cv2.imread(str(path), flags)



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


#: The largest image side leafusd decodes (px): an 8192 x 8192 RGBA texture is 256 MiB, and no card needs more.
MAX_SIDE = 8192


def _check_size(source, where: str) -> None:
    """Refuse an image whose header claims a side over MAX_SIDE, before any pixel is decoded."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(source) as im:
            w, h = im.size
    except Image.DecompressionBombError as e:  # Pillow's own limit, far over ours: the header said
        raise InputError(f"{where}: the image is too large ({e}); leafusd reads images up to {MAX_SIDE} px a "
                         "side") from None
    except (UnidentifiedImageError, OSError, ValueError):
        return  # not a format Pillow reads; OpenCV decides below
    if max(w, h) > MAX_SIDE:
        raise InputError(f"{where}: the image is {w}x{h} px; leafusd reads images up to {MAX_SIDE} px a side "
                         "(scale it down: no card needs more)")


def check_image_size(path: str | os.PathLike) -> None:
    """Refuse (InputError naming ``path``) an image file whose header claims a side over ``MAX_SIDE`` px, before
    a decoder allocates for it (OpenCV's own limit is an assertion, not a message)."""
    _check_size(path, str(path))


def read_rgba(path: str | os.PathLike) -> np.ndarray:
    """Read an image as (h, w, 4) uint8 RGBA (opaque alpha when the file has none).

    Raises
    ------
    InputError
        The file is missing, is not an image OpenCV can decode, or is over ``MAX_SIDE`` px a side.
    """
    p = check_input(path)
    if not p.is_file():
        raise InputError(f"{p}: no such image file")
    _check_size(p, str(p))
    return _to_rgba(imread(p), str(p))


def decode_rgba(data: bytes, where: str) -> np.ndarray:
    """Decode image bytes (PNG, JPEG, ...) as (h, w, 4) uint8 RGBA; ``where`` names them in an error."""
    if not data:
        raise InputError(f"{where}: no image data")
    _check_size(io.BytesIO(data), where)
    with decoder_lines_to_log(where):
        decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    return _to_rgba(decoded, where)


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
