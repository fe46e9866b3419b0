"""How much memory one job may take, and the estimate that refuses a job over it before any work starts.

A command whose options can ask for more than a machine holds (a 16384x9216 render, a GIF of a million frames, a
synth of many jobs at a large size) adds up what it will hold, from the sizes it was given, as a list of
:class:`Need`, and :func:`refuse_over_limit` refuses it with the figure and the option that would bring it down
(:func:`advice_to_fit` finds that option), before anything is allocated, drawn or started.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .errors import InputError

#: The most memory one job may take, bytes: what it allocates itself, its worker processes and the encoders it
#: starts, not the interpreter and its libraries. The issue that set it asks for "about 2 GB": above the real uses
#: (the demo's 960x540 render takes about 0.2 GB, a 1920x1080 MP4 0.6 GB, a 3840x2160 one on one process just
#: under 2 GB, most of it x264's look-ahead), and low enough that a mistyped option is refused with its figure on a
#: 4 GB machine instead of swapping it to a halt. Scenes, learning and the files the readers take use it too.
MEMORY_LIMIT = 2 * 2**30


@dataclass(frozen=True)
class Need:
    """One thing a job will hold at once: ``what`` it is (for the message), its ``bytes``, and the option of the
    job that it grows with (``"size"``, ``"jobs"``, ``"frames"``; None when no option changes it)."""

    what: str
    bytes: int
    grows_with: str | None = None


def gb(n: float) -> str:
    """Bytes as the messages give them: GB of 2**30 bytes, one decimal."""
    return f"{n / 2**30:.1f} GB"


def total(needs: Sequence[Need]) -> int:
    return int(sum(n.bytes for n in needs))


#: What a remedy gives: the advice that ends the message, and the parameter it names (None when no option helps).
Advice = tuple[str, str | None]


def refuse_over_limit(needs: Sequence[Need], *, what: str,
                      remedy: Advice | Callable[[Sequence[Need]], Advice]) -> int:
    """The total of ``needs`` in bytes, or an InputError when it is over ``MEMORY_LIMIT``.

    Parameters
    ----------
    needs : what the job will hold at its peak (one Need for a job whose need is one figure)
    what : the job, as the message names it (e.g. ``"x.mp4 at 16384x9216"``)
    remedy : the advice that ends the message and the parameter it names (e.g. ``("use a smaller size=WxH (at
        most 3840x2160 fits)", "size")``), or a function of ``needs`` that gives them, called only when the job is
        refused (:func:`advice_to_fit` makes one)

    Raises
    ------
    InputError
        "WHAT would take about 3.3 GB (frames being drawn 3.1 GB, ...), more than the 2 GB leafusd allows;
        REMEDY", with ``parameter`` set to the one the remedy names; the parts in brackets are the needs of 0.05 GB
        or more, when there are several.
    """
    need = total(needs)
    if need <= MEMORY_LIMIT:
        return need
    shown = sorted((n for n in needs if n.bytes >= 0.05 * 2**30), key=lambda n: -n.bytes) if len(needs) > 1 else []
    parts = ", ".join(f"{n.what} {gb(n.bytes)}" for n in shown)
    advice, parameter = remedy(needs) if callable(remedy) else remedy
    raise InputError(f"{what} would take about {gb(need)}{f' ({parts})' if parts else ''}, more than the "
                     f"{MEMORY_LIMIT / 2**30:g} GB leafusd allows; {advice}", parameter=parameter)


def advice_to_fit(needs: Callable[[int, int, tuple[int, int]], Sequence[Need]], *, jobs: int,
                  size: tuple[int, int], frames: int = 0, min_side: int = 2,
                  otherwise: Advice) -> Callable[[Sequence[Need]], Advice]:
    """The remedy :func:`refuse_over_limit` gives a job of ``jobs`` processes, ``frames`` frames (0: a job
    without a frame count) and frames of ``size`` (width, height), when ``needs(jobs, frames, size)`` is what it
    holds: fewer jobs when that is enough; else fewer frames, when they hold at least as much as the size does;
    else a smaller size of the same aspect (even sides, a height of ``min_side`` at least), at the jobs given;
    else ``otherwise``. Each names the most of its option that fits.
    """
    width, height = size

    def at(h: int) -> tuple[int, int]:  # an even size of this aspect, h px high at most
        h = max(2, h // 2 * 2)
        return max(2, round(h * width / height / 2) * 2), h

    def remedy(got: Sequence[Need]) -> Advice:
        if jobs > 1 and (j := largest(lambda j: fits(needs(j, frames, size)), 1, jobs - 1)):
            return f"use fewer jobs=N (at most {j})", "jobs"
        by = {g: sum(n.bytes for n in got if n.grows_with == g) for g in ("frames", "size")}
        if frames and by["frames"] >= by["size"] and (c := largest(lambda c: fits(needs(jobs, c, size)), 1,
                                                                   frames - 1)):
            return f"render fewer frames=A:B (at most {c} at {width}x{height})", "frames"
        if h := largest(lambda h: fits(needs(jobs, frames, at(h))), min_side, height - 1):
            return "use a smaller size=WxH (at most about {}x{} at this aspect)".format(*at(h)), "size"
        return otherwise

    return remedy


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
