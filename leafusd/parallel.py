"""One ordered parallel map with progress, for the commands that spread independent items over processes.

``synth`` (one clip an item), ``extract`` (one input an item) and ``render`` (one block of frames an item) use it.
"""

from __future__ import annotations

import itertools
import multiprocessing
import operator
import os
import signal
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

from .children import die_with_parent
from .errors import InputError

T = TypeVar("T")
R = TypeVar("R")


def check_jobs(jobs: int) -> int:
    """Return ``jobs`` (a count of processes, or of learn's threads) as an int, capped at the CPUs this process may
    use (more only compete for them; ``--jobs 1000`` once forked 1,003), or raise InputError if it is not a whole
    number >= 1.

    Callers with side effects (a folder made, files written) call it first, so a bad count fails before them.
    """
    try:
        n = operator.index(jobs)  # an int or a NumPy integer; 2.0 is refused rather than truncated
    except TypeError:
        raise InputError(f"jobs must be a whole number, got {jobs!r}", parameter="jobs") from None
    if n < 1:
        raise InputError(f"jobs must be at least 1, got {n}", parameter="jobs")
    return min(n, cpus())


def cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def ordered_map(func: Callable[[T], R], items: Iterable[T], *, jobs: int = 1,
                progress: Callable[[int, int], None] | None = None, weights: Sequence[int] | None = None,
                context: str = "fork", ahead: int | None = None) -> Iterator[R]:
    """``func`` of each item, yielded in the order of ``items``, computed on up to ``jobs`` processes.

    With ``jobs`` 1 (or a single item) everything runs in this process, with no pool: tracebacks are the plain
    ones and nothing is pickled. Otherwise a process pool runs the items, each in the first free worker, and
    the results come back in input order, one at a time, as soon as they and all before them are done; a
    result is dropped from here once it is yielded. On Ctrl-C the workers stop what they run; on any
    exception here, on KeyboardInterrupt, or when the caller stops iterating, the items no worker has taken
    yet are cancelled and the pool shuts down once the taken ones end, so no process outlives the call. A
    worker is killed by the kernel when this process dies (``kill -9`` included: :mod:`leafusd.children`).

    Parameters
    ----------
    func : callable
        Takes one item. With a pool it and the items must pickle (a module-level function), and its result
        must too.
    items : iterable
        The work; it is read into a list at once.
    jobs : int
        Processes, at least 1 (checked when this is called, not when iterated). Never more are started than
        there are items.
    progress : callable, optional
        ``progress(done, total)``, called after each item, in order, before its result is yielded: ``done``
        rises to ``total``.
    weights : sequence of int, optional
        What each item counts for in ``progress`` (e.g. the frames of a block of frames); default 1 each,
        so ``total`` is the number of items.
    context : str
        The multiprocessing start method. "fork" (the default) lets workers inherit module state, such as a
        shared memory map set up before the call.
    ahead : int, optional
        At most this many items are handed to the pool and not yet yielded: item ``k + ahead`` is handed over only
        once the caller has taken result ``k`` and asks for the next. This bounds what waits in memory when the
        caller is slower than the pool, and lets items write into ``ahead`` reusable slots (item ``k`` into slot
        ``k % ahead``). Default: every item at once.

    Returns
    -------
    An iterator over the results. An exception raised by ``func`` comes out of it with its own class and
    message (the worker's traceback is its ``__cause__``); the items after it are not yielded.

    Raises
    ------
    InputError
        ``jobs`` is not a whole number >= 1.
    ValueError
        ``weights`` does not give one non-negative count an item, or ``ahead`` is below 1.
    """
    jobs = check_jobs(jobs)
    work = list(items)
    counts = [1] * len(work) if weights is None else [operator.index(w) for w in weights]
    if len(counts) != len(work) or any(w < 0 for w in counts):
        raise ValueError(f"weights must be one count >= 0 for each of the {len(work)} items")
    if ahead is not None and operator.index(ahead) < 1:
        raise ValueError(f"ahead must be at least 1 item, got {ahead}")
    workers = min(jobs, len(work))
    if workers <= 1:
        return _in_process(func, work, counts, progress)
    return _in_pool(func, work, counts, progress, workers, context, len(work) if ahead is None else int(ahead))


def _in_process(func: Callable[[T], R], work: list[T], counts: list[int],
                progress: Callable[[int, int], None] | None) -> Iterator[R]:
    total, done = sum(counts), 0
    for item, w in zip(work, counts, strict=True):
        result = func(item)
        done += w
        if progress:
            progress(done, total)
        yield result


# A worker's own state. Ctrl-C reaches the whole process group: a worker stops the item it runs at once, and
# takes no other, since the parent is stopping too; a worker waiting for work lets it pass, where Python's
# default handler would kill it with a traceback on the terminal.
_busy = False
_interrupted = False


def _on_sigint(signum: int, frame: object) -> None:
    global _interrupted
    _interrupted = True
    if _busy:
        raise KeyboardInterrupt


def _worker_start(parent: int) -> None:
    die_with_parent(parent)
    signal.signal(signal.SIGINT, _on_sigint)


def _call(func: Callable[[T], R], item: T) -> R:
    global _busy
    _busy = True  # before the check: a SIGINT now either raises at once or is seen by it
    try:
        if _interrupted:
            raise KeyboardInterrupt
        return func(item)
    finally:
        _busy = False


def _in_pool(func: Callable[[T], R], work: list[T], counts: list[int],
             progress: Callable[[int, int], None] | None, workers: int, context: str, ahead: int) -> Iterator[R]:
    total, done = sum(counts), 0
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(context),
                               initializer=_worker_start, initargs=(os.getpid(),))
    try:
        queue = iter(zip(work, counts, strict=True))
        pending: deque = deque()

        def hand_over(n: int) -> None:
            for item, w in itertools.islice(queue, n):
                pending.append((pool.submit(_call, func, item), w))

        hand_over(ahead)
        while pending:
            future, w = pending.popleft()
            result = future.result()
            del future  # the future holds the result too; once it is yielded only the caller does
            done += w
            if progress:
                progress(done, total)
            yield result
            hand_over(1)  # the caller is done with the result before this one: its slot is free
    finally:
        # also on an exception, on KeyboardInterrupt, and when the caller stops early (GeneratorExit): what has
        # not started is cancelled, and the running items are waited for, so no worker is left behind
        pool.shutdown(wait=True, cancel_futures=True)
