"""flexsim.model.by_address: a compiled caller calling a compiled callee at its address gives
what the direct call gives, a callee compiled per argument types, a refusal (not a wrong
call) for the address of another signature, and no linked copy of the callee."""

from __future__ import annotations

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from flexsim.model.by_address import address, address_by, call_at  # noqa: E402


@numba.njit
def _axpy(a, x, y, out):
    for i in range(x.shape[0]):
        out[i] = a * x[i] + y[i]


@numba.njit
def _caller(addr, tok, a, X, y, out):
    """Row b of out: a X[b] + y, through the function at addr."""
    for b in range(X.shape[0]):
        call_at(addr, tok, a, X[b], y, out[b])


@numba.njit
def _direct(a, X, y, out):
    for b in range(X.shape[0]):
        _axpy(a, X[b], y, out[b])


def test_same_answer_as_the_direct_call_and_a_callee_per_signature():
    rng = np.random.default_rng(3)
    X, y = rng.normal(size=(5, 7)), rng.normal(size=7)
    out, ref = np.empty((5, 7)), np.empty((5, 7))
    _caller(*address(_axpy, (0.5, y, y, y)), 0.5, X, y, out)
    _direct(0.5, X, y, ref)
    assert np.array_equal(out, ref)
    np.testing.assert_allclose(ref, 0.5 * X + y, rtol=1e-15)
    # y strided ('A' layout): another signature of both, the right answer
    y2 = np.empty(14)
    y2[::2] = y
    out[:] = 0.0
    _caller(*address(_axpy, (0.5, y, y2[::2], y)), 0.5, X, y2[::2], out)
    assert np.array_equal(out, ref)
    assert len(_axpy.signatures) == 2
    # found again by the anchor's identity, the same answer as by the values
    anchor = object()
    assert address_by(_axpy, anchor, lambda: (0.5, y, y, y)) == address(_axpy, (0.5, y, y, y))


def test_the_address_of_another_signature_is_refused():
    """The C-contiguous y's address handed to the call site of a strided y: TypeError, not a
    call with arguments of other types."""
    X, y = np.ones((2, 3)), np.ones(6)
    with pytest.raises(TypeError, match="another signature"):
        _caller(*address(_axpy, (1.0, y[:3], y[:3], y[:3])), 1.0, X, y[::2], np.empty((2, 3)))


def test_the_caller_does_not_link_the_callee_in():
    """The direct caller's library links the callee's (numba re-optimises it in: the seconds
    of a cold compile that calls by address save); the caller by address links none of it."""
    X, y, out = np.ones((2, 3)), np.ones(3), np.empty((2, 3))
    _caller(*address(_axpy, (1.0, y, y, y)), 1.0, X, y, out)
    _direct(1.0, X, y, out)
    (fn_sig,) = [s for s in _axpy.signatures if s[2].layout == "C"]
    callee = _axpy.overloads[fn_sig].library
    (direct_sig,) = _direct.signatures
    (caller_sig,) = [s for s in _caller.signatures if s[4].layout == "C"]
    assert callee in _direct.overloads[direct_sig].library._linking_libraries
    assert callee not in _caller.overloads[caller_sig].library._linking_libraries
