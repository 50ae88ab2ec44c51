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
    not positive definite."""
    n = M.shape[0]
    for i in range(n):
        for k in range(i + 1):
            s = M[i, k]
            for m_ in range(k):
                s -= M[i, m_] * M[k, m_]
            if i == k:
                if s <= 0.0:
                    for a in range(n):
                        out[a] = np.nan
                    return
                M[i, i] = np.sqrt(s)
            else:
                M[i, k] = s / M[k, k]
    for i in range(n):
        s = r[i]
        for m_ in range(i):
            s -= M[i, m_] * out[m_]
        out[i] = s / M[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for m_ in range(i + 1, n):
            s -= M[m_, i] * out[m_]
        out[i] = s / M[i, i]
