"""How fast leafusd trains the paper's 1-D SOMs, against MiniSom doing the identical training.

K networks of N neurons, T steps each, d = 5, each network on a random subset of 3 sequences from a pool of
smooth random 5-D curves (50-90 frames). leafusd trains all networks in lockstep with its compiled kernel;
MiniSom 2.3.6 trains one network at a time with the same initial weights, the same sample order and the same
exponential alpha and sigma schedules, so both should end with the same weights up to rounding.

Prints: numba compile time (cold cache, in a fresh process) and cached load, leafusd's time (median of runs),
MiniSom's time for all K networks, the numpy reference's time, the speed ratios, and the median final
quantization error of both with their relative difference. leafusd is timed on one thread (the ratios) and on
every CPU (its threads train blocks of networks); MiniSom is single-threaded by design. These 2-core machines are
noisy, so the load average is printed too.

    python bench/learn_speed.py                       # the full benchmark (several minutes)
    python bench/learn_speed.py --minisom-networks 50 # time MiniSom on 50 networks and scale linearly
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
import warnings
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from leafusd import som  # noqa: E402
from leafusd.parallel import cpus  # noqa: E402

D = 5
ALPHA0, ALPHA_END = 0.5, 0.01
SIGMA0, SIGMA_RATIO = 8.0, 0.25
SEED = 2004


def sequence_pool(count: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Smooth random 5-D curves of 50-90 frames: a few random sinusoids per dimension plus a little noise,
    then min-max normalised per dimension over the whole pool (as the caller normalises features)."""
    seqs = []
    for _ in range(count):
        frames = int(rng.integers(50, 91))
        u = np.linspace(0.0, 1.0, frames)[:, None, None]
        freq = rng.uniform(0.3, 2.5, (1, D, 3))
        phase = rng.uniform(0.0, 2 * np.pi, (1, D, 3))
        amp = rng.uniform(0.2, 1.0, (1, D, 3))
        curve = (amp * np.sin(2 * np.pi * freq * u + phase)).sum(axis=2) + rng.normal(0.0, 0.5, D)
        seqs.append(curve + rng.normal(0.0, 0.02, curve.shape))
    allv = np.concatenate(seqs)
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    return [(s - lo) / (hi - lo) for s in seqs]


