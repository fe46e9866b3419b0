"""Whole or nothing, also for ``--force`` (issue 26): an export, a render into a folder and synth, each run over a
good earlier one and killed (SIGKILL) at moments spread over its run, the swap among them, leave the folder with the
old set or the new one, each loading and validating, and the user's own files beside it untouched.

The moments are deterministic: the run goes through a wrapper (:data:`STEPPED`) that counts its file-system steps
(every ``os.replace``, ``rename``, ``link``, ``unlink``, ``rmdir``, ``mkdir`` and the swap,
:func:`leafusd.files.publish.exchange`, on a path in the test's folder) and kills itself before step N. A first
run counts the steps; the kills are then spread over them, with the steps around the swap always among them. A few
kills at moments spread over the run's time are added on top.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from leafusd import render, validate
from leafusd.files import jsonio, publish

pytestmark = pytest.mark.slow  # some 30 killed processes

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "samples" / "scenes" / "autumn_street.toml"
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"

#: ``leafusd ARGS`` counting its file-system steps on paths under $STEP_ROOT (or relative ones): with $STOP_AT=N it
#: kills itself (SIGKILL) before step N; with $STEP_LOG it writes the steps there, one a line, when it ends.
STEPPED = """
import os, signal, sys
from leafusd import cli
from leafusd.files import publish
stop, root, log, steps = int(os.environ.get("STOP_AT", "0")), os.environ["STEP_ROOT"], os.environ.get("STEP_LOG"), []
def counted(name, call):
    def step(*args, **kwargs):
        path = os.fspath(args[0]) if args and isinstance(args[0], (str, bytes, os.PathLike)) else ""
        if isinstance(path, str) and (path.startswith(root) or not os.path.isabs(path)):
            steps.append(f"{name} {path}")
            if len(steps) == stop:
                os.kill(os.getpid(), signal.SIGKILL)
        return call(*args, **kwargs)
    return step
for name in ("replace", "rename", "link", "unlink", "rmdir", "mkdir"):
    setattr(os, name, counted(name, getattr(os, name)))
publish.exchange = counted("exchange", publish.exchange)
try:
    code = cli.run(sys.argv[1:])
finally:
    if log:
        with open(log, "w") as f:
            f.write("".join(s + "\\n" for s in steps))
