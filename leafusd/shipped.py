"""The samples that ship with leafusd (scenes, patterns, features, sprites, backgrounds): listed, and copied into a
folder of the user's as ``samples/``, so that the documentation's ``samples/...`` commands work there after
``pip install``.

The copy keeps the samples' layout: a scene's paths are relative to its file (``../patterns/maple.json``), so the
scenes find their patterns, sprites and plate in the copy as they do in a checkout.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from .errors import InputError
from .files import publish
from .files.atomic import write_error
from .resources import resource_dir

#: The sample folders, in the order they are listed.
GROUPS = ("scenes", "patterns", "features", "sprites", "backgrounds")
#: What a copy holds besides the folders: where each file comes from.
README = "README.md"
#: The folder a copy makes in the folder it is given.
FOLDER = "samples"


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
    of the same names, and every other file is left alone. The copy is built in a staging folder and swapped in
    whole (:func:`leafusd.files.publish.publishing`), so a killed copy leaves the old folder or the new one (and a
    hidden staging folder, which the next copy removes). A symlink in the way is replaced, never followed.
    """
    where = Path(folder)
    out = where / FOLDER
    for p in (where, out):
        if p.exists() and not p.is_dir():
            raise InputError(f"{p}: is a file; give a folder to copy the samples into")
    try:
        names = publish.held(out, ["*", ".*"]) if out.is_dir() and not out.is_symlink() else []
    except OSError as e:
        raise write_error(where, e) from None
    publish.refuse_filled(out, names, force=force, what="files", remedy="copy the samples into another folder, or "
                          "pass force=True to replace the sample files in it")
    root = resource_dir("samples")
    try:
        if out.is_symlink():
            out.unlink()
    except OSError as e:
        raise write_error(out, e) from None
    with publish.publishing(out) as staging:
        for group, files in sample_files().items():
            (staging / group).mkdir()
            for name in files:
                shutil.copyfile(root / group / name, staging / group / name)
        shutil.copyfile(root / README, staging / README)
        written = [out / p.relative_to(staging) for p in staging.rglob("*") if p.is_file()]
    return sorted(written)
