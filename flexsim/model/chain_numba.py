"""Compiled evaluation of the chain equations (the algorithm of ``chain_fast``, per case).

numba compiles one loop over the cases (parallel over the 2+ cores with ``prange``); each case
does the small algebra of ``chain_fast.dynamics_T`` without numpy's per-call overhead, which
dominates there (one case: ~100 numpy calls per evaluation), and uses the sparsity of the slot
Gram matrix W, of the constant partials DV1 and of the invariant matrices.  The model's
constants carry a leading case axis of size 1 (one arm for the whole batch) or B (a sweep over
link properties: each case its own integrals).  Used whenever numba is installed; otherwise
``chain_fast`` runs.  Both are tested equal to the dense reference.
"""

from __future__ import annotations

import numpy as np

try:  # pragma: no cover - exercised when numba is present
    import numba  # noqa: F401
    from numba import njit, prange
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

QUAD_NEG = (2, 5, -2, -1)


def _csr_rows(dense: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row-wise sparsity pattern shared by all cases of ``dense`` (Bc, R, C) and the values
    (Bc, nnz): (ptr, idx, val)."""
    mask = np.any(dense != 0.0, axis=0)
    ptr = np.concatenate([[0], np.cumsum(mask.sum(axis=1))]).astype(np.int64)
    rows, cols = np.nonzero(mask)
    return ptr, cols.astype(np.int64), np.ascontiguousarray(dense[:, rows, cols])


def pack(model, inv) -> dict | None:
    """Padded constant arrays for the kernel (leading case axis Bc = 1 or B), or None."""
    if not HAVE_NUMBA:
        return None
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
    # nonzeros of DV1 per link (d, t, c): about 3N of the 3 nt N entries, pattern over cases
    dv_ptr, dv_d, dv_t, dv_c, dv_v = [0], [], [], [], []
    for i in range(l):
        d, t, c = np.nonzero(np.any(DV1[:, i] != 0.0, axis=0))
        dv_d.append(d)
        dv_t.append(t)
        dv_c.append(c)
        dv_v.append(DV1[:, i][:, d, t, c])
        dv_ptr.append(dv_ptr[-1] + d.size)
    dv = (np.array(dv_ptr, np.int64), np.concatenate(dv_d).astype(np.int64),
          np.concatenate(dv_t).astype(np.int64), np.concatenate(dv_c).astype(np.int64),
          np.ascontiguousarray(np.concatenate(dv_v, axis=1)))
    # the modal block of M: Kall (Bc, nq², 1 + 2P), as in chain_fast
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
    Kall = _csr_rows(Kall.reshape(Bc, nq * nq, 1 + 2 * P))
    W = np.broadcast_to(model.W, (Bc,) + model.W.shape[1:])
    gw = np.ascontiguousarray(np.broadcast_to(model.gw, (Bc, model.K_total)))
    g = np.ascontiguousarray(np.broadcast_to(model.gravity, (Bc,)), dtype=float)
    if inv.payload is None:
        pay, Jp = np.zeros((Bc, model.n)), np.zeros(Bc)
    else:
        pay = np.ascontiguousarray(np.moveaxis(pick(inv.payload_s), -1, 0))
        Jp = np.ascontiguousarray(np.broadcast_to(inv.payload, (Bc,)), dtype=float)
    return dict(
        V0=V0, DV=dv, A=A, KC=KC, coef=coef, Ns=Ns,
        q0=np.array([int(L.q_index[0]) if L.N else 0 for L in links], np.int64),
        offs=np.asarray(model.slot_offsets, np.int64), W=_csr_rows(W), gw=gw, Kall=Kall,
        pair_i=np.array([p[0] for p in inv.pairs], np.int64),
        pair_j=np.array([p[1] for p in inv.pairs], np.int64),
        theta=np.asarray(model.theta_index, np.int64),
        psi=-1 if model.psi_index is None else int(model.psi_index),
        g=g, q_lo=q_lo, nq=nq, pay=pay, Jp=Jp, Nmax=Nmax, Bc=Bc)


if HAVE_NUMBA:  # pragma: no branch

    @njit(cache=True, inline="always")
    def _acc(C, CD, stack, p, ri, k, rv0, rv1, rv2, cd0, cd1, cd2, a0, a1, a2, z0, z1):
        """Add one rotated term to slot k: value, velocity, acceleration, θ_i partial."""
        C[0, k] += rv0
        C[1, k] += rv1
        C[2, k] += rv2
        CD[0, k] += cd0
        CD[1, k] += cd1
        CD[2, k] += cd2
        stack[p, 0, k] += a0
        stack[p, 1, k] += a1
        stack[p, 2, k] += a2
        stack[ri, 0, k] += z0
        stack[ri, 1, k] += z1

    @njit(cache=True, fastmath={"contract", "reassoc", "arcp", "nsz"})
    def _case(y, yd, V0, dv_ptr, dv_d, dv_t, dv_c, dv_v, A, KC, coef, Ns, q0s, offs, w_ptr,
              w_idx, w_val, gw, k_ptr, k_idx, k_val, pair_i, pair_j, theta, psi, g, q_lo, nq,
              pay, Jp, Nmax, M, G):
        n = y.shape[0]
        l = Ns.shape[0]
        Kt = w_ptr.shape[0] - 1
        base = psi >= 0
        r0 = 1 if base else 0
        p = l + r0
        m = p + 1
        C = np.zeros((3, Kt))
        CD = np.zeros((3, Kt))
        stack = np.zeros((m, 3, Kt))      # rigid partials J_r, then the accelerations
        ntmax = V0.shape[2]
        Aqs = np.zeros((l, 4, max(Nmax, 1)))
        for i in range(l):
            N = Ns[i]
            nt = 9 + N
            q0 = q0s[i]
            th = y[theta[i]]
            w = yd[theta[i]]
            c = np.cos(th)
            s = np.sin(th)
            V = V0[i].copy()
            VD = np.zeros((3, ntmax))
            VDD = np.zeros((3, ntmax))
            for e in range(dv_ptr[i], dv_ptr[i + 1]):
                V[dv_d[e], dv_t[e]] += dv_v[e] * y[q0 + dv_c[e]]
                VD[dv_d[e], dv_t[e]] += dv_v[e] * yd[q0 + dv_c[e]]
            for r in range(4):
                col = QUAD_COLS[r] if QUAD_COLS[r] >= 0 else nt + QUAD_COLS[r]
                qAq = 0.0
                qdAq = 0.0
                qdAqd = 0.0
                for a in range(N):
                    sa = 0.0
                    sd = 0.0
                    for b in range(N):
                        sa += A[i, r, a, b] * y[q0 + b]
                        sd += A[i, r, a, b] * yd[q0 + b]
                    Aqs[i, r, a] = sa
                    qAq += sa * y[q0 + a]
                    qdAq += sa * yd[q0 + a]
                    qdAqd += sd * yd[q0 + a]
                V[0, col] += coef[i, r] * qAq
                VD[0, col] += 2.0 * coef[i, r] * qdAq
                VDD[0, col] = 2.0 * coef[i, r] * qdAqd
            ri = r0 + i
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
                if t >= 3:
                    _acc(C, CD, stack, p, ri, offs[i] + t - 3, rv0, rv1, rv2, cd0, cd1, cd2,
                         a0, a1, a2, z0, z1)
                else:
                    for j in range(i + 1, l):
                        _acc(C, CD, stack, p, ri, offs[j] + t, rv0, rv1, rv2, cd0, cd1, cd2,
                             a0, a1, a2, z0, z1)
        if base:
            pd = yd[psi]
            for k in range(Kt):
                stack[0, 0, k] = C[2, k]
                stack[0, 1, k] = 0.0
                stack[0, 2, k] = -C[0, k]
                stack[p, 0, k] += 2.0 * pd * CD[2, k] - pd * pd * C[0, k]
                stack[p, 2, k] -= 2.0 * pd * CD[0, k] + pd * pd * C[2, k]
        # XW = stack W (W symmetric, sparse: CSR rows)
        XW = np.zeros((m, 3, Kt))
        for k in range(Kt):
            for e in range(w_ptr[k], w_ptr[k + 1]):
                k2 = w_idx[e]
                wv = w_val[e]
                for a in range(m):
                    for d in range(3):
                        XW[a, d, k] += wv * stack[a, d, k2]
        if g != 0.0:
            for k in range(Kt):
                XW[p, 1, k] += g * gw[k]
        rig = np.empty(p, np.int64)
        if base:
            rig[0] = psi
        for i in range(l):
            rig[r0 + i] = theta[i]
        for a in range(p):
            for b in range(p):
                sacc = 0.0
                for d in range(3):
                    for k in range(Kt):
                        sacc += stack[a, d, k] * XW[b, d, k]
                M[rig[a], rig[b]] = sacc
            sacc = 0.0
            for d in range(3):
                for k in range(Kt):
                    sacc += stack[a, d, k] * XW[p, d, k]
            G[rig[a]] = sacc
        for i in range(l):
            N = Ns[i]
            if N == 0:
                continue
            nt = 9 + N
            q0 = q0s[i]
            c = np.cos(y[theta[i]])
            s = np.sin(y[theta[i]])
            Y = np.zeros((m, 3, ntmax))
            for a in range(m):
                for d in range(3):
                    for t in range(3, nt):
                        Y[a, d, t] = XW[a, d, offs[i] + t - 3]
                    for j in range(i + 1, l):
                        for t in range(3):
                            Y[a, d, t] += XW[a, d, offs[j] + t]
            for a in range(m):
                for t in range(nt):
                    y0 = Y[a, 0, t]
                    y1 = Y[a, 1, t]
                    Y[a, 0, t] = c * y0 + s * y1
                    Y[a, 1, t] = -s * y0 + c * y1
            Q = np.zeros((m, N))
            for e in range(dv_ptr[i], dv_ptr[i + 1]):
                for a in range(m):
                    Q[a, dv_c[e]] += Y[a, dv_d[e], dv_t[e]] * dv_v[e]
            for a in range(m):
                for cc in range(N):
                    sacc = Q[a, cc]
                    for r in range(4):
                        col = QUAD_COLS[r] if QUAD_COLS[r] >= 0 else nt + QUAD_COLS[r]
                        sacc += Y[a, 0, col] * 2.0 * coef[i, r] * Aqs[i, r, cc]
                    if a < p:
                        M[q0 + cc, rig[a]] = sacc
                        M[rig[a], q0 + cc] = sacc
                    else:
                        G[q0 + cc] += sacc
            for cc in range(N):
                sacc = 0.0
                for k in range(N):
                    sacc += KC[i, cc, k] * y[q0 + k] + KC[i, cc, Nmax + k] * yd[q0 + k]
                G[q0 + cc] += sacc
        if nq > 0:
            P = pair_i.shape[0]
            trig = np.empty(1 + 2 * P)
            trig[0] = 1.0
            for kk in range(P):
                dlt = y[theta[pair_j[kk]]] - y[theta[pair_i[kk]]]
                trig[1 + 2 * kk] = np.cos(dlt)
                trig[2 + 2 * kk] = np.sin(dlt)
            for a in range(nq):
                for b in range(nq):
                    row = a * nq + b
                    sacc = 0.0
                    for e in range(k_ptr[row], k_ptr[row + 1]):
                        sacc += k_val[e] * trig[k_idx[e]]
                    M[q_lo + a, q_lo + b] += sacc
        if Jp != 0.0:
            for a in range(n):
                for b in range(n):
                    M[a, b] += Jp * pay[a] * pay[b]

    QUAD_COLS = np.array(QUAD_NEG, np.int64)

    @njit(cache=True, parallel=True)
    def _batch(Y, YD, V0, dv_ptr, dv_d, dv_t, dv_c, dv_v, A, KC, coef, Ns, q0s, offs, w_ptr,
               w_idx, w_val, gw, k_ptr, k_idx, k_val, pair_i, pair_j, theta, psi, g, q_lo, nq,
               pay, Jp, Nmax, M, G):
        for b in prange(Y.shape[0]):
            cb = np.int64(b) if V0.shape[0] > 1 else np.int64(0)
            _case(Y[b], YD[b], V0[cb], dv_ptr, dv_d, dv_t, dv_c, dv_v[cb], A[cb], KC[cb], coef,
                  Ns, q0s, offs, w_ptr, w_idx, w_val[cb], gw[cb], k_ptr, k_idx, k_val[cb],
                  pair_i, pair_j, theta, psi, g[cb], q_lo, nq, pay[cb], Jp[cb], Nmax, M[b],
                  G[b])

    @njit(cache=True)
    def _cholesky_solve(M, r, out):
        """out = M⁻¹ r for a symmetric positive definite M (overwritten by its factor)."""
        n = M.shape[0]
        for j in range(n):
            sacc = M[j, j]
            for k in range(j):
                sacc -= M[j, k] * M[j, k]
            if sacc <= 0.0:
                for i in range(n):
                    out[i] = np.nan
                return
            d = np.sqrt(sacc)
            M[j, j] = d
            for i in range(j + 1, n):
                sacc = M[i, j]
                for k in range(j):
                    sacc -= M[i, k] * M[j, k]
                M[i, j] = sacc / d
        for i in range(n):
            sacc = r[i]
            for k in range(i):
                sacc -= M[i, k] * out[k]
            out[i] = sacc / M[i, i]
        for i in range(n - 1, -1, -1):
            sacc = out[i]
            for k in range(i + 1, n):
                sacc -= M[k, i] * out[k]
            out[i] = sacc / M[i, i]

    def _batch_accel_py(Y, YD, F, V0, dv_ptr, dv_d, dv_t, dv_c, dv_v, A, KC, coef, Ns, q0s, offs,
                     w_ptr, w_idx, w_val, gw, k_ptr, k_idx, k_val, pair_i, pair_j, theta, psi,
                     g, q_lo, nq, pay, Jp, Nmax, YDD):
        n = Y.shape[1]
        for b in prange(Y.shape[0]):
            M = np.zeros((n, n))
            G = np.zeros(n)
            cb = np.int64(b) if V0.shape[0] > 1 else np.int64(0)
            _case(Y[b], YD[b], V0[cb], dv_ptr, dv_d, dv_t, dv_c, dv_v[cb], A[cb], KC[cb], coef,
                  Ns, q0s, offs, w_ptr, w_idx, w_val[cb], gw[cb], k_ptr, k_idx, k_val[cb],
                  pair_i, pair_j, theta, psi, g[cb], q_lo, nq, pay[cb], Jp[cb], Nmax, M, G)
            rr = np.empty(n)
            for i in range(n):
                rr[i] = F[b, i] - G[i]
            _cholesky_solve(M, rr, YDD[b])

    # the same loop twice: threads over cases for batches, none for a single run (a thread
    # pool per evaluation costs more than the case and stalls when another process holds a
    # core; prange is range in a serial compile)
    _batch_accel = njit(cache=True, parallel=True)(_batch_accel_py)
    _batch_accel_serial = njit(cache=True)(_batch_accel_py)


#: batches smaller than this run the serial kernel (threads only where a batch amortises them)
PARALLEL_MIN_CASES = 32


def _args(k: dict) -> tuple:
    return (k["V0"], *k["DV"], k["A"], k["KC"], k["coef"], k["Ns"], k["q0"], k["offs"], *k["W"],
            k["gw"], *k["Kall"], k["pair_i"], k["pair_j"], k["theta"], k["psi"], k["g"],
            k["q_lo"], k["nq"], k["pay"], k["Jp"], k["Nmax"])


def accelerations_numba(packed: dict, y: np.ndarray, yd: np.ndarray, F: np.ndarray,
                        ) -> np.ndarray:
    """ÿ = M⁻¹ (F − G) for batch-first y, yd, F (B, n); NaN rows where M is not positive
    definite (the truncated model outside its range: caught as divergence)."""
    out = np.empty_like(y)
    kernel = _batch_accel if y.shape[0] >= PARALLEL_MIN_CASES else _batch_accel_serial
    kernel(np.ascontiguousarray(y), np.ascontiguousarray(yd), np.ascontiguousarray(F),
                 *_args(packed), out)
    return out


def dynamics_numba(model, packed: dict, y: np.ndarray, yd: np.ndarray):
    """M (B, n, n) and G (B, n) (velocity, gravity, elastic and damping terms), batch-first."""
    B, n = y.shape
    M = np.zeros((B, n, n))
    G = np.zeros((B, n))
    k = packed
    _batch(np.ascontiguousarray(y), np.ascontiguousarray(yd), *_args(k), M, G)
    return M, G