def training_sets(pool: list[np.ndarray], networks: int, rng: np.random.Generator):
    samples = np.concatenate(pool)
    bounds = np.cumsum([0] + [len(s) for s in pool])
    ranges = [np.arange(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    sets = [np.concatenate([ranges[i] for i in rng.choice(len(pool), 3, replace=False)]) for _ in range(networks)]
    return samples, sets


COMPILE_SNIPPET = textwrap.dedent(
    """
    import time, numpy as np
    t0 = time.perf_counter()
    from leafusd import som
    t1 = time.perf_counter()
    x = np.random.default_rng(0).random((20, 5))
    som.train_networks(x, [np.arange(20)], neurons=4, steps=3, sigma0=1.0, seed=0)
    t2 = time.perf_counter()
    print(t1 - t0, t2 - t1)
    """
)


def compile_times() -> tuple[float, float, float]:
    """(import, first call with an empty cache, first call with the cache filled), each in a fresh process.

    The empty cache is a new NUMBA_CACHE_DIR, so the repository's own cache is left alone."""
    root = str(Path(__file__).resolve().parents[1])
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=root)
        out = []
        for _ in range(2):
            r = subprocess.run([sys.executable, "-c", COMPILE_SNIPPET], env=env, capture_output=True, text=True)
            if r.returncode != 0:
                raise RuntimeError(r.stderr)
            out.append([float(v) for v in r.stdout.split()])
    return out[0][0], out[0][1], out[1][1]


def train_minisom(samples, init, rows, alpha, sigma, k):
    """Network k with MiniSom 2.3.6, step for step the training leafusd does."""
    from minisom import MiniSom

    steps, neurons = rows.shape[0], init.shape[1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        net = MiniSom(
            1,
            neurons,
            D,
            sigma=float(sigma[0]),
            learning_rate=float(alpha[0]),
            neighborhood_function="gaussian",
            topology="rectangular",
            activation_distance="euclidean",
            decay_function=lambda lr, t, max_iter: alpha[t],  # a callable is accepted for the learning rate
            random_seed=0,
        )
    # 2.3.6 takes only a name for sigma_decay_function (none of them is exponential), so set the attribute
    # that update() calls; it is called as (sigma, t, max_iteration) like the built-ins.
    net._sigma_decay_function = lambda s, t, max_iter: sigma[t]
    net._weights = init[k][None, :, :].copy()  # the same initial weights, grid (1, N, d)
    col = rows[:, k]
    for t in range(steps):
        x = samples[col[t]]
        net.update(x, net.winner(x), t, steps)
    return net.get_weights()[0]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--networks", type=int, default=200)
    ap.add_argument("--neurons", type=int, default=80)
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--pool", type=int, default=70)
    ap.add_argument("--repeats", type=int, default=3, help="runs of leafusd and numpy; the median is quoted")
    ap.add_argument("--minisom-networks", type=int, default=None, help="time MiniSom on this many (default all)")
    args = ap.parse_args(argv)
    k_nets, n, steps = args.networks, args.neurons, args.steps
    m_nets = min(args.minisom_networks or k_nets, k_nets)

    rng = np.random.default_rng(SEED)
    pool = sequence_pool(args.pool, rng)
    samples, sets = training_sets(pool, k_nets, rng)
    kw = dict(neurons=n, steps=steps, alpha0=ALPHA0, alpha_end=ALPHA_END, sigma0=SIGMA0, sigma_ratio=SIGMA_RATIO)
    print(
        f"K={k_nets} networks x N={n} neurons x T={steps} steps, d={D}; pool of {len(pool)} sequences "
        f"({min(map(len, pool))}-{max(map(len, pool))} frames), 3 per network; "
        f"alpha {ALPHA0} -> {ALPHA_END}, sigma {SIGMA0} -> x{SIGMA_RATIO} (exponential); one thread, unless said"
    )
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2-core machine)")

    imp, cold, warm = compile_times()
    print(
        f"numba: import leafusd.som {imp:.2f} s; first call compile (cold cache) {cold:.2f} s; cached load {warm:.2f} s"
    )
    som.train_networks(samples[:20], [np.arange(20)], neurons=4, steps=3, sigma0=1.0, seed=0)  # load here too

    times, times_all = [], []
    threads = min(cpus(), numba.config.NUMBA_NUM_THREADS)
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        w_fast = som.train_networks(samples, sets, **kw, seed=SEED, threads=1)
        times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        som.train_networks(samples, sets, **kw, seed=SEED, threads=threads)
        times_all.append(time.perf_counter() - t0)
    t_fast = statistics.median(times)
    print(
        f"leafusd (numba, lockstep), one thread: {t_fast:.3f} s for {k_nets} networks (median of {len(times)}: "
        + ", ".join(f"{t:.3f}" for t in times)
        + f"); {threads} threads: {statistics.median(times_all):.3f} s"
    )

    # The identical training for MiniSom: the schedules from the public schedule(), the initial weights and
    # the per-step sample rows from the same seeded draws train_networks makes (its private _prepare).
    alpha = som.schedule(ALPHA0, ALPHA_END, steps)
    t0 = time.perf_counter()
    prepared = som._prepare(samples, sets, n, steps, ALPHA0, ALPHA_END, SIGMA0, SIGMA_RATIO, SEED)
    t_prep = time.perf_counter() - t0
    _, init, rows, alpha_p, radii, group = prepared
    sigma = radii.table()[0]  # the radius leafusd trains with, each step: the exponential, above the floor here
    assert np.array_equal(alpha, alpha_p) and np.all(group == 0)
    assert np.allclose(sigma, som.schedule(SIGMA0, SIGMA0 * SIGMA_RATIO, steps), rtol=1e-12)
    print(f"  of which validation and random draws (numpy): {t_prep:.3f} s")
    per_net, w_mini = [], []
    t_all = time.perf_counter()
    for k in range(m_nets):
        t0 = time.perf_counter()
        w_mini.append(train_minisom(samples, init, rows, alpha, sigma, k))
        per_net.append(time.perf_counter() - t0)
    t_all = time.perf_counter() - t_all
    t_mini = statistics.median(per_net) * k_nets
    scaled = "" if m_nets == k_nets else f" (timed on {m_nets} networks, scaled linearly)"
    print(
        f"MiniSom 2.3.6 (one network at a time): {t_mini:.1f} s for {k_nets} networks{scaled}; "
        f"median {statistics.median(per_net) * 1e3:.0f} ms per network, "
        f"measured total {t_all:.1f} s for {m_nets}"
    )

    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        w_np = som.train_networks(samples, sets, **kw, seed=SEED, backend="numpy")
        times.append(time.perf_counter() - t0)
    t_np = statistics.median(times)
    print(f"leafusd numpy reference (vectorised over networks): {t_np:.2f} s (median of {len(times)})")

    print(
        f"speed: leafusd is {t_mini / t_fast:.0f}x MiniSom and {t_np / t_fast:.1f}x the numpy reference; "
        f"numpy reference is {t_mini / t_np:.1f}x MiniSom"
    )

    w_mini = np.array(w_mini)
    sub = sets[:m_nets]
    qe_fast = float(np.median(som.quantization_error(w_fast, samples, sets)))
    qe_fast_sub = float(np.median(som.quantization_error(w_fast[:m_nets], samples, sub)))
    qe_mini = float(np.median(som.quantization_error(w_mini, samples, sub)))
    print(
        f"median final quantization error: leafusd {qe_fast:.5f} (all {k_nets}), {qe_fast_sub:.5f} "
        f"(the {m_nets} MiniSom trained); MiniSom {qe_mini:.5f}; relative difference "
        f"{abs(qe_fast_sub - qe_mini) / qe_mini:.2e}"
    )
    print(
        f"largest weight difference: leafusd vs MiniSom {np.max(np.abs(w_fast[:m_nets] - w_mini)):.1e}, "
        f"leafusd vs numpy reference {np.max(np.abs(w_fast - w_np)):.1e}"
    )
    ok = t_mini / t_fast >= 50 and abs(qe_fast_sub - qe_mini) / qe_mini <= 0.05
    print(f"target (>= 50x MiniSom, QE within 5%): {'met' if ok else 'NOT met'}")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
