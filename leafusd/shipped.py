"""The samples that ship with leafusd (scenes, patterns, features, sprites, backgrounds): listed, and copied into a
folder of the user's, so that the documentation's ``samples/...`` commands work after ``pip install``.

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
#: The hidden folder a copy is built in, inside its target.
STAGING_PREFIX = ".leafusd-samples-"


def sample_files() -> dict[str, list[str]]:
    """Each sample folder's file names, sorted: ``{"scenes": ["autumn_street.toml", ...], ...}``."""
    root = resource_dir("samples")
    return {group: sorted(p.name for p in (root / group).iterdir() if p.is_file() and not p.name.startswith("."))
            for group in GROUPS}


def copy_samples(folder: str | os.PathLike, *, force: bool = False) -> list[Path]:
    """Copy the samples into ``folder`` (created if missing) as ``scenes/``, ``patterns/``, ``features/``,
    ``sprites/``, ``backgrounds/`` and ``README.md``. Returns the files written, sorted.

    A folder that holds anything is refused unless ``force``; with it, the sample files replace those of the same
    names, and every other file is left alone. The copy is built in a hidden folder inside ``folder`` and renamed
    into place: a sample folder that was not there appears whole (one rename), and each file that replaces one is
    renamed over it, so a killed copy leaves no half-written file (only the hidden folder, which the next copy
    removes). A symlink in the way is replaced, never followed.
    """
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: is a file; give a folder to copy the samples into")
    try:
        out.mkdir(parents=True, exist_ok=True)
        held = [p.name for p in out.iterdir() if not p.name.startswith(STAGING_PREFIX)]
    except OSError as e:
        raise write_error(out, e) from None
    if held and not force:
        shown = ", ".join(sorted(held)[:3]) + (", ..." if len(held) > 3 else "")
        raise InputError(f"{out}: is not empty (it holds {shown}); copy the samples into an empty or a new folder, "
                         "or pass force=True to replace the sample files in it", parameter="force")
    root = resource_dir("samples")
    try:
        _remove_leftovers(out)
        staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out))
        try:
            for group, names in sample_files().items():
                (staging / group).mkdir()
                for name in names:
                    shutil.copyfile(root / group / name, staging / group / name)
            shutil.copyfile(root / README, staging / README)
            written = _publish(staging, out)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    except OSError as e:
        raise write_error(out, e) from None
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
        written += sorted(out / p.relative_to(staging) for p in entry.rglob("*")) if entry.is_dir() else [target]
        os.replace(entry, target)
    return written


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()
