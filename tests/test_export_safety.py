"""Exports appear whole or not at all (issue 16): built in a hidden staging folder and renamed into place, under a
lock on the output folder; a failure or a kill leaves the target as it was, and the next run cleans up."""

from __future__ import annotations

import hashlib
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from leafusd import export
from leafusd.errors import InputError
from leafusd.exchange import scenefile, usd_write
from leafusd.files import jsonio

from .conftest import run_cli

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "samples" / "scenes" / "autumn_street.toml"
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"
EXPECTED = sorted(["autumn_street.usda", "autumn_street.usdc", "autumn_street.usdz", "autumn_street.glb",
                   "autumn_street.gltf", "autumn_street.bin", "textures"])


def digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def small(leaves: int = 6, duration: float = 0.5):
    return jsonio.read(PATTERNS, "leafusd.patterns"), scenefile.load_scene(SCENE, leaves=leaves, duration=duration)


def boom(*args, **kwargs):
    raise InputError("the disk is on fire")


def test_a_failed_export_leaves_an_empty_target_empty(tmp_path, monkeypatch):
    monkeypatch.setattr(usd_write, "_camera", boom)  # fails in the second format, after textures and the .usda
    patterns, cfg = small()
    with pytest.raises(InputError, match="on fire"):
        export.export(patterns, cfg, tmp_path / "out", formats=["glb", "usda", "usdc"])
    assert list((tmp_path / "out").iterdir()) == []  # no textures/, no .glb, no staging folder


def test_a_failed_forced_export_leaves_the_old_set_as_it_was(tmp_path, monkeypatch):
    patterns, cfg = small()
    export.export(patterns, cfg, tmp_path / "out", formats=["glb", "usda"])
    before = digest(tmp_path / "out")
    monkeypatch.setattr(usd_write, "_camera", boom)
    cfg.seed = 99  # a different set, which must not get mixed in
    with pytest.raises(InputError, match="on fire"):
        export.export(patterns, cfg, tmp_path / "out", formats=["glb", "usda"], force=True)
    assert digest(tmp_path / "out") == before
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(".")]


def test_force_never_writes_through_a_symlink_out_of_the_folder(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep.txt").write_text("mine")
    out = tmp_path / "out"
    out.mkdir()
    (out / "textures").symlink_to(outside, target_is_directory=True)
    patterns, cfg = small()
    export.export(patterns, cfg, out, formats=["glb"], force=True)
    assert sorted(p.name for p in outside.iterdir()) == ["keep.txt"]
    assert (out / "textures").is_dir() and not (out / "textures").is_symlink()


def command(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "leafusd.cli", "export", str(PATTERNS), "-o", str(out), "--scene", str(SCENE),
            "--leaves", "400", "--duration", "10", "--quiet", *extra]


def start(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(command(out, *extra), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_second_export_into_the_same_folder_refuses_while_the_first_runs(tmp_path):
    out = tmp_path / "out"
    first = start(out)
    try:
        deadline = time.monotonic() + 30
        while not any(p.name.startswith(".leafusd-export-") for p in out.glob(".*")):  # the first holds the lock
            assert first.poll() is None and time.monotonic() < deadline, first.stderr.read() if first.stderr else ""
            time.sleep(0.05)
        r = run_cli("export", str(PATTERNS), "-o", str(out), "--leaves", "20", "--duration", "0.5", "--force")
        assert r.returncode == 2 and "another leafusd export is writing into this folder" in r.stderr
    finally:
        assert first.wait(timeout=300) == 0, first.stderr.read()
    assert sorted(p.name for p in out.iterdir()) == EXPECTED  # one set, the first's


@pytest.mark.parametrize("after", [0.5, 2.0, 4.0])
def test_a_killed_export_leaves_no_partial_set_and_a_rerun_cleans_up(tmp_path, after):
    out = tmp_path / "out"
    run = start(out)
    time.sleep(after)
    run.send_signal(signal.SIGKILL)
    run.wait()
    visible = sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) if out.exists() else []
    assert visible in ([], EXPECTED)  # nothing, or (if it finished first) the whole set
    r = subprocess.run(command(out, "--force"), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == EXPECTED  # exactly an export: no hidden file is left
    assert not [p for p in out.rglob(".*")]
    v = run_cli("validate", str(out))
    assert "FAIL" not in v.stdout, v.stdout


@pytest.fixture
def small_device(tmp_path):
    """A 3 MB file system (tmpfs): writing more than that meets a real ENOSPC."""
    mount = tmp_path / "device"
    mount.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mount)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    yield mount
    subprocess.run(["umount", "-l", str(mount)], check=False)


def test_a_full_device_is_a_clear_error_and_leaves_the_target_as_it_was(small_device):
    out = small_device / "out"
    ok = run_cli("export", str(PATTERNS), "-o", str(out), "--leaves", "10", "--duration", "2")
    assert ok.returncode == 0, ok.stderr
    before = digest(out)
    failed_while = set()
    # more leaves fill the device at later and later files: the USD text, the crate, the .usdz packer (its scratch
    # layer and its package), the glTF buffer
    for leaves in (40, 55, 80, 200):
        r = run_cli("export", str(PATTERNS), "-o", str(out), "--leaves", str(leaves), "--duration", "4", "--force")
        assert r.returncode == 2, r.stderr
        assert "Traceback" not in r.stderr and "internal error" not in r.stderr and len(r.stderr) < 400, r.stderr
        prefix = f"leafusd export: error: no space left on {small_device} while writing {out}/leaffall."
        assert r.stderr.startswith(prefix), r.stderr
        failed_while.add(r.stderr.strip().rsplit(".", 1)[1])
        assert digest(out) == before and sorted(p.name for p in out.iterdir()) == sorted(EXPECTED_SMALL)
    assert {"usda", "usdc", "usdz", "bin"} <= failed_while, failed_while


EXPECTED_SMALL = ["leaffall.usda", "leaffall.usdc", "leaffall.usdz", "leaffall.glb", "leaffall.gltf", "leaffall.bin",
                  "textures"]
