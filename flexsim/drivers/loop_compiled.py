r"""The sampled closed loop of a sweep compiled (issue 26, item 6): the paper's single link.

``flexsim.drivers.closed_loop_chain.run_chain_closed_loop`` steps a batch of closed loops in
numpy: per sample it reads the sensors, estimates, evaluates the control model and the law,
queues the torque behind its delay, and ``flexsim.rk4.run_steps`` integrates the plant and its
rigid comparison arm under the held torque with one Python call per RK4 stage.  A gain sweep
(hundreds to thousands of closed loops) spends its time there.  ``run_compiled_loop`` does the
same for the closed-form single link (``SingleLinkPlant``, Eqs. 54-55) in one numba call
(``_cases``): each case is one scalar loop over the steps with the sample's work inside it —

1. sensing: the encoder q = θ + φ'_a(0) u_a, q̇ (Eq. 27) and the distributed readings
   y = C u, ẏ = C u̇ (``SingleLinkPlant.readings``), the sensor noise (drawn beforehand by the
   driver's generator in the driver's order: the same numbers) and the encoder resolution;
2. estimation: û = B_M⁺ y, û̇ (Eqs. 62-63) and the frame angle θ̂ = q − φ'(0)·û (Eq. 58,
   ``feedback: frame``) or θ̂ = q (``joint``);
3. the control model on the estimate, in closed form on the link's own integrals
   (``flexsim.controllers.models``): ``rigid`` M' = I_1, G' = 0; ``reduced`` (``modal``,
   Eq. 28: θ̈ = β T − γ from Eqs. 54-55 on N_c modes at T = 0 and 1, M' = 1/β, G' = γ/β);
   ``top-row`` (Eq. 29: M' = I_1 + ûSû, G' = 2θ̇ û̇·Sû + f·ü̂, ü̂ the difference of û̇ over the
   last sample);
4. with ``predict`` the advance of Eq. 25 over the d queued torques (the modal estimate at
   constant rate), then the law against the reference: ``pointwise-optimal`` (Eq. 26, its gains
   per case: a gain sweep's batch) or ``computed-torque`` (Eq. 24, r̈ at mid-sample);
5. the delay queue of d samples and the zero-order hold; between samples the RK4 steps of the
   plant and of the rigid link I_1 θ̈ = T under the held torque.

Every operation is the numpy driver's, in its order, and the sums that numpy hands to BLAS or
to ``einsum`` (the products Q u of ``single_link.rhs``, the encoder's φ'(0)·u, the sensors' C u,
B_M⁺ y, the slopes' φ'(0)·û, the control model's S û and k û) are summed in the orders this
machine's numpy sums them (measured: ``GEMM``, ``GEMV``, ``VECMAT``, ``EINSUM``; OpenBLAS's
fused multiply-adds included, with ``llvm.fma``, and its kernel for the last B mod 4 cases of
a batch): a batch gives the numpy driver's records bit for bit (tested over every law, model,
feedback, delay and sensor set below, plants of 1 to 5 modes and batches of 2 to 6), where
``sums_match_numpy`` holds.  Past the measured sizes (a plant of 6 or more modes, 4 or more
control modes), or on a numpy whose BLAS sums otherwise, a case differs from the numpy driver
by round-off, as the numpy driver's own case in a batch differs from the case alone: 4.7e-12 of
the state and 9.8e-12 of the torque on the Fig. 11 loop, which feeds round-off back at the
velocity gain C1 ≈ 1/h (measured; tests/test_loop_compiled.py asserts 1e-11 there).  Each case
runs on its own (``_cases`` walks them in order), so the batch stops where the numpy driver
stops it — at the first sample where every case has ended (its plant state not finite: zeroed
from there, as ``_end_diverged`` does) or where some case's 1×1 control model is singular
(numpy's ``LinAlgError``) — and the records are cut there (``_assemble``).

What it covers (``applies``, the one routing predicate): the single-link closed form with its
rigid comparison link, no point torquers, the laws ``pointwise-optimal`` and
``computed-torque``, the control models ``rigid``, ``modal``/``reduced`` and ``top-row``, both
feedbacks, any delay with or without prediction, any sensors (encoder noise and resolution,
distributed sensors' noise), any reference (evaluated beforehand at the samples' times).  Every
other loop runs the numpy driver: the chains (modal and nonlinear — the sweep estimates' model
variant on the defaults is a nonlinear one-link chain), the exact engine, the laws ``pd`` and
``lqg``, a Python law, the damping layer.

Only sweeps use it (``flexsim.sweep.kernel._run_group``, batches of at least ``MIN_CASES``:
``compiled`` routes): ``flexsim run`` — and a sweep's batch of one, which is that run — keeps
the numpy driver whose answers the entry-point tests pin, and loads nothing of this module.
The kernel compiles on its first use on a machine (numba's disk cache, ``cache=True``; it
says so on stderr, ``_note_compile``) and loads from the cache afterwards.
"""

