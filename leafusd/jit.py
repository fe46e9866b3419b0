"""numba for leafusd's compiled kernels (the SOM trainer, the USD text writer), started as fast as a command needs.

``leafusd learn`` is timed end to end against MiniSom (bench/learn_command.py), so the cost of numba's own start
is part of the product: about 1 s of a 2 s command before this module, when the training itself is 0.5 s.

- :data:`numba`, :data:`njit`, :data:`prange`: imported with Python's cyclic collector paused (``None`` where numba
  is missing).
- :func:`start`: what a process does once before its first kernel call. It picks the fork-safe threading layer,
  and lets numba load cached kernels without setting its compiler up.
- :func:`first_call`: around each kernel call: :func:`start`, and the collector paused for a kernel's first
  call, which loads it from numba's cache.
- :data:`kernel_lock`: one parallel kernel at a time.

**Numba's private API.** :func:`start` wraps a private method of numba's (the CPU target's ``refresh``) and tells
its caller by the caller's code object (``sys._getframe(1).f_code is Cache.load_overload.__code__``). Measured on
``leafusd learn samples/features/maple_small.json`` from process start to exit, with it and without it in turn
(2 cores under a load of 16, so every figure is slow): with numba's cache filled, which is every run but the first,
4.28 s against 6.07 s (medians of 7; the quiet-machine figure is 0.2-0.3 s of a 0.8 s command, see the README's
bench/learn_command.py section); with an empty cache, the first run after an install, 44-87 s either way
(numba compiles, and a compile gets numba's refresh in full with or without the patch). Its saving is a quarter
or more of every warm command, so the patch stays, held to the numba releases it is tested on: ``pyproject.toml``
pins numba to :data:`TESTED_NUMBA` (tests/test_jit.py keeps the two equal), and outside them :func:`start` leaves
numba's refresh as it is (slower to start, never wrong). tests/test_som.py and tests/test_jit.py exercise the
patch in fresh processes (a cached load sets no compiler up, the kernels train bit for bit, a cache miss and another
module's cached ``@vectorize`` get numba's refresh in full, and so does an untested release); they passed on numba
0.60.0 (numpy 2.0.2), 0.64.0 and 0.68.1 (numpy 2.4.6), where ``Cache.load_overload`` is the same code. CI runs
them on the one numba the environment has; widening the pin means running them on the new release first.
"""

from __future__ import annotations

import contextlib
import gc
import sys
import threading
from collections.abc import Iterator


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off within, and as it was after.

    numba's import, its CPU target and the first load of each cached kernel make some 10^5 objects that last as
    long as the process, and next to no garbage; each collection that runs meanwhile walks all of them. Paused,
    the start of a process that trains took 0.15-0.2 s less of about 0.7 s.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


try:
    with collector_paused():
        import numba
        from numba import njit, prange
except ImportError:  # pragma: no cover - exercised only where numba is missing
    numba = njit = prange = None

#: One parallel kernel at a time in a process: numba's fork-safe thread pool takes one caller at once (and
#: aborts the process on a second).
kernel_lock = threading.Lock()
_started = False
#: The numba releases ``start`` patches, as (least, first not) ``major.minor``: the ones the patch is tested on.
TESTED_NUMBA = ((0, 60), (0, 69))


def patches(version: str) -> bool:
    """Whether :func:`start` patches numba ``version`` (within :data:`TESTED_NUMBA`)."""
    major_minor = tuple(int(part) for part in version.split(".")[:2])
    return TESTED_NUMBA[0] <= major_minor < TESTED_NUMBA[1]


def start() -> None:
    """Set numba up for this process's kernels; once, before the first call. A no-op without numba.

    **Threading layer.** numba's fork-safe layer, unless one was chosen (``NUMBA_THREADING_LAYER``): synth,
    extract and render fork their workers, and a process forked after GNU OpenMP's threads ran (numba's default
    here) is killed when it trains ("fork() called from a process already using GNU OpenMP"). That layer is TBB
    where it is installed, else numba's workqueue, which trains as fast here but takes one caller at a time
    (:data:`kernel_lock`).

    **Cached kernels without the compiler.** Before it loads a kernel from its cache, numba refreshes its CPU
    target: it imports and registers every implementation its compiler could lower (``numba.np.arraymath``,
    ``linalg``, the random generators, the typed containers, which import ``scipy.linalg`` to probe for BLAS) and
    refreshes its typing context. That was 0.2-0.3 s of every process that runs a kernel, and loading compiled
    machine code needs none of it: only numba's runtime (NRT, for the arrays a kernel allocates). So the
    target's ``refresh`` is wrapped: called by the cache loader (``Cache.load_overload``) for one of leafusd's
    ``@njit`` kernels, it initialises the runtime; called by anything else, such as the compiler on a cache miss,
    or the loader for another module's function (a cached ``@vectorize`` builds its wrapper with the compiler's
    registries), it is numba's own, in full. tests/test_som.py and tests/test_jit.py hold both paths to their
    results in fresh processes. Only on the numba releases it is tested on (:func:`patches`).
    """
    global _started
    if _started or numba is None:
        return
    _started = True
    if numba.config.THREADING_LAYER == "default":
        numba.config.THREADING_LAYER = "forksafe"
    if not patches(numba.__version__):
        return
    from numba.core.caching import Cache
    from numba.core.registry import cpu_target
    from numba.core.runtime import rtsys

    context = cpu_target.target_context
    full = context.refresh
    loader = Cache.load_overload.__code__

    def refresh() -> None:
        caller = sys._getframe(1)
        if caller.f_code is loader and _ours(caller.f_locals.get("self")):
            rtsys.initialize(context)  # idempotent: what running leafusd's cached machine code needs
        else:
            full()

    context.refresh = refresh


def _ours(cache: object) -> bool:
    """Whether ``cache`` is the numba cache of one of leafusd's own ``@njit`` kernels. Others get numba's full
    refresh: a cached ``@vectorize``, for one, builds its ufunc's wrapper with the compiler's registries."""
    return getattr(getattr(cache, "_py_func", None), "__module__", "").startswith("leafusd.")


def first_call(kernel: object) -> contextlib.AbstractContextManager:
    """Around every kernel call: numba :func:`start`-ed, and :func:`collector_paused` for a kernel's first call in
    this process, which loads it from numba's cache (or compiles it); nothing for the calls after, or for what is
    not a numba dispatcher."""
    start()
    return contextlib.nullcontext() if getattr(kernel, "overloads", True) else collector_paused()


def cache_is_cold(kernel: object) -> bool:
    """Whether numba's cache holds nothing loadable for ``kernel`` (an ``@njit(cache=True)`` dispatcher), so that
    its first call compiles: the first run after an install, or after leafusd's source changed. False where numba
    is missing, for what is no cached dispatcher, or where numba's cache cannot be read (numba's private API: its
    ``Cache`` object's index file, which numba itself reads before a load)."""
    cache = getattr(kernel, "_cache", None)
    index = getattr(cache, "_cache_file", None)
    if index is None or getattr(kernel, "overloads", None):  # not cached, or already compiled or loaded here
        return False
    try:
        return not index._load_index()  # {} when missing, or written for another source or numba
    except Exception:  # noqa: BLE001 - a cache that cannot be read: no claim either way
        return False
