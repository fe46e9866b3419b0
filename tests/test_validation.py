"""The fast schema validation gives jsonschema's own verdict and errors, on good documents and on broken ones.

``schema.validator`` is jsonschema with an ``items`` that checks arrays of plain numbers with numpy;
``schema.accepts`` asks the compiled jsonschema-rs. Both are held to the plain ``jsonschema.Draft202012Validator``
(with leafusd's one change: an integer is no float, not even 2.0) on many mutated documents: every error (path,
message, keyword, schema path, in order) and the error that ``best_match`` picks must be the same, and a document
the compiled validator accepts must have no error at all.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from leafusd import numeric
from leafusd.errors import InputError
from leafusd.files import jsonio, schema

ROOT = Path(__file__).resolve().parents[1]


def sample(name: str) -> dict:
    return json.loads((ROOT / "samples" / name).read_text())


def small_features(frames: int = 4) -> dict:
    """Two sequences of the sample, cut to their first ``frames`` frames (short arrays keep the plain
    validator, which the tests compare with, quick)."""
    doc = sample("features/maple_small.json")
    doc["sequences"] = doc["sequences"][:2]
    for s in doc["sequences"]:
        for k, v in s.items():
            if isinstance(v, list) and k != "frame_size":
                s[k] = v[:frames]
    return doc


def small_patterns(neurons: int = 4) -> dict:
    doc = sample("patterns/maple.json")
    doc["patterns"] = doc["patterns"][:2]
    for p in doc["patterns"]:
        for k in ("theta", "l1", "l2", "dx", "dy"):
            p[k] = p[k][:neurons]
        p["neurons"] = neurons
    return doc


#: Values put in place of a number: wrong types, values on both sides of the bounds our schemas use (0 and 1, both
#: inclusive and exclusive), floats in integer arrays (1.0 is an integer in JSON Schema), integers too large for
#: float64 or beyond its exact range, NaN and infinity, and numpy scalars (which a writer may hand over).
REPLACEMENTS = ["x", "", True, False, None, [1.0], [], {}, {"a": 1}, -1, -1e-9, 0, 0.0, -0.0, 1, 1.0, 0.5, 1.5,
                2.0, 7, 10**400, -(10**400), 2**53 + 1, -(2**53) - 1, float("nan"), float("inf"), float("-inf"),
                np.float64(1.5), np.float64(-2.0), np.int64(3), np.bool_(True)]


def numeric_arrays(doc, path=()):
    """Paths of the non-empty lists of numbers in ``doc``."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from numeric_arrays(v, (*path, k))
    elif isinstance(doc, list) and doc:
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in doc):
            yield path
        else:
            for i, v in enumerate(doc):
                yield from numeric_arrays(v, (*path, i))


def at(doc, path):
    for p in path:
        doc = doc[p]
    return doc