from __future__ import annotations

import math
import sys
import time

import llvmlite.ir as ir
import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from flexsim.controllers.models import ModalControlModel, RigidControlModel
from flexsim.drivers.closed_loop_chain import (
    ChainClosedLoop,
    ChainClosedLoopTrajectory,
    ChainEstimate,
    run_chain_closed_loop,
)
from flexsim.drivers.trajectory import Trajectory
from flexsim.model.kernel_policy import not_cached
from flexsim.model.plant import SingleLinkPlant
from flexsim.model.rk4_numba import rk4_stage
from flexsim.model.single_link import rhs_constants
from flexsim.model.single_link_numba import eqs_54_55
from flexsim.model.tableau import RK4

#: the control models the kernel evaluates (``ChainClosedLoop.kind``), by code
MODELS = {"rigid": 0, "reduced": 1, "top-row": 2}
#: the laws it evaluates (``controller.law``), by code
LAWS = {"pointwise-optimal": 0, "computed-torque": 1}


def applies(cl: ChainClosedLoop) -> bool:
    """Whether ``run_compiled_loop`` runs this closed loop (module docstring, "What it
    covers"); else the numpy driver ``run_chain_closed_loop``."""
    return (isinstance(cl.plant, SingleLinkPlant) and isinstance(cl.rigid_plant, SingleLinkPlant)
            and cl.exact_system is None and cl.act is None and cl.rigid_act is None
            and cl.kind in MODELS and cl.law in LAWS and cl.user_law is None
            and cl.lqg is None and cl.damping is None and cl.pd is None
            and len(cl.links) == 1 and cl.p == 1 and cl.n_inputs == 1
            and isinstance(cl.control, (RigidControlModel, ModalControlModel))
            and (cl.kind == "rigid") == isinstance(cl.control, RigidControlModel)
            and (cl.kind == "top-row") == bool(getattr(cl.control, "top_row", False))
            and rhs_constants(cl.plant.model)[0].shape[-1] == 1
            and (cl.po_gains is not None if cl.law == "pointwise-optimal"
                 else cl.ct_gains is not None))


#: batches of fewer cases run the numpy driver: a batch of one is what ``flexsim run`` runs,
#: and there the sweep gives the run's bits (the entry points' contract for the kinds a sweep
#: runs case by case, tests/test_entry_points.py); a batch of several differs from its cases
#: run alone by round-off on either path (BLAS's kernels depend on the batch's size)
MIN_CASES = 2
#: case-steps of closed loops this process ran on the numpy driver after which it loads the
#: kernel from numba's disk cache (~0.7 s in a process that has used no numba kernel yet,
#: measured at load 2.7: numba's own start and the load; the numpy driver costs ~3 µs per
#: case-step of the Fig. 11 loop, the kernel ~0.7 µs): a small sweep does not wait for it, a
#: batch of 100 cases of 1,000 steps takes it at once
LOAD_PAYS = 100_000
#: and after which it compiles the kernel where the disk cache lacks it (its first use on a
#: machine, ~10 s at load 2.7, measured; paid once: later sweeps load it): about the numpy
#: driver's cost of 500 cases of 1,000 steps, so that tests and small studies never compile
#: it and a real gain sweep compiles it in its first process
COMPILE_PAYS = 500_000
#: case-steps this process ran on the numpy driver while the kernel was not loaded
_rented = [0]


def compiled(cl: ChainClosedLoop, B: int, n_steps: int = 0) -> bool:
    """The routing predicate of a sweep's closed-loop batch of B cases of ``n_steps`` steps:
    the compiled loop where it ``applies``, B >= ``MIN_CASES`` and the kernel is loaded or
    worth loading (this process's closed-loop work, this batch's included, past ``LOAD_PAYS``
    case-steps, or ``COMPILE_PAYS`` where it must compile first); else the numpy driver.
    Either path gives the same records (bit for bit where ``sums_match_numpy``)."""
    if B < MIN_CASES or not applies(cl):
        return False
    if _loaded():
        return True
    _rented[0] += B * max(int(n_steps), 0)
    return _rented[0] >= (COMPILE_PAYS if not_cached(_cases) else LOAD_PAYS)


