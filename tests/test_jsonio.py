"""leafusd.files.jsonio's two-tier reader: orjson where it reads a document as the strict parser does, the strict
parser (the judge, with its messages) for everything else. One test per check orjson does not make itself."""

from __future__ import annotations

import json
import math
import re
import struct
from pathlib import Path

import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from leafusd.errors import InputError
from leafusd.files import jsonio

ROOT = Path(__file__).resolve().parents[1]


def strict(data: bytes):
    """What the strict parser alone makes of ``data``: the document, or its error's message."""
    try:
        return jsonio.parse(data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n"), source="x")
    except InputError as e:
        return str(e)


def two_tier(data: bytes):
    try:
        return jsonio.loads(data, source="x")
    except InputError as e:
        return str(e)


def same_bits(a, b) -> bool:
    """Equal documents whose floats are equal bit for bit (-0.0 is not 0.0) and whose ints are ints."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return struct.pack("<d", a) == struct.pack("<d", b)
    if isinstance(a, dict):
        return list(a) == list(b) and all(same_bits(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(same_bits(x, y) for x, y in zip(a, b, strict=True))
    return a == b


@pytest.mark.parametrize("path", sorted((ROOT / "samples").rglob("*.json")), ids=lambda p: p.name)
def test_the_samples_read_fast_and_the_same(path):
    data = path.read_bytes()
    fast = jsonio._fast(data)
    assert fast is not None, "a leafusd document takes the fast path"
    assert same_bits(fast, strict(data))


numbers = st.one_of(st.floats(allow_nan=False, allow_infinity=False).map(repr),
                    st.integers(-(10**18) + 1, 10**18 - 1).map(str),
                    st.from_regex(r"-?(0|[1-9][0-9]{0,16})(\.[0-9]{1,17})?([eE][-+]?[0-9]{1,3})?", fullmatch=True))


@settings(max_examples=300, deadline=None)
@given(st.lists(numbers, min_size=1, max_size=20))
def test_numbers_read_the_same_bit_for_bit(texts):
    data = ('{"v": [' + ", ".join(texts) + "]}").encode()
    expected = strict(data)
    got = two_tier(data)
    assert same_bits(got, expected), (texts, got, expected)


@pytest.mark.parametrize("token", ["9223372036854775808", "18446744073709551615", "18446744073709551616",
                                   "-9223372036854775809", "1" + "0" * 30])
def test_an_integer_past_int64_is_refused_as_the_strict_parser_refuses_it(token):
    data = f'{{"v": [1, {token}]}}'.encode()
    assert isinstance(orjson.loads(data)["v"][1], int | float)  # orjson alone reads it, as u64 or a float
    assert re.search(r"the integer .* is outside the 64-bit range leafusd reads", two_tier(data))
    assert two_tier(data) == strict(data)


def test_the_int64_ends_and_long_digit_runs_in_strings_still_read():
    data = b'{"a": 9223372036854775807, "b": -9223372036854775808, "c": "id 12345678901234567890"}'
    assert jsonio._fast(data) is None  # 19 digits or more: the strict parser decides
    assert two_tier(data) == {"a": 2**63 - 1, "b": -(2**63), "c": "id 12345678901234567890"}
    assert jsonio._fast(b'{"a": 999999999999999999}') == {"a": 999999999999999999}  # 18 digits: fast


def test_nesting_past_what_the_strict_parser_follows_is_refused():
    deep = b'{"v": ' + b"[" * 1010 + b"]" * 1010 + b"}"
    assert orjson.loads(deep)  # orjson alone goes to 1024 levels
    assert two_tier(deep) == "x: its JSON nests arrays or objects too deeply to read" == strict(deep)


def test_nesting_is_counted_outside_strings_and_deep_documents_go_to_the_strict_parser():
    shallow = b'{"a": "' + b"[{" * 500 + b'", "b": [[1]]}'
    assert jsonio._depth(shallow) == 3
    assert jsonio._fast(shallow) == strict(shallow)
    depth = jsonio.FAST_DEPTH + 1
    nested = b'{"v": ' + b"[" * (depth - 1) + b"]" * (depth - 1) + b"}"
    assert jsonio._depth(nested) == depth
    assert jsonio._fast(nested) is None
    assert same_bits(two_tier(nested), strict(nested))


@pytest.mark.parametrize(("token", "message"), [
    ("NaN", "x: contains NaN, which is not a valid number here"),
    ("Infinity", "x: contains Infinity, which is not a valid number here"),
    ("-Infinity", "x: contains -Infinity, which is not a valid number here"),
    ("1e400", "x: the number 1e400 is too large for a 64-bit float"),
    ("-2.5e308", "x: the number -2.5e308 is too large for a 64-bit float"),
])
def test_what_orjson_refuses_gets_the_strict_parsers_message(token, message):
    data = f'{{"v": [1, {token}]}}'.encode()
    assert two_tier(data) == message == strict(data)


def test_duplicate_keys_read_as_the_strict_parser_reads_them():
    data = b'{"a": 1, "b": 2, "a": 3}'
    fast = jsonio._fast(data)
    assert fast == {"a": 3, "b": 2} and list(fast) == ["a", "b"]
    assert list(json.loads(data)) == ["a", "b"]


def test_lone_surrogates_and_escaped_quotes_read_as_the_strict_parser_reads_them():
    for data in (b'{"a": "\\ud800"}', b'{"a": "say \\"[\\" "}'):
        assert same_bits(two_tier(data), strict(data))
        assert jsonio._fast(data) is None
    # refused by both tiers alike (issue 26: a lone surrogate is no text any file can be written with)
    assert "a string holds a lone surrogate" in two_tier(b'{"a": "\\ud800"}')


@pytest.mark.parametrize("data", [b'{\r"a": 1,\r}', b'{\r\n"a": 1,\r\n}', b'{"a": 1} x', b"[1, 2]", b'"text"',
                                  b"\xef\xbb\xbf{}"])
def test_invalid_json_and_other_values_get_the_strict_parsers_message(data):
    assert two_tier(data) == strict(data)
    assert isinstance(strict(data), str)
    if data.startswith(b"{\r"):
        assert strict(data).endswith("at line 3)")  # the line, counted as in a text file read with newlines


@pytest.mark.parametrize(("data", "message"), [(b"", "the file is empty"), (b" \n\t", "the file is empty"),
                                               (b'{"a": "\xff"}', "not a text file (expected leafusd.features JSON)")])
def test_empty_and_non_text_files_are_named(tmp_path, data, message):
    path = tmp_path / "f.json"
    path.write_bytes(data)
    with pytest.raises(InputError, match=re.escape(f"{path}: {message}")):
        jsonio.read(path, "leafusd.features")


def test_read_gives_the_strict_parsers_document():
    path = ROOT / "samples" / "features" / "maple_small.json"
    doc = jsonio.read(path, "leafusd.features")
    assert same_bits(doc, strict(path.read_bytes()))
    assert all(math.isfinite(v) for s in doc["sequences"] for v in s["cx"])


def depth_by_hand(data: bytes) -> int:
    deepest = level = 0
    inside = False
    for c in data.decode():
        if c == '"':
            inside = not inside
        elif not inside and c in "[{":
            level += 1
            deepest = max(deepest, level)
        elif not inside and c in "]}":
            level -= 1
    return deepest


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet='[]{}"a1', max_size=80), st.integers(1, 9))
def test_the_screens_see_across_their_blocks(text, block):
    data = text.encode()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(jsonio, "_MARKS_BLOCK", block)
        patch.setattr(jsonio, "_BLOCK", block)
        assert jsonio._depth(data) == depth_by_hand(data)
        assert jsonio._long_digit_run(data) == ("1" * 19 in text)