def mutants(doc: dict):
    """The document with one number replaced, at the first, middle and last index of every numeric array, by
    every value of REPLACEMENTS; then with two or three replaced at once, in different arrays or the same one."""
    arrays = list(numeric_arrays(doc))
    assert len(arrays) >= 10
    for path in arrays:
        n = len(at(doc, path))
        for index in sorted({0, n // 2, n - 1}):
            for value in REPLACEMENTS:
                bad = copy.deepcopy(doc)
                at(bad, path)[index] = value
                yield f"{'/'.join(map(str, path))}/{index} = {value!r}", bad
    rng = np.random.default_rng(16)
    for trial in range(150):
        bad = copy.deepcopy(doc)
        picks = []
        for _ in range(int(rng.integers(2, 4))):
            path = arrays[int(rng.integers(len(arrays)))]
            values = at(bad, path)
            index = int(rng.integers(len(values)))
            value = REPLACEMENTS[int(rng.integers(len(REPLACEMENTS)))]
            values[index] = value
            picks.append(f"{'/'.join(map(str, path))}/{index} = {value!r}")
        yield f"mixed {trial}: " + ", ".join(picks), bad


def described(errors):
    return [(list(e.absolute_path), e.message, e.validator, list(e.schema_path)) for e in errors]


CASES = [("features.schema.json", small_features), ("patterns.schema.json", small_patterns)]
#: The plain validator with leafusd's integers, which the standard's 2.0 and -0.0 would make counts and indices of
STRICT = jsonschema.validators.extend(jsonschema.Draft202012Validator, type_checker=(
    jsonschema.Draft202012Validator.TYPE_CHECKER.redefine(
        "integer", lambda checker, v: isinstance(v, int) and not isinstance(v, bool))))


@pytest.mark.parametrize("schema_file, make", CASES, ids=[c[0] for c in CASES])
@pytest.mark.slow
def test_fast_validation_gives_the_plain_validators_verdict_and_errors(schema_file, make):
    plain = STRICT(schema.load_schema(schema_file))
    fast = schema.validator(schema_file)
    good = make()
    assert schema.accepts(good, schema_file) and schema.first_error(good, schema_file) is None
    refused = accepted = 0
    for what, doc in mutants(good):
        plain_errors, fast_errors = list(plain.iter_errors(doc)), list(fast.iter_errors(doc))
        want = described(plain_errors)
        assert described(fast_errors) == want, what
        best_plain = jsonschema.exceptions.best_match(plain_errors)
        best_fast = jsonschema.exceptions.best_match(fast_errors)  # what schema.first_error returns
        assert (best_fast is None) == (best_plain is None), what
        if best_plain is not None:
            assert (list(best_fast.absolute_path), best_fast.message) == \
                   (list(best_plain.absolute_path), best_plain.message), what
        if schema.accepts(doc, schema_file):
            assert want == [], f"jsonschema-rs accepted a document that jsonschema refuses: {what}"
        refused += bool(want)
        accepted += not want
    assert refused > 500 and accepted > 500  # many of both kinds: not a comparison of empty lists


def test_the_error_named_is_jsonschemas_first_match(tmp_path):
    """Through the reader: the message names the file, the path and the problem, as jsonschema words it."""
    doc = small_features(frames=10)
    doc["sequences"][1]["frames"][5] = 5.5
    doc["sequences"][1]["l1"][-1] = "12"
    path = tmp_path / "features.json"
    path.write_text(json.dumps(doc))
    last = len(doc["sequences"][1]["l1"]) - 1
    with pytest.raises(InputError) as e:
        jsonio.read(path, "leafusd.features")
    assert str(e.value) == f"{path}: sequences/1/l1/{last}: '12' is not of type 'number'"
    doc["sequences"][1]["l1"][-1] = 12.0
    doc["sequences"][0]["elongation"][0] = 0.99
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError) as e:
        jsonio.read(path, "leafusd.features")
    assert str(e.value) == f"{path}: sequences/1/frames/5: 5.5 is not of type 'integer'"


def test_integral_floats_and_huge_integers_are_what_leafusd_says():
    """leafusd's integer takes no 2.0 or -0.0 (the standard's does); a bool is no number; integers beyond float64
    are compared exactly. jsonschema-rs alone would take the floats: accepts() looks for them."""
    doc = small_features()
    frames = doc["sequences"][0]["frames"]
    for integral in (3.0, -0.0):
        frames[3] = integral
        assert not schema.accepts(doc, "features.schema.json")
        assert schema.first_error(doc, "features.schema.json").message == f"{integral!r} is not of type 'integer'"
    doc["sequences"][0]["frame_size"][1] = 420.0
    frames[3] = 3
    assert schema.first_error(doc, "features.schema.json").message == "420.0 is not of type 'integer'"
    doc["sequences"][0]["frame_size"][1] = 420
    assert schema.accepts(doc, "features.schema.json")
    frames[3] = 10**400
    assert schema.first_error(doc, "features.schema.json") is None
    frames[3] = -(10**400)
    assert schema.first_error(doc, "features.schema.json").message.endswith("is less than the minimum of 0")
    frames[3] = True
    assert schema.first_error(doc, "features.schema.json").message == "True is not of type 'integer'"


def test_a_writer_names_a_nan_with_its_path(tmp_path):
    doc = small_patterns(neurons=8)
    doc["patterns"][1]["dy"][4] = float("nan")
    with pytest.raises(ValueError, match="non-finite number at /patterns/1/dy/4"):
        jsonio.write(tmp_path / "p.json", doc, "leafusd.patterns")
    assert list(tmp_path.iterdir()) == []


def test_rounded_is_pythons_round_bit_for_bit():
    rng = np.random.default_rng(4)
    for ndigits in (3, 4, 6):
        ties = (rng.integers(-10**7, 10**7, 20_000) + 0.5) / 10**ndigits  # halves, and their neighbours
        x = np.concatenate([rng.normal(0, 1, 20_000) * 10.0 ** rng.integers(-8, 14, 20_000), ties,
                            np.nextafter(ties, np.inf), np.nextafter(ties, -np.inf),
                            [0.0, -0.0, 5e-324, 1e300, -1e300, np.inf, -np.inf, 2.675, 0.03125, -0.00005]])
        got = np.array(numeric.rounded(x, ndigits))
        want = np.array([round(float(v), ndigits) for v in x])
        assert np.array_equal(got.view(np.int64), want.view(np.int64))
    assert np.isnan(numeric.rounded([np.nan], 4)[0])
    # any shape, flattened; -1.99995 is -1.99994999... in binary
    assert numeric.rounded(np.array([[1.23456, 2.0], [3.00015, -1.99995]]), 4) == [1.2346, 2.0, 3.0002, -1.9999]


_SCALARS = (st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=False, allow_infinity=False)
            | st.text(max_size=5))
_DOCS = st.recursive(_SCALARS, lambda inner: st.lists(inner, max_size=6) | st.tuples(inner, inner)
                     | st.lists(st.floats(allow_nan=False, allow_infinity=False) | st.integers(), max_size=8)
                     | st.dictionaries(st.text(max_size=4), inner, max_size=5)
                     | st.dictionaries(st.integers(0, 9) | st.none() | st.booleans(), inner, max_size=3),
                     max_leaves=40)


@settings(max_examples=400, deadline=None)
@given(_DOCS)
def test_dumps_writes_what_json_dumps_writes(doc):
    assert jsonio.dumps(doc) == json.dumps(doc, indent=1, allow_nan=False)


def test_dumps_refuses_what_json_dumps_refuses():
    for bad in ([1.0, float("nan")], {"a": [float("inf")]}, {"a": {"b": float("-inf")}}):
        with pytest.raises(ValueError):
            jsonio.dumps(bad)
    with pytest.raises(TypeError):
        jsonio.dumps({"a": [object()]})
    for doc in (json.loads((ROOT / "samples" / "patterns" / "maple.json").read_text()), [], {}, [[]], {"a": {}}):
        assert jsonio.dumps(doc) == json.dumps(doc, indent=1)