def _loaded() -> bool:
    """Whether this process has the kernel loaded (or compiled) already."""
    return bool(_cases.signatures)


def run_loop_batch(cl: ChainClosedLoop, x0: np.ndarray, n_steps: int,
                   record_every: int = 1) -> ChainClosedLoopTrajectory:
    """A sweep's batch of closed loops x0 (B, n_state): compiled where ``compiled``, else the
    numpy driver (the same records)."""
    if compiled(cl, np.shape(x0)[0], n_steps):
        return run_compiled_loop(cl, x0, n_steps, record_every)
    return run_chain_closed_loop(cl, x0, n_steps, record_every)


# ------------------------------------------------------------------------------- kernel ---

#: how numpy sums a product on this build (OpenBLAS and numpy's einsum, measured: ``_dot``):
#: ``GEMM`` fused multiply-adds from the first term (a matrix times a matrix of two or more
#: rows and columns); ``GEMV`` the second term, then fused multiply-adds of the first and the
#: rest (a C-contiguous matrix times a vector: bits for up to 3 terms); ``VECMAT`` a vector
#: times a matrix (or a one-row, one-column product): the even and odd terms of each whole
#: four in two fused chains, added, then the rest term by term (bits for up to 5 terms;
#: OpenBLAS sums the last B mod 4 cases of a batch, and batches of fewer than four, otherwise:
#: ``_dot``'s ``edge``, numpy's batch-versus-alone round-off); ``EINSUM``
#: ``einsum("bi,bi->b")``: four lanes j mod 4 summed, then (0 + 2) + (1 + 3) (bits for up to 4
#: terms).  Past those counts the sums differ from numpy's by round-off.
GEMM, GEMV, VECMAT, EINSUM = 1, 2, 3, 4


