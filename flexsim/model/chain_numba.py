"""Compiled evaluation of the chain equations (the algorithm of ``chain_fast``, per case).

numba compiles one loop over the cases (threads over chunks of them on 2+ cores); each case
does the small algebra of ``chain_fast.dynamics_T`` without numpy's per-call overhead, which
dominates there (one case: ~100 numpy calls per evaluation), and uses the sparsity of the slot
Gram matrix W, of the constant partials DV1 and of the invariant matrices.  The model's
constants carry a leading case axis of size 1 (one arm for the whole batch) or B (a sweep over
link properties: each case its own integrals).  numba is a hard dependency: every chain model
is packed for these kernels (``chain_fast`` evaluates small batches, the designed torques and
the numpy path the tests compare with).  Both are tested equal to the dense reference.

``_case_ws`` evaluates M(y) and G(y, ẏ) of one case into scratch arrays allocated once
(``_workspace``), slot-major so that the product with W runs over contiguous rows.  On it:

* ``accelerations_numba`` / ``dynamics_numba`` / ``mass_positions_numba``: one call per batch
  (``chain.rhs``, ``chain.dynamics``; M and the slot values over a recorded trajectory);
* ``integrate``: the whole RK4 integration of ``rk4.integrate(chain.rhs(...))`` in one call,
  the open-loop profiles evaluated inside (see the section below), for
  ``ChainPlant.integrate`` and so ``simulate_chain.run_plant_batch``.

Threads (chunks of cases, numba's thread count, each running the one serial ``nogil`` kernel:
``kernel_policy.run_cases``) only for batches of at least ``PARALLEL_MIN_CASES`` from the main
thread of the main process (``use_parallel``); a single run never starts a thread.  Kernels
compile on first use (once each: the threaded run calls the same compile) and are cached on
disk.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from flexsim.model.by_address import address_by, call_at
from flexsim.model.cholesky import solve_spd  # M ÿ = r (shared with chain_nl)
from flexsim.model.kernel_policy import BORROWED, c_array, not_cached, run_cases, thread_scratch
from flexsim.model.kernel_policy import use_parallel as _use_parallel
from flexsim.model.profiles_numba import (
    KIND_NONE,
    KIND_TABLE,
    KINDS,
    interp,
    shape,
    torque,
)
from flexsim.model.rk4_numba import record_and_check, rk4_stage

QUAD_NEG = (2, 5, -2, -1)


def _csr_rows(dense: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row-wise sparsity pattern shared by all cases of ``dense`` (Bc, R, C) and the values
    (Bc, nnz): (ptr, idx, val)."""
    mask = np.any(dense != 0.0, axis=0)
    ptr = np.concatenate([[0], np.cumsum(mask.sum(axis=1))]).astype(np.int64)
    rows, cols = np.nonzero(mask)
    return ptr, cols.astype(np.int64), np.ascontiguousarray(dense[:, rows, cols])


def pack(model, inv) -> dict | None:
    """Padded constant arrays for the kernel (leading case axis Bc = 1 or B)."""
    links = model.links
    l = len(links)
    Bc = max(int(model.W.shape[0]), int(model.gravity.shape[0]))
    Nmax = max(L.N for L in links)
    N1 = max(Nmax, 1)
    ntmax = 9 + Nmax
    Ns = np.array([L.N for L in links], np.int64)
    pick = lambda a: np.broadcast_to(a, a.shape[:-1] + (Bc,))  # noqa: E731  (…, Bc) views
    V0 = np.zeros((Bc, l, 3, ntmax))
    DV1 = np.zeros((Bc, l, 3, ntmax, N1))
    A = np.zeros((Bc, l, 4, N1, N1))
    KC = np.zeros((Bc, l, N1, 2 * N1))
    coef = np.zeros((l, 4))
    for i, (L, lt) in enumerate(zip(links, inv.links)):
        N, nt = L.N, 9 + L.N
        V0[:, i, :, :nt] = np.moveaxis(pick(lt.V0), -1, 0)
        if N:
            DV1[:, i, :, :nt, :N] = np.moveaxis(pick(lt.DV1), -1, 0)
            A[:, i, :, :N, :N] = np.moveaxis(pick(lt.A), -1, 0)
            kc = np.moveaxis(pick(lt.kc), -1, 0)
            KC[:, i, :N, :N] = kc[:, :, :N]
            KC[:, i, :N, N1:N1 + N] = kc[:, :, N:]
        coef[i] = lt.coef
    dv, QA = _sparse_dv(DV1), _sparse_qa(A)
    nq, q_lo = int(inv.nq), int(inv.q_lo)
    Kall = _modal_block(links, inv, Bc)
    W = np.broadcast_to(model.W, (Bc,) + model.W.shape[1:])
    gw = np.ascontiguousarray(np.broadcast_to(model.gw, (Bc, model.K_total)))
    g = np.ascontiguousarray(np.broadcast_to(model.gravity, (Bc,)), dtype=float)
    pay, Jp = _rank_one_terms(model, inv, Bc, pick)
    return _owned(dict(
        V0=V0, DV=dv, A=A, QA=QA, KC=KC, coef=coef, Ns=Ns,
        q0=np.array([int(L.q_index[0]) if L.N else 0 for L in links], np.int64),
        offs=np.asarray(model.slot_offsets, np.int64), W=_csr_rows(W), gw=gw, Kall=Kall,
        pair_i=np.array([p[0] for p in inv.pairs], np.int64),
        pair_j=np.array([p[1] for p in inv.pairs], np.int64),
        theta=np.asarray(model.theta_index, np.int64),
        psi=-1 if model.psi_index is None else int(model.psi_index),
        g=g, q_lo=q_lo, nq=nq, pay=pay, Jp=Jp, Nmax=Nmax, Bc=Bc))


