"""Lanes for the general nonlinear chain (issue 26): ``LANES`` cases of a batch integrated side
by side, each case the bits of its run alone on ``flexsim.model.chain_nl._run`` (tested).

``_case_lanes`` is ``chain_nl._case`` (exact or second-order field, the full kinetic energy,
with or without the orientation constraints of Eq. 13; Eqs. 18-22, 27, 50) with every per-case
quantity given a last axis over the lanes, so that the loops over the lanes compile to SIMD
instructions; per case it runs the same IEEE operations in the same order (neither kernel is
compiled with fastmath: a contraction or a reassociation depends on the shape of the code LLVM
sees, and so would the bits).  Per case the one-case kernel chooses, per link, the polynomial
sin/cos of the section angles at the nodes or libm's (``chain_nl._case``: libm where the link is
bent beyond 45° anywhere); the lanes make the same choice per lane and link.

What the lanes share: the arm (one ``NLChain``: the sweep batches the nonlinear chain's cases per
arm, ``flexsim.sweep.plan.structure_key``), hence the nonzero pattern of the joint Jacobians;
``_case`` assembles Zᵀ 𝕄 Z on the columns where a case's J_P or J_ω is not zero, the lanes on
the columns where one lane's is.  A column that is zero in a lane adds exact zeros there
(+0 to sums that never are −0), so the bits are the same for every finite evaluation; only
in a lane's first non-finite evaluation (a diverging case) could NaN land in other entries —
its state is not finite either way, and it stops at the same check.

``run_lanes`` has ``chain_nl._run``'s contract (the same arguments, records and ``done``): the
cases lo <= b < hi in blocks of ``LANES``; the last block's unused lanes repeat its first case
and write nothing.  A case whose state is not finite at a check (every max(record_every, 50)
steps and at the last) ends there with its own ``done``, as alone (``record_and_check``); its
lane is zeroed and the others go on.  ``chain_nl.integrate`` takes this path for batches of at
least ``MIN_CASES`` cases once the kernel is compiled, or once a process's batches are big
enough to pay for its compile (``use_lanes``); a single run never does.  Importing this module
needs numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from flexsim.model.chain_numba import block_torques
from flexsim.model.kernel_policy import BORROWED, not_cached
from flexsim.model.rk4_numba import rk4_stage_lanes
from flexsim.model.single_link_lanes import _solve_lanes
from flexsim.model.single_link_nl import _C, _QUARTER_PI, _S

#: cases side by side, a compile-time constant of the kernels (their loops over the lanes of a
#: known trip count: no remainder loops; ``docs/notes-issue26c.md`` measured 16, 32 and 64 with
#: the count read from the arrays; with the constant, per lane and evaluation of ``_case_lanes``
#: on the Fig. 2 arm, medians of 7: 16 lanes 4.5 µs, 32 lanes 3.0 µs, 64 lanes 2.3 µs, 128
#: lanes as 64)
LANES = 64
#: batches from this size run in lanes (``use_lanes``): a part-filled block of 24 still beats
#: the one-case loop (measured per evaluation, best of 12: 32 lanes 7.7 µs per case, the
#: one-case kernel 13.3 µs; 32 x 7.7 < 24 x 13.3; 64 lanes, about 2.5 µs per case:
#: 64 x 2.5 < 24 x 13.3)
MIN_CASES = 24
#: case-steps after which a process's batches run in lanes even where their kernel is not in
#: numba's disk cache yet (``use_lanes``; the compile's cost over the per-case-step saving)
COMPILE_PAYS = 2_000_000
#: case-steps of this process's batches (at least ``MIN_CASES`` cases) that ran on the
#: one-case kernel because the lanes' was not compiled (``use_lanes``)
_cold_work = [0]


def use_lanes(B: int, n_steps: int) -> bool:
    """Whether ``chain_nl.integrate`` runs a batch of B cases in lanes: B >= ``MIN_CASES``,
    and their kernel compiled already, or this process's batches that ran without it, this one
    included, worth ``COMPILE_PAYS`` case-steps (rent, then buy: a cold sweep too small to pay
    for the compile never compiles it).  Either path gives the same bits."""
    if B < MIN_CASES:
        return False
    if _run_blocks.signatures or not not_cached(_run_blocks):
        return True
    _cold_work[0] += B * max(int(n_steps), 0)
    return _cold_work[0] >= COMPILE_PAYS


@njit(cache=True)
def lane_workspace(n, l, K, Nm, p, W):
    """Scratch of ``_case_lanes`` for W cases (``chain_nl._workspace`` with a lane axis)."""
    nb = 6 + Nm
    L = 9 + 3 * Nm
    return (np.zeros((23, 3, W)), np.zeros((4, 3, 3, W)), np.zeros((5, 3, n, W)),
            np.zeros((L, K, W)), np.zeros((L, K + 1, W)), np.zeros((nb, nb, W)),
            np.zeros((nb, W)), np.zeros((6, n, W)), np.zeros((nb, n, W)), np.zeros(n, np.int64),
            np.zeros((3, n, W)), np.zeros((n, n, W)), np.zeros((n, W)), np.zeros((n, p, W)),
            np.zeros((4 + 2 * l, W)), np.zeros((32, W)), np.zeros((8, K, W)),
            np.zeros((3, K + 1, W)))


@njit(cache=True, **BORROWED)
def _rot_lanes(R, w, Jw, aw, axis, sgn, ang, rate, cvec, cs):
    """``chain_nl._rot_step`` per lane: R (3, 3, W), w, aw (3, W), Jw (3, n, W), ang and
    rate (W,); W = ``LANES``; cs (2, W) scratch: the cosines and sines (libm's, as
    ``_rot_step``), then R's update in loops of their own (they vectorise)."""
    n = cvec.shape[0]
    W = LANES
    for lane in range(W):
        u0, u1, u2 = R[0, axis, lane], R[1, axis, lane], R[2, axis, lane]
        r = sgn * rate[lane]
        w0, w1, w2 = w[0, lane], w[1, lane], w[2, lane]
        aw[0, lane] += r * (w1 * u2 - w2 * u1)
        aw[1, lane] += r * (w2 * u0 - w0 * u2)
        aw[2, lane] += r * (w0 * u1 - w1 * u0)
        w[0, lane] = w0 + r * u0
        w[1, lane] = w1 + r * u1
        w[2, lane] = w2 + r * u2
    for a in range(n):
        ca = sgn * cvec[a]
        if ca != 0.0:
            for lane in range(W):
                Jw[0, a, lane] += R[0, axis, lane] * ca
                Jw[1, a, lane] += R[1, axis, lane] * ca
                Jw[2, a, lane] += R[2, axis, lane] * ca
    i1, i2 = (axis + 1) % 3, (axis + 2) % 3
    cw, sw = cs[0], cs[1]
    for lane in range(W):
        a = sgn * ang[lane]
        cw[lane] = np.cos(a)
        sw[lane] = np.sin(a)
    for r_ in range(3):
        for lane in range(W):
            a1, a2 = R[r_, i1, lane], R[r_, i2, lane]
            R[r_, i1, lane] = cw[lane] * a1 + sw[lane] * a2
            R[r_, i2, lane] = -sw[lane] * a1 + cw[lane] * a2