@intrinsic
def _fma(typingctx, a, b, c):
    """a b + c rounded once (``llvm.fma.f64``: the FMA instruction of BLAS's kernels)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.DoubleType(), [ir.DoubleType()] * 3),
            "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


@njit(inline="always")
def _gemm(a, x, off):
    """Σ_j a_j x_{off+j} as ``GEMM``: fused multiply-adds from the first term."""
    s = 0.0
    for j in range(a.shape[0]):
        s = _fma(a[j], x[off + j], s)
    return s


@njit(inline="always")
def _gemv(a, x, off):
    """As ``GEMV``: the second term, then fused multiply-adds of the first and the rest."""
    n = a.shape[0]
    if n == 0:
        return 0.0
    if n == 1:
        return a[0] * x[off]
    s = a[1] * x[off + 1]
    s = _fma(a[0], x[off], s)
    for j in range(2, n):
        s = _fma(a[j], x[off + j], s)
    return s


@njit(inline="always")
def _vecmat(a, x, off, edge):
    """As ``VECMAT``; ``edge``: 0 a case in the batch's whole fours, 1 one of the last B mod 4
    cases (term by term), 2 a batch of fewer than four (each four as (0 + 1) + (2 + 3))."""
    n = a.shape[0]
    s = 0.0
    nb = 0 if edge == 1 else (n // 4) * 4
    if nb and edge == 0:
        e = 0.0
        o = 0.0
        for j in range(0, nb, 2):
            e = _fma(a[j], x[off + j], e)
            o = _fma(a[j + 1], x[off + j + 1], o)
        s = e + o
    elif nb:
        for j in range(0, nb, 4):
            s += ((a[j] * x[off + j] + a[j + 1] * x[off + j + 1])
                  + (a[j + 2] * x[off + j + 2] + a[j + 3] * x[off + j + 3]))
    for j in range(nb, n):
        s += a[j] * x[off + j]
    return s


@njit(inline="always")
def _einsum(a, x, off):
    """As ``EINSUM``: four lanes j mod 4, then (0 + 2) + (1 + 3)."""
    l0 = 0.0
    l1 = 0.0
    l2 = 0.0
    l3 = 0.0
    for j in range(a.shape[0]):
        p = a[j] * x[off + j]
        r = j % 4
        if r == 0:
            l0 += p
        elif r == 1:
            l1 += p
        elif r == 2:
            l2 += p
        else:
            l3 += p
    return (l0 + l2) + (l1 + l3)


@njit(inline="always")
def _dot(mode, a, x, off, edge=0):
    """Σ_j a_j x_{off+j} summed as numpy sums a product of the kind ``mode`` (``GEMM``,
    ``GEMV``, ``VECMAT``, ``EINSUM``): then the loop gives numpy's bits where its kernels are
    the measured ones."""
    if mode == GEMM:
        return _gemm(a, x, off)
    if mode == GEMV:
        return _gemv(a, x, off)
    if mode == EINSUM:
        return _einsum(a, x, off)
    return _vecmat(a, x, off, edge)


@njit(cache=True, error_model="numpy", nogil=True)
def _cases(lo, hi, plant, rigid, sense, noise, est, ctl, law, steps, refs, x0, out):
    """The cases lo <= b < hi, one after another (module docstring; the arguments are packed
    by ``_pack``).  Writes each case's records into ``out`` and its ending samples into
    ``ended`` (first sample its plant state was not finite, −1: never) and ``singular``
    (first sample its control model was singular: it stops there, −1: never)."""
    N, Q, a, bv, gc, d0, den0 = plant
    a_r, den0_r = rigid
    C, c_mode, noisy, enc_n, enc_rn, enc_res, s_n, s_rn = sense
    NQ, NQD, NY, NYD = noise
    Nc, E, e_mode, slope_B, frame = est
    kind, I1c, Sc, kc, d0c, gcc, cc, fc = ctl
    lw, C1, C2, C3, C4 = law
    dt, n_steps, re, sps, h, hh, delay, predict, ca, ccf, cb1, cb2 = steps
    X, XR, TAU, TAUC, EY, EYD, RQ, RQD, RS, RSD, ended, singular = out
    n = N + 1
    ns = 2 * n + 1
    K = 3 * N + 2
    S = C.shape[0]
    ne = 1 + Nc
    nc = 1 if kind == 0 else 1 + Nc
    B = x0.shape[0]
    for b in range(lo, hi):
        edge = 2 if B < 4 else (1 if b >= B - B % 4 else 0)
        x = x0[b].copy()
        xr = np.zeros(3)
        xr[0] = x[0]                  # rigid_start: the plant's frame angle and rate, W = 0
        xr[1] = x[n]
        xs = np.empty(ns)
        acc = np.empty(ns)
        kb = np.empty(ns)
        U = np.empty(K)
        xrs = np.empty(3)
        accr = np.empty(3)
        kbr = np.empty(3)
        y = np.empty(S)
        yd = np.empty(S)
        ey = np.zeros(ne)
        eyd = np.zeros(ne)
        yc = np.zeros(ne)
        ycd = np.zeros(ne)
        ud_prev = np.zeros(Nc)
        vdd = np.zeros(Nc)
        Su = np.empty(Nc)
        pend = np.zeros(max(delay, 1))
        T = 0.0
        T_c = 0.0
        q = 0.0
        qd = 0.0
        ended[b] = -1
        singular[b] = -1
        m = 0                         # the sample's index
        for k in range(n_steps + 1):
            if k % sps == 0:
                # --- the sample (closed_loop_chain._run.sample) ---
                finite = True
                for i in range(ns):
                    if not math.isfinite(x[i]):
                        finite = False
                if not finite:        # _end_diverged: ended here, zeroed, the others go on
                    if ended[b] < 0:
                        ended[b] = k
                    for i in range(ns):
                        x[i] = 0.0
                # measure (SingleLinkPlant.readings; noise; resolution)
                d0r = d0[0]
                q = x[0] + _vecmat(d0r, x, 1, edge)
                qd = x[n] + _vecmat(d0r, x, n + 1, edge)
                for j in range(S):
                    if c_mode == GEMM:
                        y[j] = _gemm(C[j], x, 1)
                        yd[j] = _gemm(C[j], x, n + 1)
                    else:
                        y[j] = _vecmat(C[j], x, 1, edge)
                        yd[j] = _vecmat(C[j], x, n + 1, edge)
                if noisy:
                    q = q + enc_n * NQ[m, b]
                    qd = qd + enc_rn * NQD[m, b]
                    for j in range(S):
                        y[j] = y[j] + s_n[j] * NY[m, b, j]
                        yd[j] = yd[j] + s_rn[j] * NYD[m, b, j]
                if enc_res > 0.0:
                    q = enc_res * np.rint(q / enc_res)
                # estimate (û = B_M⁺ y, Eqs. 62-63; θ̂ by Eq. 27 inverted)
                for i in range(Nc):
                    if e_mode == GEMM:
                        ey[1 + i] = _gemm(E[i], y, 0)
                        eyd[1 + i] = _gemm(E[i], yd, 0)
                    else:
                        ey[1 + i] = _vecmat(E[i], y, 0, edge)
                        eyd[1 + i] = _vecmat(E[i], yd, 0, edge)
                th = 0.0 + q
                thd = 0.0 + qd
                if frame:
                    th = th - _gemv(slope_B, ey, 1)
                    thd = thd - _gemv(slope_B, eyd, 1)
                ey[0] = th
                eyd[0] = thd
                if kind == 2:         # top-row: ü̂ over the last sample (0 at the first)
                    for i in range(Nc):
                        vdd[i] = 0.0 if m == 0 else (eyd[1 + i] - ud_prev[i]) / h
                        ud_prev[i] = eyd[1 + i]
                # control_torque: the model, the prediction (Eq. 25), the law
                for i in range(nc):
                    yc[i] = ey[i]
                    ycd[i] = eyd[i]
                sing = False
                Mm = 1.0
                Gm = 0.0
                for j in range(delay + 1 if predict else 1):
                    if j:             # Eq. 25 under the j-th queued torque, then the model
                        if Mm == 0.0:
                            sing = True
                        F = (pend[j - 1] - Gm) / Mm
                        th_p = yc[0] + h * ycd[0] + hh * F
                        yc[0] = th_p
                        ycd[0] = ycd[0] + h * F
                        for i in range(1, nc):
                            yc[i] += h * ycd[i]
                    Mm, Gm = _model(kind, nc - 1, I1c, Sc, kc, d0c, gcc, cc, fc, yc, ycd, vdd,
                                    Su)
                r_, rd_, rdd_ = refs[m, 0], refs[m, 1], refs[m, 2]
                if lw == 0:           # Eq. 26 against the reference at t_eval + h
                    if Mm == 0.0:
                        sing = True
                    dd = Gm / Mm
                    accl = (C1[b] * (rd_ - ycd[0]) + C2[b] * (r_ - yc[0]) + C3[b] * ycd[0]
                            + C4[b] * dd)
                    T_c = Mm * accl
                else:                 # Eq. 24, r̈ at mid-sample
                    T_c = Mm * (rdd_ + C1[b] * (rd_ - ycd[0]) + C2[b] * (r_ - yc[0])) + Gm
                if sing:              # numpy's LinAlgError: the batch stops at this sample
                    singular[b] = k
                    break
                if delay:
                    T = pend[0]
                    for j in range(delay - 1):
                        pend[j] = pend[j + 1]
                    pend[delay - 1] = T_c
                else:
                    T = T_c
                m += 1
            if k % re == 0:           # the record (closed_loop_chain._run.record)
                r = k // re
                for i in range(ns):
                    X[r, b, i] = x[i]
                for i in range(3):
                    XR[r, b, i] = xr[i]
                TAU[r, b] = T
                TAUC[r, b] = T_c
                for i in range(ne):
                    EY[r, b, i] = ey[i]
                    EYD[r, b, i] = eyd[i]
                RQ[r, b] = q
                RQD[r, b] = qd
                for j in range(S):
                    RS[r, b, j] = y[j]
                    RSD[r, b, j] = yd[j]
            if k == n_steps:
                break
            # one RK4 step of the plant (single_link.rhs) and the rigid link (_rigid_rhs)
            for i in range(ns):
                xs[i] = x[i]
            for i in range(3):
                xrs[i] = xr[i]
            for stg in range(4):
                for kk in range(K):          # np.matmul(Q, u): BLAS's FMAs in its order
                    U[kk] = _gemm(Q[kk], xs, 1)
                eqs_54_55(N, n, xs, U, T, a, den0, bv, gc, d0[0], kb)
                kbr[0] = xrs[1]
                kbr[1] = T * a_r / den0_r
                kbr[2] = T * xrs[1]
                rk4_stage(stg, x, xs, acc, kb, ca, ccf, cb1, cb2)
                rk4_stage(stg, xr, xrs, accr, kbr, ca, ccf, cb1, cb2)


@njit(inline="always")
def _model(kind, Nc, I1, Sm, km, d0, g, c, f, y, yd, vdd, Su):
    """M', G' of the control model ``kind`` at the estimate y = [θ, û], ẏ
    (``flexsim.controllers.models``; module docstring, step 3)."""
    if kind == 0:
        return I1, 0.0
    th_d = yd[0]
    for i in range(Nc):
        Su[i] = _gemm(Sm[i], y, 1)
    uSu = 0.0
    udSu = 0.0
    for i in range(Nc):
        uSu += y[1 + i] * Su[i]
        udSu += yd[1 + i] * Su[i]
    if kind == 2:             # Eq. 29: M' = I_1 + ûSû, G' = 2θ̇ û̇·Sû + f·ü̂ (einsum's sums)
        uSu = _einsum(Su, y, 1)
        udSu = _einsum(Su, yd, 1)
        return I1 + uSu, 2.0 * th_d * udSu + _gemv(f, vdd, 0)
    # Eq. 28 in closed form: θ̈ at T = 0 and T = 1 (single_link._accelerations_T)
    a0 = _theta_dd(0.0, Nc, I1, km, d0, g, c, y, th_d, uSu, udSu, Su)
    a1 = _theta_dd(1.0, Nc, I1, km, d0, g, c, y, th_d, uSu, udSu, Su)
    beta = a1 - a0
    return 1.0 / beta, -a0 / beta


@njit(inline="always")
def _theta_dd(T, Nc, I1, km, d0, g, c, y, th_d, uSu, udSu, Su):
    """θ̈ of Eqs. 54-55 on the N_c modes under the torque T (``single_link._accelerations_T``:
    its operations in its order)."""
    Ft = T - 2.0 * th_d * udSu
    gs = 0.0
    for i in range(Nc):
        ku = _gemm(km[i], y, 1)
        gs += g[i] * (T * d0[i] - ku + th_d * th_d * Su[i])
    return (Ft - gs) / ((I1 + uSu) - c)


@njit(cache=True, error_model="numpy")
def _products(mode, A, X, edge):
    """Row i of A (K, n) against column b of X (n, B) by ``_dot`` (``sums_match_numpy``)."""
    K, B = A.shape[0], X.shape[1]
    out = np.empty((K, B))
    col = np.empty(X.shape[0])
    for b in range(B):
        for j in range(X.shape[0]):
            col[j] = X[j, b]
        e = 2 if B < 4 else (1 if b >= B - B % 4 else 0) if edge else 0
        for i in range(K):
            out[i, b] = _dot(mode, A[i], col, 0, e)
    return out


def sums_match_numpy(seed: int = 0) -> bool:
    """Whether ``_dot`` sums as this machine's numpy does (its BLAS's kernels are the measured
    ones: then the compiled loop gives the numpy driver's bits, tested): the products of the
    kinds and sizes the loop evaluates, on random numbers, batches of 2 to 9."""
    rng = np.random.default_rng(seed)
    for B in (2, 3, 5, 9):
        for n in (1, 2, 3, 4, 5):
            A, X = rng.standard_normal((3, n)), rng.standard_normal((n, B))
            if not np.array_equal(A @ X, _products(GEMM, A, X, False)):
                return False
            if not np.array_equal(A[0] @ X, _products(VECMAT, A[:1], X, True)[0]):
                return False
            if n <= 3 and not np.array_equal(np.ascontiguousarray(X.T) @ A[0],
                                              _products(GEMV, A[:1], X, False)[0]):
                return False
            if n <= 4 and not np.array_equal(
                    np.einsum("bi,bi->b", np.ascontiguousarray(X.T), np.tile(A[0], (B, 1))),
                    _products(EINSUM, A[:1], X, False)[0]):
                return False
    return True


# ------------------------------------------------------------------------------- driver ---

def _c(a, dtype=float) -> np.ndarray:
    """A writable C-contiguous copy (one signature for every call: ``kernel_policy.c_array``)."""
    return np.array(a, dtype=dtype, order="C")


def _gain(v: np.ndarray, B: int) -> np.ndarray:
    """A gain C·I (1, 1) shared or (B, 1, 1) per case as its value per case (B,)."""
    v = np.asarray(v, float)
    return _c(np.broadcast_to(v.reshape(-1), (B,)) if v.size == 1 else v.reshape(B))


def _times(cl: ChainClosedLoop, n_samp: int) -> tuple[np.ndarray, np.ndarray]:
    """The times at which the law reads its reference, per sample (``control_torque``:
    t_eval = t_k + h per queued torque with ``predict``; Eq. 26 at t_eval + h, Eq. 24 at
    t_eval and r̈ at t_eval + h/2), by the driver's float operations."""
    tk = np.array([0.0 + k * cl.dt for k in range(0, n_samp * cl.steps_per_sample,
                                                  cl.steps_per_sample)])
    te = tk.copy()
    if cl.predict:
        for _ in range(cl.delay):
            te = te + cl.h
    if cl.law == "pointwise-optimal":
        return te + cl.h, te + cl.h
    return te, te + 0.5 * cl.h


