"""The ordered parallel map behind synth, extract and render: order, progress, errors, cancelling."""

import multiprocessing
import os
import time

import numpy as np
import pytest

from leafusd import parallel
from leafusd.errors import InputError
from leafusd.parallel import check_jobs, ordered_map


@pytest.fixture(autouse=True)
def two_cpus_at_least(monkeypatch):
    """The pool tests need two workers, even on a machine with one CPU (where jobs would be capped to 1)."""
    monkeypatch.setattr(parallel, "cpus", lambda: max(2, os.cpu_count() or 1))


def test_jobs_are_capped_at_the_cpus(monkeypatch):
    monkeypatch.setattr(parallel, "cpus", lambda: 3)
    assert (check_jobs(1), check_jobs(3), check_jobs(1000)) == (1, 3, 3)
    with pytest.raises(InputError, match="^jobs must be at least 1, got 0"):
        check_jobs(0)


# the workers' functions: module-level, so that the pool can send them
def slow_first(i: int) -> tuple[int, int, float]:
    time.sleep(0.4 if i == 0 else 0.01)  # the first item finishes last
    return i, os.getpid(), time.monotonic()


def noise(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(50, 3)).cumsum(axis=0)


def refuse_three(i: int) -> int:
    if i == 3:
        raise InputError(f"item {i} is not a clip")
    return i


def fail_first_then_mark(job: tuple[int, str]) -> int:
    i, folder = job
    if i == 0:
        time.sleep(0.05)  # let the pool start the next items
        raise InputError("the first item is bad")
    time.sleep(0.05)
    open(os.path.join(folder, f"{i}.done"), "w").close()
    return i


def test_results_come_in_input_order_when_items_finish_out_of_order():
    got = list(ordered_map(slow_first, range(8), jobs=2))
    assert [g[0] for g in got] == list(range(8))
    assert {g[1] for g in got} != {os.getpid()}  # a pool did the work
    assert got[1][2] < got[0][2]  # and item 1 was done before item 0: the order was restored, not given


def test_one_job_runs_in_this_process():
    assert {g[1] for g in ordered_map(slow_first, range(3), jobs=1)} == {os.getpid()}


@pytest.mark.parametrize("jobs", [1, 2])
def test_progress_counts_up_to_the_total(jobs):
    calls = []
    list(ordered_map(noise, range(5), jobs=jobs, progress=lambda done, total: calls.append((done, total))))
    assert calls == [(1, 5), (2, 5), (3, 5), (4, 5), (5, 5)]
    calls.clear()
    list(ordered_map(noise, range(3), jobs=jobs, weights=[16, 16, 5], progress=lambda *a: calls.append(a)))
    assert calls == [(16, 37), (32, 37), (37, 37)]


def test_one_and_two_jobs_give_the_same_results():
    one = list(ordered_map(noise, range(6), jobs=1))
    two = list(ordered_map(noise, range(6), jobs=2))
    assert len(one) == len(two) == 6
    assert all(np.array_equal(a, b) for a, b in zip(one, two, strict=True))


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_workers_input_error_arrives_as_input_error(jobs):
    got = []
    with pytest.raises(InputError, match=r"^item 3 is not a clip$") as e:
        for r in ordered_map(refuse_three, range(6), jobs=jobs):
            got.append(r)
    assert type(e.value) is InputError and e.value.exit_code == 2
    assert got == [0, 1, 2]
    assert multiprocessing.active_children() == []


def test_an_error_cancels_the_items_not_started(tmp_path):
    with pytest.raises(InputError, match="the first item is bad"):
        list(ordered_map(fail_first_then_mark, [(i, str(tmp_path)) for i in range(40)], jobs=2))
    # the items already handed to a worker may finish; the other 30-odd never start
    assert len(list(tmp_path.iterdir())) < 10
    assert multiprocessing.active_children() == []


def test_an_interrupt_or_an_early_stop_shuts_the_pool_down():
    def interrupt(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        list(ordered_map(noise, range(20), jobs=2, progress=interrupt))
    assert multiprocessing.active_children() == []
    results = ordered_map(noise, range(20), jobs=2)
    next(results)
    results.close()
    assert multiprocessing.active_children() == []


@pytest.mark.parametrize("jobs", [0, -2])
def test_fewer_than_one_job_is_refused_at_the_call(jobs):
    with pytest.raises(InputError, match=rf"^jobs must be at least 1, got {jobs}$"):
        ordered_map(noise, [1], jobs=jobs)  # not iterated: the check does not wait for the first result
    with pytest.raises(InputError, match="jobs must be a whole number"):
        check_jobs(2.0)


def test_weights_must_match_the_items():
    with pytest.raises(ValueError, match="one count >= 0 for each of the 3 items"):
        ordered_map(noise, range(3), weights=[1, 2])


def mark_start(job: tuple[int, str]) -> int:
    i, folder = job
    open(os.path.join(folder, f"{i}.started"), "w").close()
    return i


@pytest.mark.parametrize("ahead", [1, 3])
def test_ahead_bounds_the_items_handed_over_before_the_caller_takes_them(tmp_path, ahead):
    """Item k + ahead starts only once the caller has taken result k (a slow caller, a fast pool): what waits in
    memory is bounded, and an item may reuse the slot of the one ``ahead`` before it."""
    items = [(i, str(tmp_path)) for i in range(12)]
    for k in ordered_map(mark_start, items, jobs=2, ahead=ahead):
        time.sleep(0.05)  # the pool has all the time it needs to run ahead, if it may
        started = {int(p.stem) for p in tmp_path.glob("*.started")}
        assert max(started) <= k + ahead, (k, sorted(started))
    assert len(list(tmp_path.glob("*.started"))) == 12


def test_ahead_must_be_at_least_one():
    with pytest.raises(ValueError, match="ahead must be at least 1 item, got 0"):
        ordered_map(noise, range(3), jobs=2, ahead=0)


def test_the_workers_die_with_the_process_that_started_them(tmp_path):
    """A kill -9 of the parent runs no clean-up; the kernel kills its workers (PR_SET_PDEATHSIG)."""
    import signal
    import subprocess
    import sys

    script = ("import os, sys, time\n"
              "from leafusd.parallel import ordered_map\n"
              "def slow(i):\n"
              "    os.write(1, f'{os.getpid()}\\n'.encode())  # one write: the two workers' lines do not mix\n"
              "    time.sleep(60)\n"
              "for _ in ordered_map(slow, range(4), jobs=2): pass\n")
    run = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                           cwd=os.path.dirname(os.path.dirname(__file__)))
    workers = [int(run.stdout.readline()) for _ in range(2)]
    run.send_signal(signal.SIGKILL)
    run.wait()
    deadline = time.monotonic() + 10
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [w for w in workers if _alive(w)]


def _alive(pid: int) -> bool:
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")
