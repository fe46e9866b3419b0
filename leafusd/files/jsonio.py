"""JSON documents of leafusd: parsed strictly, validated against ``schemas/`` on read and on write (:mod:`.schema`),
written atomically (:mod:`.atomic`).

Reading is two-tier, as validation is. :func:`parse` (the standard library's parser with leafusd's checks) is the
judge: what it refuses, leafusd refuses, with its message. orjson parses four times faster (a 200 MB features file:
3 s against 13 s), and reads every JSON document as :func:`parse` does except in three ways, which
:func:`loads` screens for in the bytes and leaves to :func:`parse`: integers past the int64 range (orjson gives
them as an unsigned integer or a float), nesting deeper than :func:`parse` follows (orjson goes to 1024 levels),
and whatever orjson refuses (NaN, Infinity, numbers past float64, lone surrogates, invalid JSON: the messages are
:func:`parse`'s). Duplicate keys read the same in both: the last one wins.
"""

from __future__ import annotations

import json
import math
import os
import re
from typing import Any

import numpy as np
import orjson

from ..errors import InputError
from ..memory import Need, refuse_over_limit
from . import schema
from .atomic import atomic_write_bytes
from .kind import check_input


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
    doc = read_document(path, what=f"a {fmt} file", expected=f"{fmt} JSON")
    schema.validate(doc, fmt, source=str(path))
    return doc


def read_document(path: str | os.PathLike, *, what: str = "a leafusd file", expected: str = "JSON") -> dict:
    """A JSON file as a dict, not yet validated against a schema (see :func:`loads` for ``what`` and ``expected``).
    A file whose reading would pass the memory limit is refused with the figure, by its size before it is read."""
    path = check_input(path)
    try:
        if path.is_dir():
            raise IsADirectoryError
        refuse_over_reading(path, path.stat().st_size)  # before a byte is read: a 3 GB file is refused by its size
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected a {expected} file") from None
    refuse_over_reading(path, len(data), values=data.count(b",") + 1, containers=data.count(b"[") + data.count(b"{"))
    try:
        return loads(data, source=path, what=what, expected=expected)
    finally:
        del data  # as large as the document's numbers: not kept while they are checked and used


#: What reading a JSON document holds at its peak (measured, rounded up; ``bench/memory_estimates.py`` checks them):
#: 4 B a byte of the file (its bytes, the text the strict parser decodes, and the strings' characters), 48 B a value
#: (a float and its slot in a list; a comma counts one, also inside a string), 224 B an array or object (a small
#: dict), and the screen's blocks before orjson (:data:`_BLOCK`, :data:`_MARKS_BLOCK`).
READ_BYTES_PER_BYTE, READ_BYTES_PER_VALUE, READ_BYTES_PER_CONTAINER = 4, 48, 224
READ_BASE_BYTES = 128 * 2**20


def reading_memory(size: int, *, values: int = 0, containers: int = 0) -> int:
    """Bytes that reading a JSON file of ``size`` bytes holds at its peak, for ``values`` values (commas + 1) in
    ``containers`` arrays and objects (0 when not yet counted: the least a file of that size takes)."""
    return (READ_BASE_BYTES + READ_BYTES_PER_BYTE * size + READ_BYTES_PER_VALUE * values
            + READ_BYTES_PER_CONTAINER * containers)


def refuse_over_reading(path: str | os.PathLike, size: int, *, values: int = 0, containers: int = 0) -> None:
    """Refuse (InputError, with the figure) a JSON file whose reading (:func:`reading_memory`) would pass the memory
    limit: by its size before it is read, by its values and containers once its bytes are in."""
    counted = f", {values:,} values in {containers:,} arrays and objects" if values else ""
    what = f"{path}: reading its {size:,} bytes{counted}"
    refuse_over_limit([Need(what, reading_memory(size, values=values, containers=containers))], what=what,
                      remedy=("the file is larger than leafusd reads", None))


