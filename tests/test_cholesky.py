"""``flexsim.model.cholesky.solve_spd`` (the compiled kernels' M ÿ = r): column by column, it
must give the bits of the textbook row-by-row Cholesky (which the lanes' solves follow), and
the solution of a second method (numpy's LU solve) to round-off."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexsim.model.cholesky import solve_spd


def _row_by_row(M: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Cholesky–Banachiewicz in plain Python floats: each entry's sum over m ascending, then
    the division (or square root); forward and backward substitution."""
    n = M.shape[0]
    L = [[float(v) for v in row] for row in M]
    for i in range(n):
        for k in range(i + 1):
            s = L[i][k]
            for m in range(k):
                s -= L[i][m] * L[k][m]
            if i == k:
                if s <= 0.0:
                    return np.full(n, np.nan)
                L[i][i] = math.sqrt(s)
            else:
                L[i][k] = s / L[k][k]
    out = [0.0] * n
    for i in range(n):
        s = float(r[i])
        for m in range(i):
            s -= L[i][m] * out[m]
        out[i] = s / L[i][i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for m in range(i + 1, n):
            s -= L[m][i] * out[m]
        out[i] = s / L[i][i]
    return np.array(out)


@pytest.mark.parametrize("n", [1, 4, 15, 23])
def test_solve_spd_bits_of_the_row_by_row_form(n):
    rng = np.random.default_rng(n)
    for _ in range(40):
        A = rng.standard_normal((n, n))
        M = A @ A.T + 10.0 ** rng.uniform(-3, 1) * np.eye(n)
        r = rng.standard_normal(n)
        out = np.empty(n)
        solve_spd(M.copy(), r, out)
        assert np.array_equal(out, _row_by_row(M, r))
        ref = np.linalg.solve(M, r)
        assert np.allclose(out, ref, rtol=1e-9 * np.linalg.cond(M), atol=0.0)


def test_solve_spd_nan_where_not_positive_definite():
    M = np.diag([2.0, 1.0, -1.0, 3.0])
    out = np.zeros(4)
    solve_spd(M, np.ones(4), out)
    assert np.isnan(out).all() and np.isnan(_row_by_row(np.diag([2.0, 1.0, -1.0, 3.0]),
                                                        np.ones(4))).all()
