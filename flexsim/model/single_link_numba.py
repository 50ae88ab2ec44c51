"""Compiled whole integration of the single link (Eqs. 54-55): RK4 steps, torque profiles, work.

The numpy path (``flexsim.model.single_link.rhs`` stepped by ``flexsim.rk4``) costs one Python
call per stage and a dozen numpy calls inside it: ~1e4 steps/s for one case.  Here numba
compiles the whole loop — steps, the four stages, the profile (sine / bang-bang / versine /
table / none, per case A and T, the branch chosen by the step midpoint ``t_mid`` exactly as
``Profile.__call__`` does), the work integral of Eq. 57, the records every ``record_every``
steps and the divergence checks — so a run is one call without per-step allocation.

Arithmetic: the same operations in the same order as ``rhs`` and ``rk_step`` (the constants come
from ``single_link.rhs_constants``, so both paths start from the same numbers), except that the
shared-link product ``Q u`` is summed in mode order where numpy hands it to BLAS, and sin/cos
come from libm where numpy may use its SIMD versions: the two paths agree to ~1e-15 relative
(tested ≤ 1e-12).  No fastmath: every case's numbers depend on that case alone, the same in the
serial and the parallel kernel and whatever the batch it is integrated in (tested bit-equal).

Layout: cases are integrated in chunks of ``LANES`` in lockstep (lane-last work arrays, so the
per-lane loops vectorise); a chunk of one case is the plain scalar RK4.  ``_run_serial`` walks
the chunks in order; ``_run_parallel`` (``prange`` over chunks, numba's thread count, i.e.
``NUMBA_NUM_THREADS`` or ``numba.set_num_threads``) is used only for batches of at least
``PARALLEL_MIN_CASES`` cases from the main thread of the main process — a single run never
starts a thread pool.  Kernels are compiled on first use and cached on disk (``cache=True``).

Divergence: every ``max(record_every, 50)`` steps and at the last step (the schedule of
``flexsim.rk4.integrate``) a case whose state is not finite is either

* ``isolate=False`` (``flexsim.simulate.run_batch``): recorded, then the chunk stops; the
  caller cuts the records at the earliest such step over the batch, as ``rk4.integrate`` does;
* ``isolate=True`` (``flexsim.sweep.run_single_task``): flagged with that step, zeroed and
  integrated on from zero (as ``sweep._integrate_isolating``), before that step's record.
"""

from __future__ import annotations

import math
import multiprocessing
import threading
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from flexsim.controllers.profiles import NoInput, Profile, TableProfile
from flexsim.model.single_link import SingleLinkModel, rhs_constants
from flexsim.rk4 import RK4

#: cases integrated in lockstep by one chunk (lane-last work arrays)
LANES = 8
#: batches smaller than this run the serial kernel (threads only where a batch amortises them)
PARALLEL_MIN_CASES = 64

KIND_NONE, KIND_SINE, KIND_BANG, KIND_VERSINE, KIND_TABLE = 0, 1, 2, 3, 4
_KINDS = {"sine": KIND_SINE, "bang-bang": KIND_BANG, "versine": KIND_VERSINE}
TWO_PI = 2 * np.pi          # the constant of ``Profile.__call__`` (2 * np.pi * s)
CHECK_MIN = 50              # divergence checks every max(record_every, 50) steps


# ------------------------------------------------------------------------------ kernels ---

@njit(cache=True)
def _interp(x, xp, fp):
    """np.interp(x, xp, fp, left=0, right=0) for one x (numpy's branches, same arithmetic)."""
    n = xp.shape[0]
    if x != x:
        return x
    if x < xp[0] or x > xp[n - 1]:
        return 0.0
    lo, hi = 0, n                       # largest j with xp[j] <= x
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    j = lo
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    r = slope * (x - xp[j]) + fp[j]
    if r != r:
        r = slope * (x - xp[j + 1]) + fp[j + 1]
        if r != r and fp[j] == fp[j + 1]:
            r = fp[j]
    return r


