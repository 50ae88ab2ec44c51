"""The torque profiles of ``flexsim.model.inputs`` as compiled scalar functions, shared
by the compiled integrators (``flexsim.model.single_link_numba``, ``flexsim.model.chain_numba``).

Same semantics and arithmetic as ``Profile.__call__`` / ``TableProfile.__call__``: the shape
depends on the stage time t, the branch of a piecewise profile (before or after T, the two halves
of bang-bang) on the step midpoint t_mid; tables interpolate as ``np.interp(..., left=0,
right=0)``.  Importing this module needs numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from flexsim.model.kernel_policy import BORROWED

KIND_NONE, KIND_SINE, KIND_BANG, KIND_VERSINE, KIND_TABLE = 0, 1, 2, 3, 4
KINDS = {"sine": KIND_SINE, "bang-bang": KIND_BANG, "versine": KIND_VERSINE}
TWO_PI = 2 * np.pi          # the constant of ``Profile.__call__`` (2 * np.pi * s)


@njit(cache=True, error_model="numpy", **BORROWED)
def interp(x, xp, fp, lo, hi):
    """np.interp(x, xp[lo:hi], fp[lo:hi], left=0, right=0) for one x (numpy's branches and
    arithmetic)."""
    if x != x:
        return x
    if x < xp[lo] or x > xp[hi - 1]:
        return 0.0
    a, c = lo, hi                   # largest j with xp[j] <= x
    while c - a > 1:
        mid = (a + c) // 2
        if xp[mid] <= x:
            a = mid
        else:
            c = mid
    j = a
    if j == hi - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    r = slope * (x - xp[j]) + fp[j]
    if r != r:
        r = slope * (x - xp[j + 1]) + fp[j + 1]
        if r != r and fp[j] == fp[j + 1]:
            r = fp[j]
    return r


@njit(cache=True, error_model="numpy")
def shape(kind, T, t):
    """The part of an analytic profile that depends on the stage time t alone."""
    if kind == KIND_SINE:
        return np.sin(TWO_PI * (t / T))
    if kind == KIND_VERSINE:
        w = TWO_PI * (t / T)
        return np.sin(w) * (1.0 - np.cos(w))
    return 0.0


@njit(cache=True, error_model="numpy")
def torque(kind, A, T, val, tm):
    """``Profile.__call__`` given the shape value ``val`` (a table's: the interpolated torque):
    the branch is chosen by the step midpoint ``tm``."""
    if kind == KIND_SINE or kind == KIND_VERSINE:
        return A * val if tm < T else 0.0
    if kind == KIND_BANG:
        if tm < T:
            return A * (1.0 if tm < 0.5 * T else -1.0)
        return 0.0
    if kind == KIND_TABLE:
        return val
    return 0.0