@njit(cache=True, **BORROWED)
def _copy_lanes(R0, w0, J0, a0, R1, w1, J1, a1):
    """``chain_nl._copy_frame`` of every lane (W = ``LANES``)."""
    W = LANES
    for r in range(3):
        for lane in range(W):
            w1[r, lane] = w0[r, lane]
            a1[r, lane] = a0[r, lane]
        for c in range(3):
            for lane in range(W):
                R1[r, c, lane] = R0[r, c, lane]
        for c in range(J0.shape[1]):
            for lane in range(W):
                J1[r, c, lane] = J0[r, c, lane]


@njit(cache=True, **BORROWED)
def _case_lanes(n, l, base, exact, constrained, g, P, G, mp, Jp, arrs, xs, ws):
    """``chain_nl._case`` of the lanes' states xs (S, W) (y = xs[:n], ẏ = xs[n:2n]): M, G,
    B and out into ws's (``lane_workspace``: ws[11], ws[12], ws[13], ws[14]), per lane the
    one-case kernel's bits; W = ``LANES`` (the workspace's and xs's last axis)."""
    (Ny, Nz, qoff, thi, dPy, dPz, wts, Qm, Fw, cAB, cAE, cBB, cBE, phiBy, phiBz, Km, Cm,
     cG, cpsi, jrows, jcoef) = arrs
    (V3, R3, J3, FI, CI, MM, gg, Zr, Yz, act, Jv, M, Gv, Bm, out, sc, AB, FN) = ws
    W = LANES
    K = P * G
    p = Bm.shape[1]
    for a in range(n):
        for lane in range(W):
            Gv[a, lane] = 0.0
        for b in range(a + 1):
            for lane in range(W):
                M[a, b, lane] = 0.0
        for b in range(p):
            for lane in range(W):
                Bm[a, b, lane] = 0.0
    p0 = 1 if base else 0
    Rb, RE, R, Rr = R3[0], R3[1], R3[2], R3[3]
    Jwb, JwE, Jw, Jwr, JP = J3[0], J3[1], J3[2], J3[3], J3[4]
    wb, awb, wE, awE, w, aw, wr, awr = V3[0], V3[1], V3[2], V3[3], V3[4], V3[5], V3[6], V3[7]
    Pp, aP, tmp, wl, awl, aPl = V3[8], V3[9], V3[10], V3[14], V3[15], V3[16]
    cum, cumd, cumdd, Rr_, Rrd, Rrdd = V3[17], V3[18], V3[19], V3[20], V3[21], V3[22]
    aB, aE, bB, bE, aBd, aEd, bBd, bEd = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5], sc[6], sc[7]
    gam, gamd, Vg, amx, bmx = sc[8], sc[9], sc[10], sc[11], sc[12]
    ms, S0, S1, S2 = sc[14], sc[15], sc[16], sc[17]
    I00, I11, I22, I01, I02, I12 = sc[18], sc[19], sc[20], sc[21], sc[22], sc[23]
    F0, F1, F2, T0, T1, T2 = sc[24], sc[25], sc[26], sc[27], sc[28], sc[29]
    csw = sc[30:32]      # (``_rot_lanes``'s cosines and sines)
    ax = V3[10]          # (tmp: the joint axis until the next joint point)
    for r in range(3):
        for lane in range(W):
            wb[r, lane] = 0.0
            awb[r, lane] = 0.0
            Pp[r, lane] = 0.0
            aP[r, lane] = 0.0
        for c in range(3):
            for lane in range(W):
                Rb[r, c, lane] = 1.0 if r == c else 0.0
        for a in range(n):
            for lane in range(W):
                Jwb[r, a, lane] = 0.0
                JP[r, a, lane] = 0.0
    if base:
        _rot_lanes(Rb, wb, Jwb, awb, 1, 1.0, xs[0], xs[n], cpsi, csw)
        for lane in range(W):
            Bm[0, 0, lane] = 1.0
    _copy_lanes(Rb, wb, Jwb, awb, RE, wE, JwE, awE)
    for lane in range(W):
        aP[1, lane] = g
        Vg[lane] = 0.0
    for j in range(l):
        ny, nz = Ny[j], Nz[j]
        N = ny + nz
        o = qoff[j]
        for lane in range(W):
            aB[lane] = 0.0
            aE[lane] = 0.0
            bB[lane] = 0.0
            bE[lane] = 0.0
            aBd[lane] = 0.0
            aEd[lane] = 0.0
            bBd[lane] = 0.0
            bEd[lane] = 0.0
        for a in range(n):
            c1, c2, c3, c4 = cAB[j, a], cAE[j, a], cBB[j, a], cBE[j, a]
            for lane in range(W):
                y_, yd_ = xs[a, lane], xs[n + a, lane]
                aB[lane] += c1 * y_
                aE[lane] += c2 * y_
                bB[lane] += c3 * y_
                bE[lane] += c4 * y_
                aBd[lane] += c1 * yd_
                aEd[lane] += c2 * yd_
                bBd[lane] += c3 * yd_
                bEd[lane] += c4 * yd_
        if constrained:
            _copy_lanes(RE, wE, JwE, awE, R, w, Jw, aw)
            for lane in range(W):
                ax[0, lane], ax[1, lane] = RE[0, 2, lane], RE[1, 2, lane]
                ax[2, lane] = RE[2, 2, lane]
                gam[lane] = 0.0
                gamd[lane] = 0.0
            for a in range(n):
                cg = cG[j, a]
                for lane in range(W):
                    gam[lane] += cg * xs[a, lane]
                    gamd[lane] += cg * xs[n + a, lane]
            _rot_lanes(R, w, Jw, aw, 2, 1.0, gam, gamd, cG[j], csw)
            _rot_lanes(R, w, Jw, aw, 1, 1.0, bB, bBd, cBB[j], csw)
            _rot_lanes(R, w, Jw, aw, 2, -1.0, aB, aBd, cAB[j], csw)
        else:
            _copy_lanes(Rb, wb, Jwb, awb, R, w, Jw, aw)
            for lane in range(W):
                ax[0, lane], ax[1, lane] = Rb[0, 2, lane], Rb[1, 2, lane]
                ax[2, lane] = Rb[2, 2, lane]
            t_ = thi[j]
            _rot_lanes(R, w, Jw, aw, 2, 1.0, xs[t_], xs[n + t_], cG[j], csw)
        _copy_lanes(R, w, Jw, aw, Rr, wr, Jwr, awr)
        _rot_lanes(Rr, wr, Jwr, awr, 2, 1.0, aB, aBd, cAB[j], csw)
        _rot_lanes(Rr, wr, Jwr, awr, 1, -1.0, bB, bBd, cBB[j], csw)
        col = p0 + j
        for a in range(n):
            for lane in range(W):
                Bm[a, col, lane] = (ax[0, lane] * (Jwr[0, a, lane] - JwE[0, a, lane])
                                    + ax[1, lane] * (Jwr[1, a, lane] - JwE[1, a, lane])
                                    + ax[2, lane] * (Jwr[2, a, lane] - JwE[2, a, lane]))
        if base and j == 0 and not constrained:
            for a in range(n):
                for lane in range(W):
                    Bm[a, 0, lane] = Jwr[1, a, lane]
        # the section angles at the nodes: AB = [α, α̇, β, β̇, cos α, sin α, cos β, sin β]
        for i in range(K):
            for lane in range(W):
                AB[0, i, lane] = 0.0
                AB[1, i, lane] = 0.0
                AB[2, i, lane] = 0.0
                AB[3, i, lane] = 0.0
            for c in range(ny):
                f = dPy[j, i, c]
                for lane in range(W):
                    AB[0, i, lane] += f * xs[o + c, lane]
                    AB[1, i, lane] += f * xs[n + o + c, lane]
            for c in range(nz):
                f = dPz[j, i, c]
                for lane in range(W):
                    AB[2, i, lane] += f * xs[o + ny + c, lane]
                    AB[3, i, lane] += f * xs[n + o + ny + c, lane]
        if exact:
            for lane in range(W):
                amx[lane] = 0.0
                bmx[lane] = 0.0
            s1, s2, s3, s4, s5, s6 = _S
            c1, c2, c3, c4, c5, c6 = _C
            # one stored row per loop (a loop that stores several does not vectorise)
            for i in range(K):
                for lane in range(W):
                    amx[lane] = max(amx[lane], abs(AB[0, i, lane]))
                for lane in range(W):
                    bmx[lane] = max(bmx[lane], abs(AB[2, i, lane]))
                for h in range(2):
                    xr, sr, cr = AB[2 * h, i], AB[5 + 2 * h, i], AB[4 + 2 * h, i]
                    for lane in range(W):
                        x = xr[lane]
                        z = x * x
                        sr[lane] = x + x * z * (s1 + z * (s2 + z * (s3 + z * (s4 + z * (
                            s5 + z * s6)))))
                    for lane in range(W):
                        x = xr[lane]
                        z = x * x
                        r = c1 + z * (c2 + z * (c3 + z * (c4 + z * (c5 + z * c6))))
                        cr[lane] = 1.0 - 0.5 * z + z * z * r
            for lane in range(W):
                if not (amx[lane] <= _QUARTER_PI and bmx[lane] <= _QUARTER_PI):
                    for i in range(K):
                        AB[4, i, lane] = np.cos(AB[0, i, lane])
                        AB[5, i, lane] = np.sin(AB[0, i, lane])
                        AB[6, i, lane] = np.cos(AB[2, i, lane])
                        AB[7, i, lane] = np.sin(AB[2, i, lane])
            # the tangent field FI[col, i] = [d, ḋ, d̈⁰, ∂d/∂q_c ..] (``_case``'s rows)
            for i in range(K):
                ald, bed = AB[1, i], AB[3, i]
                ca, sa, cb, sb = AB[4, i], AB[5, i], AB[6, i], AB[7, i]
                for r_ in range(9):          # one stored row per loop
                    dst = FI[r_, i]
                    if r_ == 0:
                        for lane in range(W):
                            dst[lane] = ca[lane] * cb[lane]
                    elif r_ == 1:
                        for lane in range(W):
                            dst[lane] = sa[lane] * cb[lane]
                    elif r_ == 2:
                        for lane in range(W):
                            dst[lane] = sb[lane]
                    elif r_ == 3:
                        for lane in range(W):
                            dst[lane] = ((-sa[lane] * cb[lane]) * ald[lane]
                                         + (-ca[lane] * sb[lane]) * bed[lane])
                    elif r_ == 4:
                        for lane in range(W):
                            dst[lane] = ((ca[lane] * cb[lane]) * ald[lane]
                                         + (-sa[lane] * sb[lane]) * bed[lane])
                    elif r_ == 5:
                        for lane in range(W):
                            dst[lane] = cb[lane] * bed[lane]
                    elif r_ == 6:
                        for lane in range(W):
                            dst[lane] = (-ca[lane] * cb[lane] * ald[lane] * ald[lane]
                                         + 2.0 * (sa[lane] * sb[lane]) * ald[lane] * bed[lane]
                                         - ca[lane] * cb[lane] * bed[lane] * bed[lane])
                    elif r_ == 7:
                        for lane in range(W):
                            dst[lane] = (-sa[lane] * cb[lane] * ald[lane] * ald[lane]
                                         + 2.0 * (-ca[lane] * sb[lane]) * ald[lane] * bed[lane]
                                         - sa[lane] * cb[lane] * bed[lane] * bed[lane])
                    else:
                        for lane in range(W):
                            dst[lane] = -sb[lane] * bed[lane] * bed[lane]
                for c in range(ny):
                    f = dPy[j, i, c]
                    for lane in range(W):
                        sa, cb, ca = AB[5, i, lane], AB[6, i, lane], AB[4, i, lane]
                        FI[9 + 3 * c, i, lane] = (-sa * cb) * f
                        FI[10 + 3 * c, i, lane] = (ca * cb) * f
                        FI[11 + 3 * c, i, lane] = 0.0
                for c in range(ny, N):
                    f = dPz[j, i, c - ny]
                    for lane in range(W):
                        ca, sa, cb, sb = (AB[4, i, lane], AB[5, i, lane], AB[6, i, lane],
                                          AB[7, i, lane])
                        FI[9 + 3 * c, i, lane] = (-ca * sb) * f
                        FI[10 + 3 * c, i, lane] = (-sa * sb) * f
                        FI[11 + 3 * c, i, lane] = cb * f
        else:
            for i in range(K):
                for lane in range(W):
                    al, ald = AB[0, i, lane], AB[1, i, lane]
                    be, bed = AB[2, i, lane], AB[3, i, lane]
                    FI[0, i, lane] = 1.0 - 0.5 * al * al - 0.5 * be * be
                    FI[1, i, lane] = al
                    FI[2, i, lane] = be
                    FI[3, i, lane] = -al * ald + -be * bed
                    FI[4, i, lane] = ald
                    FI[5, i, lane] = bed
                    FI[6, i, lane] = -ald * ald - bed * bed
                    FI[7, i, lane] = 0.0
                    FI[8, i, lane] = 0.0
                for c in range(ny):
                    f = dPy[j, i, c]
                    for lane in range(W):
                        FI[9 + 3 * c, i, lane] = -AB[0, i, lane] * f
                        FI[10 + 3 * c, i, lane] = 1.0 * f
                        FI[11 + 3 * c, i, lane] = 0.0
                for c in range(ny, N):
                    f = dPz[j, i, c - ny]
                    for lane in range(W):
                        FI[9 + 3 * c, i, lane] = -AB[2, i, lane] * f
                        FI[10 + 3 * c, i, lane] = 0.0 * f
                        FI[11 + 3 * c, i, lane] = 1.0 * f
        # cumulative integrals from the joint end: CI[col, i] = [ρ, ρ̇, ρ̈⁰, Ξ], the end in K
        # (``_case``'s running sums, each in its order: CI_K + q_0 F_0 + q_1 F_1 + ..; the
        # z part of an in-plane mode's Ξ is +0 there, set here)
        L = 9 + 3 * N
        if G == 6:
            Qj, Fj = Qm[j], Fw[j]
            w0, w1, w2, w3, w4, w5 = Fj[0], Fj[1], Fj[2], Fj[3], Fj[4], Fj[5]
            for col in range(L):
                if col >= 9 and (col - 9) % 3 == 2 and (col - 9) // 3 < ny:
                    for i in range(K + 1):
                        for lane in range(W):
                            CI[col, i, lane] = 0.0
                    continue
                Fc, Cc = FI[col], CI[col]
                e = Cc[K]
                for lane in range(W):
                    e[lane] = 0.0
                for p_ in range(P):
                    b0 = p_ * 6
                    f0, f1, f2 = Fc[b0], Fc[b0 + 1], Fc[b0 + 2]
                    f3, f4, f5 = Fc[b0 + 3], Fc[b0 + 4], Fc[b0 + 5]
                    # one stored row per loop (so that the lanes vectorise), e last
                    for gg_ in range(7):
                        if gg_ < 6:
                            q0, q1, q2 = Qj[gg_, 0], Qj[gg_, 1], Qj[gg_, 2]
                            q3, q4, q5 = Qj[gg_, 3], Qj[gg_, 4], Qj[gg_, 5]
                            dst = Cc[b0 + gg_]
                        else:
                            q0, q1, q2, q3, q4, q5 = w0, w1, w2, w3, w4, w5
                            dst = e
                        for lane in range(W):
                            dst[lane] = (e[lane] + q0 * f0[lane] + q1 * f1[lane]
                                         + q2 * f2[lane] + q3 * f3[lane] + q4 * f4[lane]
                                         + q5 * f5[lane])
        else:
            for col in range(L):
                for lane in range(W):
                    CI[col, K, lane] = 0.0
                for p_ in range(P):
                    b0 = p_ * G
                    for gg_ in range(G):
                        i = b0 + gg_
                        for lane in range(W):
                            CI[col, i, lane] = CI[col, K, lane]
                        for kk in range(G):
                            q_ = Qm[j, gg_, kk]
                            for lane in range(W):
                                CI[col, i, lane] += q_ * FI[col, b0 + kk, lane]
                    for kk in range(G):
                        f = Fw[j, kk]
                        for lane in range(W):
                            CI[col, K, lane] += f * FI[col, b0 + kk, lane]
        for k in range(3):
            for lane in range(W):
                cum[k, lane] = CI[k, K, lane]
                cumd[k, lane] = CI[3 + k, K, lane]
                cumdd[k, lane] = CI[6 + k, K, lane]
        for k in range(3):
            for lane in range(W):
                wl[k, lane] = (R[0, k, lane] * w[0, lane] + R[1, k, lane] * w[1, lane]
                               + R[2, k, lane] * w[2, lane])
                awl[k, lane] = (R[0, k, lane] * aw[0, lane] + R[1, k, lane] * aw[1, lane]
                                + R[2, k, lane] * aw[2, lane])
                aPl[k, lane] = (R[0, k, lane] * aP[0, lane] + R[1, k, lane] * aP[1, lane]
                                + R[2, k, lane] * aP[2, lane])
        # the moments of the nodes (the payload the last node of the last link)
        nb = 6 + N
        for a in range(6, nb):
            for lane in range(W):
                gg[a, lane] = 0.0
            for b in range(nb):
                for lane in range(W):
                    MM[b, a, lane] = 0.0
        last = j == l - 1
        n_nodes = K + 1 if (last and mp > 0.0) else K
        for k in range(14, 30):
            for lane in range(W):
                sc[k, lane] = 0.0
        # the nodes' inertial forces f = w_i a_i (``_case``'s a, f) and their moments about the
        # frame, one stored row per loop (a loop that stores several does not vectorise),
        # each summed over the nodes in their order
        for i in range(n_nodes):
            wi = wts[j, i] if i < K else mp
            p0r, p1r, p2r = CI[0, i], CI[1, i], CI[2, i]
            d0r, d1r, d2r = CI[3, i], CI[4, i], CI[5, i]
            for lane in range(W):
                wl0, wl1, wl2 = wl[0, lane], wl[1, lane], wl[2, lane]
                a0 = (aPl[0, lane] + (awl[1, lane] * p2r[lane] - awl[2, lane] * p1r[lane])
                      + CI[6, i, lane])
                c1 = wl2 * p0r[lane] - wl0 * p2r[lane]
                c2 = wl0 * p1r[lane] - wl1 * p0r[lane]
                a0 += wl1 * c2 - wl2 * c1
                a0 += 2.0 * (wl1 * d2r[lane] - wl2 * d1r[lane])
                FN[0, i, lane] = wi * a0
            for lane in range(W):
                wl0, wl1, wl2 = wl[0, lane], wl[1, lane], wl[2, lane]
                a1 = (aPl[1, lane] + (awl[2, lane] * p0r[lane] - awl[0, lane] * p2r[lane])
                      + CI[7, i, lane])
                c0 = wl1 * p2r[lane] - wl2 * p1r[lane]
                c2 = wl0 * p1r[lane] - wl1 * p0r[lane]
                a1 += wl2 * c0 - wl0 * c2
                a1 += 2.0 * (wl2 * d0r[lane] - wl0 * d2r[lane])
                FN[1, i, lane] = wi * a1
            for lane in range(W):
                wl0, wl1, wl2 = wl[0, lane], wl[1, lane], wl[2, lane]
                a2 = (aPl[2, lane] + (awl[0, lane] * p1r[lane] - awl[1, lane] * p0r[lane])
                      + CI[8, i, lane])
                c0 = wl1 * p2r[lane] - wl2 * p1r[lane]
                c1 = wl2 * p0r[lane] - wl0 * p2r[lane]
                a2 += wl0 * c1 - wl1 * c0
                a2 += 2.0 * (wl0 * d1r[lane] - wl1 * d0r[lane])
                FN[2, i, lane] = wi * a2
            fn0, fn1, fn2 = FN[0, i], FN[1, i], FN[2, i]
            for lane in range(W):
                ms[lane] += wi
            for lane in range(W):
                S0[lane] += wi * p0r[lane]
            for lane in range(W):
                S1[lane] += wi * p1r[lane]
            for lane in range(W):
                S2[lane] += wi * p2r[lane]
            for lane in range(W):
                I00[lane] += wi * (p0r[lane] * p0r[lane])
            for lane in range(W):
                I11[lane] += wi * (p1r[lane] * p1r[lane])
            for lane in range(W):
                I22[lane] += wi * (p2r[lane] * p2r[lane])
            for lane in range(W):
                I01[lane] += wi * (p0r[lane] * p1r[lane])
            for lane in range(W):
                I02[lane] += wi * (p0r[lane] * p2r[lane])
            for lane in range(W):
                I12[lane] += wi * (p1r[lane] * p2r[lane])
            for lane in range(W):
                F0[lane] += fn0[lane]
            for lane in range(W):
                F1[lane] += fn1[lane]
            for lane in range(W):
                F2[lane] += fn2[lane]
            for lane in range(W):
                T0[lane] += p1r[lane] * fn2[lane] - p2r[lane] * fn1[lane]
            for lane in range(W):
                T1[lane] += p2r[lane] * fn0[lane] - p0r[lane] * fn2[lane]
            for lane in range(W):
                T2[lane] += p0r[lane] * fn1[lane] - p1r[lane] * fn0[lane]
            # an in-plane mode's Ξ has a zero z part: its terms left out (``chain_nl._case``)
            for c in range(N):
                q = 6 + c
                if c < ny:
                    for lane in range(W):
                        r0, r1, r2 = CI[0, i, lane], CI[1, i, lane], CI[2, i, lane]
                        x0, x1 = CI[9 + 3 * c, i, lane], CI[10 + 3 * c, i, lane]
                        MM[0, q, lane] += wi * x0
                        MM[1, q, lane] += wi * x1
                        MM[3, q, lane] -= wi * (r2 * x1)
                        MM[4, q, lane] += wi * (r2 * x0)
                        MM[5, q, lane] += wi * (r0 * x1 - r1 * x0)
                        gg[q, lane] += x0 * FN[0, i, lane] + x1 * FN[1, i, lane]
                    for d in range(c, N):
                        for lane in range(W):
                            MM[q, 6 + d, lane] += wi * (
                                CI[9 + 3 * c, i, lane] * CI[9 + 3 * d, i, lane]
                                + CI[10 + 3 * c, i, lane] * CI[10 + 3 * d, i, lane])
                    continue
                for lane in range(W):
                    r0, r1, r2 = CI[0, i, lane], CI[1, i, lane], CI[2, i, lane]
                    x0, x1 = CI[9 + 3 * c, i, lane], CI[10 + 3 * c, i, lane]
                    x2 = CI[11 + 3 * c, i, lane]
                    MM[0, q, lane] += wi * x0
                    MM[1, q, lane] += wi * x1
                    MM[2, q, lane] += wi * x2
                    MM[3, q, lane] += wi * (r1 * x2 - r2 * x1)
                    MM[4, q, lane] += wi * (r2 * x0 - r0 * x2)
                    MM[5, q, lane] += wi * (r0 * x1 - r1 * x0)
                    gg[q, lane] += x0 * FN[0, i, lane] + x1 * FN[1, i, lane] + x2 * FN[2, i, lane]
                for d in range(c, N):
                    for lane in range(W):
                        MM[q, 6 + d, lane] += wi * (
                            CI[9 + 3 * c, i, lane] * CI[9 + 3 * d, i, lane]
                            + CI[10 + 3 * c, i, lane] * CI[10 + 3 * d, i, lane]
                            + CI[11 + 3 * c, i, lane] * CI[11 + 3 * d, i, lane])
        for lane in range(W):
            for a in range(6):
                for b in range(6):
                    MM[a, b, lane] = 0.0
            MM[0, 0, lane] = ms[lane]
            MM[1, 1, lane] = ms[lane]
            MM[2, 2, lane] = ms[lane]
            MM[0, 4, lane] = MM[4, 0, lane] = S2[lane]
            MM[0, 5, lane] = MM[5, 0, lane] = -S1[lane]
            MM[1, 3, lane] = MM[3, 1, lane] = -S2[lane]
            MM[1, 5, lane] = MM[5, 1, lane] = S0[lane]
            MM[2, 3, lane] = MM[3, 2, lane] = S1[lane]
            MM[2, 4, lane] = MM[4, 2, lane] = -S0[lane]
            MM[3, 3, lane] = I11[lane] + I22[lane]
            MM[4, 4, lane] = I00[lane] + I22[lane]
            MM[5, 5, lane] = I00[lane] + I11[lane]
            MM[3, 4, lane] = MM[4, 3, lane] = -I01[lane]
            MM[3, 5, lane] = MM[5, 3, lane] = -I02[lane]
            MM[4, 5, lane] = MM[5, 4, lane] = -I12[lane]
            gg[0, lane], gg[1, lane], gg[2, lane] = F0[lane], F1[lane], F2[lane]
            gg[3, lane], gg[4, lane], gg[5, lane] = T0[lane], T1[lane], T2[lane]
            Vg[lane] += g * (ms[lane] * Pp[1, lane] + R[1, 0, lane] * S0[lane]
                             + R[1, 1, lane] * S1[lane] + R[1, 2, lane] * S2[lane])
        # Z = [Rᵀ J_P; Rᵀ J_ω; E] on the columns where a lane's J_P or J_ω is not zero
        na = 0
        for a in range(n):
            nzc = False
            for lane in range(W):
                if (JP[0, a, lane] != 0.0 or JP[1, a, lane] != 0.0 or JP[2, a, lane] != 0.0
                        or Jw[0, a, lane] != 0.0 or Jw[1, a, lane] != 0.0
                        or Jw[2, a, lane] != 0.0):
                    nzc = True
            if nzc:
                act[na] = a
                for k in range(3):
                    for lane in range(W):
                        Zr[k, na, lane] = (R[0, k, lane] * JP[0, a, lane]
                                           + R[1, k, lane] * JP[1, a, lane]
                                           + R[2, k, lane] * JP[2, a, lane])
                        Zr[3 + k, na, lane] = (R[0, k, lane] * Jw[0, a, lane]
                                               + R[1, k, lane] * Jw[1, a, lane]
                                               + R[2, k, lane] * Jw[2, a, lane])
                na += 1
        for ia in range(na):
            for s in range(6):
                for lane in range(W):
                    acc = 0.0
                    for r in range(6):
                        acc += MM[s, r, lane] * Zr[r, ia, lane]
                    Yz[s, ia, lane] = acc
            for c in range(N):
                for lane in range(W):
                    acc = 0.0
                    for r in range(6):
                        acc += MM[r, 6 + c, lane] * Zr[r, ia, lane]
                    Yz[6 + c, ia, lane] = acc
        for ia in range(na):
            a = act[ia]
            for ib in range(ia + 1):
                b = act[ib]
                for lane in range(W):
                    acc = 0.0
                    for r in range(6):
                        acc += Zr[r, ia, lane] * Yz[r, ib, lane]
                    M[a, b, lane] += acc
            for lane in range(W):
                acc = 0.0
                for r in range(6):
                    acc += Zr[r, ia, lane] * gg[r, lane]
                Gv[a, lane] += acc
        for c in range(N):
            q = o + c
            for ib in range(na):
                b = act[ib]
                hi_, lo_ = max(q, b), min(q, b)
                for lane in range(W):
                    M[hi_, lo_, lane] += Yz[6 + c, ib, lane]
                if q == b:
                    for lane in range(W):
                        M[q, q, lane] += Yz[6 + c, ib, lane]
            for lane in range(W):
                M[q, q, lane] += MM[6 + c, 6 + c, lane]
            for d in range(c + 1, N):
                for lane in range(W):
                    M[o + d, q, lane] += MM[6 + c, 6 + d, lane]
            for lane in range(W):
                s = 0.0
                for d in range(N):
                    s += Km[j, c, d] * xs[o + d, lane] + Cm[j, c, d] * xs[n + o + d, lane]
                Gv[q, lane] += gg[6 + c, lane] + s
        # next joint point P ← P + R ρ_E, its Jacobian and a⁰
        for lane in range(W):
            for k in range(3):
                Rr_[k, lane] = (R[k, 0, lane] * cum[0, lane] + R[k, 1, lane] * cum[1, lane]
                                + R[k, 2, lane] * cum[2, lane])
                Rrd[k, lane] = (R[k, 0, lane] * cumd[0, lane] + R[k, 1, lane] * cumd[1, lane]
                                + R[k, 2, lane] * cumd[2, lane])
                Rrdd[k, lane] = (R[k, 0, lane] * cumdd[0, lane]
                                 + R[k, 1, lane] * cumdd[1, lane]
                                 + R[k, 2, lane] * cumdd[2, lane])
            p0_, p1_, p2_ = Rr_[0, lane], Rr_[1, lane], Rr_[2, lane]
            w0, w1, w2 = w[0, lane], w[1, lane], w[2, lane]
            # v2 = α⁰ × Rρ, v1 = ω × Rρ, v3 = ω × v1, tmp = ω × Rρ̇
            e0, e1, e2 = aw[0, lane], aw[1, lane], aw[2, lane]
            v20 = e1 * p2_ - e2 * p1_
            v21 = e2 * p0_ - e0 * p2_
            v22 = e0 * p1_ - e1 * p0_
            v10 = w1 * p2_ - w2 * p1_
            v11 = w2 * p0_ - w0 * p2_
            v12 = w0 * p1_ - w1 * p0_
            v30 = w1 * v12 - w2 * v11
            v31 = w2 * v10 - w0 * v12
            v32 = w0 * v11 - w1 * v10
            d0, d1, d2 = Rrd[0, lane], Rrd[1, lane], Rrd[2, lane]
            t0 = w1 * d2 - w2 * d1
            t1 = w2 * d0 - w0 * d2
            t2 = w0 * d1 - w1 * d0
            aP[0, lane] += v20 + v30 + 2.0 * t0 + Rrdd[0, lane]
            aP[1, lane] += v21 + v31 + 2.0 * t1 + Rrdd[1, lane]
            aP[2, lane] += v22 + v32 + 2.0 * t2 + Rrdd[2, lane]
            Pp[0, lane] += p0_
            Pp[1, lane] += p1_
            Pp[2, lane] += p2_
        for a in range(n):
            for lane in range(W):
                j0, j1, j2 = Jw[0, a, lane], Jw[1, a, lane], Jw[2, a, lane]
                JP[0, a, lane] -= Rr_[1, lane] * j2 - Rr_[2, lane] * j1
                JP[1, a, lane] -= Rr_[2, lane] * j0 - Rr_[0, lane] * j2
                JP[2, a, lane] -= Rr_[0, lane] * j1 - Rr_[1, lane] * j0
        for c in range(N):
            for k in range(3):
                for lane in range(W):
                    JP[k, o + c, lane] += (R[k, 0, lane] * CI[9 + 3 * c, K, lane]
                                           + R[k, 1, lane] * CI[10 + 3 * c, K, lane]
                                           + R[k, 2, lane] * CI[11 + 3 * c, K, lane])
        # end section R_E = R R_z(α_E) R_y(−β_E)
        _copy_lanes(R, w, Jw, aw, RE, wE, JwE, awE)
        _rot_lanes(RE, wE, JwE, awE, 2, 1.0, aE, aEd, cAE[j], csw)
        _rot_lanes(RE, wE, JwE, awE, 1, -1.0, bE, bEd, cBE[j], csw)
        if last and Jp > 0.0:
            # payload rotary inertia diag(0, 0, J) in the end section: I α⁰ + ω × I ω
            for lane in range(W):
                wbx = 0.0
                wby = 0.0
                wbz = 0.0
                abz = 0.0
                for m_ in range(3):
                    wbx += RE[m_, 0, lane] * wE[m_, lane]
                    wby += RE[m_, 1, lane] * wE[m_, lane]
                    wbz += RE[m_, 2, lane] * wE[m_, lane]
                    abz += RE[m_, 2, lane] * awE[m_, lane]
                tmp[0, lane] = wby * Jp * wbz
                tmp[1, lane] = -wbx * Jp * wbz
                tmp[2, lane] = Jp * abz
            for a in range(n):
                for lane in range(W):
                    jx = (RE[0, 0, lane] * JwE[0, a, lane] + RE[1, 0, lane] * JwE[1, a, lane]
                          + RE[2, 0, lane] * JwE[2, a, lane])
                    jy = (RE[0, 1, lane] * JwE[0, a, lane] + RE[1, 1, lane] * JwE[1, a, lane]
                          + RE[2, 1, lane] * JwE[2, a, lane])
                    jz = (RE[0, 2, lane] * JwE[0, a, lane] + RE[1, 2, lane] * JwE[1, a, lane]
                          + RE[2, 2, lane] * JwE[2, a, lane])
                    Jv[2, a, lane] = jz
                    Gv[a, lane] += jx * tmp[0, lane] + jy * tmp[1, lane] + jz * tmp[2, lane]
            for a in range(n):
                nzc = False
                for lane in range(W):
                    if Jv[2, a, lane] != 0.0:
                        nzc = True
                if nzc:
                    for b in range(a + 1):
                        for lane in range(W):
                            M[a, b, lane] += Jp * Jv[2, a, lane] * Jv[2, b, lane]
        if last:
            for lane in range(W):
                out[0, lane] = Vg[lane]
                out[1, lane] = Pp[0, lane]
                out[2, lane] = Pp[1, lane]
                out[3, lane] = Pp[2, lane]
        if 4 + 2 * j + 1 < out.shape[0]:
            for lane in range(W):
                tyv = cum[1, lane]
                tzv = cum[2, lane]
                for c in range(ny):
                    tyv += phiBy[j, c] * xs[o + c, lane]
                for c in range(nz):
                    tzv += phiBz[j, c] * xs[o + ny + c, lane]
                out[4 + 2 * j, lane] = tyv
                out[5 + 2 * j, lane] = tzv
    # hubs and joint friction: M += jcoef[0, r] s_r s_rᵀ, G += jcoef[1, r] s_r (s_r·ẏ)
    for r in range(jrows.shape[0]):
        jr = jcoef[0, r]
        if jr != 0.0:
            for a in range(n):
                sa = jrows[r, a]
                if sa != 0.0:
                    for b in range(a + 1):
                        f = jr * sa * jrows[r, b]
                        for lane in range(W):
                            M[a, b, lane] += f
        cr = jcoef[1, r]
        if cr != 0.0:
            for lane in range(W):
                s = 0.0
                for b in range(n):
                    s += jrows[r, b] * xs[n + b, lane]
                s *= cr
                for a in range(n):
                    Gv[a, lane] += s * jrows[r, a]
    # M's upper triangle: the mirror of the lower one (as ``chain_nl._case``)
    for a in range(n):
        for b in range(a):
            for lane in range(W):
                M[b, a, lane] = M[a, b, lane]


