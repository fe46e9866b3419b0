"""The bulk USD-text spelling of time samples: exact float32 round trips, through Python and through USD."""

import numpy as np
import pytest
from pxr import Sdf

from leafusd.exchange import usdtext


def special_and_random_float32(n: int = 400_000) -> np.ndarray:
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**32, n, dtype=np.uint64).astype(np.uint32).view(np.float32)
    special = np.array([0.0, -0.0, 1.0, -1.0, 10.0, 0.1, 1e9, 999999999.0, 1e-45, 1.17549435e-38,
                        3.4028235e38, -3.4028235e38, 0.5, 2.0**-24], dtype=np.float32)
    return np.r_[special, bits[np.isfinite(bits)], (rng.random(50_000) * 20 - 10).astype(np.float32)]


def test_every_float32_spelling_reads_back_to_the_same_bits():
    v = special_and_random_float32()
    back = np.array([float(t) for t in usdtext.float_texts(v)]).astype(np.float32)
    assert np.array_equal(back.view(np.uint32), v.view(np.uint32))


def test_spellings_are_nine_digits_at_most_and_plain():
    """Trailing zeros and zero exponents are dropped; a float32 that is not a short decimal keeps nine digits."""
    texts = usdtext.float_texts(np.array([0.0, -0.0, 1.0, 0.5, -0.25, 1e9, 123.456], dtype=np.float32))
    assert texts == ["0", "-0", "1", "5e-1", "-2.5e-1", "1e9", "1.23456001e2"]


def test_usd_parses_the_samples_to_the_same_values():
    rng = np.random.default_rng(3)
    values = np.r_[special_and_random_float32(3 * 40 * 3)[: 3 * 40 * 3]].reshape(3, 40, 3)
    values[1] = rng.normal(size=(40, 3)).astype(np.float32)
    texts = usdtext.frame_samples(values)
    layer = Sdf.Layer.CreateAnonymous(".usda")
    body = "\n".join(f'def "p{i}"\n{{\nfloat3 v.timeSamples = {{\n{t}\n}}\n}}' for i, t in enumerate(texts))
    assert layer.ImportFromString("#usda 1.0\n" + body)
    for i in range(3):
        assert layer.ListTimeSamplesForPath(f"/p{i}.v") == list(range(40))
        got = np.array([layer.QueryTimeSample(f"/p{i}.v", float(f)) for f in range(40)], dtype=np.float32)
        assert np.array_equal(got.view(np.uint32), values[i].view(np.uint32))


@pytest.mark.parametrize("bad, message", [
    (np.zeros((2, 3)), r"not shape \(2, 3\)"),
    (np.full((1, 2, 3), np.nan), "NaN or infinity"),
])
def test_bad_values_are_refused(bad, message):
    with pytest.raises(ValueError, match=message):
        usdtext.frame_samples(bad)


def test_float64_spellings_read_back_within_two_units_in_the_last_place():
    rng = np.random.default_rng(11)
    bits = rng.integers(0, 2**63, 300_000, dtype=np.uint64).view(np.float64)
    v = np.r_[bits[np.isfinite(bits) & (np.abs(bits) > usdtext.TINY)], rng.normal(size=100_000),
              [1.0, -2.0, 0.1, 1e308, 1e-279, 0.9999995238]]
    back = np.array([float(t) for t in usdtext.float_texts(v)])
    assert (np.abs(back - v) <= 2 * np.spacing(np.abs(v))).all()
    assert usdtext.float_texts(np.array([0.5, 1e-300, -3.0])) == ["5e-1", "0", "-3"]