def _references(cl: ChainClosedLoop, n_samp: int) -> np.ndarray:
    """(n_samp, 3): r, ṙ at the law's time and r̈ at its mid-sample time (``_times``)."""
    ta, tb = _times(cl, n_samp)
    fn = cl.references[0]
    r, rd, _ = (np.broadcast_to(v, (ta.size, 1))[:, 0] for v in fn(ta[:, None]))
    rdd = np.broadcast_to(fn(tb[:, None])[2], (tb.size, 1))[:, 0]
    return _c(np.stack([r, rd, rdd], axis=1))


def _noise(cl: ChainClosedLoop, B: int, n_samp: int, S: int) -> tuple:
    """The sensor noise the driver draws, per sample q, q̇ (B, p), y, ẏ (B, S) in that order
    from one generator seeded ``controller.noise_seed`` (``closed_loop_chain.measure``):
    (n_samp, B), (n_samp, B), (n_samp, B, S), (n_samp, B, S); empty where noise-free."""
    if not cl.noisy:
        z2, z3 = np.zeros((1, 1)), np.zeros((1, 1, 1))
        return z2, z2.copy(), z3, z3.copy()
    rng = np.random.default_rng(cl.seed)
    NQ, NQD = np.empty((n_samp, B)), np.empty((n_samp, B))
    NY, NYD = np.empty((n_samp, B, S)), np.empty((n_samp, B, S))
    for m in range(n_samp):
        NQ[m] = rng.standard_normal((B, 1))[:, 0]
        NQD[m] = rng.standard_normal((B, 1))[:, 0]
        NY[m] = rng.standard_normal((B, S))
        NYD[m] = rng.standard_normal((B, S))
    return NQ, NQD, NY, NYD