def _sparse_dv(DV1: np.ndarray) -> tuple:
    """The nonzeros of DV1 per link (d, t, c), CSR over the links: about 3N of the 3 nt N
    entries, one pattern over the cases (``pack``)."""
    dv_ptr, dv_d, dv_t, dv_c, dv_v = [0], [], [], [], []
    for i in range(DV1.shape[1]):
        d, t, c = np.nonzero(np.any(DV1[:, i] != 0.0, axis=0))
        dv_d.append(d)
        dv_t.append(t)
        dv_c.append(c)
        dv_v.append(DV1[:, i][:, d, t, c])
        dv_ptr.append(dv_ptr[-1] + d.size)
    return (np.array(dv_ptr, np.int64), np.concatenate(dv_d).astype(np.int64),
            np.concatenate(dv_t).astype(np.int64), np.concatenate(dv_c).astype(np.int64),
            np.ascontiguousarray(np.concatenate(dv_v, axis=1)))


def _sparse_qa(A: np.ndarray) -> tuple:
    """The nonzeros of the quadratic forms A (i, r; a, b), row-major, CSR over (link, row):
    about half are zero (``pack``)."""
    qa_ptr, qa_a, qa_b, qa_v = [0], [], [], []
    for i in range(A.shape[1]):
        for r in range(4):
            a_, b_ = np.nonzero(np.any(A[:, i, r] != 0.0, axis=0))
            qa_a.append(a_)
            qa_b.append(b_)
            qa_v.append(A[:, i, r][:, a_, b_])
            qa_ptr.append(qa_ptr[-1] + a_.size)
    return (np.array(qa_ptr, np.int64), np.concatenate(qa_a).astype(np.int64),
            np.concatenate(qa_b).astype(np.int64),
            np.ascontiguousarray(np.concatenate(qa_v, axis=1)))


def _modal_block(links, inv, Bc: int):
    """The modal block of M: Kall (Bc, nq², 1 + 2P) in CSR rows, as in ``chain_fast``."""
    nq, q_lo = int(inv.nq), int(inv.q_lo)
    P = len(inv.pairs)
    Kall = np.zeros((Bc, nq, nq, 1 + 2 * P))
    for k, (i, i2, K3) in enumerate(inv.pairs):
        Na, Nb = links[i].N, links[i2].N
        a0, b0 = int(links[i].q_index[0]) - q_lo, int(links[i2].q_index[0]) - q_lo
        K = K3.reshape(Na, Nb, 3)[None] if K3.ndim == 2 else np.moveaxis(K3, -1, 0)
        Kall[:, a0:a0 + Na, b0:b0 + Nb, 0] += K[..., 0]
        Kall[:, a0:a0 + Na, b0:b0 + Nb, 1 + 2 * k] = K[..., 1]
        Kall[:, a0:a0 + Na, b0:b0 + Nb, 2 + 2 * k] = K[..., 2]
    return _csr_rows(Kall.reshape(Bc, nq * nq, 1 + 2 * P))


def _rank_one_terms(model, inv, Bc: int, pick) -> tuple[np.ndarray, np.ndarray]:
    """The constant rank-one terms, rows r: M += Jp[0, r] s_r s_rᵀ, G += Jp[1, r] s_r (s_r·ẏ)
    — the payload's rotary inertia, the hubs and the joint friction (both on g_j, Eq. 27):
    (s (Bc, R, n), Jp (Bc, 2, R))."""
    rows, coefs = [], []
    if inv.payload is not None:
        rows.append(np.moveaxis(pick(inv.payload_s), -1, 0))
        coefs.append((np.broadcast_to(inv.payload, (Bc,)), np.zeros(Bc)))
    if inv.hub is not None or inv.joint_damping is not None:
        from flexsim.model.chain_fast import joint_rows

        _, Gr = joint_rows(model)
        for j, L in enumerate(model.links):
            for row, val, k in ((Gr, L.J_hub, 0), (Gr, L.c_joint, 1)):
                if val is not None and np.any(val):
                    rows.append(np.broadcast_to(row[:, j], (Bc, model.n)))
                    cf = [np.zeros(Bc), np.zeros(Bc)]
                    cf[k] = np.broadcast_to(val, (Bc,))
                    coefs.append(tuple(cf))
    pay = np.zeros((Bc, len(rows), model.n))
    Jp = np.zeros((Bc, 2, len(rows)))
    for r, (row, (cj, cc)) in enumerate(zip(rows, coefs)):
        pay[:, r], Jp[:, 0, r], Jp[:, 1, r] = row, cj, cc
    return pay, Jp


def _owned(k: dict) -> dict:
    """Every array C-contiguous and writeable (a read-only broadcast view is another numba
    type: one more compilation of every kernel)."""
    def own(a):
        if isinstance(a, tuple):
            return tuple(own(x) for x in a)
        if isinstance(a, np.ndarray):
            return np.array(a, order="C", copy=True) if not (a.flags.writeable and
                                                              a.flags.c_contiguous) else a
        return a
    return {key: own(v) for key, v in k.items()}




FASTMATH = {"contract", "reassoc", "arcp", "nsz"}

def _workspace(n: int, l: int, Kt: int, m: int, ntmax: int, N1: int, P: int) -> tuple:
    """Scratch arrays of ``_case_ws`` (numpy, made in Python: a compiled allocator was one
    more kernel to compile on a cold cache, ~1.1-1.4 s; one set per thread and sizes,
    ``_scratch``: ``_case_ws`` writes every entry it reads)."""
    return (np.zeros((Kt, 3)), np.zeros((Kt, 3)), np.zeros((Kt, 3 * m)),
            np.zeros((Kt, 3 * m)), np.zeros((3, ntmax)), np.zeros((3, ntmax)),
            np.zeros((3, ntmax)), np.zeros((ntmax, 3 * m)), np.zeros((N1, m)),
            np.zeros((l, 4, N1)), np.zeros(N1), np.zeros(1 + 2 * P), np.zeros(m, np.int64),
            np.zeros(l), np.zeros(l))

@njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def _case_ws(y, yd, cst, M, G, ws):
    """M (n, n) and G (n) of one case (overwritten), the algorithm of ``chain_fast``.

    ``cst``: the case's constants, the arrays of ``_args`` with the case axis taken (a
    tuple: a call with more than 30 arguments is a ``*args`` call in Python 3.11 bytecode,
    whose tuple costs about 1 µs per call here).

    Slot arrays are slot-major with the components of the m = p + 1 rows (the p rigid
    partials J_r, then the accelerations with ÿ = 0) contiguous: ST (Kt, 3m), so that the
    product with the sparse slot Gram matrix W runs over contiguous rows.  ``ws`` from
    ``_workspace``: no allocation here."""
    (V0, dv_ptr, dv_d, dv_t, dv_c, dv_v, qa_ptr, qa_a, qa_b, qa_v, KC, coef, Ns, q0s, offs,
     w_ptr, w_idx, w_val, gw, k_ptr, k_idx, k_val, pair_i, pair_j, theta, psi, g, q_lo, nq,
     pay, Jp, Nmax) = cst
    C, CD, ST, XW, V, VD, VDD, Y, Q, Aqs, Aqd, trig, rig, cth, sth = ws
    n = y.shape[0]
    l = Ns.shape[0]
    Kt = w_ptr.shape[0] - 1
    base = psi >= 0
    r0 = 1 if base else 0
    p = l + r0
    m = p + 1
    m3 = 3 * m
    pa = 3 * p                       # column of the acceleration row's x component
    G[:] = 0.0                       # M: every entry is assigned below
    C[:, :] = 0.0
    CD[:, :] = 0.0
    ST[:, :] = 0.0
    XW[:, :] = 0.0
    for i in range(l):
        N = Ns[i]
        nt = 9 + N
        q0 = q0s[i]
        th = y[theta[i]]
        w = yd[theta[i]]
        c = np.cos(th)
        s = np.sin(th)
        cth[i] = c
        sth[i] = s
        for d in range(3):
            for t in range(nt):
                V[d, t] = V0[i, d, t]
                VD[d, t] = 0.0
                VDD[d, t] = 0.0
        for e in range(dv_ptr[i], dv_ptr[i + 1]):
            V[dv_d[e], dv_t[e]] += dv_v[e] * y[q0 + dv_c[e]]
            VD[dv_d[e], dv_t[e]] += dv_v[e] * yd[q0 + dv_c[e]]
        for r in range(4):
            col = QUAD_COLS[r] if QUAD_COLS[r] >= 0 else nt + QUAD_COLS[r]
            for a in range(N):
                Aqs[i, r, a] = 0.0
                Aqd[a] = 0.0
            for e in range(qa_ptr[4 * i + r], qa_ptr[4 * i + r + 1]):
                a = qa_a[e]
                b = qa_b[e]
                Aqs[i, r, a] += qa_v[e] * y[q0 + b]
                Aqd[a] += qa_v[e] * yd[q0 + b]
            qAq = 0.0
            qdAq = 0.0
            qdAqd = 0.0
            for a in range(N):
                sa = Aqs[i, r, a]
                qAq += sa * y[q0 + a]
                qdAq += sa * yd[q0 + a]
                qdAqd += Aqd[a] * yd[q0 + a]
            V[0, col] += coef[i, r] * qAq
            VD[0, col] += 2.0 * coef[i, r] * qdAq
            VDD[0, col] = 2.0 * coef[i, r] * qdAqd
        zi = 3 * (r0 + i)
        for t in range(nt):
            rv0 = c * V[0, t] - s * V[1, t]
            rv1 = s * V[0, t] + c * V[1, t]
            rv2 = V[2, t]
            rd0 = c * VD[0, t] - s * VD[1, t]
            rd1 = s * VD[0, t] + c * VD[1, t]
            rd2 = VD[2, t]
            rdd0 = c * VDD[0, t] - s * VDD[1, t]
            rdd1 = s * VDD[0, t] + c * VDD[1, t]
            rdd2 = VDD[2, t]
            z0 = -rv1
            z1 = rv0
            cd0 = w * z0 + rd0
            cd1 = w * z1 + rd1
            cd2 = rd2
            a0 = -w * w * rv0 - 2.0 * w * rd1 + rdd0
            a1 = -w * w * rv1 + 2.0 * w * rd0 + rdd1
            a2 = rdd2
            # slot k: the link's own slot (t >= 3) or slot t of every outboard link
            j0 = i if t >= 3 else i + 1
            j1 = i + 1 if t >= 3 else l
            for j in range(j0, j1):
                k = offs[i] + t - 3 if t >= 3 else offs[j] + t
                C[k, 0] += rv0
                C[k, 1] += rv1
                C[k, 2] += rv2
                CD[k, 0] += cd0
                CD[k, 1] += cd1
                CD[k, 2] += cd2
                ST[k, pa] += a0
                ST[k, pa + 1] += a1
                ST[k, pa + 2] += a2
                ST[k, zi] += z0
                ST[k, zi + 1] += z1
    if base:
        pd = yd[psi]
        for k in range(Kt):
            ST[k, 0] = C[k, 2]
            ST[k, 1] = 0.0
            ST[k, 2] = -C[k, 0]
            ST[k, pa] += 2.0 * pd * CD[k, 2] - pd * pd * C[k, 0]
            ST[k, pa + 2] -= 2.0 * pd * CD[k, 0] + pd * pd * C[k, 2]
    # XW = W ST (W symmetric, sparse: CSR rows), rows contiguous
    for k in range(Kt):
        for e in range(w_ptr[k], w_ptr[k + 1]):
            k2 = w_idx[e]
            wv = w_val[e]
            for j in range(m3):
                XW[k, j] += wv * ST[k2, j]
    if g != 0.0:
        for k in range(Kt):
            XW[k, pa + 1] += g * gw[k]
    if base:
        rig[0] = psi
    for i in range(l):
        rig[r0 + i] = theta[i]
    for a in range(p):               # M_rr' = J_r·W J_r' (symmetric), G_r = J_r·(W a + g)
        for b in range(a, m):
            sacc = 0.0
            for k in range(Kt):
                sacc += (ST[k, 3 * a] * XW[k, 3 * b] + ST[k, 3 * a + 1] * XW[k, 3 * b + 1]
                         + ST[k, 3 * a + 2] * XW[k, 3 * b + 2])
            if b < p:
                M[rig[a], rig[b]] = sacc
                M[rig[b], rig[a]] = sacc
            else:
                G[rig[a]] = sacc
    for i in range(l):
        N = Ns[i]
        if N == 0:
            continue
        nt = 9 + N
        q0 = q0s[i]
        c = cth[i]
        s = sth[i]
        for t in range(3, nt):           # Y = R_iᵀ (the rows of XW each term maps onto)
            kk = offs[i] + t - 3
            for j in range(m3):
                Y[t, j] = XW[kk, j]
        for t in range(3):
            for j in range(m3):
                Y[t, j] = 0.0
            for jj in range(i + 1, l):
                kk = offs[jj] + t
                for j in range(m3):
                    Y[t, j] += XW[kk, j]
        for t in range(nt):
            for a in range(m):
                y0 = Y[t, 3 * a]
                y1 = Y[t, 3 * a + 1]
                Y[t, 3 * a] = c * y0 + s * y1
                Y[t, 3 * a + 1] = -s * y0 + c * y1
        for cc in range(N):
            for a in range(m):
                Q[cc, a] = 0.0
        for e in range(dv_ptr[i], dv_ptr[i + 1]):
            cc = dv_c[e]
            tt = dv_t[e]
            d = dv_d[e]
            v = dv_v[e]
            for a in range(m):
                Q[cc, a] += Y[tt, 3 * a + d] * v
        c0, c1, c2, c3 = 2, 5, nt - 2, nt - 1        # QUAD_COLS
        f0, f1, f2, f3 = (2.0 * coef[i, 0], 2.0 * coef[i, 1], 2.0 * coef[i, 2],
                          2.0 * coef[i, 3])
        for cc in range(N):
            g0 = f0 * Aqs[i, 0, cc]
            g1 = f1 * Aqs[i, 1, cc]
            g2 = f2 * Aqs[i, 2, cc]
            g3 = f3 * Aqs[i, 3, cc]
            for a in range(m):
                sacc = Q[cc, a]
                sacc += Y[c0, 3 * a] * g0
                sacc += Y[c1, 3 * a] * g1
                sacc += Y[c2, 3 * a] * g2
                sacc += Y[c3, 3 * a] * g3
                if a < p:
                    M[q0 + cc, rig[a]] = sacc
                    M[rig[a], q0 + cc] = sacc
                else:
                    G[q0 + cc] += sacc
            sacc = 0.0
            for k in range(N):
                sacc += KC[i, cc, k] * y[q0 + k] + KC[i, cc, Nmax + k] * yd[q0 + k]
            G[q0 + cc] += sacc
    if nq > 0:
        P = pair_i.shape[0]
        trig[0] = 1.0
        for kk in range(P):
            if pair_i[kk] == pair_j[kk]:     # cos 0, sin 0
                trig[1 + 2 * kk] = 1.0
                trig[2 + 2 * kk] = 0.0
                continue
            dlt = y[theta[pair_j[kk]]] - y[theta[pair_i[kk]]]
            trig[1 + 2 * kk] = np.cos(dlt)
            trig[2 + 2 * kk] = np.sin(dlt)
        for a in range(nq):
            for b in range(nq):
                row = a * nq + b
                sacc = 0.0
                for e in range(k_ptr[row], k_ptr[row + 1]):
                    sacc += k_val[e] * trig[k_idx[e]]
                M[q_lo + a, q_lo + b] = sacc
    for r in range(pay.shape[0]):   # constant rank-one terms (``pack``)
        jr = Jp[0, r]
        if jr != 0.0:
            for a in range(n):
                pa_ = pay[r, a]
                if pa_ == 0.0:
                    continue
                for b in range(n):
                    if pay[r, b] != 0.0:
                        M[a, b] += jr * pa_ * pay[r, b]
        cr = Jp[1, r]
        if cr != 0.0:
            sacc = 0.0
            for b in range(n):
                sacc += pay[r, b] * yd[b]
            sacc *= cr
            for a in range(n):
                G[a] += sacc * pay[r, a]

