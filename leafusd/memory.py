"""How much memory one job may take, and the estimate that refuses a job over it before any work starts.

A command whose options can ask for more than a machine holds (a 16384x9216 render, a GIF of a million frames, a
synth of many jobs at a large size) adds up what it will hold, from the sizes it was given, as a list of
:class:`Need`, and :func:`check` refuses it with the figure and the option that would bring it down, before
anything is allocated, drawn or started.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .errors import InputError

#: The most memory one job may take, bytes: what it allocates itself, its worker processes and the encoders it
#: starts, not the interpreter and its libraries. The issue that set it asks for "about 2 GB": above the real uses
#: (the demo's 960x540 render takes about 0.2 GB, a 1920x1080 MP4 0.6 GB, a 3840x2160 one on one process just
#: under 2 GB, most of it x264's look-ahead), and low enough that a mistyped option is refused with its figure on a
#: 4 GB machine instead of swapping it to a halt. Scenes, learning and the files the readers take
#: use it too (:func:`check_memory`).
MEMORY_LIMIT = 2 * 2**30


@dataclass(frozen=True)
class Need:
    """One thing a job will hold at once: ``what`` it is (for the message), its ``bytes``, and the option of the
    job that it grows with (``"size"``, ``"jobs"``, ``"frames"``; None when no option changes it)."""

    what: str
    bytes: int
    grows_with: str | None = None


def check_memory(need: float, what: str, *, reduce: str, parameter: str | None = None) -> None:
    """Refuse ``need`` bytes over :data:`MEMORY_LIMIT`: "``what`` would take about X GB, more than the 2 GB
    leafusd allows; ``reduce``" (for a job whose need is one figure, not a list of :class:`Need`)."""
    if need > MEMORY_LIMIT:
        raise InputError(f"{what} would take about {need / 2**30:.1f} GB, more than the {MEMORY_LIMIT / 2**30:g} GB "
                         f"leafusd allows; {reduce}", parameter=parameter)


def gb(n: float) -> str:
    """Bytes as the messages give them: GB of 2**30 bytes, one decimal."""
    return f"{n / 2**30:.1f} GB"


def total(needs: Sequence[Need]) -> int:
    return int(sum(n.bytes for n in needs))


def check(needs: Sequence[Need], *, what: str, remedy: Callable[[Sequence[Need]], tuple[str, str | None]]) -> int:
    """The total of ``needs`` in bytes, or an InputError when it is over ``MEMORY_LIMIT``.

    Parameters
    ----------
    needs : what the job will hold at its peak
    what : the job, as the message names it (e.g. ``"x.mp4 at 16384x9216"``)
    remedy : called only when the job is refused: ``remedy(needs) -> (text, parameter)``, the advice that ends
        the message (e.g. ``"use a smaller size=WxH (at most 3840x2160 fits)"``) and the parameter it names.

    Raises
    ------
    InputError
        "WHAT would take about 3.3 GB (frames being drawn 3.1 GB, ...), more than the 2 GB leafusd allows;
        REMEDY", with ``parameter`` set to the one the remedy names.
    """
    need = total(needs)
    if need <= MEMORY_LIMIT:
        return need
    shown = sorted((n for n in needs if n.bytes >= 0.05 * 2**30), key=lambda n: -n.bytes)
    parts = ", ".join(f"{n.what} {gb(n.bytes)}" for n in shown)
    advice, parameter = remedy(needs)
    raise InputError(f"{what} would take about {gb(need)}{f' ({parts})' if parts else ''}, more than the "
                     f"{MEMORY_LIMIT / 2**30:g} GB leafusd allows; {advice}", parameter=parameter)


def largest(fits: Callable[[int], bool], lo: int, hi: int) -> int | None:
    """The largest ``v`` in [lo, hi] for which ``fits(v)``, when ``fits`` holds up to some value and not above it
    (memory grows with each option); None when not even ``lo`` fits."""
    if hi < lo or not fits(lo):
        return None
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if fits(mid):
            lo = mid
        else:
            hi = mid - 1
    return lo


def fits(needs: Sequence[Need]) -> bool:
    return total(needs) <= MEMORY_LIMIT
