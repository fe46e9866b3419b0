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
    results in fresh processes.
    """
    global _started
    if _started or numba is None:
        return
    _started = True
    if numba.config.THREADING_LAYER == "default":
        numba.config.THREADING_LAYER = "forksafe"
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
