"""What kind of thing a path names, checked before any input is opened: reading a FIFO waits for a writer that
never comes, a device never ends, and a socket cannot be read as a file at all. Every reader asks
:func:`check_input` (or :func:`special_kind`) first, so these are refused by name in every command, with or
without ``--allow-outside``, and also when a file names them (a USD sublayer, a frame in a folder, a manifest).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from ..errors import InputError

_KINDS = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"))


def special_kind(path: str | os.PathLike) -> str | None:
    """"a FIFO", "a socket", "a character device" or "a block device" when ``path`` (symlinks followed) is one;
    None for a regular file, a folder, or a path that names nothing (``stat`` never opens, so it never waits)."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    return next((name for test, name in _KINDS if test(mode)), None)


def check_input(path: str | os.PathLike, *, want: str = "file", named_by: str | os.PathLike | None = None,
                what: str | None = None) -> Path:
    """``path``, refused (InputError) when it is a FIFO, socket or device: "<path>: is a FIFO, not a file"; and
    when it is a folder where a file is wanted, or a file where a folder is ("is a folder, not a file"), so that
    neither is reported as missing. A path that names nothing is the caller's to report ("no such ...").

    ``want`` says what was expected ("file", "folder", "file or folder"); ``named_by`` and ``what`` name the file
    that refers to ``path`` and what for (a sublayer, a frame), for the message."""
    kind = special_kind(path)
    if kind is None and want in ("file", "folder") and os.path.exists(path):
        folder = os.path.isdir(path)
        kind = "a folder" if folder and want == "file" else "a file" if not folder and want == "folder" else None
    if kind is not None:
        where = f"{named_by}: {what} {path}" if named_by is not None else f"{path}"
        raise InputError(f"{where}: is {kind}, not a {want}")
    return Path(path)
