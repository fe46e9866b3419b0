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
from typing import TYPE_CHECKING, Any

import jsonschema_rs
import numpy as np

from ..errors import InputError
from ..resources import resource_dir

if TYPE_CHECKING:
    import jsonschema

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


# ---------------------------------------------------------------------------------------------- validation
# Python's jsonschema walks every number of a document, some 5 µs each: 100 s for a features file of 2.5 M frames.
# Two things keep validation a small part of a command:
# - jsonschema-rs (compiled) gives the verdict, 0.4 s for those 2.5 M frames. A document it accepts is valid.
# - Only for one it refuses (or cannot take, such as NaN or numpy scalars) does jsonschema run, to name the error
#   exactly as before. Its ``items`` is replaced by one that checks an array of plain numbers in one numpy pass
#   and descends only into the elements that may break the schema, so its errors (which, their paths, messages
#   and order) are exactly those of ``jsonschema.Draft202012Validator``, at about a tenth of its time. It is
#   imported only then (0.04 s of every command's start otherwise).

#: Keywords that a "plain numeric" items schema may hold: the checks numpy does, and annotations that check nothing.
_NUMERIC_CHECKS = frozenset({"type", "minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"})
_ANNOTATIONS = frozenset({"description", "title", "$comment"})
#: Integers up to this size are exact in float64, so numpy compares them as Python does.
_EXACT = 2.0**53
_numeric_specs: dict[int, tuple[Any, tuple | None]] = {}


def _numeric_spec(items: Any) -> tuple | None:
    """``(integer, bounds)`` when ``items`` is a plain numeric schema (type number or integer with optional
    bounds, nothing else), where ``bounds`` is a tuple of (keyword, value); None for any other schema."""
    cached = _numeric_specs.get(id(items))
    if cached is not None and cached[0] is items:
        return cached[1]
    spec = None
    if (isinstance(items, dict) and items.get("type") in ("number", "integer")
            and set(items) <= _NUMERIC_CHECKS | _ANNOTATIONS):
        bounds = tuple((k, items[k]) for k in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum")
                       if k in items)
        # a bound numpy would round (a huge int) or that is not a number leaves the array to jsonschema
        if all(type(v) in (int, float) and math.isfinite(v) and abs(v) < _EXACT for _, v in bounds):
            spec = (items["type"] == "integer", bounds)
    _numeric_specs[id(items)] = (items, spec)  # the schema dict is kept, so its id is not reused
    return spec


def _suspects(values: list, integer: bool, bounds: tuple) -> Any:
    """Indices of the elements of ``values`` that may break the numeric schema ``(integer, bounds)``: every
    element not listed surely passes. Bools, strings, None, lists and non-float/int objects (numpy scalars) are
    listed, as are non-finite values and integers too large for float64, so jsonschema decides them."""
    kinds = set(map(type, values))
    try:
        if kinds <= {float, int}:
            x = np.array(values, dtype=np.float64)
            odd = None
        else:
            odd = np.array([type(v) not in (float, int) for v in values], dtype=bool)
            x = np.array([0.0 if o else v for v, o in zip(values, odd, strict=True)], dtype=np.float64)
    except OverflowError:  # an integer beyond float64
        return range(len(values))
    bad = ~np.isfinite(x)
    if odd is not None:
        bad |= odd
    if int in kinds:
        bad |= np.abs(x) >= _EXACT
    if integer and float in kinds:  # leafusd's integer is not a float, even 1.0 (see fast_validator_class)
        bad |= np.array([type(v) is float for v in values], dtype=bool)
    for key, limit in bounds:
        if key == "minimum":
            bad |= x < limit
        elif key == "maximum":
            bad |= x > limit
        elif key == "exclusiveMinimum":
            bad |= x <= limit
        else:
            bad |= x >= limit
    return np.flatnonzero(bad).tolist()


