"""The two-tier validation of leafusd's JSON documents against ``schemas/``: jsonschema-rs gives the verdict, and
only a document it refuses goes to jsonschema, which names the error."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from functools import cache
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