def _pack(cl: ChainClosedLoop, x0: np.ndarray, n_steps: int, re: int) -> tuple:
    """The kernel's arguments (``_cases``) and its outputs, preallocated."""
    model = cl.plant.model
    B = x0.shape[0]
    N = model.n_modes
    Qb, a, bvec, gcol, d0c, den0 = rhs_constants(model)
    _, a_r, _, _, _, den0_r = rhs_constants(cl.rigid_plant.model)
    plant = (N, _c(Qb[:, :, 0]), float(a[0]), _c(bvec[:, 0]), _c(gcol[:, 0]),
             _c(model.dphi0[:1]), float(den0[0]))
    rigid = (float(a_r[0]), float(den0_r[0]))
    ls = cl.links[0]
    C = _c(cl.sensors.C[0] if cl.sensors.C else np.zeros((0, N)))
    S = C.shape[0]
    sps = cl.steps_per_sample
    n_samp = n_steps // sps + 1
    sense = (C, VECMAT if S == 1 else GEMM, bool(cl.noisy), float(cl.enc_noise[0]),
             float(cl.enc_rate_noise[0]), float(cl.enc_resolution[0]),
             _c(np.broadcast_to(ls.noise, (S,))), _c(np.broadcast_to(ls.rate_noise, (S,))))
    Nc = ls.n_c
    E = _c(ls.extractor.E if ls.extractor is not None else np.zeros((Nc, S)))
    est = (Nc, E, VECMAT if Nc == 1 else GEMM, _c(ls.slope_B), cl.feedback == "frame")
    kind = MODELS[cl.kind]
    if kind == 0:
        I1 = float(cl.control.I1)
        z1, z2 = np.zeros(1), np.zeros((1, 1))
        ctl = (kind, I1, z2, z2.copy(), z1, z1.copy(), 0.0, z1.copy())
    else:
        cm = cl.control.model
        ctl = (kind, float(cm.I1[0]), _c(cm.S[0]), _c(cm.k[0]), _c(cm.dphi0[0]), _c(cm.g[0]),
               float(cm.c[0]), _c(cm.f[0]))
    if cl.law == "pointwise-optimal":
        g = cl.po_gains
        law = (0, _gain(g.C1, B), _gain(g.C2, B), _gain(g.C3, B), _gain(g.C4, B))
    else:
        C1, C2 = cl.ct_gains
        law = (1, _gain(C1, B), _gain(C2, B), np.zeros(B), np.zeros(B))
    dt, h = float(cl.dt), float(cl.h)
    ca, ccf = dt * RK4.a[1][0], dt * RK4.a[3][2]     # rk4.rk_step's (dt a_ij), (dt b_i)
    cb1, cb2 = dt * RK4.b[0], dt * RK4.b[1]
    steps = (dt, int(n_steps), int(re), int(sps), h, 0.5 * h**2, int(cl.delay),
             bool(cl.predict), ca, ccf, cb1, cb2)
    n_rec = n_steps // re + 1
    ne = 1 + Nc
    out = (np.zeros((n_rec, B, 2 * N + 3)), np.zeros((n_rec, B, 3)), np.zeros((n_rec, B)),
           np.zeros((n_rec, B)), np.zeros((n_rec, B, ne)), np.zeros((n_rec, B, ne)),
           np.zeros((n_rec, B)), np.zeros((n_rec, B)), np.zeros((n_rec, B, S)),
           np.zeros((n_rec, B, S)), np.full(B, -1, np.int64), np.full(B, -1, np.int64))
    args = (plant, rigid, sense, _noise(cl, B, n_samp, S), est, ctl, law, steps,
            _references(cl, n_samp), _c(x0))
    return args, out