def _scratch(K: tuple, n: int) -> tuple:
    """This thread's ``_workspace`` for the packed chain K (``_args``) of n coordinates
    (``kernel_policy.thread_scratch``)."""
    V0, Ns, w_ptr, pair_i, psi = K[0], K[12], K[15], K[22], K[25]
    l = Ns.shape[0]
    m = l + (2 if psi >= 0 else 1)
    nmax = max(1, int(Ns.max())) if l else 1
    return thread_scratch((n, l, w_ptr.shape[0] - 1, m, V0.shape[3], nmax, pair_i.shape[0]),
                          _workspace)

QUAD_COLS = np.array(QUAD_NEG, np.int64)

@njit(cache=True, error_model="numpy", inline="always")
def _case_cst(K, cb):
    """The constants of case cb (index 0 where the batch shares one arm) from the packed
    constants K (``_args``): ``_case_ws``'s ``cst``."""
    (V0, dv_ptr, dv_d, dv_t, dv_c, dv_v, qa_ptr, qa_a, qa_b, qa_v, KC, coef, Ns, q0s, offs,
     w_ptr, w_idx, w_val, gw, k_ptr, k_idx, k_val, pair_i, pair_j, theta, psi, g, q_lo, nq,
     pay, Jp, Nmax) = K
    return (V0[cb], dv_ptr, dv_d, dv_t, dv_c, dv_v[cb], qa_ptr, qa_a, qa_b, qa_v[cb],
            KC[cb], coef, Ns, q0s, offs, w_ptr, w_idx, w_val[cb], gw[cb], k_ptr, k_idx,
            k_val[cb], pair_i, pair_j, theta, psi, g[cb], q_lo, nq, pay[cb], Jp[cb], Nmax)

@njit(cache=True, error_model="numpy", nogil=True)
def _terms(addr, tok, lo, hi, mode, Y, YD, F, K, M, G, CS, ws):
    """The terms of the cases lo <= b < hi (K: the packed constants, ``_args``), one entry
    for what a build, a closed loop and a log need, ``_case_ws`` called at addr, tok
    (``by_address``: not linked in):

    mode 0  M[b], G[b] of Y[b], YD[b]                                 (``_batch``)
    mode 1  ÿ of M ÿ = F − G into G[b] (G: (B, n))                     (``_batch_accel``)
    mode 2  M[b] and the slot values CS[b] (Kt, 3) of Y[b] at ẏ = 0    (``_batch_mass``)

    in the workspace ws (``_scratch``)."""
    n = Y.shape[1]
    V0 = K[0]
    if mode == 2:
        for c0 in range(lo, hi, 64):
            yd = np.zeros(n)
            Gs = np.empty(n)
            for b in range(c0, min(hi, c0 + 64)):
                cb = b if V0.shape[0] > 1 else 0
                call_at(addr, tok, Y[b], yd, _case_cst(K, cb), M[b], Gs, ws)
                C = ws[0]
                for i in range(C.shape[0]):     # (loops: a slice assignment compiles numba's
                    for j in range(C.shape[1]):  # shape-error formatting, ~2 s cold)
                        CS[b, i, j] = C[i, j]
        return
    for b in range(lo, hi):
        cb = np.int64(b) if V0.shape[0] > 1 else np.int64(0)
        if mode == 0:
            call_at(addr, tok, Y[b], YD[b], _case_cst(K, cb), M[b], G[b], ws)
        else:
            Mb = np.empty((n, n))
            Gb = np.empty(n)
            call_at(addr, tok, Y[b], YD[b], _case_cst(K, cb), Mb, Gb, ws)
            rr = np.empty(n)
            for i in range(n):
                rr[i] = F[b, i] - Gb[i]
            solve_spd(Mb, rr, G[b])


