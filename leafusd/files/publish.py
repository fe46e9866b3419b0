"""Output folders that are replaced whole: a run's files are built in a staging folder, then swapped into place in
one step, so that a kill at any moment leaves the folder with the old set or the new one, never a mix; and the one
rule by which a folder that already holds an earlier run's files is refused without ``force``.

How the swap works (Linux). The staging folder is a hidden sibling of the output folder,
``.<folder>.leafusd-swap-XXXXXXXX`` (mkdtemp's 8 random characters), on the same file system. Once the run has
written its set there:

1. everything else the output folder holds (the user's own files, at any depth, and whatever earlier runs wrote
   that this one does not replace) is hard-linked into the staging folder at the same place (the same files, not
   copies: nothing is copied, and a program that holds one open keeps writing the user's file); its folders are
   made anew with their mode, owner and times. The staging folder gets the output folder's mode, owner, group and
   extended attributes (ACLs among them);
2. one ``renameat2(RENAME_EXCHANGE)`` call swaps the two folders: the output folder's path now names the new set
   with the user's files beside it, and the sibling's name the old folder. It is atomic: no moment shows a mix;
3. the old folder is emptied: a name that is the same file in the new folder (a link of step 1), or that the new
   set replaces, is removed; anything else (a file that another program put into the folder after step 1) is
   moved into the new folder, so it is kept too.

Why a swap of the folder, and not a rename of each file: renames one by one leave, when killed between two, the new
``.bin`` beside the old ``.gltf``. Why hard links, and not moving the user's files across: a moved file is
missing from the folder for a moment, and a kill then strands it in the hidden sibling; a link is in both folders
at once. What changes for the user: the output folder is a new folder (a new inode) with the old one's mode, owner
and attributes; a process whose current folder it was (a shell ``cd``-ed into it) is left in the old one, which is
removed, and has to ``cd`` into it again.

Where the swap cannot be done the set is published file by file, each an atomic rename (the old behaviour: a kill
during those renames can leave a mix): where ``renameat2`` is missing (not Linux, a kernel before 3.15) or the file
system refuses it or hard links; where the output folder is a mount point (its parent is another file system) or
its parent folder cannot be written; and where the output folder is the current folder, or holds it (``-o .``):
a swap would leave the user's shell in the removed old folder. (The staging folder is then a hidden folder inside
the output folder.)

A killed run leaves its staging folder (or, killed during step 3, the old folder) under the hidden sibling name;
the next run into the same folder removes it. Clean-up removes only names of that form (the prefix and mkdtemp's
random part) that no live run holds (each run holds a ``flock`` on its folders while it swaps).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import os
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from fnmatch import fnmatchcase
from pathlib import Path

from ..errors import InputError
from .atomic import made_by_tempfile, no_space, write_error

try:
    import fcntl
except ImportError:  # Windows: no flock, and no swap either
    fcntl = None

#: What a staging folder beside the output folder is named after: ``.<folder><SWAP_MARK>XXXXXXXX``.
SWAP_MARK = ".leafusd-swap-"
#: The errors after which the swap is given up for the file-by-file path: no ``renameat2`` or no
#: ``RENAME_EXCHANGE`` here, another file system, no hard links allowed.
_NO_SWAP = {errno.ENOSYS, errno.EINVAL, errno.EXDEV, errno.EPERM, errno.EACCES, errno.EMLINK, errno.ENOTSUP,
            errno.EOPNOTSUPP}
_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100


def swap_prefix(folder: str | os.PathLike) -> str:
    """The name prefix of ``folder``'s staging sibling: ``.<name>.leafusd-swap-``; a long name is cut and a digest
    of the whole name added, so that the name stays legal and two folders never share a prefix."""
    name = Path(folder).name
    if len(name.encode("utf-8", "surrogateescape")) > 100:
        digest = hashlib.sha256(name.encode("utf-8", "surrogateescape")).hexdigest()[:12]
        name = f"{name[:40]}-{digest}"
    return f".{name}{SWAP_MARK}"


def exchange(a: str | os.PathLike, b: str | os.PathLike) -> None:
    """Swap the paths ``a`` and ``b`` (two folders on one file system) in one atomic step: ``renameat2`` with
    ``RENAME_EXCHANGE``. OSError (ENOSYS where the call is missing) when it cannot."""
    call = getattr(_libc(), "renameat2", None)
    if call is None:
        raise OSError(errno.ENOSYS, "renameat2 is not available here", os.fspath(a))
    call.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if call(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) != 0:
        code = ctypes.get_errno()
        raise OSError(code, os.strerror(code), os.fspath(a), None, os.fspath(b))


_LIBC: list = []


def _libc():
    if not _LIBC:
        try:
            _LIBC.append(ctypes.CDLL(None, use_errno=True))
        except (OSError, TypeError):  # no C library to load (Windows): no swap
            _LIBC.append(None)
    return _LIBC[0]


# ---------------------------------------------------------------------------------------------- the refusal
def held(folder: str | os.PathLike, patterns: Sequence[str], *, files_only: bool = False) -> list[str]:
    """The names in ``folder`` (not below it) that match any of ``patterns`` (``fnmatch``, case-sensitive), sorted;
    [] for a folder that does not exist. As in :mod:`glob`, a hidden name matches only a pattern that starts with a
    dot (``["*", ".*"]`` for anything). ``files_only`` leaves folders out."""
    try:
        entries = list(os.scandir(folder))
    except (FileNotFoundError, NotADirectoryError):
        return []
    return sorted(e.name for e in entries
                  if any(fnmatchcase(e.name, p) and (p.startswith(".") or not e.name.startswith(".")) for p in patterns)
                  and not (files_only and e.is_dir(follow_symlinks=False)))


def refuse_filled(folder: str | os.PathLike, names: Sequence[str], *, force: bool, what: str | None = None,
                  remedy: str | None = None, option: str | None = None, show: int = 4) -> None:
    """The one overwrite rule of every command that writes a folder: a folder that already holds ``names`` (an
    earlier run's files, in the order given) is refused unless ``force``, with an InputError that names the folder
    (after ``option``, when given), ``what`` it holds and the first ``show`` of the names, then says ``remedy``
    (by default: pass force=True to replace them). Its parameter is ``force``, so that the CLI says ``--force`` for
    ``force=True``."""
    if not names or force:
        return
    if remedy is None:
        remedy = f"pass force=True to replace {'it' if len(names) == 1 else 'them'}"
    listing = ", ".join(names[:show]) + (f" and {len(names) - show} more" if len(names) > show else "")
    where = f"{option} {folder}" if option else f"{folder}"
    body = f"{what} ({listing})" if what else listing
    raise InputError(f"{where}: already holds {body}; {remedy}", parameter="force")


# ---------------------------------------------------------------------------------------------- the swap
@contextmanager
def publishing(folder: str | os.PathLike, *, replaces: Callable[[str], bool] | None = None,
               whole: Sequence[str] = (), inner_prefix: str = ".leafusd-staging-") -> Iterator[Path]:
    """A staging folder to write a run's set into; when the block succeeds the set replaces what ``folder`` held,
    whole and in one step (see the module's text). ``folder`` is created if missing.

    What ``folder`` held is kept beside the new set except the paths the set writes and the files (not folders)
    that ``replaces`` takes (a path relative to ``folder``, ``/``-separated: an earlier run's ``frame_00042.png``
    that this run has no more); a folder of the set named in ``whole`` replaces the old one at its path entirely,
    others are merged.
    ``inner_prefix`` names the staging folder where it has to be inside ``folder``.

    When the block fails, ``folder`` is left as it was and the staging folder removed; errors that name a place in
    the staging folder name its place in ``folder`` instead, and a full device is :func:`~.atomic.no_space`.
    """
    shown = Path(folder)
    try:
        shown.mkdir(parents=True, exist_ok=True)
        real = shown.resolve()
        remove_leftovers(real, inner_prefix=inner_prefix)
        staging, beside = _make_staging(real, inner_prefix)
    except OSError as e:
        raise write_error(shown, e) from None
    locks = [_hold(staging)]
    swapped = False
    try:
        try:
            yield staging
            locks.append(_hold(real))
            swapped = _publish(staging, real, replaces or (lambda _: False), set(whole), beside=beside)
        except InputError as e:  # the user's place is named, not the staging folder's
            e.args = (str(e).replace(f"{staging}{os.sep}", f"{shown}{os.sep}").replace(str(staging), str(shown)),)
            raise
        except OSError as e:
            if e.errno in (errno.ENOSPC, errno.EDQUOT):
                name = Path(e.filename) if e.filename else staging
                raise no_space(shown / name.relative_to(staging) if name.is_relative_to(staging) else shown
                               ) from None
            raise write_error(shown, e) from None
    finally:
        if not swapped:  # the set was never swapped in: the staging folder holds it, and links at most
            shutil.rmtree(staging, ignore_errors=True)
        for fd in locks:
            if fd is not None:
                os.close(fd)


def _make_staging(real: Path, inner_prefix: str) -> tuple[Path, bool]:
    """The staging folder and whether it is beside ``real`` (else inside it: no swap can be done, or the folder is
    the current one, which the user's shell would be left outside of after a swap)."""
    parent = real.parent
    try:
        here = Path.cwd()
    except OSError:  # the current folder was removed
        here = None
    current = here is not None and (here == real or real in here.parents)
    if parent != real and not current and os.stat(parent).st_dev == os.stat(real).st_dev:
        try:
            return Path(tempfile.mkdtemp(prefix=swap_prefix(real), dir=parent)), True
        except PermissionError:  # the parent folder is not the user's to write: stage inside the folder
            pass
        except OSError as e:
            if e.errno != errno.EROFS:
                raise
    return Path(tempfile.mkdtemp(prefix=inner_prefix, dir=real)), False


def _hold(path: Path) -> int | None:
    """An open descriptor of the folder ``path`` holding an exclusive ``flock`` on it, which tells
    :func:`remove_leftovers` that a live run owns it (released when the descriptor is closed, or the run dies);
    None where folders are not opened so (Windows)."""
    if fcntl is None:
        return None
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    with contextlib.suppress(OSError):
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


def remove_leftovers(real: Path, *, inner_prefix: str) -> list[Path]:
    """Remove what killed runs into the folder ``real`` left: its staging siblings (``.<name>.leafusd-swap-`` and
    8 random characters) and staging folders inside it (``inner_prefix`` and 8), which no live run holds. Nothing
    else, however like them a user's own file is named. Returns what was removed."""
    removed = []
    for where, prefix in ((real.parent, swap_prefix(real)), (real, inner_prefix)):
        try:
            entries = list(os.scandir(where))
        except OSError:
            continue
        for entry in entries:
            if not (made_by_tempfile(entry.name, prefix) and entry.is_dir(follow_symlinks=False)):
                continue
            fd = None
            if fcntl is not None:
                try:
                    fd = os.open(entry.path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:  # a live run's
                    os.close(fd)
                    continue
                except OSError:
                    if fd is None:
                        continue
            try:
                shutil.rmtree(entry.path, ignore_errors=True)  # links go by name only: the files stay in ``real``
                removed.append(Path(entry.path))
            finally:
                if fd is not None:
                    os.close(fd)
    return removed


def _publish(staging: Path, real: Path, replaces: Callable[[str], bool], whole: set[str], *, beside: bool) -> bool:
    """Put the set built in ``staging`` in place in ``real``: by the swap where it can be done (True), else file by
    file (False)."""
    ours = set(_tree(staging))
    if beside:
        try:
            _carry_over(real, staging, "", ours, replaces, whole)
            _copy_identity(real, staging)
            exchange(staging, real)
        except OSError as e:
            if e.errno not in _NO_SWAP:
                raise
        else:
            with contextlib.suppress(OSError):  # the new set is in place: what is left goes with the next run
                _retire(staging, real, "", ours, replaces, whole)
                os.rmdir(staging)
            return True
    _rename_into(staging, real, "", ours, whole)
    for name in held(real, ["*", ".*"], files_only=True):
        if name not in ours and replaces(name):
            (real / name).unlink(missing_ok=True)
    return False


def _tree(folder: Path, rel: str = "") -> Iterator[str]:
    """Every path under ``folder``, relative and ``/``-separated, folders included."""
    for entry in os.scandir(folder):
        path = f"{rel}{entry.name}"
        yield path
        if entry.is_dir(follow_symlinks=False):
            yield from _tree(Path(entry.path), f"{path}/")


def _carry_over(old: Path, new: Path, rel: str, ours: set[str], replaces, whole: set[str]) -> None:
    """Hard-link into ``new`` everything in ``old`` that the set neither writes nor replaces (folders made anew),
    merging into the set's folders unless they are ``whole``."""
    for entry in os.scandir(old):
        path, target = f"{rel}{entry.name}", new / entry.name
        if path in ours:
            if path not in whole and entry.is_dir(follow_symlinks=False) and target.is_dir() \
                    and not target.is_symlink():
                _carry_over(Path(entry.path), target, f"{path}/", ours, replaces, whole)
            continue
        if replaces(path) and not entry.is_dir(follow_symlinks=False):
            continue
        _link_tree(Path(entry.path), target)


def _link_tree(source: Path, target: Path) -> None:
    """``target`` as the same files as ``source``: a hard link of each file (a symlink is linked as itself), a new
    folder with the same mode, owner and times for each folder."""
    if not source.is_dir() or source.is_symlink():
        os.link(source, target, follow_symlinks=False)
        return
    os.mkdir(target)
    for entry in os.scandir(source):
        _link_tree(Path(entry.path), target / entry.name)
    _copy_identity(source, target, times=True)


def _copy_identity(source: Path, target: Path, *, times: bool = False) -> None:
    """Give the folder ``target`` the mode, owner, group and extended attributes of ``source`` (and its times)."""
    st = os.stat(source)
    if times:
        shutil.copystat(source, target)  # mode, times, flags, extended attributes
    else:
        os.chmod(target, stat.S_IMODE(st.st_mode))
        for name in (os.listxattr(source) if hasattr(os, "listxattr") else []):
            with contextlib.suppress(OSError):
                os.setxattr(target, name, os.getxattr(source, name))
    target_st = os.stat(target)
    if (target_st.st_uid, target_st.st_gid) != (st.st_uid, st.st_gid):
        with contextlib.suppress(OSError):  # only root gives a file away; a group of the user's is kept
            os.chown(target, st.st_uid, st.st_gid)
            os.chmod(target, stat.S_IMODE(st.st_mode))  # chown clears the set-id bits


def _retire(old: Path, new: Path, rel: str, ours: set[str], replaces, whole: set[str]) -> None:
    """Empty the folder swapped out, ``old``: remove what ``new`` holds too (the same file: a link), and what the
    set writes or replaces; move anything else into ``new`` (what another program put into the folder while the
    links were made)."""
    for entry in os.scandir(old):
        path, there = f"{rel}{entry.name}", new / entry.name
        try:
            now = os.lstat(there)
        except FileNotFoundError:
            now = None
        if entry.is_dir(follow_symlinks=False):
            if now is None and path not in ours:
                os.rename(entry.path, there)
            elif path in whole or not stat.S_ISDIR(now.st_mode if now else 0):
                shutil.rmtree(entry.path, ignore_errors=True)
            else:
                _retire(Path(entry.path), there, f"{path}/", ours, replaces, whole)
                with contextlib.suppress(OSError):
                    os.rmdir(entry.path)
            continue
        mine = entry.stat(follow_symlinks=False)
        linked = now is not None and (now.st_ino, now.st_dev) == (mine.st_ino, mine.st_dev)
        if path in ours or replaces(path) or linked:
            os.unlink(entry.path)
        elif now is None or not stat.S_ISDIR(now.st_mode):
            os.replace(entry.path, there)  # newer than its link in ``new``: it wins


def _rename_into(staging: Path, out: Path, rel: str, ours: set[str], whole: set[str]) -> None:
    """The file-by-file path: rename every file of the set onto its place in ``out`` (each rename atomic, the set
    as a whole not); a ``whole`` folder loses its old files first. A symlink in the way is replaced, never
    followed."""
    for entry in sorted(os.scandir(staging), key=lambda e: e.name):
        path, target = f"{rel}{entry.name}", out / entry.name
        if path not in ours:
            continue
        if entry.is_dir(follow_symlinks=False):
            if target.is_symlink() or target.is_file():
                target.unlink()
            elif target.is_dir() and path in whole:
                shutil.rmtree(target)
            target.mkdir(exist_ok=True)
            _rename_into(Path(entry.path), target, f"{path}/", ours, whole)
        else:
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(entry.path, target)
