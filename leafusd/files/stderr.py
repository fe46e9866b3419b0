"""What C and C++ libraries print on the process's stderr (libpng's warnings, USD's packager), held back while
they run: one redirection at a time, into an unnamed temporary file."""

from __future__ import annotations

import os
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

#: One redirection of the process's stderr at a time (a second one inside it would restore the first's file).
_REDIRECT = threading.Lock()
#: The file the lines go to meanwhile (its descriptor), one a process: a forked worker makes its own.
_SINK: dict[int, int] = {}
#: The most of what was printed that is kept, per redirection.
HELD_BYTES = 65536


@dataclass
class Held:
    """What was printed on stderr while it was held (the first ``HELD_BYTES``), once the redirection ended."""

    text: str = ""


def _sink() -> int:
    fd = _SINK.get(os.getpid())
    if fd is None:
        with tempfile.TemporaryFile() as f:  # a bare descriptor outlives the file object: no unclosed file at exit
            fd = _SINK[os.getpid()] = os.dup(f.fileno())
    return fd


@contextmanager
def held_stderr() -> Iterator[Held]:
    """Redirect the process's stderr (descriptor 2) meanwhile; the :class:`Held` it gives has the text after.

    Without a stderr to redirect, nothing is held and the text stays empty.
    """
    held = Held()
    with _REDIRECT:
        try:
            saved = os.dup(2)
        except OSError:  # no stderr to redirect
            yield held
            return
        sink = _sink()
        sys.stderr.flush()
        os.ftruncate(sink, 0)
        os.lseek(sink, 0, os.SEEK_SET)
        os.dup2(sink, 2)
        try:
            yield held
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            os.lseek(sink, 0, os.SEEK_SET)
            held.text = os.read(sink, HELD_BYTES).decode("utf-8", "replace")