@njit(cache=True)
def _shape(kind, T, t, tab_t, tab_f):
    """The part of the torque that depends on the stage time t alone (sin, the table)."""
    if kind == KIND_SINE:
        return np.sin(TWO_PI * (t / T))
    if kind == KIND_VERSINE:
        w = TWO_PI * (t / T)
        return np.sin(w) * (1.0 - np.cos(w))
    if kind == KIND_TABLE:
        return _interp(t, tab_t, tab_f)
    return 0.0


@njit(cache=True)
def _torque(kind, A, T, val, tm):
    """``Profile.__call__`` given the shape value: the branch is chosen by the midpoint tm."""
    if kind == KIND_SINE or kind == KIND_VERSINE:
        return A * val if tm < T else 0.0
    if kind == KIND_BANG:
        if tm < T:
            return A * (1.0 if tm < 0.5 * T else -1.0)
        return 0.0
    if kind == KIND_TABLE:
        return val
    return 0.0


@njit(cache=True)
def _stage(N, W, xs, tq, q, a, bv, gc, d0, den0, U, kb):
    """One evaluation of ``single_link.rhs`` for the W lanes of xs (2N+3, W) into kb."""
    n = N + 1
    K = 3 * N + 2
    for k in range(K):
        for l in range(W):
            U[k, l] = 0.0
    for j in range(N):
        for k in range(K):
            for l in range(W):
                U[k, l] += q[k, j, l] * xs[1 + j, l]
    for l in range(W):
        uSu = 0.0
        udSu = 0.0
        for i in range(N):
            uSu += xs[1 + i, l] * U[i, l]
            udSu += xs[n + 1 + i, l] * U[i, l]
        th_d = xs[n, l]
        th2 = th_d * th_d
        T = tq[l]
        num = T * a[l]
        if N:
            num += U[3 * N, l]
            num -= th2 * U[3 * N + 1, l]
            udSu *= th_d
            num -= 2.0 * udSu
        uSu += den0[l]
        num /= uSu
        for i in range(n):
            kb[i, l] = xs[n + i, l]
        kb[n, l] = num
        w = th_d
        for i in range(N):
            od = bv[i, l] * T
            od -= U[N + i, l]
            od += th2 * U[2 * N + i, l]
            od -= gc[i, l] * num
            kb[n + 1 + i, l] = od
            w += d0[i, l] * xs[n + 1 + i, l]
        kb[2 * n, l] = T * w


@njit(cache=True)
def _record(r, c0, nl, N, x, kind, Ap, Tp, tab_t, tab_f, dt, t_rec, phiL, iT, keep,
            X, TAU, max_w, max_tau, th_T, w_T):
    n = N + 1
    tr = t_rec[r]
    tmr = tr + 0.5 * dt
    for l in range(nl):
        b = c0 + l
        w = 0.0
        for i in range(N):
            w += phiL[i, l] * x[1 + i, l]
        aw = abs(w)
        if aw > max_w[b] or aw != aw:
            max_w[b] = aw
        tau = _torque(kind, Ap[l], Tp[l], _shape(kind, Tp[l], tr, tab_t, tab_f), tmr)
        at = abs(tau)
        if at > max_tau[b] or at != at:
            max_tau[b] = at
        if iT[b] == r:
            th_T[b] = x[0, l]
            w_T[b] = x[2 * n, l]
        if keep:
            for i in range(2 * n + 1):
                X[r, b, i] = x[i, l]
            TAU[r, b] = tau


