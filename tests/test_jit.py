"""leafusd.jit: numba started for leafusd's kernels (the cached-kernel path is tested in test_som.py, on the
SOM's kernels)."""

from __future__ import annotations

import gc

import pytest

from leafusd import jit


@pytest.mark.parametrize("enabled", [True, False])
def test_the_collector_is_paused_while_numba_loads_and_left_as_it_was(enabled):
    before = gc.isenabled()
    (gc.enable if enabled else gc.disable)()
    try:
        with jit.collector_paused():
            assert not gc.isenabled()
        assert gc.isenabled() is enabled
        with pytest.raises(KeyError), jit.collector_paused():
            raise KeyError("x")
        assert gc.isenabled() is enabled
    finally:
        (gc.enable if before else gc.disable)()


def test_first_call_pauses_the_collector_until_the_kernel_is_loaded():
    add_one = jit.njit(lambda a: a + 1)
    with jit.first_call(add_one):
        assert not gc.isenabled()
        assert add_one(1) == 2
    assert gc.isenabled()
    with jit.first_call(add_one):  # loaded now: nothing paused
        assert gc.isenabled()
    with jit.first_call(len):  # not a dispatcher
        assert gc.isenabled()
