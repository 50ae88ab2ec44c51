"""The small SPD solve of the compiled modal kernels (``flexsim.model.chain_numba``,
``flexsim.model.chain_nl``, ``flexsim.model.single_link_nl``): M ÿ = r by Cholesky, in
place, no allocation.  Importing this module needs numba."""

from __future__ import annotations

import numpy as np
from numba import njit

from flexsim.model.kernel_policy import BORROWED


@njit(cache=True, error_model="numpy", **BORROWED)
def solve_spd(M, r, out):
    """out = M⁻¹ r by Cholesky (M's lower triangle overwritten by the factor); NaN when M is
    not positive definite.

    Column by column: once column k's pivot is known, the entries below it (and in the
    forward substitution the remaining right-hand sides) are independent sums that the CPU
    overlaps, where row by row each waited for the one before it (~30 % faster for n = 15).
    Each entry is the same sum in the same order as the row-by-row form (Σ over m ascending,
    then the division), so the bits are those of that form and of the lanes' solves."""
    n = M.shape[0]
    for k in range(n):
        s = M[k, k]
        for m_ in range(k):
            s -= M[k, m_] * M[k, m_]
        if s <= 0.0:
            for a in range(n):
                out[a] = np.nan
            return
        d = np.sqrt(s)
        M[k, k] = d
        for i in range(k + 1, n):
            s = M[i, k]
            for m_ in range(k):
                s -= M[i, m_] * M[k, m_]
            M[i, k] = s / d
    for i in range(n):
        out[i] = r[i]
    for m_ in range(n):
        v = out[m_] / M[m_, m_]
        out[m_] = v
        for i in range(m_ + 1, n):
            out[i] -= M[i, m_] * v
    for i in range(n - 1, -1, -1):
        s = out[i]
        for m_ in range(i + 1, n):
            s -= M[m_, i] * out[m_]
        out[i] = s / M[i, i]