_E2 = np.zeros((0, 0))        # the arrays a mode of ``_terms`` does not use
_E3 = np.zeros((0, 0, 0))


def _batch(lo: int, hi: int, Y, YD, K, M, G) -> None:
    """M and G of the cases lo <= b < hi (``_terms`` mode 0)."""
    n = Y.shape[1]
    _terms(*_address(K, n), lo, hi, 0, Y, YD, _E2, K, M, G, _E3, _scratch(K, n))


def _batch_accel(lo: int, hi: int, Y, YD, F, K, YDD) -> None:
    """ÿ of the cases lo <= b < hi (``_terms`` mode 1)."""
    n = Y.shape[1]
    _terms(*_address(K, n), lo, hi, 1, Y, YD, F, K, _E3, YDD, _E3, _scratch(K, n))


def _batch_mass(lo: int, hi: int, Y, K, M, CS) -> None:
    """M(y) and the slot values of the cases lo <= b < hi (``_terms`` mode 2)."""
    n = Y.shape[1]
    _terms(*_address(K, n), lo, hi, 2, Y, _E2, _E2, K, M, _E2, CS, _scratch(K, n))


#: batches smaller than this run the serial kernel (threads only where a batch amortises them)
PARALLEL_MIN_CASES = 32


def use_parallel(B: int) -> bool:
    """Threads for a batch of B cases (``flexsim.model.kernel_policy.use_parallel``)."""
    return _use_parallel(B, PARALLEL_MIN_CASES)


def _args(k: dict) -> tuple:
    """The packed constants of ``pack`` as the kernels take them (one tuple, 32 entries: V0,
    the DV and QA sparsity, KC, coef, Ns, q0, offs, W's sparsity, gw, Kall's, the pairs,
    theta, psi, g, q_lo, nq, pay, Jp, Nmax)."""
    return (k["V0"], *k["DV"], *k["QA"], k["KC"], k["coef"], k["Ns"], k["q0"], k["offs"], *k["W"],
            k["gw"], *k["Kall"], k["pair_i"], k["pair_j"], k["theta"], k["psi"], k["g"],
            k["q_lo"], k["nq"], k["pay"], k["Jp"], k["Nmax"])


def accelerations_numba(packed: dict, y: np.ndarray, yd: np.ndarray, F: np.ndarray,
                        ) -> np.ndarray:
    """ÿ = M⁻¹ (F − G) for batch-first y, yd, F (B, n); NaN rows where M is not positive
    definite (the truncated model outside its range: caught as divergence)."""
    B = y.shape[0]
    out = np.empty(y.shape)      # C-contiguous whatever y's layout (one signature)
    run_cases(_batch_accel, B, use_parallel(B), c_array(y), c_array(yd), c_array(F),
              _args(packed), out)
    return out


