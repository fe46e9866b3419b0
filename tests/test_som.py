"""The 1-D SOM trainer: determinism, the compiled kernel against the numpy reference, what a trained map is,
the paper's claim about the neighbourhood radius, and option checks."""

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numba
import numpy as np
import pytest

from leafusd import som

ROOT = Path(__file__).resolve().parents[1]

D = 5


def curve_samples(n=400, seed=0):
    """Noisy points along a smooth open 1-D curve in 5-D, with the curve parameter of each point."""
    rng = np.random.default_rng(seed)
    s = np.sort(rng.random(n))
    pts = np.stack([np.cos(np.pi * s), np.sin(np.pi * s), s, s**2, 0.3 * np.sin(2 * np.pi * s)], axis=1)
    return pts + rng.normal(0.0, 0.01, pts.shape), s


def motion_sequences(n_seq=12, seed=0):
    """Sinusoid-like 5-D sequences (theta, l1, l2, dx, dy stand-ins) of 50-70 frames, each with its own phase,
    amplitude and offsets, plus sensor-like noise. Returns the stacked vectors and each sequence's row range."""
    rng = np.random.default_rng(seed)
    seqs = []
    for _ in range(n_seq):
        ang = np.linspace(0.0, 1.5 * np.pi, int(rng.integers(50, 71))) + rng.uniform(0.0, 2 * np.pi)
        amp, size, drift = rng.uniform(0.5, 1.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
        f = np.stack(
            [
                amp * np.sin(ang),
                size + 0.3 * amp * np.cos(ang),
                -size + 0.2 * np.sin(2 * ang),
                amp * np.cos(ang) + drift,
                drift + 0.3 * np.sin(2 * ang + 1.0),
            ],
            axis=1,
        )
        seqs.append(f + rng.normal(0.0, 0.03, f.shape))
    bounds = np.cumsum([0] + [len(f) for f in seqs])
    return np.concatenate(seqs), [np.arange(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def subsets(ranges, networks, per_net=3, seed=5):
    """Each network's training set: the rows of ``per_net`` distinct random sequences."""
    rng = np.random.default_rng(seed)
    return [
        np.concatenate([ranges[i] for i in rng.choice(len(ranges), per_net, replace=False)]) for _ in range(networks)
    ]


def pattern_distance(a, b):
    """Mean neuron-wise distance of two maps read along the line; a 1-D map has no preferred direction, so the
    better of the two orientations counts."""
    return min(np.linalg.norm(a - b, axis=1).mean(), np.linalg.norm(a - b[::-1], axis=1).mean())


def align(maps):
    """The maps, each turned to read in the direction closest to the first one."""
    flip = [np.linalg.norm(m[::-1] - maps[0], axis=1).mean() < np.linalg.norm(m - maps[0], axis=1).mean() for m in maps]
    return np.array([m[::-1] if f else m for m, f in zip(maps, flip, strict=True)])


@pytest.fixture(scope="module")
def small():
    """A small problem: 4 networks on overlapping random subsets of 300 vectors."""
    rng = np.random.default_rng(7)
    x = rng.normal(size=(300, D))
    sets = [rng.choice(300, size, replace=False) for size in (40, 80, 120, 17)]
    return x, sets


KW = dict(neurons=12, steps=1500, sigma0=4.0)


def test_same_seed_same_weights_and_other_seed_differs(small):
    x, sets = small
    a = som.train_networks(x, sets, **KW, seed=11)
    b = som.train_networks(x, sets, **KW, seed=11)
    c = som.train_networks(x, sets, **KW, seed=12)
    assert a.shape == (4, 12, D) and a.dtype == np.float64
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize(
    ("sigma0", "floor"),
    [
        (4.0, som.SIGMA_FLOOR),
        # 0.7 trains at the floor throughout, 2.0 reaches it part-way, 6.0 ends above it
        (np.array([0.7, 2.0, 6.0, 2.0]), som.SIGMA_FLOOR),
        (np.array([0.7, 2.0, 6.0, 2.0]), 0.0),
    ],
    ids=["shared", "per-network", "per-network-unfloored"],
)
def test_kernel_matches_numpy_reference(small, sigma0, floor):
    x, sets = small
    kw = dict(KW, sigma0=sigma0, sigma_floor=floor)
    fast = som.train_networks(x, sets, **kw, seed=3)
    ref = som.train_networks(x, sets, **kw, seed=3, backend="numpy")
    assert np.max(np.abs(fast - ref)) < 1e-9


@pytest.mark.parametrize(
    "sigma0",
    [4.0, np.array([0.7, 2.0, 6.0, 2.0, 0.7, 9.0, 2.0]), np.array([3.0, 5.0, 7.0, 9.0, 11.0, 13.0, 15.0])],
    ids=["one group", "groups shared across blocks", "a group a network"],
)
def test_any_thread_count_gives_the_same_bits(small, sigma0):
    """The networks are cut into one block a thread; 7 networks over 2 or 3 threads are uneven blocks, and a
    sigma group whose networks sit in two blocks gets a table in each. None of it may change a bit."""
    x, sets = small
    sets = sets + sets[:3]  # 7 networks
    kw = dict(KW, sigma0=sigma0, steps=700, seed=5)
    one = som.train_networks(x, sets, **kw, threads=1)
    for threads in (2, 3, 7, 64):  # 64: more than numba has threads, and than there are networks
        assert som.train_networks(x, sets, **kw, threads=threads).tobytes() == one.tobytes(), threads
    assert np.max(np.abs(one - som.train_networks(x, sets, **kw, backend="numpy"))) < 1e-9


def test_the_kernel_gets_one_block_of_networks_a_thread(small, monkeypatch):
    x, sets = small
    sets = sets + sets[:1]  # 5 networks
    seen = []
    kernel = som._train_kernel

    def spy(*args):
        seen.append((args[-1].tolist(), numba.get_num_threads()))
        return kernel(*args)

    before = numba.get_num_threads()
    monkeypatch.setattr(som, "_train_kernel", spy)
    som.train_networks(x, sets, **KW, seed=1, threads=2)
    som.train_networks(x, sets, **KW, seed=1, threads=1)
    som.train_networks(x, sets[:1], **KW, seed=1, threads=2)
    assert seen == [([0, 2, 5], 2), ([0, 5], 1), ([0, 1], 1)]
    assert numba.get_num_threads() == before  # the caller's setting is left as it was


@pytest.mark.parametrize("threads", [0, -1, 1.5, True])
def test_a_bad_thread_count_is_refused(small, threads):
    x, sets = small
    with pytest.raises(ValueError, match=r"^threads must be"):
        som.train_networks(x, sets, **KW, seed=1, threads=threads)


CHILD = """
import sys
import numpy as np
from leafusd import som
rng = np.random.default_rng(0)
x = rng.normal(size=(200, 5))
w = som.train_networks(x, [np.arange(50), np.arange(100, 200), np.arange(30, 90)], neurons=9, steps=300,
                       sigma0=np.array([2.0, 3.0, 2.0]), seed=2)
som.best_matching(w[0], x)
sys.stdout.buffer.write(w.tobytes())
"""


def _child(code, **env):
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                       env=dict(os.environ, PYTHONPATH=str(ROOT), **env))
    assert r.returncode == 0, r.stderr.decode()
    return r.stdout


@pytest.mark.slow
def test_numba_thread_count_of_the_process_changes_no_bit():
    assert _child(CHILD, NUMBA_NUM_THREADS="1") == _child(CHILD, NUMBA_NUM_THREADS="2")


@pytest.mark.slow
def test_a_process_runs_cached_kernels_without_numbas_compiler_and_still_compiles():
    """jit.start: a process that loads the kernels from numba's cache sets up no compiler (numba.np.arraymath,
    scipy.linalg stay unimported) and trains bit for bit as this process does; afterwards numba still compiles a
    new function in full (np.dot against scipy's BLAS) and the kernels still run."""
    code = CHILD.replace("sys.stdout.buffer.write(w.tobytes())", """
print("numba.np.arraymath" in sys.modules, "scipy.linalg" in sys.modules,
      sum(som._train_kernel.stats.cache_hits.values()), sum(som._best_matching_kernel.stats.cache_hits.values()))
import numba
a = np.arange(12.0).reshape(3, 4)
print(np.array_equal(numba.njit(lambda p, q: np.dot(p, q))(a, a.T), a @ a.T), "scipy.linalg" in sys.modules)
again = som.train_networks(x, [np.arange(50), np.arange(100, 200), np.arange(30, 90)], neurons=9, steps=300,
                           sigma0=np.array([2.0, 3.0, 2.0]), seed=2)
print(again.tobytes().hex())
""")
    here = _child(CHILD)  # fills numba's cache if it is empty
    out = _child(code).decode().split("\n")
    assert out[0].split() == ["False", "False", "1", "1"]  # both loaded from the cache, no compiler set up
    assert out[1].split() == ["True", "True"]
    assert bytes.fromhex(out[2]) == here


@pytest.mark.slow
def test_a_process_with_an_empty_cache_compiles_the_kernels_in_full(tmp_path):
    """The first run after an install: jit.start's cache loads find nothing, and numba's compiler, set up in full
    then, compiles kernels that train bit for bit as the cached ones."""
    assert _child(CHILD, NUMBA_CACHE_DIR=str(tmp_path)) == _child(CHILD)
    assert list(tmp_path.rglob("*.nbi"))  # it compiled, and cached what it compiled


def test_a_process_forked_after_training_trains_too():
    """synth, extract and render fork their workers (leafusd.parallel, "fork"), maybe after this process trained:
    a worker that trains must not be killed or hang (GNU OpenMP's threads do not survive a fork)."""
    code = CHILD.replace("sys.stdout.buffer.write(w.tobytes())", """
from leafusd.parallel import ordered_map
def again(_):
    return som.train_networks(x, [np.arange(50), np.arange(100, 200), np.arange(30, 90)], neurons=9, steps=300,
                              sigma0=np.array([2.0, 3.0, 2.0]), seed=2, threads=2).tobytes()
print(all(b == w.tobytes() for b in ordered_map(again, range(2), jobs=2)))
""")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_NUM_THREADS="2"))
    assert r.returncode == 0 and r.stdout.split() == ["True"], r.stderr


