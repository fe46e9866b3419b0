"""Shared fixtures. Test footage uses seed 1234; the accuracy benchmark uses another seed."""

from __future__ import annotations

import io
import json
import logging
import os
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

import pytest

from leafusd import synth

TEST_SEED = 1234
ROOT = Path(__file__).resolve().parent.parent
BLENDER_VENV = ROOT / ".venv-blender"


@pytest.fixture(scope="session")
def footage(tmp_path_factory) -> Path:
    """Three synthesized leaf clips (lossless) with truth.json and capture.json."""
    out = tmp_path_factory.mktemp("footage")
    synth.synthesize(out, clips=3, seed=TEST_SEED)
    return out


@pytest.fixture(scope="session")
def extracted(footage, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("features") / "features.json"
    r = run_cli("extract", str(footage), "-o", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="session")
def small_export(tmp_path_factory) -> Path:
    """A small export of the autumn street sample (3 leaves, 0.3 s) as .glb and .gltf (+ .bin, textures/), made
    with the package's own exporter: valid files to start from."""
    from leafusd import export
    from leafusd.exchange import scenefile
    from leafusd.files import jsonio

    out = tmp_path_factory.mktemp("small_export") / "export"
    patterns = jsonio.read(ROOT / "samples" / "patterns" / "maple.json", "leafusd.patterns")
    cfg = scenefile.load_scene(ROOT / "samples" / "scenes" / "autumn_street.toml", leaves=3, duration=0.3)
    export.export(patterns, cfg, out, formats=["glb", "gltf"], instancing="xform")
    return out


def run_cli(*args: str, process: bool = False) -> subprocess.CompletedProcess:
    """Run ``leafusd ARGS`` and return its exit code, stdout and stderr.

    By default in this process, through :func:`leafusd.cli.main` (what the entry point runs): a fresh interpreter
    costs 1-3 s of imports a call. Its file descriptors 1 and 2 are redirected too, so what a library or a child
    process (ffmpeg, node) prints there is in the result, as from a process. ``process=True`` runs the real entry
    point in its own interpreter, for tests about the process itself: the exit code that reaches the shell,
    tracebacks, signals, what gets imported.
    """
    if process:
        return subprocess.run([sys.executable, "-m", "leafusd.cli", *args], capture_output=True, text=True)
    from leafusd import cli

    log = logging.getLogger("leafusd")  # main() gives it a handler on the sys.stderr of the moment
    log_state = (log.handlers[:], log.level, log.propagate)
    log.handlers.clear()  # as in a fresh process: not a handler on the stream of an earlier main()
    environ = dict(os.environ)  # main() sets the libraries' log levels there
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        sys.stdout.flush()
        sys.stderr.flush()
        streams, fds = (sys.stdout, sys.stderr), (os.dup(1), os.dup(2))
        os.dup2(out.fileno(), 1)
        os.dup2(err.fileno(), 2)
        # unbuffered text on the same files: Python's and the libraries' writes stay in order
        sys.stdout, sys.stderr = (io.TextIOWrapper(io.FileIO(os.dup(fd), "w"), encoding="utf-8", write_through=True)
                                  for fd in (1, 2))
        try:
            try:
                code = cli.main(list(args))
            except SystemExit as e:  # argparse: usage errors, --help, --version
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
                if isinstance(e.code, str):
                    print(e.code, file=sys.stderr)
            except Exception:  # --debug lets a bug through: the interpreter would print it and exit 1
                traceback.print_exc()
                code = 1
        finally:
            for stream in (sys.stdout, sys.stderr):
                stream.close()
            sys.stdout, sys.stderr = streams
            for fd, saved in zip((1, 2), fds, strict=True):
                os.dup2(saved, fd)
                os.close(saved)
            log.handlers[:] = log_state[0]
            log.setLevel(log_state[1])
            log.propagate = log_state[2]
            os.environ.clear()
            os.environ.update(environ)
        texts = []
        for f in (out, err):
            f.seek(0)
            texts.append(f.read().decode("utf-8", errors="replace"))
    return subprocess.CompletedProcess(["leafusd", *args], code, *texts)


@pytest.fixture(scope="session")
def blender() -> Path:
    """The Blender venv's python, created on first use (tests/interop/setup_blender.sh, about 30 s)."""
    r = subprocess.run(["bash", str(ROOT / "tests" / "interop" / "setup_blender.sh"), str(BLENDER_VENV)],
                       capture_output=True, text=True)
    assert r.returncode == 0, f"could not set up Blender: {r.stdout}{r.stderr}"
    return BLENDER_VENV / "bin" / "python"


@pytest.fixture(scope="session")
def tinygltf(tmp_path_factory) -> Path:
    """tests/interop/tinygltf_sample.cpp, built against Debian's libtinygltf-dev."""
    exe = tmp_path_factory.mktemp("tinygltf") / "tinygltf_sample"
    flags = subprocess.run(["pkg-config", "--cflags", "--libs", "tinygltf"], capture_output=True, text=True)
    assert flags.returncode == 0, "libtinygltf-dev is missing: run `make test` (apt-get install libtinygltf-dev)"
    source = ROOT / "tests" / "interop" / "tinygltf_sample.cpp"
    r = subprocess.run(["g++", "-std=c++17", "-O2", "-o", str(exe), str(source), *flags.stdout.split()],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return exe


def sample_tinygltf(exe: Path, path: Path, times) -> dict:
    r = subprocess.run([str(exe), str(path), *(repr(float(t)) for t in times)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)
