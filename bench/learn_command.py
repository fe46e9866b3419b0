"""`leafusd learn` end to end, as a user runs it, against MiniSom 2.3.6 doing the same training.

The job: the sample features (samples/features/maple_small.json, 12 sequences), 200 networks x 80 neurons x
10,000 steps, learn's defaults otherwise (sigma drawn from 3:15 for each network, alpha 0.5 -> 0.01, three
sequences a network, seed 0).

- leafusd: `leafusd learn` in a fresh process (bench/timing.py), timed from start to exit: the interpreter,
  the imports, numba loading its cached kernels, reading and validating the features, training, writing and
  validating patterns.json. The median of --repeats, after one run that fills numba's cache. Twice: as a user
  runs it, which trains on every CPU the process may use (learn's --jobs default; a thread a CPU), and with
  --jobs 1, one thread.
- MiniSom: the identical training, one network at a time, as bench/learn_speed.py sets it up: the normalised
  samples and each network's rows are the ones learn hands its kernel (captured from learn.learn in this
  process), the initial weights, the sample of each step and the alpha and sigma schedules those that
  leafusd.som draws from them. Timed on --minisom-networks networks and scaled linearly to all of them (MiniSom
  trains one network at a time, so its time is linear in the networks), a few networks between each pair of the
  command's runs, so that both meet the machine's load alike.

MiniSom is single-threaded by design: a Python loop over the steps of one network, each step a few numpy
operations on arrays of 80 x 5 values, too small for numpy to spread over threads. leafusd's kernel spreads the
networks over threads, each thread a block of networks; the thread counts of both are printed.

Also printed: where the command's time goes, the kernel alone in this process (on every CPU and on one), that
the command wrote the patterns learn.learn gives here, and how far MiniSom's weights are from leafusd's. These
2-core machines are shared and noisy, so the load average is printed too: a busy machine leaves the threads
less to run on.

    python bench/learn_command.py                         # about a minute
    python bench/learn_command.py --minisom-networks 200  # MiniSom on every network (about 45 s more)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import timing  # noqa: E402
from learn_speed import train_minisom  # noqa: E402

from leafusd import learn, som  # noqa: E402
from leafusd.files import jsonio  # noqa: E402
from leafusd.parallel import cpus  # noqa: E402

FEATURES = timing.ROOT / "samples" / "features" / "maple_small.json"
FLOOR = ("import numpy as np; from leafusd import som; "
         "som.train_networks(np.zeros((20, 5)), [np.arange(20)] * 2, neurons=4, steps=3, sigma0=1.0, seed=0)")


def _spent(*names):
    return lambda r: sum(r.spent.get(n, 0.0) for n in names)


#: The command's wall time in parts that add up to it. The first is what the timed functions leave out: the
#: interpreter's start, the imports (leafusd.cli's and those leafusd.cli.learn.run makes) and building the parser.
READ, LEARN, WRITE = "leafusd.files.jsonio:read", "leafusd.learn:learn", "leafusd.files.jsonio:write"
START, KERNEL = "leafusd.jit:start", "leafusd.som:_train_kernel"
BREAKDOWN = (
    ("interpreter, imports, parsing", lambda r: r.wall - _spent(READ, LEARN, WRITE)(r)),
    ("reading the features", _spent(READ)),
    ("numba started (jit.start)", _spent(START)),
    ("kernel: cached load and training", _spent(KERNEL)),
    ("learn's numpy work", lambda r: _spent(LEARN)(r) - _spent(START, KERNEL)(r)),
    ("writing patterns.json", _spent(WRITE)),
)
PARTS = (READ, LEARN, START, KERNEL, WRITE)


def start_floor() -> float:
    """Wall time of a fresh process that only starts the kernel: interpreter, numpy, numba, the cached load."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", FLOOR], check=True, cwd=timing.ROOT,
                   env=dict(os.environ, PYTHONPATH=str(timing.ROOT)))
    return time.perf_counter() - t0


