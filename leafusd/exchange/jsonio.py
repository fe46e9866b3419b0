"""JSON documents of leafusd: validated against ``schemas/`` on read and on write, written atomically."""

from __future__ import annotations

import errno
import json
import math
import os
import tempfile
from collections.abc import Iterator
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


def _is_integer(checker, value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


#: Draft 2020-12, except that an "integer" is an integer: the standard also takes 1.0 and -0.0, which leafusd would
#: then use as counts and indices (``range(-0.0, ...)``, ``np.linspace(..., 2.0)`` raise TypeError).
Validator = jsonschema.validators.extend(
    jsonschema.Draft202012Validator,
    type_checker=jsonschema.Draft202012Validator.TYPE_CHECKER.redefine("integer", _is_integer))


@cache
def load_schema(name: str) -> dict:
    path = SCHEMA_DIR / name
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def _first_error(doc: Any, schema: dict) -> jsonschema.ValidationError | None:
    validator = Validator(schema)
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
    """JSON text as a dict, refused (InputError naming ``source``) when it is not JSON, holds NaN or Infinity or a
    number that no 64-bit integer or float holds, nests deeper than the parser can follow, or is valid JSON that is
    not an object."""

    def no_constants(name: str) -> float:
        raise InputError(f"{source}: contains {name}, which is not a valid number here")

    def int64(digits: str) -> int:
        # numpy holds no wider integer (a list with one becomes an array of objects); the length test comes first
        # because Python refuses to convert over 4300 digits
        if len(digits) > 20 or not -(2**63) <= int(digits) < 2**63:
            raise InputError(f"{source}: the integer {_short(digits)} is outside the 64-bit range leafusd reads")
        return int(digits)

    def finite(digits: str) -> float:
        value = float(digits)
        if not math.isfinite(value):  # 1e400 reads as inf
            raise InputError(f"{source}: the number {_short(digits)} is too large for a 64-bit float")
        return value

    try:
        doc = json.loads(text, parse_constant=no_constants, parse_int=int64, parse_float=finite)
    except json.JSONDecodeError as e:
        raise InputError(f"{source}: not valid JSON ({e.msg} at line {e.lineno})") from None
    except RecursionError:
        raise InputError(f"{source}: its JSON nests arrays or objects too deeply to read") from None
    if not isinstance(doc, dict):
        raise InputError(f"{source}: valid JSON, but a {type(doc).__name__}, not an object: not {what}")
    return doc


def _short(digits: str) -> str:
    return digits if len(digits) <= 24 else f"{digits[:12]}...{digits[-6:]} ({len(digits)} characters)"


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def finish_temp(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Give a temporary file the permissions of a normally created one and rename it into place."""
    os.chmod(tmp, _umask_mode())
    os.replace(tmp, path)


@contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str | None = None) -> Iterator[Path]:
    """A free temporary name beside ``path`` for a writer to create; renamed onto ``path`` if the block succeeds,
    removed if it fails, so a crash never leaves a half-written file. ``suffix`` defaults to the path's own
    (writers such as USD and OpenCV choose the format by it)."""
    path = Path(path)
    try:
        if path.is_dir():
            raise InputError(f"{path}: is a folder; give a file name to write")
        path.parent.mkdir(parents=True, exist_ok=True)
        # the stem is cut so that a legal long name (up to 255 bytes) still has room for the temporary one's
        fd, name = tempfile.mkstemp(prefix=f".{path.stem[:100]}.", suffix=path.suffix if suffix is None else suffix,
                                    dir=path.parent)
    except OSError as e:
        raise write_error(path, e) from None
    os.close(fd)
    tmp = Path(name)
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


def write_error(path: Path, error: OSError) -> InputError:
    """An OSError met while writing ``path``, as an InputError naming ``path`` (not a temporary name)."""
    if error.errno == errno.ENOSPC:
        return InputError(f"no space left on the device while writing {path}")
    return InputError(f"{path}: cannot write it ({error.strerror or error})")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path`` and rename it into place."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write(path: str | os.PathLike, doc: dict, fmt: str) -> None:
    """Validate ``doc`` against its schema, then write it atomically."""
    _reject_nonfinite(doc)
    validate(doc, fmt, source=str(path))
    text = json.dumps(doc, indent=1, allow_nan=False)
    atomic_write_bytes(path, (text + "\n").encode("utf-8"))