def run_lanes(lo: int, hi: int, x0: np.ndarray, steps: tuple, profiles: tuple, scal: tuple,
              arrs: tuple, X: np.ndarray, done: np.ndarray) -> None:
    """``chain_nl._run`` for the cases lo <= b < hi, ``LANES`` at a time (its contract: the
    same arguments, records and ``done``, per case the same bits): per block of cases the
    steps and stages per lane, each stage's derivative ``chain_nl._accel_case``'s
    (``_case_lanes``, B T + F_x, the input power, ``_solve_lanes``); after each step
    ``record_and_check`` per live lane (a lane whose state is not finite stops: its lane
    zeroed in the block).  This wrapper (Python, one call per chunk of cases on its thread)
    allocates the scratch; the compiled loops (``_run_blocks``) count no references
    (``kernel_policy.BORROWED``, as ``chain_nl._run``)."""
    n, l, base, exact, constrained, g, P, G, mp, Jp = scal
    S = x0.shape[1]
    p = profiles[0].shape[0]
    W = LANES
    _run_blocks(lo, hi, x0, steps, profiles, scal, arrs, X, done,
                lane_workspace(n, l, P * G, arrs[4].shape[2] + arrs[5].shape[2], p, W),
                np.empty((2, n, W)), np.empty((3, W)), np.empty((4, S, W)),
                np.empty(W, np.int64), np.empty(W, np.bool_), np.empty((p, W)), np.zeros(n))