def captured_job(features: dict, **options) -> tuple[dict, tuple, dict]:
    """learn.learn's patterns document, the (samples, sets, keywords) it hands som.train_networks, and the
    weights that returns."""
    seen: dict = {}
    train = som.train_networks

    def spy(samples, sets, **kw):
        seen["job"] = (samples, sets, kw)
        seen["weights"] = train(samples, sets, **kw)
        return seen["weights"]

    som.train_networks = spy
    try:
        doc = learn.learn(features, **options)
    finally:
        som.train_networks = train
    return doc, seen["job"], seen["weights"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--networks", type=int, default=200)
    ap.add_argument("--neurons", type=int, default=80)
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=5, help="runs of the command; the median is quoted")
    ap.add_argument("--minisom-networks", type=int, default=20, help="networks MiniSom is timed on")
    args = ap.parse_args(argv)
    k_nets, m_nets = args.networks, min(args.minisom_networks, args.networks)
    threads = min(cpus(), numba.config.NUMBA_NUM_THREADS, k_nets)  # what learn's --jobs default trains on
    print(f"job: {FEATURES.relative_to(timing.ROOT)}, {k_nets} networks x {args.neurons} neurons x {args.steps} "
          "steps, learn's defaults otherwise")
    print(f"threads: `leafusd learn` {threads} (its --jobs default, every CPU the process may use: {cpus()}), and 1 "
          "with --jobs 1; MiniSom 1 (single-threaded by design)")
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2-core machine)")

    features = jsonio.read(FEATURES, "leafusd.features")
    options = dict(networks=k_nets, neurons=args.neurons, steps=args.steps, seed=0, source=str(FEATURES))
    som.train_networks(np.zeros((20, 5)), [np.arange(20)], neurons=4, steps=3, sigma0=1.0, seed=0)  # load numba
    doc, (samples, sets, kw), w_fast = captured_job(features, **options)
    prepared = som._prepare(samples, sets, kw["neurons"], kw["steps"], kw["alpha0"], kw["alpha_end"], kw["sigma0"],
                            kw["sigma_ratio"], kw["seed"])
    _, init, rows, alpha, radii, group = prepared
    sig_u = radii.table()

    # The command's runs and MiniSom's networks take turns, so that a change in the machine's load (other work on
    # it comes and goes) meets all of them alike: each round runs the command, the command with --jobs 1, and
    # MiniSom on the next few networks.
    per_net, cpu_net, w_mini = [], [], []
    chunks = np.array_split(np.arange(m_nets), args.repeats)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "patterns.json"
        cmd = ["learn", str(FEATURES), "-o", str(out), "--networks", str(k_nets), "--neurons", str(args.neurons),
               "--steps", str(args.steps), "--quiet"]
        timing.run(cmd, timed=())  # fills numba's cache if it is empty
        runs, runs_1 = [], []
        for chunk in chunks:
            runs.append(timing.run(cmd, timed=PARTS + timing.VALIDATION))
            runs_1.append(timing.run(cmd + ["--jobs", "1"], timed=PARTS + timing.VALIDATION))
            for k in chunk:
                t0, c0 = time.perf_counter(), time.process_time()
                w_mini.append(train_minisom(samples, init, rows, alpha, sig_u[group[k]], k))
                per_net.append(time.perf_counter() - t0)
                cpu_net.append(time.process_time() - c0)
        written = json.loads(out.read_text())
    t_cmd = statistics.median(r.wall for r in runs)
    t_cmd_1 = statistics.median(r.wall for r in runs_1)
    valid = statistics.median(sum(r.spent.get(t, 0.0) for t in timing.VALIDATION) for r in runs)
    floor = statistics.median(start_floor() for _ in range(args.repeats))
    cpu_cmd = statistics.median(r.cpu for r in runs)
    print(f"leafusd learn, end to end, {threads} threads: {t_cmd:.3f} s (median of {len(runs)}: "
          f"{timing.seconds(runs)}); {cpu_cmd:.3f} s of CPU")
    print(f"leafusd learn --jobs 1, end to end: {t_cmd_1:.3f} s (median of {len(runs_1)}: {timing.seconds(runs_1)}); "
          f"{statistics.median(r.cpu for r in runs_1):.3f} s of CPU")
    print(f"  where the time goes (medians, s)  {threads} threads  --jobs 1")
    for label, part in BREAKDOWN:
        print(f"  {label:>32}: {statistics.median(map(part, runs)):8.3f}  {statistics.median(map(part, runs_1)):8.3f}")
    print(f"  schema validation {valid * 1e3:.1f} ms in all, {100 * valid / t_cmd:.1f}% of the command (target <= 10%)")
    print(f"  a fresh process that imports numpy and leafusd.som and makes one tiny call (numba loading its cached "
          f"kernels): {floor:.3f} s")
    print(f"the command wrote the document learn.learn gives in this process: {written == doc}")

    times, times_1 = [], []
    for _ in range(3):
        for threads_now, into in ((threads, times), (1, times_1)):
            t0 = time.perf_counter()
            som.train_networks(samples, sets, **dict(kw, threads=threads_now))
            into.append(time.perf_counter() - t0)
    t_kernel, t_kernel_1 = statistics.median(times), statistics.median(times_1)
    print(f"som.train_networks alone, numba loaded (median of 3): {t_kernel:.3f} s on {threads} threads, "
          f"{t_kernel_1:.3f} s on 1 ({t_kernel_1 / t_kernel:.2f}x)")

    t_mini = statistics.median(per_net) * k_nets
    cpu_mini = statistics.median(cpu_net) * k_nets
    print(f"MiniSom 2.3.6, one network at a time: {t_mini:.1f} s for {k_nets} networks (timed on {m_nets}, between "
          f"the command's runs, median {statistics.median(per_net) * 1e3:.0f} ms a network, scaled linearly); "
          f"largest weight difference from leafusd's {np.max(np.abs(w_fast[:m_nets] - np.array(w_mini))):.1e}")
    ratio = t_mini / t_cmd
    print(f"MiniSom's CPU time: {cpu_mini:.1f} s for {k_nets} networks; by CPU time `leafusd learn` is "
          f"{cpu_mini / cpu_cmd:.0f}x MiniSom (a busy machine slows both, but not alike)")
    print(f"speed: `leafusd learn` end to end is {ratio:.0f}x MiniSom on {threads} threads (target >= 50), "
          f"{t_mini / t_cmd_1:.0f}x with --jobs 1; the kernel alone {t_mini / t_kernel:.0f}x on {threads} threads, "
          f"{t_mini / t_kernel_1:.0f}x on 1; the kernel plus the start of a process that runs it "
          f"{t_mini / (t_kernel + floor):.0f}x")
    print(f"targets: {'met' if ratio >= 50 and valid / t_cmd <= 0.10 else 'NOT met'}")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
