"""files.publish (issue 26): a folder's set is replaced whole by one swap, the user's files beside it kept (the same
files), in the swap's path and in the file-by-file one where the swap cannot be done; the one overwrite rule."""

from __future__ import annotations

import errno
import fcntl
import os
import stat
import tempfile
from pathlib import Path

import pytest

from leafusd.errors import InputError
from leafusd.files import publish


def make_old(out: Path) -> dict[str, int]:
    """An earlier run's set (a.bin, a.gltf, tex/t.png, frame_00007.png, pkg/old.txt) and the user's files beside it
    (at the top, hidden, nested, in the set's own folder, a symlink); the user's files' inode numbers."""
    for rel, text in {"a.bin": "old bin", "a.gltf": "old gltf", "tex/t.png": "old t", "frame_00007.png": "old frame",
                      "pkg/old.txt": "old pkg", "notes.txt": "mine", ".a.notes": "hidden", "deep/er/x.txt": "deep",
                      "tex/mine.png": "my texture"}.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_text(text)
    (out / "link").symlink_to("notes.txt")
    return {rel: os.lstat(out / rel).st_ino for rel in ("notes.txt", ".a.notes", "deep/er/x.txt", "tex/mine.png",
                                                        "link")}


def write_new(staging: Path) -> None:
    (staging / "tex").mkdir()
    (staging / "pkg").mkdir()
    for rel, text in {"a.bin": "new bin", "a.gltf": "new gltf", "tex/t.png": "new t", "frame_00001.png": "new frame",
                      "pkg/new.txt": "new pkg"}.items():
        (staging / rel).write_text(text)


def files(out: Path) -> dict[str, str]:
    return {p.relative_to(out).as_posix(): p.read_text() for p in sorted(out.rglob("*"))
            if p.is_file() and not p.is_symlink()}


NEW = {"a.bin": "new bin", "a.gltf": "new gltf", "tex/t.png": "new t", "frame_00001.png": "new frame",
       "pkg/new.txt": "new pkg", "notes.txt": "mine", ".a.notes": "hidden", "deep/er/x.txt": "deep",
       "tex/mine.png": "my texture"}


def is_frame(path: str) -> bool:
    return path.startswith("frame_")


def publish_new(out: Path) -> None:
    with publish.publishing(out, replaces=is_frame, whole=["pkg"]) as staging:
        assert staging.parent in (out.resolve().parent, out.resolve())  # beside the folder, or inside it
        write_new(staging)


def test_the_swap_replaces_the_set_and_keeps_the_users_files_the_same_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    inodes = make_old(out)
    out.chmod(0o750)
    before = os.stat(out).st_ino
    publish_new(out)
    assert files(out) == NEW  # the old frame replaced (replaces), pkg/ whole (no old.txt), tex/ merged
    assert {rel: os.lstat(out / rel).st_ino for rel in inodes} == inodes  # links: the very same files
    assert os.readlink(out / "link") == "notes.txt"
    assert os.stat(out).st_ino != before and stat.S_IMODE(os.stat(out).st_mode) == 0o750  # a new folder, same mode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging folder, no old folder left


