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
    M, (n,); raises ``numpy.linalg.LinAlgError`` when M is not positive definite."""
    L = np.linalg.cholesky(M)
    A = np.linalg.solve(L, np.linalg.solve(L, K).T)   # L⁻¹ K L⁻ᵀ (K symmetric)
    return np.linalg.eigvalsh(0.5 * (A + A.T))
