"""Exports appear whole or not at all (issues 16 and 26): built in a hidden staging folder beside the target and
swapped into place in one step (:mod:`leafusd.files.publish`), under a lock on the output folder; a failure or a
kill leaves the target as it was, and the next run cleans up. (The kill at 20 moments, the swap among them, is
``test_publish_kill.py``'s.)"""

from __future__ import annotations

import hashlib
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from leafusd import export
from leafusd.errors import InputError
from leafusd.exchange import scenefile, usd_write
from leafusd.files import jsonio, publish

from .conftest import run_cli

pytestmark = pytest.mark.slow  # exports, and killed processes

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


#: ``leafusd export ARGS`` in a process that stops before the first ``os.replace`` onto a path that PATTERN (a
#: regular expression) finds: it prints "paused DESTINATION" and waits for a line on stdin (or to be killed). Every
#: file an export writes reaches its place in the hidden staging folder, whole, by an ``os.replace``.
PAUSED_EXPORT = """
import os, re, sys
from leafusd import cli
where, replace = re.compile(sys.argv[1]), os.replace
def pause_then_replace(src, dst, *args, **kwargs):
    global where
    if where is not None and where.search(os.fspath(dst)):
        where = None
        print("paused", os.fspath(dst), flush=True)
        sys.stdin.readline()
    return replace(src, dst, *args, **kwargs)
os.replace = pause_then_replace
cli.run(sys.argv[2:])
"""
#: Where a paused export stops: a regular expression on the destination of its renames.
STAGED = rf"/[^/]*{re.escape(publish.SWAP_MARK)}[^/]+/"
PAUSES = {
    "the first texture": STAGED + r"textures/[^/.][^/]*$",  # the lock is held, the staging folder holds nothing yet
    "the .usdc": STAGED + r"[^/.][^/]*\.usdc$",  # the textures and the .usda are written, the other formats not
}


def command(out: Path, *extra: str) -> list[str]:
    """A small export of the street scene (6 leaves, 0.5 s): all six files and textures/, in a few seconds."""
    return ["export", str(PATTERNS), "-o", str(out), "--scene", str(SCENE), "--leaves", "6", "--duration", "0.5",
            "--quiet", *extra]


def start_paused(out: Path, pause: str, *extra: str) -> subprocess.Popen:
    """The export of :func:`command` in its own process, stopped before the rename that PAUSES[pause] names."""
    run = subprocess.Popen([sys.executable, "-c", PAUSED_EXPORT, PAUSES[pause], *command(out, *extra)],
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = run.stdout.readline()
    if not line.startswith("paused "):
        run.kill()
        _, err = run.communicate()
        pytest.fail(f"the export did not reach {pause} (exit {run.returncode}): {line}{err}")
    return run


def visible(out: Path) -> dict[str, str]:
    """What a user sees in ``out``: the digest of every file outside hidden names."""
    return {k: v for k, v in digest(out).items() if not any(part.startswith(".") for part in Path(k).parts)}


def test_a_second_export_into_the_same_folder_refuses_while_the_first_runs(tmp_path):
    out = tmp_path / "out"
    first = start_paused(out, "the first texture")  # it holds the lock
    try:
        r = run_cli("export", str(PATTERNS), "-o", str(out), "--leaves", "20", "--duration", "0.5", "--force")
        assert r.returncode == 2 and "another leafusd export is writing into this folder" in r.stderr
    finally:
        first.stdin.write("go on\n")
        first.stdin.flush()
        assert first.wait(timeout=300) == 0, first.stderr.read()
    assert sorted(p.name for p in out.iterdir()) == EXPECTED  # one set, the first's


@pytest.mark.parametrize(("pause", "old"), [("the first texture", False), ("the .usdc", True)])
def test_a_killed_export_leaves_no_partial_set_and_a_rerun_cleans_up(tmp_path, pause, old):
    """Killed while it writes: the target holds nothing (``old``: the previous export, byte for byte), and the next
    export cleans up what the killed one left."""
    out = tmp_path / "out"
    if old:
        r = run_cli(*command(out))
        assert r.returncode == 0, r.stderr
    before = visible(out) if old else {}
    run = start_paused(out, pause, "--force", "--seed", "7")  # another seed: another set, had any of it landed
    run.send_signal(signal.SIGKILL)
    run.communicate()
    assert run.returncode == -signal.SIGKILL
    leftovers = [p for p in tmp_path.iterdir() if p.name.startswith(publish.swap_prefix(out))]
    assert leftovers, "no staging folder: the kill did not land while it wrote"
    assert visible(out) == before  # nothing, or the previous export as it was
    r = run_cli(*command(out, "--force"))
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == EXPECTED  # exactly an export: no hidden file is left
    assert not [p for p in out.rglob(".*")] and not any(p.exists() for p in leftovers)
    v = run_cli("validate", str(out))
    assert v.returncode == 0 and "FAIL" not in v.stdout, v.stdout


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


def test_a_full_device_fails_a_synth_or_a_render_into_a_folder_cleanly_and_leaves_the_old_set(small_device, tmp_path):
    """Footage and frames publish whole too (issue 26): a full device is exit 2 naming the mount (not "the
    device"), and the folder keeps the earlier run's files, with no first clips or frames of the failed one."""
    footage, frames = small_device / "footage", small_device / "frames"
    ok = run_cli("synth", "-o", str(footage), "--clips", "1", "--size", "96x96", "--quiet")
    assert ok.returncode == 0, ok.stderr
    glb = tmp_path / "out" / "autumn_street.glb"  # its plate (a photograph) makes frames that fill 3 MB at once
    ok = run_cli(*command(glb.parent, "--format", "glb"))
    assert ok.returncode == 0, ok.stderr
    ok = run_cli("render", str(glb), "-o", str(frames), "--frames", "0:2", "--size", "64x36", "--quiet")
    assert ok.returncode == 0, ok.stderr
    before = {"footage": digest(footage), "frames": digest(frames)}
    runs = {"footage": ["synth", "-o", str(footage), "--clips", "8", "--size", "480x420", "--force"],
            "frames": ["render", str(glb), "-o", str(frames), "--size", "1920x1080", "--force", "--jobs", "2"]}
    for name, argv in runs.items():
        r = run_cli(*argv, "--quiet")
        assert r.returncode == 2, r.stderr
        assert re.fullmatch(rf"leafusd \w+: error: no space left on {re.escape(str(small_device))} while writing "
                            rf"{re.escape(str(small_device / name))}/(clip|frame)_\d+\.(mp4|png)\n", r.stderr), r.stderr
        assert digest(small_device / name) == before[name]
        assert sorted(p.name for p in small_device.iterdir()) == ["footage", "frames"]  # no staging folder is left