@njit(cache=True)
def _chunk(c0, nl, W, N, Q, a, bv, gc, d0, den0, phiL, kind, A, T, tab_t, tab_f, x0, dt,
           n_steps, re, chk, ca, cc, cb1, cb2, isolate, keep, t_rec, iT,
           X, TAU, xf, done, bad, max_w, max_tau, th_T, w_T):
    """Integrate cases c0 .. c0+nl-1 (nl ≤ W lanes; lanes past nl repeat the last case)."""
    n = N + 1
    ns = 2 * n + 1
    K = 3 * N + 2
    # the lanes' constants, lane-last
    q = np.empty((K, max(N, 1), W))
    al = np.empty(W)
    dl = np.empty(W)
    bvl = np.empty((max(N, 1), W))
    gcl = np.empty((max(N, 1), W))
    d0l = np.empty((max(N, 1), W))
    phl = np.empty((max(N, 1), W))
    Ap = np.empty(W)
    Tp = np.empty(W)
    x = np.empty((ns, W))
    xs = np.empty((ns, W))
    acc = np.empty((ns, W))
    kb = np.empty((ns, W))
    U = np.empty((K, W))
    tq = np.empty(W)
    val = np.empty(W)
    for l in range(W):
        b = c0 + min(l, nl - 1)
        bm = b if Q.shape[0] > 1 else 0
        bp = b if A.shape[0] > 1 else 0
        for k in range(K):
            for j in range(N):
                q[k, j, l] = Q[bm, k, j]
        al[l] = a[bm]
        dl[l] = den0[bm]
        for i in range(N):
            bvl[i, l] = bv[bm, i]
            gcl[i, l] = gc[bm, i]
            d0l[i, l] = d0[bm, i]
            phl[i, l] = phiL[bm, i]
        Ap[l] = A[bp]
        Tp[l] = T[bp]
        for i in range(ns):
            x[i, l] = x0[b, i]
    _record(0, c0, nl, N, x, kind, Ap, Tp, tab_t, tab_f, dt, t_rec, phl, iT, keep,
            X, TAU, max_w, max_tau, th_T, w_T)
    t_val = np.nan                       # the stage time ``val`` holds the shape at
    half = 0.5 * dt
    for s in range(1, n_steps + 1):
        t = (s - 1) * dt
        tm = t + half
        for stg in range(4):
            if stg == 0:
                ts = t
            elif stg == 3:
                ts = t + dt
            else:
                ts = tm
            if stg != 2:                 # stages 2 and 3 share (t + dt/2, t_mid)
                if ts != t_val:
                    for l in range(nl):
                        val[l] = _shape(kind, Tp[l], ts, tab_t, tab_f)
                    t_val = ts
                for l in range(nl):
                    tq[l] = _torque(kind, Ap[l], Tp[l], val[l], tm)
                for l in range(nl, W):
                    tq[l] = tq[nl - 1]
            if stg == 0:
                _stage(N, W, x, tq, q, al, bvl, gcl, d0l, dl, U, kb)
                for i in range(ns):
                    for l in range(W):
                        acc[i, l] = x[i, l] + cb1 * kb[i, l]
                        xs[i, l] = x[i, l] + ca * kb[i, l]
            elif stg == 1:
                _stage(N, W, xs, tq, q, al, bvl, gcl, d0l, dl, U, kb)
                for i in range(ns):
                    for l in range(W):
                        acc[i, l] += cb2 * kb[i, l]
                        xs[i, l] = x[i, l] + ca * kb[i, l]
            elif stg == 2:
                _stage(N, W, xs, tq, q, al, bvl, gcl, d0l, dl, U, kb)
                for i in range(ns):
                    for l in range(W):
                        acc[i, l] += cb2 * kb[i, l]
                        xs[i, l] = x[i, l] + cc * kb[i, l]
            else:
                _stage(N, W, xs, tq, q, al, bvl, gcl, d0l, dl, U, kb)
                for i in range(ns):
                    for l in range(W):
                        x[i, l] = acc[i, l] + cb1 * kb[i, l]
        check = s % chk == 0 or s == n_steps
        stop = False
        if check and isolate:
            for l in range(nl):
                fin = True
                for i in range(ns):
                    if not math.isfinite(x[i, l]):
                        fin = False
                if not fin:
                    b = c0 + l
                    if not bad[b]:
                        bad[b] = True
                        done[b] = s
                    for i in range(ns):
                        x[i, l] = 0.0
        if s % re == 0:
            _record(s // re, c0, nl, N, x, kind, Ap, Tp, tab_t, tab_f, dt, t_rec, phl, iT,
                    keep, X, TAU, max_w, max_tau, th_T, w_T)
        if check and not isolate:
            for l in range(nl):
                fin = True
                for i in range(ns):
                    if not math.isfinite(x[i, l]):
                        fin = False
                if not fin:
                    b = c0 + l
                    bad[b] = True
                    done[b] = s
                    stop = True
            if stop:
                break
    for l in range(nl):
        for i in range(ns):
            xf[c0 + l, i] = x[i, l]


