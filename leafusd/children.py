"""Child processes that end with leafusd.

A ``kill -9`` of leafusd runs no clean-up of its own, so what it started has to end by itself: an encoder left
running would finish a hidden temporary file nobody renames, and a pool worker would go on writing clips. On
Linux each child asks the kernel, before it runs anything, to send it SIGKILL when its parent dies
(``prctl(PR_SET_PDEATHSIG)``); a child whose parent died before it could ask exits at once.

The kernel counts the *thread* that started the child as its parent: a child started from a thread that ends
before it is killed then. leafusd starts its encoders and pools from the thread that uses them.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Callable

PR_SET_PDEATHSIG = 1
# loaded here, in the parent: a child between fork and exec should call into libc, not load it
_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


def die_with_parent(parent: int) -> None:
    """In a child process: be killed (SIGKILL) when the process ``parent`` (the pid that started it) dies, and
    exit now if it already has. Elsewhere than on Linux it only checks that the parent is still there."""
    if _LIBC is not None and _LIBC.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != parent:  # the parent died between the fork and the prctl: nobody will stop this child
        os._exit(1)


def preexec(*, own_group: bool = True) -> Callable[[], None]:
    """A ``preexec_fn`` for :class:`subprocess.Popen` that makes the program die with this process (the thread
    that starts it). ``own_group`` puts it in a process group of its own, so that Ctrl-C at the terminal reaches
    leafusd alone, which then stops the program itself (an encoder interrupted on its own would finish the file
    as if it were complete)."""
    parent = os.getpid()

    def run() -> None:
        die_with_parent(parent)
        if own_group:
            os.setpgrp()

    return run
