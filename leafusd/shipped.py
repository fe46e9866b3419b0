"""The samples that ship with leafusd (scenes, patterns, features, sprites, backgrounds): listed, and copied into a
folder of the user's as ``samples/``, so that the documentation's ``samples/...`` commands work there after
``pip install``.

The copy keeps the samples' layout: a scene's paths are relative to its file (``../patterns/maple.json``), so the
scenes find their patterns, sprites and plate in the copy as they do in a checkout.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from .errors import InputError
from .files.atomic import write_error
from .resources import resource_dir

#: The sample folders, in the order they are listed.
GROUPS = ("scenes", "patterns", "features", "sprites", "backgrounds")
#: What a copy holds besides the folders: where each file comes from.
README = "README.md"
#: The folder a copy makes in the folder it is given.
FOLDER = "samples"
#: The hidden folder a copy is built in, inside the folder it is given.
STAGING_PREFIX = ".leafusd-samples-"


def sample_files() -> dict[str, list[str]]:
    """Each sample folder's file names, sorted: ``{"scenes": ["autumn_street.toml", ...], ...}``."""
    root = resource_dir("samples")
    return {group: sorted(p.name for p in (root / group).iterdir() if p.is_file() and not p.name.startswith("."))
            for group in GROUPS}


def copy_samples(folder: str | os.PathLike, *, force: bool = False) -> list[Path]:
    """Copy the samples into ``folder/samples`` (:data:`FOLDER`; ``folder`` is created if missing) as
    ``scenes/``, ``patterns/``, ``features/``, ``sprites/``, ``backgrounds/`` and ``README.md``, so that the
    documentation's ``samples/...`` paths work from ``folder``. Returns the files written, sorted.

    A ``samples`` folder that holds anything is refused unless ``force``; with it, the sample files replace those
    of the same names, and every other file is left alone. The copy is built in a hidden folder inside ``folder``
    and renamed into place: a new ``samples`` folder appears whole (one rename), and each file that replaces one
    is renamed over it, so a killed copy leaves no half-written file (only the hidden folder, which the next copy
    removes). A symlink in the way is replaced, never followed.
    """
    where = Path(folder)
    out = where / FOLDER
    for p in (where, out):
        if p.exists() and not p.is_dir():
            raise InputError(f"{p}: is a file; give a folder to copy the samples into")
    try:
        where.mkdir(parents=True, exist_ok=True)
        held = sorted(p.name for p in out.iterdir()) if out.is_dir() and not out.is_symlink() else []
    except OSError as e:
        raise write_error(where, e) from None
    if held and not force:
        shown = ", ".join(held[:3]) + (", ..." if len(held) > 3 else "")
        raise InputError(f"{out}: already holds files ({shown}); copy the samples into another folder, or pass "
                         "force=True to replace the sample files in it", parameter="force")
    root = resource_dir("samples")
    try:
        _remove_leftovers(where)
        staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=where))
        try:
            built = staging / FOLDER
            for group, names in sample_files().items():
                (built / group).mkdir(parents=True)
                for name in names:
                    shutil.copyfile(root / group / name, built / group / name)
            shutil.copyfile(root / README, built / README)
            written = _publish(staging, where)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    except OSError as e:
        raise write_error(where, e) from None
    return sorted(written)


def _remove_leftovers(out: Path) -> None:
    """Remove the hidden folders that a killed copy left in ``out``."""
    for entry in out.iterdir():
        if entry.name.startswith(STAGING_PREFIX) and entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)


def _publish(staging: Path, out: Path) -> list[Path]:
    """Rename what ``staging`` holds into ``out``: a folder that ``out`` lacks at once, else file by file."""
    written = []
    for entry in sorted(staging.iterdir()):
        target = out / entry.name
        if target.is_symlink() or (target.exists() and target.is_dir() != entry.is_dir()):
            _remove(target)
        if entry.is_dir() and target.is_dir():
            written += _publish(entry, target)
            continue
        written += [out / p.relative_to(staging) for p in entry.rglob("*") if p.is_file()] if entry.is_dir() \
            else [target]
        os.replace(entry, target)
    return written


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()