@pytest.mark.slow
def test_two_python_threads_may_train_at_once():
    """The fork-safe thread pool takes one caller at a time (numba aborts the process on a second): trainings
    from two Python threads wait for each other. In a child process, since a failure is an abort."""
    code = CHILD.replace("sys.stdout.buffer.write(w.tobytes())", """
from concurrent.futures import ThreadPoolExecutor
def again(_):
    return som.train_networks(x, [np.arange(50), np.arange(100, 200), np.arange(30, 90)], neurons=9, steps=3000,
                              sigma0=np.array([2.0, 3.0, 2.0]), seed=2, threads=2).tobytes()
with ThreadPoolExecutor(2) as pool:
    got = list(pool.map(again, range(4)))
print(len(set(got)) == 1)
""")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_NUM_THREADS="2"))
    assert r.returncode == 0 and r.stdout.split() == ["True"], r.stderr


def test_numpy_fallback_warns_once_and_gives_the_same_weights(small, monkeypatch):
    x, sets = small
    monkeypatch.setattr(som, "_train_kernel", None)
    monkeypatch.setattr(som, "_warned_no_numba", False)
    with pytest.warns(RuntimeWarning, match="pip install numba"):
        a = som.train_networks(x, sets, **KW, seed=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        som.train_networks(x, sets, **KW, seed=3)
    assert np.array_equal(a, som.train_networks(x, sets, **KW, seed=3, backend="numpy"))


def test_schedule_is_exponential_between_its_end_points():
    a = som.schedule(0.5, 0.01, 101)
    assert a.shape == (101,)
    assert a[0] == 0.5 and a[-1] == pytest.approx(0.01, rel=1e-12)
    assert np.allclose(a[1:] / a[:-1], (0.01 / 0.5) ** (1 / 100))  # a constant factor per step
    s = som.schedule(np.array([8.0, 2.0]), np.array([2.0, 0.5]), 5)
    assert s.shape == (2, 5)
    assert np.allclose(s[:, -1], [2.0, 0.5]) and np.allclose(s[:, 0], [8.0, 2.0])
    assert np.array_equal(som.schedule(3.0, 1.0, 1), [3.0])


def test_sigma_floor_is_where_a_neighbour_gets_half_the_winner_update():
    # The criterion: h(1) = exp(-1 / (2 sigma**2)) = 1/2 at the floor, so sigma = 1 / sqrt(2 ln 2).
    assert som.NEIGHBOUR_SHARE == 0.5
    assert np.exp(-1.0 / (2.0 * som.SIGMA_FLOOR**2)) == pytest.approx(som.NEIGHBOUR_SHARE, rel=1e-12)
    assert som.SIGMA_FLOOR == pytest.approx(0.8493218002880191, rel=1e-12)
    # The bound the criterion rests on: the gap to a neighbour stays within (1 - rho) / rho of the winner's error,
    # which is 1 at the floor, and grows fast below it.
    def bound(sigma):
        rho = np.exp(-1.0 / (2.0 * sigma**2))
        return (1 - rho) / rho

    assert bound(som.SIGMA_FLOOR) == pytest.approx(1.0)
    assert bound(1.0) < 1 < 6 < bound(0.5) < bound(0.25)
    assert bound(0.25) > 2900


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("sigma0", [0.1, 0.5, som.SIGMA_FLOOR])
def test_a_start_below_the_floor_trains_at_the_floor(backend, sigma0):
    """One step from known weights: the winner moves by alpha0, its neighbours by half of that, at any start."""
    rng = np.random.default_rng(3)
    x, sets = rng.normal(size=(50, D)), [np.arange(50)]
    kw = dict(neurons=9, steps=1, alpha0=0.5, sigma0=sigma0, seed=8)
    w1 = som.train_networks(x, sets, **kw, backend=backend)[0]
    _, w0, rows, *_ = som._prepare(x, sets, 9, 1, 0.5, 0.01, sigma0, 0.25, 8)
    pull = x[rows[0, 0]] - w0[0]  # (N, d): x - m_i before the step
    share = ((w1 - w0[0]) / pull).mean(axis=1) / 0.5  # h_ci, the same in every dimension
    c = int(np.argmax(share))
    expected = np.exp(-((np.arange(9) - c) ** 2) / (2 * som.SIGMA_FLOOR**2))
    assert np.allclose(share, expected, rtol=1e-9, atol=1e-12)
    assert share[c] == pytest.approx(1.0) and share[c + 1 if c < 8 else c - 1] == pytest.approx(0.5)


def test_sigma_schedule_is_floored_and_decays_as_before_above_the_floor():
    steps, floor = 1001, som.SIGMA_FLOOR
    for sigma0 in (0.1, 0.5, floor, 1.0, 3.0, floor / 0.25, 4.0, 15.0, 40.0):
        s = som.sigma_schedule(sigma0, steps)
        plain = som.schedule(sigma0, sigma0 * 0.25, steps)  # the unfloored exponential
        assert s.shape == (steps,)
        assert s.min() >= floor  # never below the floor
        assert s[-1] == pytest.approx(max(sigma0 * 0.25, floor), rel=1e-12)
        above = plain >= floor
        assert np.array_equal(s[above], plain[above])  # the decay is untouched where it is above the floor
        assert np.all(s[~above] == floor)  # and held there once it reaches it
        assert np.all(np.diff(s) <= 0)
    assert np.array_equal(som.sigma_schedule(15.0, steps), som.schedule(15.0, 3.75, steps))
    assert np.array_equal(som.sigma_schedule(0.5, 7), np.full(7, floor))
    assert np.array_equal(som.sigma_schedule(0.5, 7, sigma_floor=0.0), som.schedule(0.5, 0.125, 7))
    # per network, as the trainers use it
    s = som.sigma_schedule(np.array([0.5, 2.0, 8.0]), 11, sigma_ratio=0.5)
    assert s.shape == (3, 11)
    assert np.allclose(s[:, -1], [floor, 1.0, 4.0]) and np.allclose(s[:, 0], [floor, 2.0, 8.0])
    with pytest.raises(ValueError, match="sigma_floor"):
        som.sigma_schedule(1.0, 5, sigma_floor=-1.0)
    with pytest.raises(ValueError, match="floor"):
        som.schedule(1.0, 0.5, 5, floor=float("nan"))


def test_the_floor_changes_nothing_when_sigma_ends_above_it(small):
    x, sets = small
    kw = dict(KW, seed=5)  # sigma 4 -> 1, above the floor throughout
    assert np.array_equal(som.train_networks(x, sets, **kw), som.train_networks(x, sets, **kw, sigma_floor=0.0))
    low = dict(kw, sigma0=1.0)  # 1 -> 0.25: the floor acts
    assert not np.allclose(som.train_networks(x, sets, **low), som.train_networks(x, sets, **low, sigma_floor=0.0))


def test_quantization_error_is_mean_distance_to_best_matching_neuron():
    x = np.array([[0.0, 0.0], [1.0, 0.0], [4.0, 0.0]])
    w = np.array([[[0.0, 0.0], [3.0, 0.0]]])
    qe = som.quantization_error(w, x, [np.array([0, 1, 2])])
    assert qe.shape == (1,)
    assert qe[0] == pytest.approx((0.0 + 1.0 + 1.0) / 3)


def test_trained_map_approximates_its_data_and_is_topologically_ordered():
    x, s = curve_samples()
    sets = [np.arange(len(x))]
    kw = dict(neurons=30, steps=6000, sigma0=5.0, seed=2)
    w = som.train_networks(x, sets, **kw)
    init = som._prepare(x, sets, kw["neurons"], kw["steps"], 0.5, 0.01, kw["sigma0"], 0.25, kw["seed"])[1]
    qe, qe0 = som.quantization_error(w, x, sets)[0], som.quantization_error(init, x, sets)[0]
    assert qe < 0.2 * qe0, (qe, qe0)

    # Read along the line, the map walks the curve in one direction: the curve parameter of each neuron's
    # nearest data point is monotonic.
    pos = s[np.argmin(np.linalg.norm(w[0][:, None, :] - x[None, :, :], axis=2), axis=1)]
    steps = np.diff(pos)
    assert np.all(steps > 0) or np.all(steps < 0), pos
    # Neighbouring neurons are closer to each other than neurons further apart on the line.
    gap = [np.linalg.norm(w[0][j:] - w[0][:-j], axis=1).mean() for j in (1, 2, 5, 10)]
    assert gap[0] < gap[1] < gap[2] < gap[3], gap


def test_large_sigma_gives_similar_average_patterns_small_sigma_diverse_close_fits():
    """The paper's claim: a wide neighbourhood pulls every map towards the average motion, so patterns from
    different training subsets look alike; a narrow one follows each subset's own vectors, so they differ.
    The small start decays onto the floor, so the claim is checked with the floor in force."""
    assert 1.5 * 0.25 < som.SIGMA_FLOOR < 30.0 * 0.25
    x, ranges = motion_sequences()
    sets = subsets(ranges, networks=20)
    stats = {}
    for name, sigma0 in (("large", 30.0), ("small", 1.5)):
        w = som.train_networks(x, sets, neurons=30, steps=3000, sigma0=sigma0, seed=4)
        aligned = align(w)
        average = aligned.mean(axis=0)
        stats[name] = dict(
            spread=np.mean([pattern_distance(w[a], w[b]) for a in range(20) for b in range(a + 1, 20)]),
            to_average=np.linalg.norm(aligned - average, axis=2).mean(),
            qe=som.quantization_error(w, x, sets).mean(),
        )
    large, small = stats["large"], stats["small"]
    assert large["spread"] < 0.75 * small["spread"], stats
    assert large["to_average"] < 0.75 * small["to_average"], stats
    assert small["qe"] < 0.5 * large["qe"], stats


@pytest.mark.parametrize(
    ("change", "name"),
    [
        (dict(neurons=1), "neurons"),
        (dict(steps=0), "steps"),
        (dict(steps=-5), "steps"),
        (dict(sigma0=0.0), "sigma0"),
        (dict(sigma0=np.array([1.0, -1.0, 1.0, 1.0])), "sigma0"),
        (dict(sigma0=np.array([1.0, 2.0])), "sigma0"),
        (dict(sigma_ratio=0.0), "sigma_ratio"),
        (dict(sigma_floor=-0.5), "sigma_floor"),
        (dict(sigma_floor=float("inf")), "sigma_floor"),
        (dict(alpha0=0.0), "alpha0"),
        (dict(alpha_end=-0.1), "alpha_end"),
    ],
)
def test_bad_options_raise_value_error_naming_the_option(small, change, name):
    x, sets = small
    kw = dict(KW, seed=1) | change
    with pytest.raises(ValueError, match=name):
        som.train_networks(x, sets, **kw)


def test_a_backend_it_does_not_have_is_refused_with_the_choices(small):
    x, sets = small
    assert list(som.BACKENDS) == ["numba", "numpy"]
    with pytest.raises(ValueError, match=r"backend must be one of 'numba', 'numpy'; got 'cuda'"):
        som.train_networks(x, sets, **KW, seed=1, backend="cuda")


def test_bad_sets_and_samples_raise_value_error(small):
    x, sets = small
    with pytest.raises(ValueError, match=r"sets\[1\] is empty"):
        som.train_networks(x, [sets[0], np.array([], dtype=int)], **KW, seed=1)
    with pytest.raises(ValueError, match=r"sets\[0\].*out of range"):
        som.train_networks(x, [np.array([0, 300])], **KW, seed=1)
    with pytest.raises(ValueError, match="sets"):
        som.train_networks(x, [], **KW, seed=1)
    bad = x.copy()
    bad[5, 2] = np.nan
    with pytest.raises(ValueError, match="samples must be finite"):
        som.train_networks(bad, sets, **KW, seed=1)


@pytest.mark.parametrize("compiled", [True, False])
def test_best_matching_is_the_nearest_neuron_by_direct_distance(compiled, monkeypatch):
    """Each row's nearest neuron and squared distance, as numpy computes them directly (bit for bit: the
    quantization errors and directions written to patterns files depend on the last digits), ties to the
    lowest index; a subset of rows by ``rows``."""
    if not compiled:
        monkeypatch.setattr(som, "_best_matching_kernel", None)
    rng = np.random.default_rng(3)
    x = rng.normal(size=(5000, D))
    w = rng.normal(size=(37, D))
    w[20] = w[7]  # a tie: neuron 7 wins it
    x[11] = w[7]
    rows = rng.choice(5000, 900)
    bmu, dist2 = som.best_matching(w, x, rows)
    diff = x[rows][:, None, :] - w[None]
    d2 = np.sum(diff * diff, axis=2)
    np.testing.assert_array_equal(bmu, np.argmin(d2, axis=1))
    np.testing.assert_array_equal(dist2, np.min(d2, axis=1))
    bmu, dist2 = som.best_matching(w, x)
    assert bmu.shape == (5000,) and bmu[11] == 7 and dist2[11] == 0.0
    with pytest.raises(ValueError, match=r"weights must have shape \(N, d=5\)"):
        som.best_matching(w[:, :3], x)
    with pytest.raises(ValueError, match="out of range for 5000 samples"):
        som.best_matching(w, x, np.array([0, 5000]))


def test_the_radii_in_factors_are_the_per_network_schedule_bit_for_bit():
    # learn draws a sigma0 per network; the kernel multiplies the factors out as it trains
    rng = np.random.default_rng(3)
    for steps, ratio, floor in ((10_000, 0.25, som.SIGMA_FLOOR), (7, 0.1, 0.0), (1, 0.5, som.SIGMA_FLOOR),
                                (2_049, 1.7, 0.3)):
        sigma0 = np.unique(rng.uniform(0.2, 30.0, 150))
        radii = som._radii(sigma0, steps, sigma_ratio=ratio, sigma_floor=floor)
        assert radii.decay.shape[0] <= 3 and radii.decay.shape[1] == steps  # one row per distinct ratio
        frac = np.arange(steps, dtype=np.float64) / max(steps - 1, 1)
        direct = np.maximum(sigma0[:, None] * ((sigma0 * ratio) / sigma0)[:, None] ** frac, floor)
        assert np.array_equal(radii.table().view(np.int64), direct.view(np.int64))
        assert np.array_equal(som.sigma_schedule(sigma0, steps, sigma_ratio=ratio, sigma_floor=floor), direct)
    with pytest.raises(ValueError, match="schedule start must be finite and > 0"):
        som.sigma_schedule(np.array([1.0, -2.0]), 5)
    for sigma0, ratio in ((1e300, 1e10), (1e-300, 1e-30)):  # an end radius that overflows, or underflows to 0
        with pytest.raises(ValueError, match="schedule end must be finite and > 0"):
            som.sigma_schedule(sigma0, 5, sigma_ratio=ratio, sigma_floor=0.0)
    assert som.sigma_schedule(np.full((2, 3), 4.0), 5).shape == (2, 3, 5)


def test_the_sample_rows_are_one_draw_of_every_network_in_turn():
    """_prepare draws each network's positions in turn: the same stream as one (K, T) draw with per-network
    bounds (what patterns were learned with), without holding that array."""
    x = np.zeros((400_000, 5))
    x[:, 0] = np.arange(400_000)  # distinct rows, so the init is drawn within a non-empty range
    for sizes, steps, seed in (([1, 7, 300_000, 2], 1001, 3), ([50] * 9, 1, 0), ([3, 99_999, 12, 5], 257, 11)):
        sets = [np.arange(n) + 7 * i for i, n in enumerate(sizes)]
        rows = som._prepare(x, sets, 4, steps, 0.5, 0.01, 2.0, 0.25, seed)[2]
        rng = np.random.default_rng(seed)
        rng.random((len(sets), 4, 5))  # the initial weights come first
        local = rng.integers(0, np.array(sizes)[:, None], size=(len(sets), steps))
        assert np.array_equal(rows, np.stack([s[local[j]] for j, s in enumerate(sets)], axis=1))
