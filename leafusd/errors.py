"""Errors that the CLI turns into a message and an exit code, never a traceback (unless --debug)."""

from __future__ import annotations

import math


class LeafusdError(Exception):
    """Base class. ``exit_code`` is what the CLI returns.

    ``parameter`` names the keyword argument at fault, as the message spells it; the CLI shows its option there
    instead (``min_area must be ...`` is ``--min-area must be ...`` on the command line), so the core's messages
    speak of its own parameters and only the CLI knows option names.
    """

    exit_code = 2

    def __init__(self, message: str = "", *, parameter: str | None = None):
        super().__init__(message)
        self.parameter = parameter


class InputError(LeafusdError):
    """Bad usage or bad input: a missing file, a file that is not what it claims, a bad option."""

    exit_code = 2


class ValidationFailed(LeafusdError):
    """An artefact was read correctly but failed a check."""

    exit_code = 1


def check_positive(name: str, value: float | None) -> float | None:
    """Return ``value`` if it is None or a finite number above zero, else raise naming ``name``."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise InputError(f"{name} must be a finite number above 0; got {value}", parameter=name)
    return value


def check_choice(name: str, value: str, choices: dict | list | tuple) -> str:
    """Return ``value`` if it is one of ``choices``, else raise with the valid choices listed."""
    if value not in choices:
        valid = ", ".join(sorted(choices))
        raise InputError(f"{name} must be one of {valid}; got {value!r}", parameter=name)
    return value
