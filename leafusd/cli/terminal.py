"""What the commands show on the terminal besides their errors: progress bars, summaries, and the libraries'
own log lines kept quiet."""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

#: Work shorter than this shows no progress: a line on a pipe is noise for a command that is done at once.
QUIET_SECONDS = 1.0
#: On a pipe or a file, a progress line at most this often.
LINE_SECONDS = 5.0
#: How many spaces the JSON of ``--json`` is indented by, every command alike.
JSON_INDENT = 2
#: What a terminal would act on rather than show, in a file name or any text a message quotes: the C0 and C1
#: controls but newline and tab (ESC starts the sequences that retitle a window or rewrite the screen), DEL, the
#: bidirectional overrides that reorder a line as it is shown, and lone surrogates (a file name's bytes that are no
#: UTF-8, as Python decodes them).
UNPRINTABLE = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069"
                         "\ud800-\udfff]")


def _escaped(match: re.Match) -> str:
    code = ord(match.group())
    if 0xDC80 <= code <= 0xDCFF:  # a byte of a name that is no UTF-8 (surrogateescape): the byte
        return f"\\x{code - 0xDC00:02x}"
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def printable(text: str) -> str:
    """``text`` with what a terminal would act on written out as escapes (:data:`UNPRINTABLE`): a file named
    ``a\x1b]0;owned\x07.json`` is shown as those characters, and retitles no window."""
    return UNPRINTABLE.sub(_escaped, text)


def show(text: str, *, stream=None, flush: bool = False) -> None:
    """Print a message, a warning or a summary line: the one way the commands put text on the terminal, so that
    every one goes through :func:`printable` (``stream``: stdout by default)."""
    print(printable(text), file=sys.stdout if stream is None else stream, flush=flush)


class ProgressLines:
    """Progress as plain lines on a stream that is no terminal (a pipe, a file, a CI log): ``leafusd synth: 3/70``,
    the first once the work has run :data:`QUIET_SECONDS`, then at most every :data:`LINE_SECONDS`, and the last
    when the work is done (when any line was printed)."""

    def __init__(self, label: str, stream, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.label, self.stream, self.clock = label, stream, clock
        self.started = clock()
        self.last: float | None = None

    def __call__(self, done: int, total: int) -> None:
        now = self.clock()
        finished = total and done >= total
        due = (now - self.started >= QUIET_SECONDS if self.last is None else now - self.last >= LINE_SECONDS)
        if due or (finished and self.last is not None):
            print(f"leafusd {self.label}: {done}/{total}", file=self.stream, flush=True)
            self.last = now


@contextmanager
def progress_bar(label: str, enabled: bool) -> Iterator[Callable[[int, int], None] | None]:
    """Progress on stderr unless --quiet: a rich progress bar when stderr is a terminal (whatever stdout is), and
    otherwise a line now and then (:class:`ProgressLines`) for work longer than a second."""
    if not enabled:
        yield None
        return
    if not sys.stderr.isatty():
        yield ProgressLines(label, sys.stderr)
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    # rich's default console is stdout's: on a pipe it would draw nothing, and on a terminal it mixes with the JSON
    with Progress("[bold]" + label, BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(label, total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield update


def say(args: argparse.Namespace, text: str) -> None:
    if not args.quiet:
        show(text)


def announce_compile(args: argparse.Namespace) -> None:
    """On stderr, unless --quiet: that training will first compile the SOM kernel (numba's cache is cold, as on the
    first run after an install), which is some 20 s of silence otherwise."""
    from .. import som

    if not args.quiet and som.kernel_needs_compile():
        print(f"leafusd {args.command}: compiling the SOM kernel once, ~20 s (numba keeps it for the next runs)",
              file=sys.stderr, flush=True)


def warn(args: argparse.Namespace, text: str) -> None:
    """A warning on stderr (also with --quiet and --json), kept for the ``warnings`` of --json's document."""
    show(f"leafusd {args.command}: warning: {text}", stream=sys.stderr)
    args.warnings = [*getattr(args, "warnings", []), text]


def json_document(args: argparse.Namespace, *, summary: dict, inputs: Iterable = (), outputs: Iterable = ()) -> dict:
    """What --json prints, the same keys for every command: ``command``; ``inputs`` and ``outputs``, the paths it
    read and wrote; ``summary``, the command's own counts and results; ``warnings``, what it warned of on stderr."""
    return {"command": args.command, "inputs": [str(p) for p in inputs], "outputs": [str(p) for p in outputs],
            "summary": summary, "warnings": list(getattr(args, "warnings", []))}


def print_json(args: argparse.Namespace, *, summary: dict, inputs: Iterable = (), outputs: Iterable = ()) -> None:
    print(json.dumps(json_document(args, summary=summary, inputs=inputs, outputs=outputs), indent=JSON_INDENT))


def report(args: argparse.Namespace, text: str, *, summary: dict, inputs: Iterable = (),
           outputs: Iterable = ()) -> None:
    """A command's summary: as JSON with --json (:func:`json_document`), else as a sentence (unless --quiet)."""
    if getattr(args, "json", False):
        print_json(args, summary=summary, inputs=inputs, outputs=outputs)
    else:
        say(args, text)


class PrintableFormatter(logging.Formatter):
    """The debug log's lines through :func:`printable`, as every other message: USD's and the encoders' messages
    quote file names too."""

    def format(self, record: logging.LogRecord) -> str:
        return printable(super().format(record))


#: What keeps OpenCV quiet (its own log, and the FFmpeg it decodes with), read when it is first loaded.
QUIET_OPENCV = {"OPENCV_LOG_LEVEL": "SILENT", "OPENCV_FFMPEG_LOGLEVEL": "-8"}


def quiet_libraries(*, debug: bool) -> None:
    """Keep the libraries' own log lines (USD's warnings, OpenCV's and ffmpeg's complaints, Python warnings such as
    numpy's RuntimeWarning, libpng's lines through :func:`leafusd.files.image.decoder_lines_to_log`) off the
    terminal unless ``--debug``: leafusd's message says what went wrong. With ``--debug`` they are shown, and
    leafusd's debug log (the ``leafusd.*`` loggers, where USD's diagnostics and the encoder's messages go) too."""
    log = logging.getLogger("leafusd")
    if not log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(PrintableFormatter("%(name)s: %(message)s"))
        log.addHandler(handler)
    log.setLevel(logging.DEBUG if debug else logging.WARNING)
    log.propagate = False
    # the libraries' Python warnings (numpy's RuntimeWarning on a degenerate input, ...) are for the debug log:
    # leafusd's own message or result says what matters, on success and failure alike
    logging.captureWarnings(True)
    said = logging.getLogger("py.warnings")
    said.handlers = log.handlers[:]
    said.setLevel(logging.DEBUG if debug else logging.CRITICAL + 1)
    said.propagate = False
    for name, quiet in QUIET_OPENCV.items():
        if not debug:
            os.environ.setdefault(name, quiet)
        elif os.environ.get(name) == quiet:  # a quiet level inherited from a run without --debug
            del os.environ[name]
    if "cv2" in sys.modules:  # already loaded
        cv2 = sys.modules["cv2"]
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_INFO if debug else cv2.utils.logging.LOG_LEVEL_SILENT)
