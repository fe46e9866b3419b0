"""JSON documents of leafusd: validated against ``schemas/`` on read and on write, written atomically."""

from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import re
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from functools import cache
from pathlib import Path
from typing import Any

import jsonschema

from ..errors import InputError
from ..resources import resource_dir

SCHEMA_DIR = resource_dir("schemas")

# format name -> (schema file, current version)
FORMATS = {
    "leafusd.features": ("features.schema.json", 1),
    "leafusd.capture": ("capture.schema.json", 1),
    "leafusd.patterns": ("patterns.schema.json", 1),
    "leafusd.reference": ("reference.schema.json", 1),
}


@cache
def load_schema(name: str) -> dict:
    path = SCHEMA_DIR / name
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def _first_error(doc: Any, schema: dict) -> jsonschema.ValidationError | None:
    validator = jsonschema.Draft202012Validator(schema)
    return jsonschema.exceptions.best_match(validator.iter_errors(doc))


def check_schema(doc: Any, schema_file: str, *, source: str = "<document>") -> None:
    """Raise :class:`InputError` naming ``source`` and the first problem if ``doc`` breaks ``schemas/schema_file``
    (for files of other tools' formats, which carry no leafusd format and version)."""
    err = _first_error(doc, load_schema(schema_file))
    if err is not None:
        where = "/".join(str(p) for p in err.absolute_path) or "(top level)"
        raise InputError(f"{source}: {where}: {err.message}")


def validate(doc: Any, fmt: str, *, source: str = "<document>") -> None:
    """Raise :class:`InputError` naming ``source`` and the first problem if ``doc`` breaks its schema."""
    schema_file, version = FORMATS[fmt]
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise InputError(f"{source}: not a {fmt} file (format is {found!r})")
    if doc.get("version") != version:
        raise InputError(
            f"{source}: {fmt} version {doc.get('version')!r} is not supported (this leafusd reads {version})"
        )
    err = _first_error(doc, load_schema(schema_file))
    if err is not None:
        where = "/".join(str(p) for p in err.absolute_path) or "(top level)"
        raise InputError(f"{source}: {where}: {err.message}")


def _reject_nonfinite(obj: Any, path: str = "") -> None:
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"non-finite number at {path or '(top level)'}")
    if isinstance(obj, dict):
        for k, v in obj.items():
            _reject_nonfinite(v, f"{path}/{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _reject_nonfinite(v, f"{path}/{i}")


def read(path: str | os.PathLike, fmt: str) -> dict:
    """Read and validate a leafusd JSON file. Errors name the file and the problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected a {fmt} JSON file") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file (expected {fmt} JSON)") from None
    if not text.strip():
        raise InputError(f"{path}: the file is empty")

    doc = parse(text, source=path, what=f"a {fmt} file")
    validate(doc, fmt, source=str(path))
    return doc


def parse(text: str, *, source: str | os.PathLike, what: str = "a leafusd file") -> dict:
    """JSON text as a dict, refused (InputError naming ``source``) when it is not JSON, holds NaN or Infinity,
    nests deeper than the parser can follow, or is valid JSON that is not an object."""

    def no_constants(name: str) -> float:
        raise InputError(f"{source}: contains {name}, which is not a valid number here")

    try:
        doc = json.loads(text, parse_constant=no_constants)
    except json.JSONDecodeError as e:
        raise InputError(f"{source}: not valid JSON ({e.msg} at line {e.lineno})") from None
    except RecursionError:
        raise InputError(f"{source}: its JSON nests arrays or objects too deeply to read") from None
    if not isinstance(doc, dict):
        raise InputError(f"{source}: valid JSON, but a {type(doc).__name__}, not an object: not {what}")
    return doc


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
    holds a lock on it (``flock``) until it is renamed or removed: a run that was killed leaves a file that
    nobody holds, which :func:`remove_stale` tells from one that a live process is still writing. (Without
    ``hold`` the name is free when the block starts: some writers, such as USD's, refuse an existing file.)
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
    try:
        if hold:
            fcntl.flock(fd, fcntl.LOCK_EX)  # a new file: nobody else has it, so this does not wait
        else:
            os.close(fd)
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
            os.close(fd)  # after the rename or the removal: the lock is never off a file that is still temporary


def _temp_prefix(path: Path) -> str:
    # the stem is cut so that a legal long name (up to 255 bytes) still has room for the temporary one's
    return f".{path.stem[:100]}."


#: What :func:`tempfile.mkstemp` puts between a temporary name's prefix and its suffix.
_RANDOM = re.compile(r"[a-z0-9_]{8}")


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
        for entry in entries:
            name = entry.name
            if not name.startswith(".") or not entry.is_file(follow_symlinks=False):
                continue
            for end, prefixes in by_suffix.items():
                core = name[: len(name) - len(end)] if name.endswith(end) else None
                if core and _RANDOM.fullmatch(core[-8:]) and core[:-8] in prefixes and _unheld_unlink(entry.path):
                    removed.append(Path(entry.path))
                    break
    return removed


def _unheld_unlink(path: str) -> bool:
    """Remove ``path`` if no process holds a lock on it; True if it was removed."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:  # a live writer holds it
        os.close(fd)
        return False
    try:
        os.unlink(path)  # while locked: no writer can be starting on it
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def write_error(path: Path, error: OSError) -> InputError:
    """An OSError met while writing ``path``, as an InputError naming ``path`` (not a temporary name)."""
    if error.errno == errno.ENOSPC:
        return InputError(f"no space left on the device while writing {path}")
    return InputError(f"{path}: cannot write it ({error.strerror or error})")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path`` and rename it into place."""
    with atomic_path(path, hold=True) as tmp:
        tmp.write_bytes(data)


def write(path: str | os.PathLike, doc: dict, fmt: str) -> None:
    """Validate ``doc`` against its schema, then write it atomically."""
    _reject_nonfinite(doc)
    validate(doc, fmt, source=str(path))
    text = json.dumps(doc, indent=1, allow_nan=False)
    atomic_write_bytes(path, (text + "\n").encode("utf-8"))