#: Deeper than this, :func:`parse` decides: far below where it stops (Python's recursion limit, 1000 frames, less
#: its caller's) and far above a leafusd document's nesting (5).
FAST_DEPTH = 100
#: An integer of fewer digits is inside int64 (2**63 has 19); a run this long may not be, and :func:`parse` decides.
_LONG_DIGITS = b"1" * 19
_DIGITS = bytes(ord("1") if ord("0") <= i <= ord("9") else ord(" ") for i in range(256))
_BLOCK = 1 << 24  # bytes screened at once: the screen's copies stay small beside the document
_NOT_STRUCTURE = bytes(set(range(256)) - set(b'"[]{}'))
_STEP = np.zeros(256, dtype=np.int8)  # what each bracket does to the depth
_STEP[[ord("["), ord("{")]] = 1
_STEP[[ord("]"), ord("}")]] = -1
_MARKS_BLOCK = 1 << 22  # brackets and quotes counted at once (18 bytes of arrays each)


def loads(data: bytes, *, source: str | os.PathLike, what: str = "a leafusd file", expected: str = "JSON") -> dict:
    """JSON bytes (UTF-8) as a dict, exactly as :func:`parse` reads their text (which it is given whenever orjson
    might read them otherwise, see the module's docstring), refused with :func:`parse`'s errors. ``expected`` names
    what a file that is not UTF-8 text should have been."""
    doc = _fast(data)
    if doc is not None:
        return doc
    try:  # as Path.read_text gives it: universal newlines, which the line of an error counts
        text = data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")
    except UnicodeDecodeError:
        raise InputError(f"{source}: not a text file (expected {expected})") from None
    if not text.strip():
        raise InputError(f"{source}: the file is empty")
    return parse(text, source=source, what=what)


def _fast(data: bytes) -> dict | None:
    """orjson's reading of ``data``, or None when :func:`parse` must decide: a long digit run, an escaped quote
    (which the depth screen cannot place), deep nesting, anything orjson refuses, or JSON that is not an object."""
    if b'\\"' in data or _long_digit_run(data) or _depth(data) > FAST_DEPTH:
        return None
    try:
        doc = orjson.loads(data)
    except orjson.JSONDecodeError:
        return None
    return doc if type(doc) is dict else None


def _long_digit_run(data: bytes) -> bool:
    """Whether ``data`` holds a run of 19 or more digits anywhere (in a string too: a false alarm costs time only)."""
    overlap = len(_LONG_DIGITS) - 1
    return any(_LONG_DIGITS in data[start : start + _BLOCK + overlap].translate(_DIGITS)
               for start in range(0, len(data), _BLOCK))


def _depth(data: bytes) -> int:
    """How deep the arrays and objects of ``data`` nest, brackets inside strings not counted. Exact for JSON without
    an escaped quote (``\\"``), where every quote opens or closes a string. The brackets and quotes are taken in
    blocks, so that a file of nothing else costs no more than a few copies of a block."""
    marks = data.translate(None, _NOT_STRUCTURE)
    deepest = level = quotes = 0
    for start in range(0, len(marks), _MARKS_BLOCK):
        block = np.frombuffer(marks, dtype=np.uint8, count=min(_MARKS_BLOCK, len(marks) - start), offset=start)
        quote = block == ord('"')
        step = np.where((np.cumsum(quote) + quotes) & 1, 0, _STEP[block])  # 0 inside a string
        depth = np.cumsum(step, dtype=np.int64) + level
        deepest, level, quotes = max(deepest, int(depth.max())), int(depth[-1]), quotes + int(quote.sum())
    return deepest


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
    if _SURROGATE_ESCAPE.search(text) and (where := _lone_surrogate(doc)) is not None:
        raise InputError(f"{source}: {where}: a string holds a lone surrogate (\\ud800-\\udfff alone), which is "
                         "not Unicode text (UTF-8 cannot hold it)")
    return doc


#: How a lone surrogate gets into JSON text (escaped: UTF-8 cannot encode one): only then are the strings walked.
_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F]")
_SURROGATES = re.compile("[\ud800-\udfff]")


def _lone_surrogate(obj: Any, path: str = "") -> str | None:
    """The place (``/a/0/b``) of the first string (a key or a value) holding a lone surrogate, or None."""
    if isinstance(obj, str):
        return (path or "(top level)") if _SURROGATES.search(obj) else None
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for k, v in items:
        if isinstance(k, str) and _SURROGATES.search(k):
            return f"{path}/{k!a}"
        if (found := _lone_surrogate(v, f"{path}/{k}")) is not None:
            return found
    return None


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
