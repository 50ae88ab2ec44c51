"""Compiled whole integration of the single link (Eqs. 54-55): RK4 steps, torque profiles, work.

The numpy path (``flexsim.model.single_link.rhs`` stepped by ``flexsim.rk4``) costs one Python
call per stage and a dozen numpy calls inside it: ~1e4 steps/s for one case.  Here numba
compiles the whole loop — steps, the four stages, the profile (sine / bang-bang / versine /
table / none, per case A and T, the branch chosen by the step midpoint ``t_mid`` exactly as
``Profile.__call__`` does), the work integral of Eq. 57, the records every ``record_every``
steps and the divergence checks — so a run is one call without per-step allocation.

Arithmetic: the same operations in the same order as ``rhs`` and ``rk_step`` (the constants come
from ``single_link.rhs_constants``, so both paths start from the same numbers); ``_block`` repeats
``_run``'s lane by lane, so a change to Eqs. 54-55 goes into ``single_link.rhs``, ``_run`` and
``_block`` alike (tests/test_compiled.py fails otherwise).  Against the
numpy path with per-case constants the records are bit-equal (tested); a shared link's product
``Q u`` numpy hands to BLAS, which sums in another order: 1e-15 to 6e-14 relative on the seed
link with 0..8 modes, every profile and model switch (tested ≤ 1e-12), 9e-12 on a clamped-free
link whose I₁ − f·m⁻¹f is I₁/700 (numpy's two orders differ by as much).  sin/cos come from libm.
No fastmath (``error_model="numpy"``: a division by zero gives inf/NaN as in numpy, caught as
divergence): every case's numbers depend on that case alone, the same in the serial and the
parallel kernel and whatever the batch it is integrated in (tested bit-equal).

Layout: one case is one scalar RK4 loop in one function body (``_run``: no calls with array
arguments inside the step loop, each of which would cost the reference counts of its arrays).
``_run`` walks the cases lo <= b < hi in order (``nogil``).  The whole blocks of ``LANES``
cases of a batch (a sweep over the input, the initial state or the link itself) run
``_run_blocks`` instead: ``LANES`` cases side by side in one loop body (``_block``, the
coordinates (coordinate, lane) so that the innermost loops run over the lanes and compile to
SIMD instructions), the same operations per case in the same order — the same bits as
``_run`` (tested) — at ~3x the one-case loop's rate on this host (``LANES``); the cases after
the last whole block, and a block in which a case stops (divergence without ``isolate``), go
through ``_run``.  Threads (``kernel_policy.run_cases``: contiguous chunks of cases — of
whole blocks — numba's thread count: ``NUMBA_NUM_THREADS`` or ``numba.set_num_threads``, each
chunk one call of the same compiled entry) are used only for batches of at least
``PARALLEL_MIN_CASES`` cases from the main thread of the main process — a single run never
starts a thread.  The kernels are compiled on first use, once, and cached on disk
(``cache=True``): a second process loads them without compiling; a single run loads only
``_run``.

Divergence: every ``max(record_every, 50)`` steps and at the last step (the schedule of
``flexsim.rk4.integrate``) a case whose state is not finite is either

* ``isolate=False`` (``flexsim.drivers.simulate.run_batch``): recorded, then the case stops; the
  caller cuts the records at the earliest such step over the batch, as ``rk4.integrate`` does;
* ``isolate=True`` (``flexsim.sweep.run_single_task``): flagged with that step, zeroed and
  integrated on from zero (as ``sweep._integrate_isolating``), before that step's record.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
from numba import njit

from flexsim.model.inputs import NoInput, Profile, TableProfile
from flexsim.model.kernel_policy import run_cases
from flexsim.model.kernel_policy import use_parallel as _use_parallel
from flexsim.model.profiles_numba import (
    KIND_NONE,
    KIND_TABLE,
    KINDS,
    interp,
)
from flexsim.model.profiles_numba import shape as _shape
from flexsim.model.profiles_numba import torque as _torque
from flexsim.model.rk4_numba import rk4_stage, rk4_stage_lanes
from flexsim.model.single_link import SingleLinkModel, rhs_constants
from flexsim.model.tableau import RK4

#: batches smaller than this run the serial kernel (threads only where a batch amortises them)
PARALLEL_MIN_CASES = 64

_KINDS = KINDS
CHECK_MIN = 50              # divergence checks every max(record_every, 50) steps
#: cases integrated side by side by ``_block`` (SIMD over cases).  Measured on this host, one
#: thread, the seed link's 3 modes, against the one-case loop: 8 or 16 lanes 1.5-1.8x (LLVM
#: unrolls a loop of 16 fully and then vectorises little of it), 64 lanes 3.0x (the lane loops
#: stay loops and are vectorised, with run-time alias checks), 128 lanes 2.5x
LANES = 64


# ------------------------------------------------------------------------------ kernels ---

@njit(cache=True, error_model="numpy")
def _block(b0, N, Q, a, bv, gc, d0, den0, phiL, kind, A, T, tab_t, tab_f, x0, dt, n_steps, re,
           chk, ca, cc, cb1, cb2, isolate, keep, t_rec, iT,
           X, TAU, xf, done, bad, max_w, max_tau, th_T, w_T):
    """Integrate the ``LANES`` cases b0 <= b < b0 + LANES side by side (a shared link or, when
    Q.shape[0] > 1, each case its own: the constants copied per lane at the start):
    ``_run``'s operations in ``_run``'s order for every case, each array (coordinate, lane)
    so that the innermost loops run over the lanes with a compile-time trip count and LLVM
    turns them into SIMD instructions (the same IEEE operations per lane: the same bits as
    ``_run``, tested).  Returns False when a case diverged without ``isolate`` (it must stop
    there): the block's outputs are reset and the caller runs it again case by case
    (``_run``); True otherwise."""
    W = LANES
    n = N + 1
    ns = 2 * n + 1
    K = 3 * N + 2
    per = Q.shape[0] > 1            # per-case links: each lane its own constants
    qL = np.empty((K, N, W))
    alL = np.empty(W)
    dlL = np.empty(W)
    bvL = np.empty((N, W))
    gcL = np.empty((N, W))
    d0L = np.empty((N, W))
    phL = np.empty((N, W))
    for lane in range(W):
        bm = b0 + lane if per else 0
        alL[lane] = a[bm]
        dlL[lane] = den0[bm]
        for j in range(N):
            bvL[j, lane] = bv[bm, j]
            gcL[j, lane] = gc[bm, j]
            d0L[j, lane] = d0[bm, j]
            phL[j, lane] = phiL[bm, j]
            for k in range(K):
                qL[k, j, lane] = Q[bm, k, j]
    x = np.empty((ns, W))
    xs = np.empty((ns, W))
    acc = np.empty((ns, W))
    kb = np.empty((ns, W))
    U = np.empty((K, W))
    Ab = np.empty(W)
    Tb = np.empty(W)
    val = np.empty(W)
    tq = np.empty(W)
    uSu = np.empty(W)
    udSu = np.empty(W)
    th2 = np.empty(W)
    num = np.empty(W)
    wv = np.empty(W)
    for lane in range(W):
        b = b0 + lane
        bp = b if A.shape[0] > 1 else 0
        Ab[lane] = A[bp]
        Tb[lane] = T[bp]
        for i in range(ns):
            x[i, lane] = x0[b, i]
    t_val = np.nan
    half = 0.5 * dt
    for s in range(n_steps + 1):
        if s:
            t = (s - 1) * dt
            tm = t + half
            for i in range(ns):
                for lane in range(W):
                    xs[i, lane] = x[i, lane]
            for stg in range(4):
                if stg != 2:
                    ts = t if stg == 0 else (tm if stg == 1 else t + dt)
                    if ts != t_val:
                        if kind == KIND_TABLE:      # one table for the block
                            v = interp(ts, tab_t, tab_f, 0, tab_t.shape[0])
                            for lane in range(W):
                                val[lane] = v
                        else:
                            for lane in range(W):
                                val[lane] = _shape(kind, Tb[lane], ts)
                        t_val = ts
                    for lane in range(W):
                        tq[lane] = _torque(kind, Ab[lane], Tb[lane], val[lane], tm)
                for k in range(K):
                    for lane in range(W):
                        U[k, lane] = 0.0
                if per:                          # U = Q u, the stage's main cost
                    for j in range(N):
                        for k in range(K):
                            for lane in range(W):
                                U[k, lane] += qL[k, j, lane] * xs[1 + j, lane]
                else:                            # one link: Q's entries broadcast
                    for j in range(N):
                        for k in range(K):
                            qkj = Q[0, k, j]
                            for lane in range(W):
                                U[k, lane] += qkj * xs[1 + j, lane]
                for lane in range(W):
                    uSu[lane] = 0.0
                    udSu[lane] = 0.0
                for i in range(N):
                    for lane in range(W):
                        uSu[lane] += xs[1 + i, lane] * U[i, lane]
                        udSu[lane] += xs[n + 1 + i, lane] * U[i, lane]
                for lane in range(W):
                    th_d = xs[n, lane]
                    t2 = th_d * th_d
                    nm = tq[lane] * alL[lane]
                    if N:
                        nm += U[3 * N, lane]
                        nm -= t2 * U[3 * N + 1, lane]
                        nm -= 2.0 * (udSu[lane] * th_d)
                    nm /= uSu[lane] + dlL[lane]
                    th2[lane] = t2
                    num[lane] = nm
                    wv[lane] = th_d
                for i in range(n):
                    for lane in range(W):
                        kb[i, lane] = xs[n + i, lane]
                for lane in range(W):
                    kb[n, lane] = num[lane]
                for i in range(N):
                    for lane in range(W):
                        od = bvL[i, lane] * tq[lane]
                        od -= U[N + i, lane]
                        od += th2[lane] * U[2 * N + i, lane]
                        od -= gcL[i, lane] * num[lane]
                        kb[n + 1 + i, lane] = od
                        wv[lane] += d0L[i, lane] * xs[n + 1 + i, lane]
                for lane in range(W):
                    kb[2 * n, lane] = tq[lane] * wv[lane]
                rk4_stage_lanes(stg, x, xs, acc, kb, ca, cc, cb1, cb2)
            if s % chk == 0 or s == n_steps:
                for lane in range(W):
                    finite = True
                    for i in range(ns):
                        if not math.isfinite(x[i, lane]):
                            finite = False
                    if finite:
                        continue
                    if not isolate:              # this case stops here: the block is
                        for b in range(b0, b0 + W):  # reset for the one-case loop
                            done[b] = n_steps
                            bad[b] = False
                            max_w[b] = 0.0
                            max_tau[b] = 0.0
                            th_T[b] = np.nan
                            w_T[b] = np.nan
                        return False
                    b = b0 + lane                # sweep._integrate_isolating: zero, go on
                    if not bad[b]:
                        bad[b] = True
                        done[b] = s
                    for i in range(ns):
                        x[i, lane] = 0.0
        if s % re == 0:                          # the record, as _run.s
            r = s // re
            tr = t_rec[r]
            vr = interp(tr, tab_t, tab_f, 0, tab_t.shape[0]) if kind == KIND_TABLE else 0.0
            for lane in range(W):
                b = b0 + lane
                w = 0.0
                for i in range(N):
                    w += phL[i, lane] * x[1 + i, lane]
                aw = abs(w)
                if aw > max_w[b] or aw != aw:
                    max_w[b] = aw
                if kind != KIND_TABLE:
                    vr = _shape(kind, Tb[lane], tr)
                tau = _torque(kind, Ab[lane], Tb[lane], vr, tr + 0.5 * dt)
                at = abs(tau)
                if at > max_tau[b] or at != at:
                    max_tau[b] = at
                if iT[b] == r:
                    th_T[b] = x[0, lane]
                    w_T[b] = x[2 * n, lane]
                if keep:
                    for i in range(ns):
                        X[r, b, i] = x[i, lane]
                    TAU[r, b] = tau
    for lane in range(W):
        for i in range(ns):
            xf[b0 + lane, i] = x[i, lane]
    return True


@njit(inline="always")
def eqs_54_55(N, n, xs, U, tq, al, dl, bv, gc, d0, kb):
    """ẋ of the single link at the stage state xs under the torque tq into kb (Eqs. 54-55:
    ``single_link.rhs``'s operations in its order), from the products U = Q u, which the
    caller sums in its own order (this kernel as numpy's loop does; ``flexsim.drivers.
    loop_compiled`` as its BLAS does); al, dl, bv, gc, d0: ``rhs_constants``."""
    uSu = 0.0
    udSu = 0.0
    for i in range(N):
        uSu += xs[1 + i] * U[i]
        udSu += xs[n + 1 + i] * U[i]
    th_d = xs[n]
    th2 = th_d * th_d
    num = tq * al
    if N:
        num += U[3 * N]
        num -= th2 * U[3 * N + 1]
        udSu *= th_d
        num -= 2.0 * udSu
    uSu += dl
    num /= uSu
    for i in range(n):
        kb[i] = xs[n + i]
    kb[n] = num
    w = th_d
    for i in range(N):
        od = bv[i] * tq
        od -= U[N + i]
        od += th2 * U[2 * N + i]
        od -= gc[i] * num
        kb[n + 1 + i] = od
        w += d0[i] * xs[n + 1 + i]
    kb[2 * n] = tq * w


@njit(cache=True, error_model="numpy", nogil=True)
def _run(lo, hi, md, pr, x0, st, fl, outs):
    """The cases lo <= b < hi one by one, in order (``run_cases`` runs chunks of them on
    threads).  Packed (``integrate``): md = (N, Q, a, bv, gc, d0, den0, phiL) the link, pr =
    (kind, A, T, tab_t, tab_f) the torque profile, st = (dt, n_steps, re, chk, ca, cc, cb1,
    cb2) the steps, fl = (isolate, keep, t_rec, iT), outs = (X, TAU, xf, done, bad, max_w,
    max_tau, th_T, w_T).  One function body, the case loop inside: no calls with array
    arguments in the step loop (each would cost the reference counts of its arrays), and no
    per-case callee (numba links and re-optimises every callee into each caller: seconds of a
    cold compile)."""
    N, Q, a, bv, gc, d0, den0, phiL = md
    kind, A, T, tab_t, tab_f = pr
    dt, n_steps, re, chk, ca, cc, cb1, cb2 = st
    isolate, keep, t_rec, iT = fl
    X, TAU, xf, done, bad, max_w, max_tau, th_T, w_T = outs
    for b in range(lo, hi):
        n = N + 1
        ns = 2 * n + 1
        K = 3 * N + 2
        bm = b if Q.shape[0] > 1 else 0
        bp = b if A.shape[0] > 1 else 0
        q = Q[bm]
        al, dl = a[bm], den0[bm]
        bvl, gcl, d0l, phl = bv[bm], gc[bm], d0[bm], phiL[bm]
        Ab, Tb = A[bp], T[bp]
        x = x0[b].copy()
        xs = np.empty(ns)
        acc = np.empty(ns)
        kb = np.empty(ns)
        U = np.empty(K)
        t_val = np.nan                   # the stage time ``val`` holds the shape of the torque at
        val = 0.0
        half = 0.5 * dt
        for s in range(n_steps + 1):
            if s:
                t = (s - 1) * dt
                tm = t + half
                tq = 0.0
                for i in range(ns):
                    xs[i] = x[i]                     # stage 1 evaluates at x
                for stg in range(4):
                    if stg != 2:             # stages 2 and 3 share (t + dt/2, t_mid)
                        ts = t if stg == 0 else (tm if stg == 1 else t + dt)
                        if ts != t_val:
                            if kind == KIND_TABLE:
                                val = interp(ts, tab_t, tab_f, 0, tab_t.shape[0])
                            else:
                                val = _shape(kind, Tb, ts)
                            t_val = ts
                        tq = _torque(kind, Ab, Tb, val, tm)
                    # rhs (single_link.rhs, the same operations in the same order)
                    for k in range(K):
                        U[k] = 0.0
                    for j in range(N):
                        uj = xs[1 + j]
                        for k in range(K):
                            U[k] += q[k, j] * uj
                    eqs_54_55(N, n, xs, U, tq, al, dl, bvl, gcl, d0l, kb)
                    rk4_stage(stg, x, xs, acc, kb, ca, cc, cb1, cb2)   # rk4.rk_step's combinations
                check = s % chk == 0 or s == n_steps
                finite = True
                if check:
                    for i in range(ns):
                        if not math.isfinite(x[i]):
                            finite = False
                    if not finite and isolate:       # sweep._integrate_isolating: zero, go on
                        if not bad[b]:
                            bad[b] = True
                            done[b] = s
                        for i in range(ns):
                            x[i] = 0.0
            else:
                check = False
                finite = True
            if s % re == 0:                          # the record
                r = s // re
                w = 0.0
                for i in range(N):
                    w += phl[i] * x[1 + i]
                aw = abs(w)
                if aw > max_w[b] or aw != aw:        # np.maximum: NaN sticks
                    max_w[b] = aw
                tr = t_rec[r]
                if kind == KIND_TABLE:
                    vr = interp(tr, tab_t, tab_f, 0, tab_t.shape[0])
                else:
                    vr = _shape(kind, Tb, tr)
                tau = _torque(kind, Ab, Tb, vr, tr + 0.5 * dt)
                at = abs(tau)
                if at > max_tau[b] or at != at:
                    max_tau[b] = at
                if iT[b] == r:
                    th_T[b] = x[0]
                    w_T[b] = x[2 * n]
                if keep:
                    for i in range(ns):
                        X[r, b, i] = x[i]
                    TAU[r, b] = tau
            if check and not finite and not isolate:  # rk4.integrate: recorded, then stop
                bad[b] = True
                done[b] = s
                break
        for i in range(ns):
            xf[b, i] = x[i]


@njit(cache=True, error_model="numpy", nogil=True)
def _run_blocks(lo, hi, md, pr, x0, st, fl, outs, redo):
    """The whole blocks of ``LANES`` cases in lo <= b < hi (lo a multiple of ``LANES``) by
    ``_block`` (arguments packed as ``_run``'s); redo[k] = 1 where block k must be run again
    by ``_run`` (a case that stops).  It does not call ``_run``: linking that would make LLVM
    optimise the one-case loop again into this library (seconds of a cold compile), and a
    single run, which needs only ``_run``, loads nothing of this."""
    N, Q, a, bv, gc, d0, den0, phiL = md
    kind, A, T, tab_t, tab_f = pr
    dt, n_steps, re, chk, ca, cc, cb1, cb2 = st
    isolate, keep, t_rec, iT = fl
    X, TAU, xf, done, bad, max_w, max_tau, th_T, w_T = outs
    b = lo
    while b + LANES <= hi:
        if not _block(b, N, Q, a, bv, gc, d0, den0, phiL, kind, A, T, tab_t, tab_f, x0, dt,
                      n_steps, re, chk, ca, cc, cb1, cb2, isolate, keep, t_rec, iT,
                      X, TAU, xf, done, bad, max_w, max_tau, th_T, w_T):
            redo[b // LANES] = 1
        b += LANES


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


def _c(a, dtype=float) -> np.ndarray:
    """A writable C-contiguous copy: every call passes the same array types (readonly or
    non-contiguous arrays would be other signatures, compiled and cached again)."""
    return np.array(a, dtype=dtype, order="C")


def _case_first(a: np.ndarray) -> np.ndarray:
    """(…, B') batch-last constant -> (B', …) C-contiguous float64."""
    return _c(np.moveaxis(np.asarray(a, float), -1, 0))


def _profile_args(torque, B: int) -> tuple:
    empty = np.zeros(1)
    if isinstance(torque, Profile):
        A = _c(np.broadcast_to(np.asarray(torque.A, float), (B,)))
        T = _c(np.broadcast_to(np.asarray(torque.T, float), (B,)))
        return _KINDS[torque.kind], A, T, empty, empty
    if isinstance(torque, TableProfile):
        return KIND_TABLE, empty, np.ones(1), _c(torque.time), _c(torque.torque)
    if isinstance(torque, NoInput):
        return KIND_NONE, empty, np.ones(1), empty, empty
    raise TypeError(f"the compiled kernel does not evaluate {type(torque).__name__}")


def use_parallel(B: int) -> bool:
    """Threads for a batch of B cases (``flexsim.model.kernel_policy.use_parallel``)."""
    return _use_parallel(B, PARALLEL_MIN_CASES)


def integrate(model: SingleLinkModel, torque, x0: np.ndarray, dt: float, n_steps: int,
              record_every: int = 1, *, isolate: bool = False, keep: bool = True,
              t_rec: np.ndarray | None = None, i_T: np.ndarray | None = None,
              parallel: bool | None = None) -> KernelResult:
    """RK4 of Eqs. 54-55 for x0 (B, 2N+3) in one compiled call (see the module doc).

    ``t_rec`` (n_rec,) the record times the torque is reported at (default ``dt·re·r``);
    ``i_T`` (B,) the record index at which θ and W are kept per case (−1: none);
    ``parallel``: None chooses by ``use_parallel``.
    """
    x0 = _c(x0)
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
    phiL = _c(model.phi_tip)                                  # (B', N)
    a = _c(np.broadcast_to(np.asarray(a, float), (Bm,)))
    den0 = _c(np.broadcast_to(np.asarray(den0, float), (Bm,)))
    for arr in (bv, gc, d0, phiL):
        if arr.shape[0] != Bm:
            raise ValueError("model arrays disagree in their leading size")
    if Bm not in (1, B):
        raise ValueError(f"model for {Bm} cases, state for {B}")
    kind, A, T, tab_t, tab_f = _profile_args(torque, B)
    if t_rec is None:
        t_rec = dt * re * np.arange(n_rec)
    t_rec = _c(t_rec)
    iT = np.full(B, -1, np.int64) if i_T is None else _c(i_T, np.int64)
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
    b_, c_ = RK4.b, RK4.c                          # the classical tableau, as _run assumes
    assert c_ == (0.0, 0.5, 0.5, 1.0) and b_[0] == b_[3] and b_[1] == b_[2]
    assert RK4.a[2] == (0.0, RK4.a[1][0]) and RK4.a[3][:2] == (0.0, 0.0)
    ca, cc = dt * RK4.a[1][0], dt * RK4.a[3][2]    # the numpy path's (dt * a_ij) factors
    cb1, cb2 = dt * b_[0], dt * b_[1]              # and (dt * b_i)
    if parallel is None:
        parallel = use_parallel(B)
    args = ((N, Q, a, bv, gc, d0, den0, phiL), (kind, A, T, tab_t, tab_f), x0,
            (float(dt), n_steps, re, max(re, CHECK_MIN), ca, cc, cb1, cb2),
            (bool(isolate), bool(keep), t_rec, iT),
            (X, TAU, xf, done, bad, max_w, max_tau, th_T, w_T))
    n_block = B // LANES                       # whole blocks of cases
    if n_block:
        redo = np.zeros(n_block, np.int8)
        run_cases(_run_blocks, n_block * LANES, bool(parallel), *args, redo, align=LANES)
        for k in np.flatnonzero(redo).tolist():       # a case stopped: one by one
            _run(k * LANES, (k + 1) * LANES, *args)
    if n_block * LANES < B:                           # the tail
        run_cases(_run, B - n_block * LANES, bool(parallel and not n_block), *args,
                  offset=n_block * LANES)
    return KernelResult(X if keep else None, TAU if keep else None, xf, done, bad, max_w,
                        max_tau, th_T, w_T)


def warm_up() -> None:
    """Load the kernel (from the disk cache, else compile it): one step of a rigid link,
    with the argument types of every real call."""
    z2, z3 = np.zeros((1, 0)), np.zeros((1, 0, 0))
    model = SingleLinkModel(
        n_modes=0, length=np.ones(1), I1=np.ones(1), m=z3, k=z3, h=z3, f=z2, dphi0=z2,
        phi_tip=z2, G_tip=z3, S=z3, m_inv=z3, g=z2, c=np.zeros(1), stiffening=True,
        softening=True)
    integrate(model, NoInput(), np.zeros((1, 3)), 1e-3, 1, 1, parallel=False)


def compiled_records(model: SingleLinkModel, torque, x0: np.ndarray, dt: float, n_steps: int,
                     record_every: int = 1, compiled: bool | None = None):
    """The whole RK4 integration of a batch x0 (B, 2N+3) compiled
    (``flexsim.model.single_link_numba.integrate``): (t (R,), X (R, B, 2N+3), torque (R, B),
    n_done) with the records and the divergence cut of ``flexsim.rk4.integrate``; None where it
    does not apply — ``compiled`` None: a torque the kernel does not evaluate; False: never
    (the numpy path, the tests' reference); True: always (a torque it does not evaluate raises
    TypeError).  Then step ``rhs`` with ``flexsim.rk4.integrate`` (the same records to ~1e-15
    relative, tested)."""
    if compiled and not supports(torque):
        raise TypeError(f"the compiled kernel does not evaluate {type(torque).__name__}")
    if compiled is False or not supports(torque) or not x0.shape[0]:
        return None
    kernel = sys.modules[__name__]
    n_rec = n_steps // record_every + 1
    t = 0.0 + dt * record_every * np.arange(n_rec)     # rk4.integrate's record times
    res = kernel.integrate(model, torque, x0, dt, n_steps, record_every, isolate=False,
                           keep=True, t_rec=t)
    n_done = int(res.done.min())
    r = n_done // record_every + 1 if n_done < n_steps else n_rec
    return t[:r], res.X[:r], res.tau[:r], n_done
