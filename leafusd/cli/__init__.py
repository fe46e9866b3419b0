"""The ``leafusd`` command: a thin layer over the Python API.

The CLI parses: every option becomes a typed value here (sizes are tuples, frame runs are slices), and the core
takes those and checks their ranges. Each command's module (``leafusd.cli.synth``, ...) adds its options next to
the handler that uses them; the options it passes to the core as they are go through
:meth:`Parser.core_options`, so that adding one is one line. Options common to commands come from one builder
each (:mod:`.options`: ``-o``, ``--jobs``, ``--seed``, ``--json``; ``--quiet`` and ``--debug`` everywhere). The
core's errors name its parameters; the CLI shows the option instead (:func:`as_option`).

Exit codes: 0 ok, 1 validation failed, 2 bad usage or bad input, 3 a bug in leafusd. Errors name the file and the
problem; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import gc
import os
import re
import sys
import traceback
from typing import NoReturn

from .. import __version__
from ..errors import LeafusdError
from . import compare, demo, export, extract, learn, plot, preview, render, samples, synth, validate
from .parser import Parser
from .terminal import quiet_libraries, show

#: The commands, in the order ``leafusd --help`` lists them; each module has ``HELP``, ``EXAMPLE``,
#: ``add_options(parser)`` and ``run(args)``.
COMMANDS = (synth, extract, compare, learn, export, render, validate, demo, preview, plot, samples)
#: The top help's examples follow the pipeline, with plot after the files it draws.
EXAMPLES = (synth, extract, compare, learn, export, plot, render, validate, demo, preview, samples)

__all__ = ["COMMANDS", "INTERNAL_ERROR", "Parser", "as_option", "build_parser", "main", "run"]


def build_parser() -> Parser:
    """The ``leafusd`` parser. Plain names and numbers only: building it loads no OpenCV, numba, USD or NumPy
    (see :mod:`leafusd.choices`)."""
    common = Parser(add_help=False)
    common.add_argument("--debug", action="store_true", help="show tracebacks")
    common.add_argument("--quiet", action="store_true", help="no progress bars, no summary")
    # the same flags after the command; without a default of their own, they keep what came before it
    after = Parser(add_help=False)
    after.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    after.add_argument("--quiet", action="store_true", default=argparse.SUPPRESS,
                       help="no progress bars, no summary")

    top = Parser(prog="leafusd", parents=[common], formatter_class=argparse.RawDescriptionHelpFormatter,
                 allow_abbrev=False,
                 description="Learn how flat objects fall from video and ship new falling motion as assets.",
                 epilog="examples:\n" + "\n".join(f"  {m.EXAMPLE}" for m in EXAMPLES))
    top.add_argument("--version", action="version", version=f"leafusd {__version__}")
    for command in COMMANDS:
        p = top.add_command(command.__name__.rpartition(".")[2], command.HELP, command.EXAMPLE, parents=[after])
        command.add_options(p)
        p.set_defaults(func=command.run)
    return top


def as_option(error: LeafusdError, parser: Parser, spelled: dict[str, str] | None = None) -> str:
    """An error's message with the parameter it names spelled as the command's option: ``min_area must be``
    becomes ``--min-area must be``, and ``pass force=True`` becomes ``pass --force``. An option's dest is the
    name of the core's parameter it sets; ``spelled`` is the option as typed, by dest, where it was typed in a
    deprecated spelling (the message names what the user wrote)."""
    text, parameter = str(error), error.parameter
    if not parameter:
        return text
    flag = spelled[parameter] if spelled and parameter in spelled else parser.flag(parameter)
    if flag is None:
        return text
    # the name leads the message, followed by a space or ": " (so a path that starts with it stays), or it is
    # spelled as a keyword argument, name=VALUE
    text = re.sub(rf"^{re.escape(parameter)}(?=:? )", flag, text)
    return re.sub(rf"\b{re.escape(parameter)}=\w+(?::\w+)?", flag, text, count=1)  # frames=A:B too


#: Exit code of a bug in leafusd (0 ok, 1 validation failed, 2 bad usage or input).
INTERNAL_ERROR = 3


def closed_pipe() -> int:
    """The reader of stdout is gone (``leafusd compare --json a b | head -1``): the command ends quietly with 0,
    as ``cat`` does under ``head``. What stdout still buffers goes nowhere, so that the interpreter's exit flush
    does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # a stdout without a descriptor (captured in-process): nothing to flush to
        pass
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    quiet_libraries(debug=args.debug)
    try:
        code = int(args.func(args))
        sys.stdout.flush()  # here, so that a reader gone (a closed pipe) is met below, not at the interpreter's exit
        return code
    except BrokenPipeError:
        return closed_pipe()
    except LeafusdError as e:
        if args.debug:
            show(traceback.format_exc().rstrip("\n"), stream=sys.stderr)  # a name in it is escaped too
        show(f"leafusd {args.command}: error: {as_option(e, args.parser, getattr(args, 'spelled', None))}",
             stream=sys.stderr)
        return e.exit_code
    except OSError as e:  # e.g. an output folder that cannot be written
        if args.debug:
            show(traceback.format_exc().rstrip("\n"), stream=sys.stderr)  # a name in it is escaped too
        where = f"{e.filename}: " if e.filename else ""
        show(f"leafusd {args.command}: error: {where}{e.strerror or e}", stream=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        if args.debug:
            raise
        show(f"leafusd {args.command}: internal error: {type(e).__name__}: {e} "
             "(this is a bug in leafusd: please report it with the command and --debug's traceback)",
             stream=sys.stderr)
        return INTERNAL_ERROR


def run(argv: list[str] | None = None) -> NoReturn:
    """The ``leafusd`` command: :func:`main`, then the exit without the interpreter's last collections.

    At exit CPython frees what the modules hold a reference cycle at a time; after a SOM kernel ran, numba's
    object graph made that 0.25-0.35 s of a 2 s ``leafusd learn`` (bench/learn_command.py). Frozen
    (:func:`gc.freeze`), those objects are left to the OS, which takes a process's memory back at once. Files and
    temporaries are closed and removed before: by the commands themselves and by :mod:`atexit`, which still runs.
    """
    code = main(argv)
    gc.freeze()
    sys.exit(code)
