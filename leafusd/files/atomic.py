"""Files that appear whole or not at all: a temporary name beside the target, renamed into place; the temporaries
of a killed run cleaned up; write errors (a full device among them) as errors naming the user's path."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from filelock import FileLock, Timeout

from ..errors import InputError


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def finish_temp(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Give a temporary file the permissions of a normally created one and rename it into place."""
    os.chmod(tmp, _umask_mode())
    os.replace(tmp, path)


@contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str | None = None, hold: bool = False) -> Iterator[Path]:
    """A free temporary name beside ``path`` for a writer to create; renamed onto ``path`` if the block succeeds,
    removed if it fails, so a crash never leaves a half-written file. ``suffix`` defaults to the path's own
    (writers such as USD and OpenCV choose the format by it).

    With ``hold`` the temporary file is left in place for the writer to open (and overwrite), and this process
    holds a lock on it (:func:`temp_lock`: ``filelock`` on ``<temporary>.lock``, removed by :func:`release`) until it is
    renamed or removed: a run that was killed leaves a file that nobody holds, which :func:`remove_stale` tells
    from one that a live process is still writing. (Without ``hold`` the name is free when the block starts:
    some writers, such as USD's, refuse an existing file.) The lock is on a file beside the temporary one, not
    on the temporary one itself, because Windows renames no file that is held open.
    """
    path = Path(path)
    try:
        if path.is_dir():
            raise InputError(f"{path}: is a folder; give a file name to write")
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=_temp_prefix(path), suffix=path.suffix if suffix is None else suffix,
                                    dir=path.parent)
    except OSError as e:
        raise write_error(path, e) from None
    tmp = Path(name)
    os.close(fd)
    lock = temp_lock(tmp)
    try:
        if hold:
            lock.acquire()  # a new name: nobody else has it, so this does not wait
        else:
            tmp.unlink()  # some writers refuse to open an existing file
        try:
            yield tmp
            finish_temp(tmp, path)
        except OSError as e:  # the user's path is named, not the temporary one
            tmp.unlink(missing_ok=True)
            raise write_error(path, e) from None
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    finally:
        if hold:
            release(lock)  # after the rename or the removal: the lock is never off a file that is still temporary


def temp_lock(tmp: str | os.PathLike) -> FileLock:
    """The lock that a writer holds on its temporary file ``tmp`` (:func:`atomic_path` with ``hold``): a
    ``filelock`` on ``<tmp>.lock``, which :func:`release` removes."""
    return FileLock(f"{os.fspath(tmp)}.lock")


def release(lock: FileLock) -> None:
    """Release a held ``lock`` and remove its file. The file goes first, while it is held: a process that opened
    it meanwhile finds, once it gets the lock, that the file was unlinked, and takes a new one (filelock checks),
    so the lock is never held twice. (Windows removes no open file; there filelock's release removes it.)"""
    with contextlib.suppress(OSError):
        os.unlink(lock.lock_file)
    lock.release()


def _temp_prefix(path: Path) -> str:
    # the stem is cut so that a legal long name (up to 255 bytes) still has room for the temporary one's
    return f".{path.stem[:100]}."


#: What :func:`tempfile.mkstemp` puts between a temporary name's prefix and its suffix.
_RANDOM = re.compile(r"[a-z0-9_]{8}")


def made_by_tempfile(name: str, prefix: str, suffix: str = "") -> bool:
    """Whether ``name`` is one that :func:`tempfile.mkstemp` or :func:`tempfile.mkdtemp` gives for ``prefix`` and
    ``suffix``: the prefix, its 8 random characters, the suffix, nothing else. Clean-up removes only such names, so
    a user's own file that merely starts like one (``.small.notes`` beside ``small.glb``) is never touched."""
    core = len(name) - len(prefix) - len(suffix)
    return (core == 8 and name.startswith(prefix) and name.endswith(suffix)
            and _RANDOM.fullmatch(name[len(prefix):len(prefix) + 8]) is not None)


def remove_stale(paths: Iterable[str | os.PathLike], *, suffix: str | None = None) -> list[Path]:
    """Remove the temporary files that :func:`atomic_path` (``hold=True``) gave ``paths`` in a run that was killed:
    each ``.<stem>.XXXXXXXX<suffix>`` beside a path that no live process holds locked. A file that is being
    written (its lock is held) is left alone, and so is anything else (other names, folders, symlinks). One listing
    of each folder, however many paths it holds. Returns the files removed.
    """
    wanted: dict[Path, dict[str, set[str]]] = {}  # folder -> suffix -> prefixes
    for p in map(Path, paths):
        wanted.setdefault(p.parent, {}).setdefault(p.suffix if suffix is None else suffix, set()).add(_temp_prefix(p))
    removed = []
    for folder, by_suffix in wanted.items():
        try:
            entries = list(os.scandir(folder))
        except (FileNotFoundError, NotADirectoryError):
            continue
        names = {entry.name for entry in entries}
        for entry in entries:
            name = entry.name
            if not name.startswith(".") or not entry.is_file(follow_symlinks=False):
                continue
            if _is_temp(name, by_suffix) and _unheld_unlink(entry.path):
                removed.append(Path(entry.path))
            elif name.endswith(".lock") and name[:-5] not in names and _is_temp(name[:-5], by_suffix):
                _unheld_unlink(entry.path[:-5])  # a lock that a run killed after its rename left: released, gone
    return removed


def _is_temp(name: str, by_suffix: dict[str, set[str]]) -> bool:
    """Whether ``name`` is one of :func:`atomic_path`'s temporary names for the wanted suffixes and prefixes."""
    return any(made_by_tempfile(name, prefix, end) for end, prefixes in by_suffix.items() for prefix in prefixes)


def _unheld_unlink(path: str) -> bool:
    """Remove ``path`` if no process holds a lock on it; True if it was removed."""
    lock = temp_lock(path)
    try:
        lock.acquire(blocking=False)
    except (Timeout, OSError):  # a live writer holds it (or its folder takes no lock file)
        return False
    try:
        os.unlink(path)  # while locked: no writer can be starting on it
        return True
    except OSError:
        return False
    finally:
        release(lock)


def mount_point(path: str | os.PathLike) -> Path:
    """The mount point of the file system that holds ``path`` (or would hold it): its highest ancestor on the same
    device."""
    here = Path(os.path.abspath(path))
    while not here.exists() and here != here.parent:
        here = here.parent
    device = here.stat().st_dev
    while here != here.parent and here.parent.stat().st_dev == device:
        here = here.parent
    return here


def no_space(path: str | os.PathLike) -> InputError:
    """The error for a device that filled up while ``path`` was written, naming both."""
    try:
        where = str(mount_point(path))
    except OSError:
        where = "the device"
    return InputError(f"no space left on {where} while writing {path}")


def write_error(path: Path, error: OSError) -> InputError:
    """An OSError met while writing ``path``, as an InputError naming ``path`` (not a temporary name)."""
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        return no_space(path)
    return InputError(f"{path}: cannot write it ({error.strerror or error})")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path`` and rename it into place."""
    with atomic_path(path, hold=True) as tmp:
        tmp.write_bytes(data)