def _run_py(W, N, Q, a, bv, gc, d0, den0, phiL, kind, A, T, tab_t, tab_f, x0, dt, n_steps,
            re, chk, ca, cc, cb1, cb2, isolate, keep, t_rec, iT,
            X, TAU, xf, done, bad, max_w, max_tau, th_T, w_T):
    B = x0.shape[0]
    n_chunks = (B + W - 1) // W
    for c in prange(n_chunks):
        c0 = c * W
        _chunk(c0, min(W, B - c0), W, N, Q, a, bv, gc, d0, den0, phiL, kind, A, T, tab_t,
               tab_f, x0, dt, n_steps, re, chk, ca, cc, cb1, cb2, isolate, keep, t_rec, iT,
               X, TAU, xf, done, bad, max_w, max_tau, th_T, w_T)


# the same loop twice: prange is range in the serial compile; threads only for large batches
_run_serial = njit(cache=True)(_run_py)
_run_parallel = njit(cache=True, parallel=True)(_run_py)


# ------------------------------------------------------------------------------ drivers ---

def supports(torque) -> bool:
    """Whether the kernel evaluates this torque input (the profiles of ``build_input``)."""
    return (isinstance(torque, (TableProfile, NoInput))
            or (isinstance(torque, Profile) and torque.kind in _KINDS))


@dataclass
class KernelResult:
    """What one call returns; per case (B,) unless noted.

    X (n_rec, B, 2N+3) and tau (n_rec, B) the records (``keep``; rows past a stop are unset);
    x_final (B, 2N+3); done: steps completed while finite (n_steps if never flagged); bad: the
    case was flagged; max_w, max_tau: max |φ(L)·u| and |torque| over the records; theta_T,
    work_T: θ and W at the record ``i_T`` (NaN where none).
    """

    X: np.ndarray | None
    tau: np.ndarray | None
    x_final: np.ndarray
    done: np.ndarray
    bad: np.ndarray
    max_w: np.ndarray
    max_tau: np.ndarray
    theta_T: np.ndarray
    work_T: np.ndarray


def _case_first(a: np.ndarray) -> np.ndarray:
    """(…, B') batch-last constant -> (B', …) C-contiguous float64."""
    return np.ascontiguousarray(np.moveaxis(np.asarray(a, float), -1, 0))


def _profile_args(torque, B: int) -> tuple:
    empty = np.zeros(1)
    if isinstance(torque, Profile):
        A = np.ascontiguousarray(np.broadcast_to(np.asarray(torque.A, float), (B,)))
        T = np.ascontiguousarray(np.broadcast_to(np.asarray(torque.T, float), (B,)))
        return _KINDS[torque.kind], A, T, empty, empty
    if isinstance(torque, TableProfile):
        return (KIND_TABLE, empty, np.ones(1), np.ascontiguousarray(torque.time, float),
                np.ascontiguousarray(torque.torque, float))
    if isinstance(torque, NoInput):
        return KIND_NONE, empty, np.ones(1), empty, empty
    raise TypeError(f"the compiled kernel does not evaluate {type(torque).__name__}")


def use_parallel(B: int) -> bool:
    """Threads over cases: a large batch, more than one numba thread, and the main thread of
    the main process (a pool worker, Dask worker or thread runs serially: its siblings hold the
    other cores)."""
    if B < PARALLEL_MIN_CASES:
        return False
    import numba

    if numba.get_num_threads() < 2:
        return False
    if multiprocessing.parent_process() is not None:
        return False
    return threading.current_thread() is threading.main_thread()


