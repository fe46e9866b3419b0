"""Errors that the CLI turns into a message and an exit code, never a traceback (unless --debug)."""

from __future__ import annotations

import math
import numbers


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


def check_range(name: str, value: float | None, low: float, high: float, *, above: bool = False,
                unit: str = "") -> float | None:
    """Return ``value`` if it is None or a finite number from ``low`` to ``high`` (above ``low``, not at it, with
    ``above``), else raise naming ``name`` and the range: ``fps must be above 0 and at most 100,000; got 1e+308``."""
    if value is not None and not (math.isfinite(value) and (value > low if above else value >= low)
                                  and value <= high):
        span = f"above {low:,g} and at most {high:,g}" if above else f"from {low:,g} to {high:,g}"
        raise InputError(f"{name} must be {span}{unit}; got {value:g}", parameter=name)
    return value


def check_seed(seed: int, name: str = "seed") -> int:
    """Return ``seed`` if it is a non-negative integer (numpy's seeds are), else raise naming ``name``: every
    command that draws (synth, learn, demo, export) checks it here, where it enters."""
    if not isinstance(seed, numbers.Integral) or isinstance(seed, bool) or seed < 0:
        raise InputError(f"{name} must be a non-negative integer; got {seed!r}", parameter=name)
    return int(seed)
