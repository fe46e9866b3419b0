"""Running a leafusd command as a user does, in a fresh process, and seeing where its time went.

:func:`run` starts ``python -c DRIVER`` with the checkout first on the path. The driver wraps the functions it is
told to time (``"module:function"``; every call adds its wall time to that name), then runs ``leafusd.cli.run``,
what the ``leafusd`` command runs, with the command's arguments. The parent takes the process's wall time from
start to exit and its peak resident memory (``os.wait4``'s rusage of that child alone). Wrapping costs a few
microseconds a call; the functions timed here are called a few times a command.
"""

from __future__ import annotations

import compileall
import json
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: What counts as validation: the schema checks of every leafusd JSON document read or written, of the scene
#: TOML and of other tools' formats (schema.validate holds the NaN check's fast path too).
VALIDATION = ("leafusd.files.schema:validate", "leafusd.files.schema:check_schema",
              "leafusd.exchange.scenefile:validate_scene")

DRIVER = textwrap.dedent(
    """
    import functools, importlib, json, os, sys, time
    spent = {}
    def wrap(target):
        module, name = target.split(":")
        mod = importlib.import_module(module)
        f = getattr(mod, name)
        @functools.wraps(f)
        def timed(*a, **k):
            t = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent[target] = spent.get(target, 0.0) + time.perf_counter() - t
        setattr(mod, name, timed)
    targets = json.loads(sys.argv[1])
    for target in targets:
        wrap(target)
    from leafusd import cli
    try:
        cli.run(sys.argv[2:])  # what the leafusd command runs; it exits
    finally:
        with open(os.environ["LEAFUSD_BENCH_SPENT"], "w") as f:
            json.dump(spent, f)
    """
)


@dataclass
class Run:
    wall: float  # s, process start to exit
    cpu: float  # s of CPU (user and system) the process used: what being descheduled on a busy machine leaves out
    peak_mb: float  # peak resident memory of the process, MB
    spent: dict[str, float] = field(default_factory=dict)  # s in each timed function
    returncode: int = 0
    stderr: str = ""

    def share(self, targets=VALIDATION) -> float:
        """Fraction of the wall time spent in ``targets``."""
        return sum(self.spent.get(t, 0.0) for t in targets) / self.wall


def byte_compile() -> None:
    """leafusd's modules byte-compiled (``__pycache__``), as a user's install has them: pip compiles a package it
    installs, and Python caches what it imports. This machine's environment sets ``PYTHONDONTWRITEBYTECODE``, and
    the checkout is installed in place (``pip install -e``), so every process would compile leafusd's sources
    again: about 45 ms of ``leafusd learn``. Once a session, before the first run."""
    global _compiled
    if not _compiled:
        compileall.compile_dir(str(ROOT / "leafusd"), quiet=1)
        _compiled = True


_compiled = False


def run(args: list[str], *, timed: tuple[str, ...] = VALIDATION, cwd: Path = ROOT) -> Run:
    """``leafusd ARGS`` in a fresh process (see the module docstring), leafusd byte-compiled first
    (:func:`byte_compile`). Raises RuntimeError if it fails."""
    byte_compile()
    with tempfile.NamedTemporaryFile(suffix=".json") as spent_file:
        env = dict(os.environ, PYTHONPATH=str(ROOT), LEAFUSD_BENCH_SPENT=spent_file.name)
        t0 = time.perf_counter()
        with open(os.devnull, "wb") as out, tempfile.TemporaryFile() as err:
            p = subprocess.Popen([sys.executable, "-c", DRIVER, json.dumps(list(timed)), *args], cwd=cwd, env=env,
                                 stdout=out, stderr=err)
            _, status, usage = os.wait4(p.pid, 0)
            wall = time.perf_counter() - t0
            p.returncode = os.waitstatus_to_exitcode(status)  # reaped here, so Popen must not wait again
            err.seek(0)
            stderr = err.read().decode(errors="replace")
        text = Path(spent_file.name).read_text()
    if p.returncode != 0:
        raise RuntimeError(f"leafusd {' '.join(args)} exited {p.returncode}: {stderr}")
    return Run(wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, json.loads(text) if text else {},
               p.returncode, stderr)


def median_run(args: list[str], repeats: int, **kw) -> tuple[Run, list[Run]]:
    """``repeats`` runs; the one of median wall time, and all of them."""
    runs = [run(args, **kw) for _ in range(repeats)]
    return sorted(runs, key=lambda r: r.wall)[len(runs) // 2], runs


def seconds(runs: list[Run]) -> str:
    return ", ".join(f"{r.wall:.2f}" for r in runs)


def median(values) -> float:
    return statistics.median(values)


def median_seconds(fn, repeats: int = 5) -> float:
    """Median wall seconds of ``repeats`` calls of ``fn``, in this process."""
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t)
    return statistics.median(runs)
