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


@pytest.mark.slow
def test_another_modules_cached_ufunc_still_loads_after_leafusds_kernels(tmp_path):
    """Only leafusd's own kernels load without numba's compiler set up: a user's cached @vectorize, loaded after
    them, gets numba's full refresh (its ufunc wrapper needs the compiler's registries)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    (tmp_path / "user_ufunc.py").write_text(
        "from numba import vectorize\n\n\n@vectorize(['float64(float64)'], cache=True)\ndef double(a):\n"
        "    return a * 2\n")
    code = ("import sys\nimport numpy as np\nfrom leafusd import som\n"
            "som.train_networks(np.random.default_rng(0).normal(size=(60, 5)), [np.arange(50)], neurons=4, steps=10, "
            "sigma0=1.0, seed=0)\nimport user_ufunc\nprint(user_ufunc.double(np.arange(3.0)).tolist())\n")
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=f"{root}{os.pathsep}{tmp_path}")
    for _ in range(2):  # the first run compiles and caches the ufunc, the second loads it from the cache
        r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 0 and r.stdout.split("\n")[0] == "[0.0, 2.0, 4.0]", r.stderr[-2000:]
    assert list(tmp_path.rglob("*.nbi"))


def test_the_patch_is_held_to_the_numba_releases_it_is_tested_on():
    import re
    import tomllib
    from pathlib import Path

    import numba

    (lo, hi) = jit.TESTED_NUMBA
    deps = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    pin = [re.sub(r"\s", "", d) for d in deps["dependencies"] if re.match(r"numba\b", d)]
    assert pin == [f"numba>={lo[0]}.{lo[1]},<{hi[0]}.{hi[1]}"]
    assert jit.patches("0.60.0") and jit.patches("0.68.1") and jit.patches("0.64.0rc1")
    assert not jit.patches("0.59.1") and not jit.patches("0.69.0") and not jit.patches("1.0.0")
    assert jit.patches(numba.__version__)  # this environment runs the patch, so its tests test it


@pytest.mark.slow
def test_outside_the_tested_releases_cached_kernels_load_with_numbas_own_refresh(tmp_path):
    """The other path of the version check: numba's refresh left as it is sets the compiler up on a cached load
    (numba.np.arraymath imported), and the kernels train bit for bit as with the patch."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys\nimport numpy as np\nfrom leafusd import jit, som\n"
            "if sys.argv[1] == 'other':  # this numba, as if untested\n    jit.TESTED_NUMBA = ((0, 0), (0, 1))\n"
            "w = som.train_networks(np.random.default_rng(0).normal(size=(60, 5)), [np.arange(50)], neurons=4, "
            "steps=10, sigma0=1.0, seed=0)\n"
            "print('numba.np.arraymath' in sys.modules, sum(som._train_kernel.stats.cache_hits.values()), "
            "w.tobytes().hex())\n")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]), NUMBA_CACHE_DIR=str(tmp_path))
    out = {}
    for release in ("tested", "tested", "other"):  # the first fills the cache; the others load from it
        r = subprocess.run([sys.executable, "-c", code, release], env=env, capture_output=True, text=True,
                           timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        out[release] = r.stdout.split()
    assert out["tested"][:2] == ["False", "1"] and out["other"][:2] == ["True", "1"]
    assert out["tested"][2] == out["other"][2]