def _note_compile() -> float | None:
    """Say on stderr that the kernel compiles (its first use on this machine); the start
    time, or None where it loads from numba's cache or is loaded already."""
    if _loaded() or not not_cached(_cases):
        return None
    print("note: compiling the sweep's closed-loop kernel (first use on this machine)",
          file=sys.stderr, flush=True)
    return time.perf_counter()


def run_compiled_loop(cl: ChainClosedLoop, x0: np.ndarray, n_steps: int,
                      record_every: int = 1) -> ChainClosedLoopTrajectory:
    """``run_chain_closed_loop`` of a batch x0 (B, 2N+3) compiled (module docstring): the
    same records, ending and stop, to round-off.  Raises ValueError where it does not
    ``apply``."""
    if not applies(cl):
        raise ValueError("the compiled closed loop covers the single link's loops only "
                         "(flexsim.drivers.loop_compiled.applies)")
    x0 = np.asarray(x0, float)
    args, out = _pack(cl, x0, int(n_steps), int(record_every))
    t0 = _note_compile()
    with np.errstate(all="ignore"):
        _cases(0, x0.shape[0], *args, out)
    if t0 is not None:
        print(f"note: compiled it in {time.perf_counter() - t0:.1f} s", file=sys.stderr,
              flush=True)
    return _assemble(cl, out, int(n_steps), int(record_every))