@njit(cache=True, nogil=True, **BORROWED)
def _run_blocks(lo, hi, x0, steps, profiles, scal, arrs, X, done, ws, R2, V3, S4, ci, live,
                Tl, Fx):
    """``run_lanes``' loops in its scratch: ws ``lane_workspace``, R2 (2, n, W) the rhs and
    ÿ, V3 (3, W) the solve's scratch and the input power, S4 (4, S, W) the states x, xs,
    the RK4 sum and the stage derivative, ci (W,) the lanes' profile columns, live (W,),
    Tl (p, W) the stage torques, Fx (n,) zero."""
    dt, n_steps, re, chk, ca, cc, cb1, cb2 = steps
    kinds, PA, PT, tab_ptr, tab_t, tab_v = profiles
    n, l, base, exact, constrained, g, P, G, mp, Jp = scal
    S = x0.shape[1]
    p = kinds.shape[0]
    W = LANES
    M, Gv, Bm = ws[11], ws[12], ws[13]
    rhs, ydd = R2[0], R2[1]
    sv, bad, pw = V3[0], V3[1], V3[2]
    x, xs, acc, kb = S4[0], S4[1], S4[2], S4[3]
    half = 0.5 * dt
    for b0 in range(lo, hi, W):      # a block: the unused lanes repeat case b0, write nothing
        n_live = 0
        for lane in range(W):
            b = b0 + lane
            live[lane] = b < hi
            bb = b if live[lane] else b0
            ci[lane] = bb if PA.shape[1] > 1 else 0
            for i in range(S):
                x[i, lane] = x0[bb, i]
            if live[lane]:
                n_live += 1
                for i in range(S):
                    X[0, b, i] = x0[b, i]
                done[b] = n_steps
        for s in range(1, n_steps + 1):
            t = (s - 1) * dt
            tm = t + half
            for i in range(S):
                for lane in range(W):
                    xs[i, lane] = x[i, lane]
            for stg in range(4):
                ts = t if stg == 0 else (t + half if stg < 3 else t + dt)
                block_torques(ci, ts, tm, kinds, PA, PT, tab_ptr, tab_t, tab_v, Tl)
                _case_lanes(n, l, base, exact, constrained, g, P, G, mp, Jp, arrs, xs, ws)
                for lane in range(W):
                    pw[lane] = 0.0
                for a in range(n):           # ``_accel_case``: B T + F_x, its power, the rhs
                    for lane in range(W):
                        sv[lane] = Fx[a]
                    for k in range(p):
                        for lane in range(W):
                            sv[lane] += Bm[a, k, lane] * Tl[k, lane]
                    for lane in range(W):
                        pw[lane] += sv[lane] * xs[n + a, lane]
                        rhs[a, lane] = sv[lane] - Gv[a, lane]
                _solve_lanes(M, rhs, ydd, sv, bad)
                for a in range(n):
                    for lane in range(W):
                        kb[a, lane] = xs[n + a, lane]
                        kb[n + a, lane] = ydd[a, lane]
                for lane in range(W):
                    kb[2 * n, lane] = pw[lane]
                rk4_stage_lanes(stg, x, xs, acc, kb, ca, cc, cb1, cb2)
            if s % re == 0:                  # ``record_and_check`` per live lane
                for lane in range(W):
                    if live[lane]:
                        for i in range(S):
                            X[s // re, b0 + lane, i] = x[i, lane]
            if s % chk == 0 or s == n_steps:
                for lane in range(W):
                    ok = True
                    for i in range(S):
                        if not np.isfinite(x[i, lane]):
                            ok = False
                    if live[lane] and not ok:
                        done[b0 + lane] = s
                        live[lane] = False
                        n_live -= 1
                    if not ok:
                        for i in range(S):
                            x[i, lane] = 0.0
            if n_live == 0:
                break
