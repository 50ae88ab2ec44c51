"""Small dense linear algebra on numpy alone.

``eigvalsh_pair(K, M)``: the eigenvalues of the symmetric-definite pencil K v = λ M v, the
same reduction LAPACK's ``dsygv`` (scipy.linalg.eigh's default) performs — Cholesky M = L Lᵀ,
then the symmetric standard problem L⁻¹ K L⁻ᵀ — on numpy's LAPACK.  It is here because
importing ``scipy.linalg`` costs ~0.2 s, a fifth of a short ``flexsim run`` that does not load
numba (closed loops: numba's own start imports scipy.linalg anyway), and the builds need only
the eigenvalues (the RK4 stability limit, Campbell diagrams); eigenvectors and everything else
stay on scipy.  Tested against ``scipy.linalg.eigh`` (tests/test_linalg.py).
"""

from __future__ import annotations

import numpy as np


def eigvalsh_pair(K: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Ascending eigenvalues λ of K v = λ M v for symmetric K and symmetric positive-definite
    M, (n,); raises ``numpy.linalg.LinAlgError`` when M is not positive definite.  Stacks
    (..., n, n) give (..., n), each pencil the bits of its own call (numpy's linear algebra
    runs LAPACK once per matrix of a stack)."""
    L = np.linalg.cholesky(M)
    A = np.linalg.solve(L, np.swapaxes(np.linalg.solve(L, K), -1, -2))   # L⁻¹ K L⁻ᵀ
    return np.linalg.eigvalsh(0.5 * (A + np.swapaxes(A, -1, -2)))