def _assemble(cl: ChainClosedLoop, out: tuple, n_steps: int, re: int
              ) -> ChainClosedLoopTrajectory:
    """The batch's records cut where the numpy driver stops it: at the first sample where
    every case has ended, or where a case's control model is singular (module docstring)."""
    X, XR, TAU, TAUC, EY, EYD, RQ, RQD, RS, RSD, ended, singular = out
    stop = n_steps + 1                       # the sample step the run stops at (none)
    if ended.size and (ended >= 0).all():
        stop = int(ended.max())
    if (singular >= 0).any():
        stop = min(stop, int(singular[singular >= 0].min()))
    if stop <= n_steps:
        n_done, r = stop, (stop - 1) // re + 1 if stop > 0 else 0
        ended = np.where(ended > stop, -1, ended)
    else:
        n_done, r = n_steps, n_steps // re + 1
    tt = cl.dt * re * np.arange(r)
    tau = TAU[:r, :, None]
    traj = Trajectory(tt, X[:r], tau, n_done)
    rig = Trajectory(tt, XR[:r], tau, n_done)
    return ChainClosedLoopTrajectory(traj, rig, TAUC[:r, :, None],
                                     ChainEstimate(EY[:r], EYD[:r]), RQ[:r, :, None],
                                     RQD[:r, :, None], RS[:r], RSD[:r], ended)

