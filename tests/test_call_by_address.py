"""kernel_policy.call_by_address: a compiled caller calling a compiled callee through its
address gives what the direct call gives, compiles its own entry for arguments of another
type (never a wrong unboxing), and does not link the callee's code into its own."""

from __future__ import annotations

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from flexsim.model.kernel_policy import call_by_address  # noqa: E402


@numba.njit
def _axpy(a, x, y, out):
    for i in range(x.shape[0]):
        out[i] = a * x[i] + y[i]


@numba.njit
def _caller(f, a, X, y, out):
    """Row b of out: a X[b] + y, through f."""
    for b in range(X.shape[0]):
        f(a, X[b], y, out[b])


@numba.njit
def _direct(a, X, y, out):
    for b in range(X.shape[0]):
        _axpy(a, X[b], y, out[b])


def test_same_answer_as_the_direct_call_and_an_entry_per_type():
    rng = np.random.default_rng(3)
    X, y = rng.normal(size=(5, 7)), rng.normal(size=7)
    out, ref = np.empty((5, 7)), np.empty((5, 7))
    call_by_address(_caller, _axpy, (0.5, y, y, y), 0.5, X, y, out)
    _direct(0.5, X, y, ref)
    assert np.array_equal(out, ref)
    np.testing.assert_allclose(ref, 0.5 * X + y, rtol=1e-15)
    # y strided ('A' layout): another signature of both caller and callee, the right answer
    y2 = np.empty(14)
    y2[::2] = y
    call_by_address(_caller, _axpy, (0.5, y, y2[::2], y), 0.5, X, y2[::2], out)
    assert np.array_equal(out, ref)
    assert len(_caller.signatures) == 2 and len(_axpy.signatures) == 2


def test_the_caller_does_not_link_the_callee_in():
    """The direct caller's library links the callee's (numba re-optimises it in: the seconds
    of a cold compile that call_by_address saves); the caller by address links none of it."""
    X, y, out = np.ones((2, 3)), np.ones(3), np.empty((2, 3))
    call_by_address(_caller, _axpy, (1.0, y, y, y), 1.0, X, y, out)
    _direct(1.0, X, y, out)
    (fn_sig,) = [s for s in _axpy.signatures if s[2].layout == "C"]
    callee = _axpy.overloads[fn_sig].library
    (direct_sig,) = _direct.signatures
    (caller_sig,) = [s for s in _caller.signatures if s[3].layout == "C"]
    assert callee in _direct.overloads[direct_sig].library._linking_libraries
    assert callee not in _caller.overloads[caller_sig].library._linking_libraries
