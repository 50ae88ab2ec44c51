"""``flexsim.model.linalg.eigvalsh_pair`` against scipy.linalg.eigh (the second method) and a
closed form."""

import numpy as np
import pytest
from scipy.linalg import eigh

from flexsim.model.linalg import eigvalsh_pair


def test_pencil_matches_scipy_on_random_definite_pairs():
    rng = np.random.default_rng(3)
    for n in (1, 2, 5, 16):
        A = rng.standard_normal((n, n))
        K = A + A.T
        B = rng.standard_normal((n, n))
        M = B @ B.T + n * np.eye(n)
        ref = eigh(K, M, eigvals_only=True)
        assert np.allclose(eigvalsh_pair(K, M), ref, rtol=1e-12, atol=1e-12 * abs(ref).max())


def test_spring_mass_closed_form():
    """Two masses m, springs k to ground and between them: ω² = k/m and 3k/m."""
    m, k = 2.0, 50.0
    K = np.array([[2 * k, -k], [-k, 2 * k]])
    M = m * np.eye(2)
    assert np.allclose(eigvalsh_pair(K, M), [k / m, 3 * k / m], rtol=1e-14)


def test_indefinite_mass_raises():
    with pytest.raises(np.linalg.LinAlgError):
        eigvalsh_pair(np.eye(2), np.diag([1.0, -1.0]))
