"""The argparse types (text into the typed values the core takes) and the builders of the options that several
commands share. A type parses; the core checks the ranges of what it is given (its messages name the parameter,
which the CLI shows as the option), so a type refuses only text that is not a value at all, and a size or a frame
run that could not be one."""

from __future__ import annotations

import argparse

from ..errors import InputError
from .parser import AddsArguments


def roi_type(text: str) -> tuple[int, int, int, int]:
    """argparse type of --roi: ``X,Y,W,H`` in px."""
    try:
        x, y, w, h = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be X,Y,W,H in px, e.g. 40,0,400,420; got {text!r}") from None
    return x, y, w, h


MAX_SIDE = 16384


def size_type(text: str) -> tuple[int, int]:
    """argparse type of --size: ``WxH`` in px, each side 1 to MAX_SIDE (each command checks its own least)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"want WxH in px, e.g. 480x420; got {text!r}") from None
    if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE):
        raise argparse.ArgumentTypeError(f"each side must be 1 to {MAX_SIDE} px; got {text!r}")
    return w, h


def frames_type(text: str) -> slice | None:
    """argparse type of --frames: ``A:B`` (B excluded), ``A:`` (to the end) or ``N``, 0-based, as a slice; empty
    means every frame."""
    if not text.strip():
        return None
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            run = slice(int(a) if a else 0, int(b) if b else None)
        else:
            run = slice(int(text), int(text) + 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"want A:B, A: or N (0-based frame numbers), got {text!r}") from None
    if run.start < 0 or (run.stop is not None and run.stop <= run.start):
        raise argparse.ArgumentTypeError(f"want 0 <= A < B, got {text!r}")
    return run


def sigma_type(text: str) -> float | tuple[float, float]:
    """argparse type of --sigma: ``S`` or ``A:B`` (a range drawn from per network); learn checks the values."""
    try:
        parts = [float(p) for p in text.split(":")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number or A:B; got {text!r}") from None
    if len(parts) not in (1, 2):
        raise argparse.ArgumentTypeError(f"must be a number or A:B; got {text!r}")
    return parts[0] if len(parts) == 1 else (parts[0], parts[1])


def formats_type(text: str) -> list[str]:
    """argparse type of --format: a comma-separated list of the formats leafusd writes (the registry's)."""
    from .. import exchange

    chosen = [f for f in (part.strip() for part in text.split(",")) if f]
    if not chosen:
        raise argparse.ArgumentTypeError("names no format")
    try:
        return [exchange.get(f).name for f in chosen]
    except InputError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def stem_type(text: str) -> str:
    """argparse type of --name: a file name stem."""
    from ..exchange.layout import check_stem

    try:
        return check_stem(text)
    except InputError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


# ---------------------------------------------------------------------------------------------- shared options
def add_output(p: AddsArguments, helptext: str, *, required: bool = True) -> None:
    p.add_argument("-o", "--output", required=required, help=helptext)


def add_jobs(p: AddsArguments, helptext: str, *, default: int | None = 1) -> None:
    """``--jobs``; a default of None is every CPU the process may use (the core resolves it)."""
    p.add_argument("--jobs", type=int, default=default,
                   help=f"{helptext} (default {default})" if default is not None
                   else f"{helptext} (default: every CPU this process may use)")


def add_seed(p: AddsArguments, default: int | None, helptext: str = "random seed") -> None:
    """``--seed``: an integer; the core refuses a negative one (numpy's seeds are not)."""
    p.add_argument("--seed", type=int, default=default,
                   help=f"{helptext} (default {default})" if default is not None else helptext)


def add_allow_outside(p: AddsArguments) -> None:
    p.add_argument("--allow-outside", action="store_true",
                   help="let the file name files outside its folder (USD sublayers, references, textures; glTF "
                        "buffers and images); by default they are refused")


def add_json(p: AddsArguments, helptext: str = "print the summary as JSON") -> None:
    p.add_argument("--json", action="store_true", help=helptext)