@cache
def fast_validator_class() -> type:
    """Draft 2020-12 with the numpy ``items``; it gives the same errors as ``jsonschema.Draft202012Validator``,
    except that an "integer" is an integer: the standard also takes 1.0 and -0.0, which leafusd would then use as
    counts and indices (``range(-0.0, ...)``, ``np.linspace(..., 2.0)`` raise TypeError)."""
    import jsonschema

    plain_items = jsonschema.Draft202012Validator.VALIDATORS["items"]

    def items(validator, items, instance, schema):
        spec = None
        if type(instance) is list and "prefixItems" not in schema:
            spec = _numeric_spec(items)
        if spec is None:
            yield from plain_items(validator, items, instance, schema)
            return
        for index in _suspects(instance, *spec):
            yield from validator.descend(instance=instance[index], schema=items, path=index)

    def is_integer(checker, value) -> bool:
        return isinstance(value, int) and not isinstance(value, bool)

    types = jsonschema.Draft202012Validator.TYPE_CHECKER.redefine("integer", is_integer)
    return jsonschema.validators.extend(jsonschema.Draft202012Validator, {"items": items}, type_checker=types)


@cache
def validator(schema_file: str) -> jsonschema.protocols.Validator:
    """The jsonschema validator (:func:`fast_validator_class`) of ``schemas/schema_file``, built once."""
    return fast_validator_class()(load_schema(schema_file))


@cache
def _compiled(schema_file: str) -> jsonschema_rs.Validator:
    return jsonschema_rs.validator_for(load_schema(schema_file))


@cache
def _integer_paths(schema_file: str) -> tuple[tuple[str | None, ...], ...]:
    """Where ``schemas/schema_file`` wants an integer: paths of object keys, None for every item of an array."""
    schema = load_schema(schema_file)
    found: list[tuple[str | None, ...]] = []

    def walk(node: Any, path: tuple[str | None, ...], depth: int) -> None:
        if not isinstance(node, dict) or depth > 32:
            return
        if isinstance(node.get("$ref"), str) and node["$ref"].startswith("#/$defs/"):
            walk(schema["$defs"][node["$ref"].removeprefix("#/$defs/")], path, depth + 1)
        if node.get("type") == "integer":
            found.append(path)
        for key, sub in node.get("properties", {}).items():
            walk(sub, (*path, key), depth + 1)
        walk(node.get("items"), (*path, None), depth + 1)
        for sub in [*node.get("oneOf", []), *node.get("anyOf", []), *node.get("allOf", [])]:
            walk(sub, path, depth + 1)

    walk(schema, (), 0)
    return tuple(dict.fromkeys(found))


def _float_where_integer(doc: Any, schema_file: str) -> bool:
    """Whether a float stands where the schema wants an integer (jsonschema-rs, like the standard, takes 2.0)."""
    def values(node: Any, path: tuple[str | None, ...]) -> Iterator[Any]:
        if not path:
            yield node
        elif path[0] is None:
            if type(node) is list:
                if len(path) == 1:  # an array of integers: its types at once
                    if float in set(map(type, node)):
                        yield 0.0
                else:
                    for item in node:
                        yield from values(item, path[1:])
        elif type(node) is dict and path[0] in node:
            yield from values(node[path[0]], path[1:])

    return any(type(v) is float for path in _integer_paths(schema_file) for v in values(doc, path))


def accepts(doc: Any, schema_file: str) -> bool:
    """Whether ``doc`` is valid against ``schemas/schema_file``, by jsonschema-rs, with leafusd's integers (no float
    where an integer is due). True means valid. False means invalid or not decided: it also refuses NaN and
    infinity, and objects JSON has no type for (numpy scalars), which jsonschema may accept; :func:`first_error`
    decides those."""
    try:
        return _compiled(schema_file).is_valid(doc) and not _float_where_integer(doc, schema_file)
    except ValueError:  # "Unsupported type": an object that is none of JSON's
        return False


def first_error(doc: Any, schema_file: str) -> jsonschema.ValidationError | None:
    """The error that jsonschema's ``best_match`` picks among all of ``doc``'s errors against
    ``schemas/schema_file``, or None when it has none."""
    from jsonschema.exceptions import best_match

    return best_match(validator(schema_file).iter_errors(doc))


def _check(doc: Any, schema_file: str, source: str) -> None:
    if accepts(doc, schema_file):
        return
    err = first_error(doc, schema_file)
    if err is not None:
        where = "/".join(str(p) for p in err.absolute_path) or "(top level)"
        raise InputError(f"{source}: {where}: {err.message}")


