"""Readers never leave their folder: the rule for every path a file names (a glTF buffer or image URI, a USD
asset path).

A relative reference must resolve, symlinks followed, to a regular file inside the folder of the file that names
it. ``data:`` URIs are the caller's (they name no file). Absolute paths, ``file:`` and other URI schemes, devices,
and anything that resolves outside are refused with an :class:`~leafusd.errors.InputError` that names the file and
the reference, before anything is opened.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from urllib.parse import unquote

from ..errors import InputError
from .kind import special_kind

_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def outside(folder: str | os.PathLike, reference: str) -> str | None:
    """Why ``reference`` (relative to ``folder``) is not a file inside ``folder``, or None when it is."""
    if not reference:
        return "it is empty"
    if _SCHEME.match(reference) and not re.match(r"^[A-Za-z]:[\\/]", reference):
        return f"it is a {reference.split(':', 1)[0]}: URI, not a relative path"
    path = unquote(reference)  # a glTF URI is percent-encoded; %2e%2e is ..
    if os.path.isabs(path) or re.match(r"^[A-Za-z]:[\\/]", path) or path.startswith("\\"):
        return "it is an absolute path"
    root = Path(folder).resolve()
    try:
        target = (root / path).resolve()
        if not target.is_relative_to(root):
            return f"it resolves outside {root}"
        if (kind := special_kind(target)) is not None:
            return f"it is {kind}, not a file"
        if target.exists() and not target.is_file():
            return "it is not a regular file"
    except (OSError, ValueError) as e:
        return _refused_name(e)
    return None


def _refused_name(error: OSError | ValueError) -> str:
    """Why a name no file can have is refused: too long (ENAMETOOLONG), a NUL byte (ValueError)."""
    return f"the OS refuses the name ({getattr(error, 'strerror', None) or error})"


def inside(folder: str | os.PathLike, reference: str, *, named_by: str | os.PathLike, what: str) -> Path:
    """The file ``reference`` names inside ``folder``; refused (InputError naming ``named_by``) when it is not one.

    ``what`` says what the reference is for the message ("buffer 0", "image 3", "the texture of /World/x").
    """
    why = outside(folder, reference)
    if why is not None:
        raise InputError(f"{named_by}: {what} {reference!r} is refused: {why} (a reader only reads files inside "
                         "the asset's own folder)")
    return (Path(folder).resolve() / unquote(reference)).resolve()


def read_inside(folder: str | os.PathLike, reference: str, *, named_by: str | os.PathLike, what: str,
                limit: int | None = None, allow_outside: bool = False) -> bytes:
    """The bytes of the file ``reference`` names inside ``folder`` (see :func:`inside`), refused when it holds more
    than ``limit`` bytes (read no further than that). ``allow_outside`` lets a relative or absolute path name a
    file anywhere; it must still be a regular file."""
    if allow_outside and not _SCHEME.match(reference):
        try:
            path = (Path(folder) / unquote(reference)).resolve()
            irregular = path.exists() and not path.is_file()
        except (OSError, ValueError) as e:
            raise InputError(f"{named_by}: {what} {reference!r} is refused: {_refused_name(e)}") from None
        if irregular:
            kind = special_kind(path)
            why = f"it is {kind}, not a file" if kind else "it is not a regular file"
            raise InputError(f"{named_by}: {what} {reference!r} is refused: {why}")
    else:
        path = inside(folder, reference, named_by=named_by, what=what)
    try:
        size = path.stat().st_size
        if limit is not None and size > limit:
            raise InputError(f"{named_by}: {what} {reference!r} holds {size} bytes, more than the {limit} it "
                             "declares")
        return path.read_bytes()
    except OSError as e:  # the file at fault is the one that names it
        raise InputError(f"{named_by}: {what} {reference!r}: cannot read {path} ({e.strerror})") from None
