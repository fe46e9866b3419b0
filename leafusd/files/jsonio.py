"""JSON documents of leafusd: parsed strictly, validated against ``schemas/`` on read and on write (:mod:`.schema`),
written atomically (:mod:`.atomic`)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from ..errors import InputError
from . import schema
from .atomic import atomic_write_bytes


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
    schema.validate(doc, fmt, source=str(path))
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


def write(path: str | os.PathLike, doc: dict, fmt: str) -> None:
    """Validate ``doc`` against its schema, then write it atomically."""
    schema.validate(doc, fmt, source=str(path))
    try:
        text = dumps(doc)
    except ValueError:  # a NaN or infinity: say where (the walk costs nothing on documents without one)
        _reject_nonfinite(doc)
        raise
    atomic_write_bytes(path, (text + "\n").encode("utf-8"))
