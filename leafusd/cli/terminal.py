"""What the commands show on the terminal besides their errors: progress bars, summaries, and the libraries'
own log lines kept quiet."""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def progress_bar(label: str, enabled: bool) -> Iterator[Callable[[int, int], None] | None]:
    """A rich progress bar on stderr when it is a terminal and not --quiet; otherwise nothing."""
    if not enabled or not sys.stderr.isatty():
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    with Progress("[bold]" + label, BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  transient=True) as bar:
        task = bar.add_task(label, total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield update


def say(args: argparse.Namespace, text: str) -> None:
    if not args.quiet:
        print(text)


def report(args: argparse.Namespace, summary: dict, text: str) -> None:
    """A command's summary: as JSON with --json, else as a sentence (unless --quiet)."""
    if getattr(args, "json", False):
        print(json.dumps(summary, indent=2))
    else:
        say(args, text)


#: What keeps OpenCV quiet (its own log, and the FFmpeg it decodes with), read when it is first loaded.
QUIET_OPENCV = {"OPENCV_LOG_LEVEL": "SILENT", "OPENCV_FFMPEG_LOGLEVEL": "-8"}


def quiet_libraries(*, debug: bool) -> None:
    """Keep the libraries' own log lines (USD's warnings, OpenCV's and ffmpeg's complaints) off the terminal unless
    ``--debug``: leafusd's message says what went wrong. With ``--debug`` they are shown, and leafusd's debug log
    (the ``leafusd.*`` loggers, where USD's diagnostics and the encoder's messages go) too."""
    log = logging.getLogger("leafusd")
    if not log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
        log.addHandler(handler)
    log.setLevel(logging.DEBUG if debug else logging.WARNING)
    log.propagate = False
    for name, quiet in QUIET_OPENCV.items():
        if not debug:
            os.environ.setdefault(name, quiet)
        elif os.environ.get(name) == quiet:  # a quiet level inherited from a run without --debug
            del os.environ[name]
    if "cv2" in sys.modules:  # already loaded
        cv2 = sys.modules["cv2"]
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_INFO if debug else cv2.utils.logging.LOG_LEVEL_SILENT)
