"""When the compiled integrators use threads, and how their serial and threaded compiles stay
apart (shared by ``flexsim.model.single_link_numba`` and ``flexsim.model.chain_numba``)."""

from __future__ import annotations

import multiprocessing
import threading
import types

import numpy as np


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


def twin(py_func, suffix: str):
    """A copy of ``py_func`` under another name: numba's on-disk cache keys kernels by the
    function's qualified name and line, not by ``parallel=``, so the serial and the threaded
    compile of one loop must not share a function object (else one loads the other's code)."""
    f = types.FunctionType(py_func.__code__, py_func.__globals__, py_func.__name__ + suffix,
                           py_func.__defaults__, py_func.__closure__)
    f.__qualname__ = py_func.__qualname__ + suffix
    return f


def c_array(a) -> np.ndarray:
    """``a`` as a C-contiguous, writable float64 array (a copy only where needed).  A compiled
    kernel's signature includes each array's layout and writability, so a read-only view
    (``np.broadcast_to``, a row of one) would compile the whole kernel a second time —
    seconds per kernel on a cold cache."""
    a = np.asarray(a)
    if a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=np.float64, order="C")
