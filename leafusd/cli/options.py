"""The argparse types (text into the typed values the core takes) and the builders of the options that several
commands share. A type parses; the core checks the ranges of what it is given (its messages name the parameter,
which the CLI shows as the option), so a type refuses only text that is not a value at all, and a size or a frame
run that could not be one."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..errors import InputError
from ..files import publish
from ..text import plural
from .parser import AddsArguments
from .terminal import show

#: ``--jobs``'s default is every CPU the process may use, at most this many: past it, a command's workers mostly
#: wait on each other and hold memory.
MAX_DEFAULT_JOBS = 8
#: ``--seed``'s default, every command alike.
DEFAULT_SEED = 0


def default_jobs() -> int:
    """Every CPU this process may use (its affinity, where the OS tells it), at most :data:`MAX_DEFAULT_JOBS`."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows: no affinity to read
        usable = os.cpu_count() or 1
    return max(1, min(usable, MAX_DEFAULT_JOBS))


class DeprecatedAlias(argparse.Action):
    """An option's old spelling, kept for one release: it sets the new option's dest and warns on stderr (and in
    --json's ``warnings``). Hidden from ``--help``; ``replacement`` is the new spelling."""

    def __init__(self, option_strings, dest, *, replacement: str, **kwargs) -> None:
        super().__init__(option_strings, dest, help=argparse.SUPPRESS, **kwargs)
        self.replacement = replacement

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        text = (f"{option_string} is deprecated and goes in the next release; it is {self.replacement} now (the "
                f"same value)")
        show(f"{parser.prog}: warning: {text}", stream=sys.stderr)
        namespace.warnings = [*getattr(namespace, "warnings", []), text]
        namespace.spelled = {**getattr(namespace, "spelled", {}), self.dest: option_string}  # for the errors
        setattr(namespace, self.dest, values)


def add_deprecated(p: AddsArguments, old: str, new: argparse.Action, **kwargs) -> None:
    """``old`` as a deprecated spelling of the option ``new`` (same dest and type)."""
    p.add_argument(old, dest=new.dest, type=new.type, metavar=new.metavar, action=DeprecatedAlias,
                   replacement=new.option_strings[-1], default=argparse.SUPPRESS, **kwargs)
    new.help = f"{new.help}; {old}, its old spelling, still works this release, with a warning"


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
def path_type(text: str) -> str:
    """A file or folder as typed. An empty one is refused: the OS takes ``''`` for the current folder, so
    ``-o ''`` would write there and ``validate ''`` read it."""
    if not text:
        raise argparse.ArgumentTypeError("an empty path names no file or folder")
    return text


def add_output(p: AddsArguments, helptext: str, *, required: bool = True) -> None:
    p.add_argument("-o", "--output", type=path_type, required=required, help=helptext)


def add_jobs(p: AddsArguments, helptext: str) -> None:
    """``--jobs``, every command alike: by default :func:`default_jobs`."""
    p.add_argument("--jobs", type=int, default=default_jobs(),
                   help=f"{helptext} (default: every CPU this process may use, at most {MAX_DEFAULT_JOBS})")


def add_seed(p: AddsArguments, helptext: str = "random seed", *, override: str | None = None) -> None:
    """``--seed``: an integer (the core refuses a negative one: numpy's seeds are not), by default
    :data:`DEFAULT_SEED`; or, with ``override``, a value that replaces ``override``'s seed (default: that one)."""
    if override is not None:
        p.add_argument("--seed", type=int, default=None, help=f"random seed (default: the {override}'s)")
    else:
        p.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"{helptext} (default {DEFAULT_SEED})")


def add_force(p: AddsArguments, what: str | None = None) -> None:
    """``--force``, every writer alike: a file is always replaced, whole and at once; a folder that already holds
    ``what`` is refused without it (a writer of one file takes it too, so that every writer takes the same
    options)."""
    p.add_argument("--force", action="store_true",
                   help=f"replace {what} already in an output folder (a file is always replaced whole)" if what
                   else "taken by every writer; this one writes a file, which is always replaced whole")


def output_file(path: str, example: str, option: str = "-o") -> str:
    """An output that is a file: refused when it names a folder (``-o dir/`` would write a file named ``dir``);
    ``example`` is a file name to suggest in it."""
    if path.endswith(("/", os.sep)) or Path(path).is_dir():
        raise InputError(f"{option} {path}: is a folder; {option} names the file to write (e.g. "
                         f"{Path(path) / example})")
    return path


def refuse_filled(folder: str | os.PathLike, pattern: str, what: str, *, force: bool, option: str = "-o") -> None:
    """The overwrite rule (:func:`leafusd.files.publish.refuse_filled`) for an output folder that a command writes
    file by file: one that holds ``pattern`` files (an earlier run's, each a ``what``) is refused without
    ``--force``; with it, those files are removed, so that none is left beside the new ones."""
    old = publish.held(folder, [pattern])
    publish.refuse_filled(folder, old, force=force, what=plural(len(old), what), option=option)
    for name in old:
        (Path(folder) / name).unlink()


def add_allow_outside(p: AddsArguments) -> None:
    p.add_argument("--allow-outside", action="store_true",
                   help="let the file name files outside its folder (USD sublayers, references, textures; glTF "
                        "buffers and images); by default they are refused")


def add_scene(p: AddsArguments, helptext: str) -> None:
    """``--scene``: a scene TOML. The commands that take one take it as ``--scene`` or as their INPUT alike
    (:func:`scene_or_input`)."""
    p.add_argument("--scene", metavar="TOML", type=path_type, help=helptext)


def scene_or_input(args: argparse.Namespace) -> None:
    """A scene TOML given as INPUT becomes ``--scene``: ``export scene.toml`` is ``export --scene scene.toml``, as
    ``plot scene.toml`` is ``plot --scene scene.toml``."""
    if args.input and str(args.input).lower().endswith(".toml"):
        if args.scene:
            raise InputError(f"two scenes: {args.input} and --scene {args.scene}; give one")
        args.scene, args.input = args.input, None


def add_json(p: AddsArguments, helptext: str = "print the summary as JSON") -> None:
    p.add_argument("--json", action="store_true", help=helptext)