sys.exit(code)
"""

#: The user's own files in the output folder, at its top, in a folder of theirs and in one of leafusd's.
USERS = {"notes.txt": "my notes", ".small.notes": "hidden notes", ".viewer.bak": "an old page",
         "mine/deep/x.txt": "deep", "textures/mine.png": "not a png of leafusd's"}


@pytest.fixture(autouse=True)
def _the_file_system_swaps_folders(tmp_path):
    """The guarantee is the swap's: where the file system cannot exchange two folders (renameat2's
    RENAME_EXCHANGE), leafusd falls back to file by file, as docs/cli.md says, and these kills would mix sets."""
    a, b = tmp_path / ".probe-a", tmp_path / ".probe-b"
    a.mkdir()
    b.mkdir()
    try:
        publish.exchange(a, b)
    except OSError as e:
        pytest.skip(f"this file system cannot swap two folders in one step ({e.strerror})")
    finally:
        a.rmdir()
        b.rmdir()


def stepped(args: list[str], root: Path, *, stop: int = 0, log: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "STEP_ROOT": str(root), "STOP_AT": str(stop), "PYTHONPATH": str(ROOT)}
    if log is not None:
        env["STEP_LOG"] = str(log)
    return subprocess.run([sys.executable, "-c", STEPPED, "--quiet", *args], env=env, capture_output=True,
                          text=True, timeout=300)


def cli(args: list[str]) -> None:
    r = subprocess.run([sys.executable, "-m", "leafusd.cli", "--quiet", *args], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=300)
    assert r.returncode == 0, r.stderr


def digest(folder: Path, *, leave_out=()) -> dict[str, str]:
    """Every file under ``folder`` but hidden ones and ``leave_out``: its sha256 (of a .usdz, the names, sizes and
    CRCs of what it holds: USD's packager stamps each entry with the time it was added)."""
    return {rel: _sha(p) for p in sorted(folder.rglob("*"))
            if p.is_file() and (rel := p.relative_to(folder).as_posix()) not in leave_out
            and not any(part.startswith(".") for part in Path(rel).parts)}


def _sha(path: Path) -> str:
    if path.suffix == ".usdz":
        with zipfile.ZipFile(path) as z:
            return repr([(i.filename, i.file_size, i.CRC) for i in z.infolist()])
    return hashlib.sha256(path.read_bytes()).hexdigest()


def with_users(pristine: Path, out: Path, users: dict[str, str] = USERS) -> dict[str, tuple[int, str]]:
    """``out`` as a copy of ``pristine`` with the ``users``' files beside its set; their inode numbers and texts."""
    shutil.copytree(pristine, out)
    kept = {}
    for rel, text in users.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_text(text)
        kept[rel] = ((out / rel).stat().st_ino, text)
    return kept


def untouched(out: Path, kept: dict[str, tuple[int, str]]) -> None:
    """The user's files are where they were: the same files (inodes), with the same text."""
    for rel, (inode, text) in kept.items():
        assert (out / rel).read_text() == text and (out / rel).stat().st_ino == inode, rel


def moments(steps: list[str], count: int = 20) -> list[int]:
    """``count`` step numbers (1-based) spread over the run: the steps just before and after the swap, the first
    link and the first removal of the swapped-out folder, and the rest evenly over every step."""
    swap = next(k for k, s in enumerate(steps, 1) if s.startswith("exchange "))
    first_link = next((k for k, s in enumerate(steps, 1) if s.startswith("link ")), swap)
    must = {first_link, swap - 1, swap, swap + 1, swap + 2, len(steps)}
    even = [round(1 + k * (len(steps) - 1) / (count - len(must) - 1)) for k in range(count - len(must))]
    chosen = sorted(must | set(even))
    k = 1
    while len(chosen) < count:  # where an even step fell on a must, the next free one
        if k not in chosen:
            chosen = sorted({*chosen, k})
        k += 1
    return chosen


def killed_at_steps(old: Path, args, sets: dict[str, dict], root: Path, *, count: int, users: dict = USERS,
                    check=None) -> tuple[dict[int, str], list[str]]:
    """Run ``args(out)`` over a copy of ``old`` with the ``users``' files beside it: once to count its steps (it
    must end with the new set), then killed before each of ``count`` :func:`moments`. After each kill the folder
    must hold one of ``sets``, with the user's files untouched, and pass ``check(out)``. Returns the set each kill
    left, by step, and the steps."""
    counted = root / "count" / "out"
    kept = with_users(old, counted, users)
    r = stepped(args(counted), root, log=root / "steps")
    assert r.returncode == 0, r.stderr
    assert digest(counted, leave_out=users) == sets["new"]
    untouched(counted, kept)
    steps = (root / "steps").read_text().splitlines()
    seen = {}
    for n in moments(steps, count):
        out = root / f"kill{n}" / "out"
        kept = with_users(old, out, users)
        r = stepped(args(out), root, stop=n)
        assert r.returncode == -signal.SIGKILL, (n, r.returncode, r.stderr)
        state = digest(out, leave_out=users)
        seen[n] = next((name for name, files in sets.items() if files == state), None)
        assert seen[n] is not None, f"killed before step {n} ({steps[n - 1]}): a mix of the two sets"
        untouched(out, kept)
        if check:
            check(out)
    assert set(seen.values()) == {"old", "new"}, seen
    return seen, steps


def kill_at_time(args: list[str], seconds: float) -> int:
    """Run ``leafusd ARGS`` and SIGKILL it ``seconds`` after it started (unless it ended first); its return code."""
    run = subprocess.Popen([sys.executable, "-m", "leafusd.cli", "--quiet", *args], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": str(ROOT)})
    time.sleep(seconds)
    run.send_signal(signal.SIGKILL)
    return run.wait(timeout=60)


# ---------------------------------------------------------------------------------------------- export --force
def export_args(out: Path, *extra: str, leaves: int = 4) -> list[str]:
    """A small export of the street scene: every format, ``leaves`` leaves (the new set has 5: other sizes)."""
    return ["export", str(PATTERNS), "-o", str(out), "--scene", str(SCENE), "--leaves", str(leaves), "--duration",
            "0.3", *extra]


def new_export(out: Path) -> list[str]:
    return export_args(out, "--force", leaves=5)


def assets_load(out: Path) -> None:
    """Every asset in ``out`` reads with leafusd's own reader."""
    for asset in validate.assets_in(out):
        assert render.read_scene(asset).frames > 0, asset


def test_a_forced_export_killed_at_20_moments_leaves_the_old_set_or_the_new(tmp_path):
    old, new = tmp_path / "old", tmp_path / "new"
    cli(export_args(old))
    cli(export_args(new, leaves=5))
    sets = {"old": digest(old), "new": digest(new)}
    assert sets["old"] != sets["new"] and sets["old"].keys() == sets["new"].keys()
    for folder in (old, new):  # validated once each; a state equal to one byte for byte validates as it does
        assert all(f.status != "fail" for f in validate.validate(folder)), folder
    seen, steps = killed_at_steps(old, new_export, sets, tmp_path, count=20, check=assets_load)
    swap = next(k for k, s in enumerate(steps, 1) if s.startswith("exchange "))
    assert all(seen[n] == ("old" if n <= swap else "new") for n in seen), seen
    print("export kills (step: set):", seen)
    # kills at moments spread over the run's time, on top: wherever they land, one set or the other
    timed = tmp_path / "timed" / "out"
    kept = with_users(old, timed)
    for t in (0.8, 1.6, 2.4, 3.2):
        kill_at_time(new_export(timed), t)
        assert digest(timed, leave_out=USERS) in (sets["old"], sets["new"]), t
        untouched(timed, kept)
    # a run after a kill in the swapped-out folder's removal cleans up what the kill left, and only that
    out = tmp_path / f"kill{swap + 2}" / "out"
    assert [p for p in out.parent.iterdir() if p.name.startswith(publish.swap_prefix(out))]
    cli(new_export(out))
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]
    assert digest(out, leave_out=USERS) == sets["new"]


# ---------------------------------------------------------------------------------------------- render and synth
@pytest.fixture(scope="module")
def small_glb(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("export") / "out"
    cli(export_args(out, "--format", "glb"))
    return out / "autumn_street.glb"


def render_args(glb: Path, out: Path, *extra: str) -> list[str]:
    return ["render", str(glb), "-o", str(out), "--jobs", "1", *extra]


def test_a_forced_render_into_a_folder_killed_at_8_moments_leaves_the_old_frames_or_the_new(small_glb, tmp_path):
    old, new = tmp_path / "old", tmp_path / "new"
    cli(render_args(small_glb, old, "--frames", "0:5", "--size", "64x36"))
    cli(render_args(small_glb, new, "--frames", "2:9", "--size", "48x28"))
    sets = {"old": digest(old), "new": digest(new)}
    seen, _ = killed_at_steps(old, lambda out: render_args(small_glb, out, "--frames", "2:9", "--size", "48x28",
                                                           "--force"), sets, tmp_path, count=8)
    print("render kills (step: set):", seen)


def synth_args(out: Path, *extra: str) -> list[str]:
    return ["synth", "-o", str(out), "--size", "96x96", "--fps", "60", "--jobs", "1", *extra]


def test_a_forced_synth_killed_at_8_moments_leaves_the_old_footage_or_the_new(tmp_path):
    old, new = tmp_path / "old", tmp_path / "new"
    cli(synth_args(old, "--clips", "2"))
    cli(synth_args(new, "--clips", "3", "--seed", "1"))
    sets = {"old": digest(old), "new": digest(new)}
    users = {k: v for k, v in USERS.items() if not k.startswith("textures/")}

    def whole(out: Path) -> None:  # every clip that truth.json names is there
        truth = jsonio.read(out / "truth.json", "leafusd.features")
        assert all((out / s["source"]).is_file() for s in truth["sequences"])

    seen, _ = killed_at_steps(old, lambda out: synth_args(out, "--clips", "3", "--seed", "1", "--force"), sets,
                              tmp_path, count=8, users=users, check=whole)
    print("synth kills (step: set):", seen)
