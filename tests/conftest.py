"""Shared fixtures. Test footage uses seed 1234; the accuracy benchmark uses another seed."""

from __future__ import annotations

import json
import subprocess
import sys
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


def run_cli(*args: str) -> subprocess.CompletedProcess:
    """Run the installed CLI as a user would (a separate process, so exit codes are real)."""
    return subprocess.run([sys.executable, "-m", "leafusd.cli", *args], capture_output=True, text=True)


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
