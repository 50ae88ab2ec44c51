"""The classical RK4 step's bookkeeping as compiled scalar helpers, shared by the compiled
integrators (``flexsim.model.single_link_numba``, ``flexsim.model.chain_numba``,
``flexsim.model.chain_nl``): each computes its stage derivative kb and calls ``rk4_stage``,
which makes the combinations of ``flexsim.rk4.rk_step`` in its order (so the compiled and the
numpy paths agree to round-off); the two chain integrators record and check the state with
``record_and_check`` as ``flexsim.rk4.integrate`` does.  Inlined into their callers.  Importing
this module needs numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(inline="always")
def rk4_stage(stg, x, xs, acc, kb, ca, cc, cb1, cb2):
    """After stage ``stg`` (0..3) with derivative kb: accumulate x + Σ dt b_i k_i in acc and
    set the next stage's state xs (x + dt a_i k_i), or, after the last, the new state x.
    ca = dt·a21 = dt·a32, cc = dt·a43, cb1 = dt·b1 = dt·b4, cb2 = dt·b2 = dt·b3."""
    S = x.shape[0]
    if stg == 0:
        for i in range(S):
            acc[i] = x[i] + cb1 * kb[i]
            xs[i] = x[i] + ca * kb[i]
    elif stg == 1:
        for i in range(S):
            acc[i] += cb2 * kb[i]
            xs[i] = x[i] + ca * kb[i]
    elif stg == 2:
        for i in range(S):
            acc[i] += cb2 * kb[i]
            xs[i] = x[i] + cc * kb[i]
    else:
        for i in range(S):
            x[i] = acc[i] + cb1 * kb[i]


@njit(inline="always")
def rk4_stage_lanes(stg, x, xs, acc, kb, ca, cc, cb1, cb2):
    """``rk4_stage`` for states (S, W) of W cases side by side (``single_link_numba._block``):
    the same combinations, the lanes innermost (a compile-time W vectorises)."""
    S, W = x.shape
    if stg == 0:
        for i in range(S):
            for lane in range(W):
                acc[i, lane] = x[i, lane] + cb1 * kb[i, lane]
                xs[i, lane] = x[i, lane] + ca * kb[i, lane]
    elif stg == 1:
        for i in range(S):
            for lane in range(W):
                acc[i, lane] += cb2 * kb[i, lane]
                xs[i, lane] = x[i, lane] + ca * kb[i, lane]
    elif stg == 2:
        for i in range(S):
            for lane in range(W):
                acc[i, lane] += cb2 * kb[i, lane]
                xs[i, lane] = x[i, lane] + cc * kb[i, lane]
    else:
        for i in range(S):
            for lane in range(W):
                x[i, lane] = acc[i, lane] + cb1 * kb[i, lane]


@njit(inline="always")
def record_and_check(s, re, chk, n_steps, x, X, b, done):
    """After step s: record x into X[s // re, b] every ``re`` steps; every ``chk`` steps and
    at the last one check it, and when it is not finite set done[b] = s and return False (the
    caller stops: ``rk4.integrate`` records, then stops).  True to go on."""
    S = x.shape[0]
    if s % re == 0:
        r = s // re
        for i in range(S):
            X[r, b, i] = x[i]
    if s % chk == 0 or s == n_steps:
        for i in range(S):
            if not np.isfinite(x[i]):
                done[b] = s
                return False
    return True