def integrate(model: SingleLinkModel, torque, x0: np.ndarray, dt: float, n_steps: int,
              record_every: int = 1, *, isolate: bool = False, keep: bool = True,
              t_rec: np.ndarray | None = None, i_T: np.ndarray | None = None,
              parallel: bool | None = None) -> KernelResult:
    """RK4 of Eqs. 54-55 for x0 (B, 2N+3) in one compiled call (see the module doc).

    ``t_rec`` (n_rec,) the record times the torque is reported at (default ``dt·re·r``);
    ``i_T`` (B,) the record index at which θ and W are kept per case (−1: none);
    ``parallel``: None chooses by ``use_parallel``.
    """
    x0 = np.ascontiguousarray(x0, float)
    B = x0.shape[0]
    N = model.n_modes
    ns = 2 * N + 3
    if x0.shape[1] != ns:
        raise ValueError(f"state has {x0.shape[1]} columns, the model {ns}")
    re = int(record_every)
    n_steps = int(n_steps)
    n_rec = n_steps // re + 1
    Qb, a, bvec, gcol, d0c, den0 = rhs_constants(model)
    Q = _case_first(Qb)                            # (B', K, N)
    Bm = Q.shape[0]
    bv, gc, d0 = _case_first(bvec), _case_first(gcol), _case_first(d0c)
    phiL = np.ascontiguousarray(np.asarray(model.phi_tip, float))          # (B', N)
    a = np.ascontiguousarray(np.broadcast_to(np.asarray(a, float), (Bm,)))
    den0 = np.ascontiguousarray(np.broadcast_to(np.asarray(den0, float), (Bm,)))
    for arr in (bv, gc, d0, phiL):
        if arr.shape[0] != Bm:
            raise ValueError("model arrays disagree in their leading size")
    if Bm not in (1, B):
        raise ValueError(f"model for {Bm} cases, state for {B}")
    kind, A, T, tab_t, tab_f = _profile_args(torque, B)
    if t_rec is None:
        t_rec = dt * re * np.arange(n_rec)
    t_rec = np.ascontiguousarray(t_rec, float)
    iT = (np.full(B, -1, np.int64) if i_T is None
          else np.ascontiguousarray(i_T, np.int64))
    if keep:
        X = np.empty((n_rec, B, ns))
        TAU = np.empty((n_rec, B))
    else:
        X = np.empty((0, 0, 0))
        TAU = np.empty((0, 0))
    xf = np.empty((B, ns))
    done = np.full(B, n_steps, np.int64)
    bad = np.zeros(B, np.bool_)
    max_w = np.zeros(B)
    max_tau = np.zeros(B)
    th_T = np.full(B, np.nan)
    w_T = np.full(B, np.nan)
    b_, c_ = RK4.b, RK4.c
    assert c_ == (0.0, 0.5, 0.5, 1.0) and b_[0] == b_[3] and b_[1] == b_[2]
    ca, cc = dt * RK4.a[1][0], dt * RK4.a[3][2]    # the numpy path's (dt * a_ij) factors
    cb1, cb2 = dt * b_[0], dt * b_[1]              # and (dt * b_i)
    W = min(LANES, max(B, 1))
    if parallel is None:
        parallel = use_parallel(B)
    kernel = _run_parallel if parallel else _run_serial
    if B:
        kernel(W, N, Q, a, bv, gc, d0, den0, phiL, kind, A, T, tab_t, tab_f, x0, float(dt),
               n_steps, re, max(re, CHECK_MIN), ca, cc, cb1, cb2, bool(isolate), bool(keep),
               t_rec, iT, X, TAU, xf, done, bad, max_w, max_tau, th_T, w_T)
    return KernelResult(X if keep else None, TAU if keep else None, xf, done, bad, max_w,
                        max_tau, th_T, w_T)