def test_a_symlinked_output_folder_swaps_the_folder_it_names(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    make_old(real)
    (tmp_path / "link").symlink_to(real, target_is_directory=True)
    publish_new(tmp_path / "link")
    assert (tmp_path / "link").is_symlink() and files(real) == NEW


def test_a_failed_block_leaves_the_folder_as_it_was(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    make_old(out)
    before = files(out)
    with pytest.raises(InputError, match=rf"^{out}/a.bin: on fire$"):
        with publish.publishing(out) as staging:
            write_new(staging)
            raise InputError(f"{staging}/a.bin: on fire")  # named in the staging folder: its place in out is told
    assert files(out) == before and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize("why", ["no renameat2", "parent not writable"])
def test_where_the_swap_cannot_be_done_the_set_is_published_file_by_file(tmp_path, monkeypatch, why):
    out = tmp_path / "out"
    out.mkdir()
    inodes = make_old(out)
    if why == "no renameat2":
        def missing(a, b):
            raise OSError(errno.ENOSYS, "renameat2 is not available here")
        monkeypatch.setattr(publish, "exchange", missing)
    else:
        mkdtemp = tempfile.mkdtemp

        def refused(*, prefix, dir):
            if Path(dir) == tmp_path:
                raise PermissionError(errno.EACCES, "Permission denied", dir)
            return mkdtemp(prefix=prefix, dir=dir)
        monkeypatch.setattr(publish.tempfile, "mkdtemp", refused)
    publish_new(out)
    assert files(out) == NEW and {rel: os.lstat(out / rel).st_ino for rel in inodes} == inodes
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"] and not list(out.glob(".leafusd-*"))


def test_a_file_put_into_the_folder_while_it_is_swapped_is_kept(tmp_path, monkeypatch):
    """Another program writes into the folder after the links were made, before the swap: its file is in the old
    folder, and is moved into the new one (a replaced one wins over the link of the file it replaced)."""
    out = tmp_path / "out"
    out.mkdir()
    make_old(out)
    swap = publish.exchange

    def meanwhile(a, b):
        (out / "late.txt").write_text("late")
        (out / ".notes.tmp").write_text("mine, edited")
        os.replace(out / ".notes.tmp", out / "notes.txt")
        swap(a, b)
    monkeypatch.setattr(publish, "exchange", meanwhile)
    publish_new(out)
    assert files(out) == {**NEW, "late.txt": "late", "notes.txt": "mine, edited"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_exchange_swaps_two_folders_and_says_why_it_cannot(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "in_a").write_text("a")
    publish.exchange(tmp_path / "a", tmp_path / "b")
    assert [p.name for p in (tmp_path / "b").iterdir()] == ["in_a"] and not list((tmp_path / "a").iterdir())
    with pytest.raises(FileNotFoundError):
        publish.exchange(tmp_path / "a", tmp_path / "missing")


def test_leftovers_are_only_unheld_folders_of_leafusds_names(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    killed = Path(tempfile.mkdtemp(prefix=publish.swap_prefix(out), dir=tmp_path))
    (killed / "a.bin").write_text("half")
    inner = Path(tempfile.mkdtemp(prefix=".leafusd-staging-", dir=out))
    live = Path(tempfile.mkdtemp(prefix=publish.swap_prefix(out), dir=tmp_path))
    users = [tmp_path / ".out.leafusd-swap-mine", tmp_path / f"{publish.swap_prefix(out)}12345678.bak",
             tmp_path / ".other.leafusd-swap-abcdefgh", out / ".leafusd-staging-notes"]
    for p in users:
        p.mkdir()
    fd = os.open(live, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # a live run holds it
        assert sorted(publish.remove_leftovers(out, inner_prefix=".leafusd-staging-")) == sorted([killed, inner])
    finally:
        os.close(fd)
    assert live.is_dir() and all(p.is_dir() for p in users)


def test_a_long_folder_name_gets_a_legal_prefix_of_its_own():
    long_a, long_b = "x" * 240 + "a", "x" * 240 + "b"
    a, b = publish.swap_prefix(Path(long_a)), publish.swap_prefix(Path(long_b))
    assert a != b and len(a) + 8 < 100 and a.endswith(publish.SWAP_MARK)


def test_the_one_overwrite_rule():
    publish.refuse_filled("out", [], force=False)  # nothing held: no refusal
    publish.refuse_filled("out", ["a"], force=True)
    with pytest.raises(InputError) as e:
        publish.refuse_filled("out", ["f0", "f1", "f2", "f3", "f4", "f5"], force=False, what="6 frames", option="-o")
    assert str(e.value) == "-o out: already holds 6 frames (f0, f1, f2, f3 and 2 more); pass force=True to replace them"
    assert e.value.parameter == "force"
    with pytest.raises(InputError, match=r"^out: already holds a.usda; pass force=True to replace it$"):
        publish.refuse_filled("out", ["a.usda"], force=False)


def test_held_lists_what_matches_at_the_top_only(tmp_path):
    for rel in ("frame_00001.png", "frame_x.txt", "sub/frame_00002.png", "clip_000.mp4", ".x.abcdefgh.mp4"):
        (tmp_path / rel).parent.mkdir(exist_ok=True)
        (tmp_path / rel).write_text("x")
    (tmp_path / "clip_dir").mkdir()
    assert publish.held(tmp_path, ["frame_*.png"]) == ["frame_00001.png"]
    assert publish.held(tmp_path, ["clip_*"], files_only=True) == ["clip_000.mp4"]
    assert publish.held(tmp_path, ["*.mp4"]) == ["clip_000.mp4"]  # a hidden name only for a pattern with a dot
    assert publish.held(tmp_path, ["*", ".*"])[0] == ".x.abcdefgh.mp4"
    assert publish.held(tmp_path / "missing", ["*"]) == []


def test_the_current_folder_is_published_file_by_file_so_that_the_shell_stays_in_it(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    inodes = make_old(out)
    before = os.stat(out).st_ino
    monkeypatch.chdir(out)
    publish_new(Path("."))
    assert os.stat(out).st_ino == before and Path.cwd() == out  # the same folder: `-o .` leaves the shell in it
    assert files(out) == NEW and {rel: os.lstat(out / rel).st_ino for rel in inodes} == inodes
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"] and not list(out.glob(".leafusd-*"))
