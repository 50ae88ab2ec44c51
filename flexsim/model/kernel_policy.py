"""When the compiled integrators use threads, and how they run on them (shared by
``flexsim.model.single_link_numba``, ``flexsim.model.chain_numba`` and
``flexsim.model.chain_nl``).

Each batch kernel is one serial loop over the cases ``lo <= b < hi``, compiled once with
``nogil=True``; the threaded run (``run_cases``) splits the cases into contiguous chunks and
calls that same compiled kernel on each chunk from its own thread.  So a threaded batch costs
no second compile (there is no ``parallel=True`` twin of a kernel), and every case runs the
same machine code whether threaded or not: the same bits."""

from __future__ import annotations

import multiprocessing
import threading

import numpy as np

#: numba options of a compiled kernel that allocates nothing and is called per evaluation or
#: step: no reference counting of its array arguments and views (numba's ``_nrt=False``, the
#: option numba's own string kernels use).  Each array a numba function takes or views costs an
#: atomic increment and decrement of its memory's count (~5 ns each), and the call that does
#: it is opaque to LLVM, which then reloads a loop's values after it; ``single_link_nl.terms``
#: spent ~210 ns of its ~830 ns an evaluation there (its 9 + 9 arrays and their rows).  Same
#: machine arithmetic, same bits; numba refuses to compile an allocation under it, so
#: "allocates nothing" is checked.  The caller keeps every array alive for the call (they
#: come from its scratch): the integrations' loops are such kernels, called by a Python
#: wrapper that allocates (``single_link_nl.run``, ``chain_nl._run``, the lanes' ``run_lanes``).
BORROWED = {"_nrt": False}

#: the worker threads of ``run_cases`` (one executor, started on the first threaded batch)
_POOL: list = []
_POOL_LOCK = threading.Lock()


def use_parallel(B: int, min_cases: int) -> bool:
    """Threads over cases: a batch of at least ``min_cases``, more than one numba thread, and
    the main thread of the main process (a pool worker, Dask worker or thread runs serially:
    its siblings hold the other cores).  A single run never takes threads."""
    if B < min_cases:
        return False
    import numba

    if numba.get_num_threads() < 2:
        return False
    if multiprocessing.parent_process() is not None:
        return False
    return threading.current_thread() is threading.main_thread()


def chunks(B: int, parallel: bool, align: int = 1) -> list[int]:
    """The bounds of the case chunks ``run_cases`` runs, one per thread: [0, B] serially, else
    numba's thread count (``numba.get_num_threads``, what ``numba.set_num_threads`` and
    ``NUMBA_NUM_THREADS`` set) of contiguous chunks as even as B allows, the inner bounds
    rounded up to multiples of ``align`` (a kernel that integrates blocks of ``align`` cases
    side by side then runs whole blocks on every thread but the last)."""
    k = 1
    if parallel and B > 1:
        import numba

        k = max(1, min(numba.get_num_threads(), B))
    inner = [min(B, -(-(B * i // k) // align) * align) for i in range(1, k)]
    return [0, *inner, B]


def _executor():
    with _POOL_LOCK:
        if not _POOL:
            from concurrent.futures import ThreadPoolExecutor

            import numba

            _POOL.append(ThreadPoolExecutor(max(1, numba.config.NUMBA_NUM_THREADS - 1),
                                            thread_name_prefix="flexsim-kernel"))
        return _POOL[0]


def run_cases(kernel, B: int, parallel: bool, *args, align: int = 1, offset: int = 0) -> None:
    """``kernel(lo, hi, *args)`` for the cases offset <= b < offset + B: one call here, or with
    ``parallel`` one call per chunk of ``chunks`` (``align``) on the worker threads and this one
    (the kernel compiled with ``nogil=True``, each case writing only its own rows of the
    outputs)."""
    bounds = [offset + b for b in chunks(B, parallel, align)]
    if len(bounds) <= 2:
        kernel(bounds[0], bounds[-1], *args)
        return
    pool = _executor()
    futures = [pool.submit(kernel, bounds[i], bounds[i + 1], *args)
               for i in range(1, len(bounds) - 1)]
    try:
        kernel(bounds[0], bounds[1], *args)
    finally:
        for f in futures:
            f.result()


def c_array(a) -> np.ndarray:
    """``a`` as a C-contiguous, writable float64 array (a copy only where needed).  A compiled
    kernel's signature includes each array's layout and writability, so a read-only view
    (``np.broadcast_to``, a row of one) would compile the whole kernel a second time —
    seconds per kernel on a cold cache."""
    a = np.asarray(a)
    if a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=np.float64, order="C")


_SCRATCH = threading.local()


def thread_scratch(key: tuple, make):
    """This thread's scratch arrays ``make(*key)`` for the sizes ``key``, made once (a batch
    of terms, the accelerations of a stepped run's every stage); the kernels that use one
    write every entry they read first, so a set serves any model of its sizes."""
    sets = getattr(_SCRATCH, "sets", None)
    if sets is None or len(sets) > 32:
        sets = _SCRATCH.sets = {}
    ws = sets.get((make, key))
    if ws is None:
        ws = sets[(make, key)] = make(*key)
    return ws


def not_cached(*kernels) -> bool:
    """True when numba's disk cache holds no compiled version of one of ``kernels`` yet (its
    first call compiles it: seconds to a minute for the chain engines); False when all are
    cached, or when this cannot be told (numba's cache layout is not a public API)."""
    import os

    try:
        return any(not os.path.exists(k._cache._cache_file._index_path) for k in kernels)
    except Exception:  # noqa: BLE001 - a hint only
        return False