def check_schema(doc: Any, schema_file: str, *, source: str = "<document>") -> None:
    """Raise :class:`InputError` naming ``source`` and the first problem if ``doc`` breaks ``schemas/schema_file``
    (for files of other tools' formats, which carry no leafusd format and version)."""
    _check(doc, schema_file, source)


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
    _check(doc, schema_file, source)


def _reject_nonfinite(obj: Any, path: str = "") -> None:
    """Raise ValueError naming the first NaN or infinity of ``obj`` (a writer's bug, not the user's input)."""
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
    del text  # as large as the document's numbers: not kept while they are checked and used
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


#: The types whose lists :func:`dumps` hands to the C encoder whole (not ``bool``: its type is not ``int``).
_NUMBER_TYPES = frozenset((float, int))


def dumps(doc: Any) -> str:
    """``json.dumps(doc, indent=1, allow_nan=False)``: the same text, faster.

    With an indent, :mod:`json` encodes in Python, a generator step for every number. Here the dicts and lists
    are walked in Python and each list of plain numbers (most of a leafusd document) goes to the C encoder in one
    call; the one-line list it gives is broken into the lines ``json.dumps`` writes (a number's text holds no
    ``", "``). Anything else is encoded by ``json.dumps`` too, so the errors are of its classes: ValueError on
    NaN, TypeError on what JSON has no type for (a list that holds itself, which no leafusd document does, is a
    RecursionError). A 1.1 MB patterns document: 25-40% less time.
    """
    out: list[str] = []
    _encode(doc, 0, out)
    return "".join(out)


def _encode(obj: Any, level: int, out: list[str]) -> None:
    if isinstance(obj, dict) and obj and all(type(k) is str for k in obj):
        pad = "\n" + " " * (level + 1)
        sep = "{" + pad
        for key, value in obj.items():
            out.append(sep + json.dumps(key) + ": ")
            _encode(value, level + 1, out)
            sep = "," + pad
        out.append("\n" + " " * level + "}")
    elif isinstance(obj, list | tuple) and obj:
        pad = "\n" + " " * (level + 1)
        if set(map(type, obj)) <= _NUMBER_TYPES:
            text = json.dumps(obj, allow_nan=False)
            out.append("[" + pad + text[1:-1].replace(", ", "," + pad) + "\n" + " " * level + "]")
            return
        sep = "[" + pad
        for value in obj:
            out.append(sep)
            _encode(value, level + 1, out)
            sep = "," + pad
        out.append("\n" + " " * level + "]")
    else:  # scalars, empty containers, and dicts with keys JSON must convert (json's rules, re-indented)
        out.append(json.dumps(obj, indent=1, allow_nan=False).replace("\n", "\n" + " " * level))


def rounded(values: np.ndarray, ndigits: int) -> list[float]:
    """``[round(float(v), ndigits) for v in values]``, vectorised, the same floats bit for bit.

    :func:`numpy.round` scales, rounds to an integer and divides back, which is Python's correctly rounded
    result except where the scaled value lands within a rounding error of a half: those few are rounded by
    Python. Infinities and NaN are returned as they are, as Python's ``round`` returns them.

    Parameters
    ----------
    values : array_like of float, any shape (flattened)
    ndigits : int, 0 to 15, the decimals kept

    Returns
    -------
    list of float
    """
    x = np.asarray(values, dtype=np.float64).ravel()
    scale = 10.0**ndigits
    with np.errstate(over="ignore", invalid="ignore"):  # what overflows is rounded by Python below
        scaled = x * scale
        out = np.round(x, ndigits)
        near_half = np.abs(np.abs(scaled - np.floor(scaled)) - 0.5) <= 4 * np.spacing(np.abs(scaled))
    result = out.tolist()
    for i in np.flatnonzero(near_half | (np.abs(scaled) >= 2.0**52)):
        result[i] = round(float(x[i]), ndigits)
    return result


def write(path: str | os.PathLike, doc: dict, fmt: str) -> None:
    """Validate ``doc`` against its schema, then write it atomically."""
    validate(doc, fmt, source=str(path))
    try:
        text = dumps(doc)
    except ValueError:  # a NaN or infinity: say where (the walk costs nothing on documents without one)
        _reject_nonfinite(doc)
        raise
    atomic_write_bytes(path, (text + "\n").encode("utf-8"))