def mass_positions_numba(packed: dict, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M(y) (B, n, n) and the slot values C (B, Kt, 3) (the third output of
    ``chain_fast.dynamics_T``, components last) for batch-first y (B, n): what
    ``chain.mass_matrix`` and the gravity potential of ``chain.energy`` need, compiled."""
    y = np.array(y, dtype=float, order="C")
    B, n = y.shape
    M = np.empty((B, n, n))
    CS = np.empty((B, packed["W"][0].size - 1, 3))
    run_cases(_batch_mass, B, use_parallel(B), y, _args(packed), M, CS)
    return M, CS


def dynamics_numba(model, packed: dict, y: np.ndarray, yd: np.ndarray):
    """M (B, n, n) and G (B, n) (velocity, gravity, elastic and damping terms), batch-first."""
    B, n = y.shape
    M = np.zeros((B, n, n))
    G = np.zeros((B, n))
    run_cases(_batch, B, use_parallel(B), c_array(y), c_array(yd), _args(packed), M, G)
    return M, G


# --------------------------------------------------------------- whole integration ---------
#
# ``integrate`` runs rk4.integrate(chain.rhs(model, torque), ...) in one compiled call: the RK4
# steps and stages, the open-loop joint torques (``flexsim.controllers.profiles``: sine,
# versine, bang-bang with per-case A and T and the branch chosen by the step midpoint t_mid,
# tables, none), F = B(y) T with the base torque's −cos θ_1 φ'_z(0) row, the accelerations of
# ``_case`` + ``_cholesky_solve`` (the kernel ``rhs`` calls), the work row W, the records and
# the divergence checks every max(record_every, 50) steps and at the last step.
#
# Arithmetic: the operations of ``rhs`` and ``rk4.rk_step`` in their order, no fastmath in the
# driver (``_case`` keeps its own flags); F = B₀ T and the work Fᵀẏ are summed in index order
# where numpy may hand them to BLAS / einsum, and sin/cos come from libm where numpy may use
# SIMD versions: the two paths agree to round-off (tested ≤ 1e-12 relative).  Each case's
# numbers depend on that case alone (same in the serial and the parallel kernel).

CHECK_MIN = 50              # rk4.integrate checks every max(record_every, 50) steps

_KINDS = KINDS

@njit(cache=True, error_model="numpy", **BORROWED)
def _joint_torques(ci, t, tm, kinds, PA, PT, tab_ptr, tab_t, tab_v, out):
    """``JointInputs(profiles)(t, tm)[ci]`` into out (p,)."""
    for j in range(kinds.shape[0]):
        k = kinds[j]
        if k == KIND_TABLE:
            out[j] = interp(t, tab_t, tab_v, tab_ptr[j], tab_ptr[j + 1])
        elif k == KIND_NONE:
            out[j] = 0.0
        else:
            T = PT[j, ci]
            out[j] = torque(k, PA[j, ci], T, shape(k, T, t), tm)

@njit(cache=True, error_model="numpy", **BORROWED)
def block_torques(ci, t, tm, kinds, PA, PT, tab_ptr, tab_t, tab_v, TQ):
    """TQ[j, lane] = ``_joint_torques(ci[lane], t, tm, ...)[j]`` for the lanes of a block
    (TQ (p, W)): the same operations, with the branch on each joint's kind outside the loop
    over the lanes.  Measured (the seed link's sine): 15-22 ns per lane against 134 ns per
    ``_joint_torques`` call, whose table branch alone, never taken, cost ~80 ns a call; in
    the lanes kernels 0.45 µs per case-step (``docs/benchmarks.md``)."""
    W = TQ.shape[1]
    for j in range(kinds.shape[0]):
        k = kinds[j]
        if k == KIND_TABLE:     # a table is every case's: one value for the block
            v = interp(t, tab_t, tab_v, tab_ptr[j], tab_ptr[j + 1])
            for lane in range(W):
                TQ[j, lane] = v
        elif k == KIND_NONE:
            for lane in range(W):
                TQ[j, lane] = 0.0
        else:
            for lane in range(W):
                c = ci[lane]
                T = PT[j, c]
                TQ[j, lane] = torque(k, PA[j, c], T, shape(k, T, t), tm)


#: steps whose stage torques ``step_torques`` makes at a time for a one-case kernel
CHUNK = 64


@njit(cache=True, error_model="numpy", **BORROWED)
def step_torques(ci, s0, n, dt, kinds, PA, PT, tab_ptr, tab_t, tab_v, TB):
    """TB[j, i, stg] = the torque of joint j at stage stg of step s0 + i (i < n) of case ci:
    ``_joint_torques(ci, ts, tm, ...)`` at the stage times of the compiled RK4 loops (t =
    (s - 1) dt, tm = t + dt/2, ts = t, tm, tm, t + dt: the same expressions, the same bits),
    for a one-case kernel, one call per ``CHUNK`` steps (``block_torques``: a call per stage
    cost ~0.1 µs)."""
    half = 0.5 * dt
    for j in range(kinds.shape[0]):
        k = kinds[j]
        for i in range(n):
            t = (s0 + i - 1) * dt
            tm = t + half
            for stg in range(4):
                ts = t if stg == 0 else (t + half if stg < 3 else t + dt)
                if k == KIND_TABLE:
                    TB[j, i, stg] = interp(ts, tab_t, tab_v, tab_ptr[j], tab_ptr[j + 1])
                elif k == KIND_NONE:
                    TB[j, i, stg] = 0.0
                else:
                    T = PT[j, ci]
                    TB[j, i, stg] = torque(k, PA[j, ci], T, shape(k, T, ts), tm)


@njit(cache=True, error_model="numpy")
def _torque_records(t_rec, dt, kinds, PA, PT, tab_ptr, tab_t, tab_v, TAU):
    """TAU[r, c] = torque(t_r, t_r + dt/2)[c] for every torque case c (run_plant_batch):
    ``block_torques`` per record, the cases as its lanes."""
    ci = np.arange(TAU.shape[1])
    TQ = np.empty((TAU.shape[2], TAU.shape[1]))
    for r in range(t_rec.shape[0]):
        tr = t_rec[r]
        block_torques(ci, tr, tr + 0.5 * dt, kinds, PA, PT, tab_ptr, tab_t, tab_v, TQ)
        for c in range(TAU.shape[1]):
            for j in range(TAU.shape[2]):
                TAU[r, c, j] = TQ[j, c]

def _run(lo: int, hi: int, x0: np.ndarray, steps: tuple, prof: tuple, inp: tuple, K: tuple,
         X: np.ndarray, done: np.ndarray) -> None:
    """rk4.integrate of chain.rhs for the cases lo <= b < hi, in order (``run_cases`` runs
    chunks of them on threads), records into X[:, b]; done[b] the steps.  Packed
    (``run_compiled``, ``packed=True``): steps = (dt, n_steps, re, chk, ca, cc, cb1, cb2),
    prof = the profiles of ``pack_inputs`` (kinds, PA, PT, tab_ptr, tab_t, tab_v), inp =
    ``_input_constants`` (B0, prow, slz, th0), K = the chain's constants (``_args``).
    The compiled loops (``_run_cases``) call ``_case_ws`` by address (``by_address``: not
    linked in)."""
    n = (x0.shape[1] - 1) // 2
    _run_cases(*_address(K, n), lo, hi, x0, steps, prof, inp, K, X, done, _scratch(K, n))


def _address(K: tuple, n: int) -> tuple[int, int]:
    """``_case_ws``' address and type token (``by_address``) for the arguments its compiled
    callers pass, once per packed chain (by the identity of its V0)."""
    return address_by(_case_ws, K[0], lambda: _like(K, n))


def _like(K: tuple, n: int) -> tuple:
    """Values of the types of ``_case_ws``'s arguments as its compiled callers pass them (case
    0's constants: ``_case_cst``, run as Python)."""
    y = np.empty(n)
    cst = _case_cst.py_func(K, 0)
    return (y, y, cst, np.empty((n, n)), y, _scratch(K, n))


@njit(cache=True, error_model="numpy", nogil=True)
def _run_cases(addr, tok, lo, hi, x0, steps, prof, inp, K, X, done, ws):
    """``_run``'s loops in the workspace ws (``_scratch``); ``_case_ws`` called at addr, tok.
    The case loop is inside this one entry, not a loop over a per-case kernel: a kernel that
    calls another by name links and re-optimises it (a per-case callee cost 5.5 s of every
    cold compile)."""
    dt, n_steps, re, chk, ca, cc, cb1, cb2 = steps
    kinds, PA, PT, tab_ptr, tab_t, tab_v = prof
    B0, prow, slz, th0 = inp
    (V0, dv_ptr, dv_d, dv_t, dv_c, dv_v, qa_ptr, qa_a, qa_b, qa_v, KC, coef, Ns, q0s, offs,
     w_ptr, w_idx, w_val, gw, k_ptr, k_idx, k_val, pair_i, pair_j, theta, psi, g, q_lo, nq,
     pay, Jp, Nmax) = K
    S = x0.shape[1]
    n = (S - 1) // 2
    p = B0.shape[2]
    for b in range(lo, hi):
        cb = b if V0.shape[0] > 1 else 0
        cp = b if B0.shape[0] > 1 else 0
        ci = b if PA.shape[1] > 1 else 0
        V0b, dvb, qvb, KCb, wb = V0[cb], dv_v[cb], qa_v[cb], KC[cb], w_val[cb]
        gwb, kvb, gb, payb, Jpb = gw[cb], k_val[cb], g[cb], pay[cb], Jp[cb]
        B0b, slzb = B0[cp], slz[cp]
        npsi = prow.shape[0]
        x = x0[b].copy()
        xs = np.empty(S)
        acc = np.empty(S)
        kb = np.empty(S)
        M = np.empty((n, n))
        G = np.empty(n)
        F = np.empty(n)
        rr = np.empty(n)
        ydd = np.empty(n)
        Tq = np.empty(p)
        cst = (V0b, dv_ptr, dv_d, dv_t, dv_c, dvb, qa_ptr, qa_a, qa_b, qvb, KCb, coef, Ns, q0s,
               offs, w_ptr, w_idx, wb, gwb, k_ptr, k_idx, kvb, pair_i, pair_j, theta, psi, gb,
               q_lo, nq, payb, Jpb, Nmax)
        for i in range(S):
            X[0, b, i] = x[i]
        done[b] = n_steps
        half = 0.5 * dt
        for s in range(1, n_steps + 1):
            t = (s - 1) * dt
            tm = t + half
            for i in range(S):
                xs[i] = x[i]
            for stg in range(4):
                ts = t if stg == 0 else (t + half if stg < 3 else t + dt)
                _joint_torques(ci, ts, tm, kinds, PA, PT, tab_ptr, tab_t, tab_v, Tq)
                for i in range(n):
                    f = 0.0
                    for k in range(p):
                        f += B0b[i, k] * Tq[k]
                    F[i] = f
                if npsi:
                    cz = np.cos(xs[th0])
                    for r in range(npsi):
                        F[prow[r]] -= cz * slzb[r] * Tq[0]
                call_at(addr, tok, xs[:n], xs[n:2 * n], cst, M, G, ws)
                for i in range(n):
                    rr[i] = F[i] - G[i]
                solve_spd(M, rr, ydd)
                w = 0.0
                for i in range(n):
                    kb[i] = xs[n + i]
                    kb[n + i] = ydd[i]
                    w += F[i] * xs[n + i]
                kb[2 * n] = w
                rk4_stage(stg, x, xs, acc, kb, ca, cc, cb1, cb2)
            if not record_and_check(s, re, chk, n_steps, x, X, b, done):
                break


def pack_inputs(profiles) -> tuple | None:
    """Kernel arrays of a tuple of one-joint profiles (``Profile`` sine / versine / bang-bang,
    ``TableProfile``, ``NoInput``, each of one batch size Bt): (kinds (p,), A (p, Bt),
    T (p, Bt), table offsets (p+1,), table times, table torques, Bt); None for anything else."""
    from flexsim.model.inputs import NoInput, Profile, TableProfile

    p = len(profiles)
    sizes, kinds, As, Ts, tt, tv = [], [], [], [], [], []
    ptr = [0]
    for pr in profiles:
        if type(pr) is Profile:
            if pr.kind not in _KINDS:
                return None
            A, T = np.asarray(pr.A), np.asarray(pr.T)
            if A.ndim != 1 or T.ndim != 1 or not (np.isrealobj(A) and np.isrealobj(T)):
                return None
            try:
                size = np.broadcast_shapes(A.shape, T.shape)[0]
            except ValueError:
                return None
            kinds.append(_KINDS[pr.kind])
            As.append(np.broadcast_to(A.astype(float), (size,)))
            Ts.append(np.broadcast_to(T.astype(float), (size,)))
        elif type(pr) is TableProfile:
            time, tau = np.asarray(pr.time), np.asarray(pr.torque)
            if (time.ndim != 1 or time.shape != tau.shape or time.size == 0
                    or not (np.isrealobj(time) and np.isrealobj(tau))):
                return None
            size = int(pr.batch)
            kinds.append(KIND_TABLE)
            tt.append(time.astype(float))
            tv.append(tau.astype(float))
            As.append(None)
            Ts.append(None)
        elif type(pr) is NoInput:
            size = int(pr.batch)
            kinds.append(KIND_NONE)
            As.append(None)
            Ts.append(None)
        else:
            return None
        ptr.append(ptr[-1] + (tt[-1].size if kinds[-1] == KIND_TABLE else 0))
        sizes.append(size)
    if not p or len(set(sizes)) != 1 or sizes[0] < 1:
        return None                      # np.stack in JointInputs fails: the numpy path says so
    Bt = sizes[0]
    PA = np.zeros((p, Bt))
    PT = np.ones((p, Bt))
    for j in range(p):
        if As[j] is not None:
            PA[j], PT[j] = As[j], Ts[j]
    cat = lambda parts: np.ascontiguousarray(np.concatenate(parts)) if parts else np.zeros(1)  # noqa
    return (np.array(kinds, np.int64), PA, PT, np.array(ptr, np.int64), cat(tt), cat(tv), Bt)


def _input_constants(model) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """B₀ (Bc, n, p) with the ψ column's out-of-plane rows zeroed, those rows (k,), φ'_z(0)
    (Bc, k) and θ_1's index: the constants of ``chain.rhs``."""
    from flexsim.model.chain_fast import input_matrix

    n = model.n
    Bc = max(L.slope_B.shape[0] for L in model.links)
    B0 = input_matrix(model, np.zeros((Bc, n)))
    rows = np.zeros(0, np.int64)
    slz = np.zeros((Bc, 0))
    if model.base_rotation:
        L = model.links[0]
        rows = np.asarray(L.q_index[L.N_y:], np.int64)
        B0[:, rows, 0] = 0.0
        slz = np.ascontiguousarray(L.slope_B[:, L.N_y:], dtype=float)
    return (np.ascontiguousarray(B0, dtype=float), rows, slz, int(model.theta_index[0]))


def integrate(model, torque, x0: np.ndarray, dt: float, n_steps: int, record_every: int = 1,
              parallel: bool | None = None):
    """``flexsim.rk4.integrate(chain.rhs(model, torque), x0.T, dt, n_steps, record_every)`` and
    the torque records of ``simulate_chain.run_plant_batch`` in one compiled call.

    x0 (B, 2n+1).  Returns (t (R,), X (R, B, 2n+1), tau, n_done) with the records cut after a
    failure as ``rk4.integrate`` cuts them; tau (R, Bt, p) as ``np.stack`` of the torques at
    the record times (R, Bt) for a bare profile.  None where the kernel does not apply
    (a torque it does not evaluate, inconsistent sizes, a model without links or packed
    constants):
    the caller takes the numpy path.  ``parallel``: None chooses by ``use_parallel``.
    """
    if model.packed is None or not model.links:
        return None
    k = model.packed
    p = model.n_joints

    def engine_args(B: int) -> tuple | None:
        if k["Bc"] not in (1, B):
            return None
        B0, rows, slz, th0 = _input_constants(model)
        if B0.shape[0] not in (1, B) or B0.shape[2] != p:
            return None
        return ((B0, rows, slz, th0), _args(k))

    from flexsim.model.inputs import NoInput, Profile, TableProfile

    bare = isinstance(torque, (Profile, TableProfile, NoInput))
    res = run_compiled(_run, torque, x0, model.n, p, dt, n_steps, record_every, parallel,
                       use_parallel, engine_args, bare_ok=True, packed=True)
    if res is None:
        return None
    t, X, TAU, n_done = res
    return t, X, (TAU[:, :, 0] if bare else TAU), n_done


def run_compiled(kernel, torque, x0: np.ndarray, n: int, p: int, dt: float, n_steps: int,
                 record_every: int, parallel: bool | None, use_parallel_of, engine_args,
                 bare_ok: bool = False, packed: bool = False, align: int = 1):
    """The shared entry of the chains' compiled whole integrations (this module's
    ``integrate`` and ``flexsim.model.chain_nl.integrate``): the torque as packed profiles
    (a ``JointInputs``, or with ``bare_ok`` one bare profile for every joint), the records and
    the RK4 factors, then ``kernel(lo, hi, x0, dt, n_steps, re, check, ca, cc, cb1, cb2,
    *profiles, *engine_args(B), X, done)`` over the cases (threads by ``run_cases`` where
    ``parallel``, None: ``use_parallel_of(B)``) and the records cut by ``finish_records``.
    ``packed``: the kernel takes the step data and the profiles as two tuples, ``kernel(lo,
    hi, x0, (dt, n_steps, re, check, ca, cc, cb1, cb2), profiles, *engine_args(B), X, done)``
    (this module's ``_run``; the flat form stays for ``chain_nl``'s kernels until they pack
    theirs).  ``align``: threaded chunks in multiples of it (``run_cases``: a kernel of lanes
    runs whole blocks on every thread but the last).
    Returns (t, X, TAU (R, Bt, n_profiles), n_done), or None where the kernel does not apply
    (another torque, inconsistent sizes, ``engine_args`` None)."""
    from flexsim.model.inputs import JointInputs, NoInput, Profile, TableProfile

    if bare_ok and isinstance(torque, (Profile, TableProfile, NoInput)):
        profiles = (torque,)
    elif type(torque) is JointInputs:
        profiles = tuple(torque.profiles)
    else:
        return None
    x0 = np.asarray(x0)
    if x0.ndim != 2 or not np.isrealobj(x0):
        return None
    B, S = x0.shape
    if S != 2 * n + 1 or B == 0:
        return None
    rec = pack_inputs(profiles)
    if rec is None or len(profiles) not in (1, p) or rec[-1] not in (1, B):
        return None
    run = rec if len(profiles) == p else pack_inputs(profiles * p)
    args = engine_args(B)
    re, n_steps = int(record_every), int(n_steps)
    if args is None or re < 1 or n_steps < 0:
        return None
    n_rec = n_steps // re + 1
    t = 0.0 + dt * re * np.arange(n_rec)          # rk4.integrate's record times
    X = np.empty((n_rec, B, S))
    done = np.empty(B, np.int64)
    from flexsim.model.tableau import compiled_factors

    ca, cc, cb1, cb2 = compiled_factors(dt)
    if parallel is None:
        parallel = use_parallel_of(B)
    steps = (float(dt), n_steps, re, max(re, CHECK_MIN), ca, cc, cb1, cb2)
    lead = (steps, tuple(run[:6])) if packed else (*steps, *run[:6])
    run_cases(kernel, B, bool(parallel), np.array(x0, dtype=float, order="C"), *lead, *args, X,
              done, align=align)
    return finish_records(t, X, done, n_steps, re, float(dt), rec, len(profiles))


def finish_records(t: np.ndarray, X: np.ndarray, done: np.ndarray, n_steps: int, re: int,
                   dt: float, rec: tuple, n_profiles: int):
    """The records of a compiled whole integration cut as ``rk4.integrate`` cuts them after
    a failure, and the torques at the record times: (t, X, TAU (R, Bt, n_profiles), n_done)
    (shared by this module's ``integrate`` and ``flexsim.model.chain_nl.integrate``)."""
    n_done = int(done.min())
    r = n_done // re + 1 if n_done < n_steps else t.size
    t, X = t[:r], X[:r]
    TAU = np.empty((r, rec[-1], n_profiles))
    _torque_records(t, dt, *rec[:6], TAU)
    return t, X, TAU, n_done


def first_use_compiles(stepped: bool = False) -> bool:
    """True when the paper's chain kernel of a run is not in numba's disk cache yet (a first
    run on this machine compiles it, ~10-30 s): the whole integration, or with ``stepped``
    the accelerations a Python-stepped run (a closed loop) calls."""
    return not_cached(_case_ws, _terms if stepped else _run_cases)
