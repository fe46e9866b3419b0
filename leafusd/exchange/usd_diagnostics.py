"""USD's own diagnostics, kept out of the user's terminal.

USD prints its warnings and status lines to stderr as it composes and writes stages ("Warning: in _ReportErrors
at line 3326 of stage.cpp -- Could not load sublayer ..."). leafusd says what matters in its own messages, so the
USD entry points run under :func:`quiet`: the lines go to the ``leafusd.usd`` logger at debug level, which the
CLI shows with ``--debug``. USD's errors still raise; :func:`problem` turns one into a short reason.
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Callable
from typing import ParamSpec, TypeVar

from pxr import Tf

from ..errors import InputError
from ..files.atomic import no_space

log = logging.getLogger("leafusd.usd")

P = ParamSpec("P")
R = TypeVar("R")


def quiet(func: Callable[P, R]) -> Callable[P, R]:
    """Run ``func`` with USD's warnings and status lines logged at debug level instead of printed."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with Tf.DiagnosticTrap() as trap:
            try:
                return func(*args, **kwargs)
            finally:
                for diagnostic in [*trap.GetWarnings(), *trap.GetStatuses()]:
                    log.debug("%s", diagnostic.commentary.strip())
                trap.Clear()  # a trap re-posts what it holds when it closes

    return wrapper


def problem(error: Tf.ErrorException) -> str:
    """The reason USD gives for ``error``, without its source locations and its "Failed to open layer" echo."""
    reasons = list(dict.fromkeys(e.commentary.strip() for e in error.args if hasattr(e, "commentary")))
    causes = [r for r in reasons if not r.startswith("Failed to open layer")] or reasons
    text = "; ".join(" ".join(r.split()) for r in causes) or " ".join(str(error).split())
    return text if len(text) <= 300 else text[:297] + "..."


def write_failed(path: str | os.PathLike, error: Tf.ErrorException) -> InputError:
    """USD's error while writing ``path`` as an InputError naming ``path``: a full device is said so."""
    if any("No space left on device" in getattr(e, "commentary", "") for e in error.args):
        return no_space(path)
    return InputError(f"{path}: USD could not write it ({problem(error)})")
