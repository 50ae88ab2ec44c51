"""The nonlinear chain's straightforward per-case kernel (plain Python): the form of the
equations in ``flexsim.model.chain_nl``'s docstring written directly, node by node, with
allocations and dense products.  The oracle of the fast compiled kernel ``_case``
(``tests/test_chain_nl_compiled.py``); too slow for anything else."""

from __future__ import annotations

import numpy as np

from flexsim.model.chain_nl import NLChain, _cross, _rot_step, _scal


def _case_reference(n, l, base, exact, constrained, g, P, G, mp, Jp,
                    Ny, Nz, qoff, thi, dPy, dPz, wts, Qm, Fw, cAB, cAE, cBB, cBE, phiBy, phiBz,
                    Km, Cm, y, yd, M, Gv, Bm, out):
    """M (n, n), G (n,), B (n, p) of one case into the given arrays; out (4 + 2l,): gravity
    potential [J], end point (3) [m], tip deflections per link.

    The straightforward form of the equations (module docstring), plain Python, never
    compiled: the oracle of the fast kernel ``_case`` (``_evaluate_reference``; tested equal
    to round-off)."""
    K = P * G
    for a in range(n):
        Gv[a] = 0.0
        for b in range(n):
            M[a, b] = 0.0
        for b in range(Bm.shape[1]):
            Bm[a, b] = 0.0
    p0 = 1 if base else 0
    tmp = np.zeros(3)
    # base body (turntable): R_y(ψ)
    Rb = np.eye(3)
    wb = np.zeros(3)
    Jwb = np.zeros((3, n))
    awb = np.zeros(3)
    cpsi = np.zeros(n)
    if base:
        cpsi[0] = 1.0
        _rot_step(Rb, wb, Jwb, awb, 1, 1.0, y[0], yd[0], cpsi)
        Bm[0, 0] = 1.0
    # previous end section (starts as the base)
    RE = Rb.copy()
    wE = wb.copy()
    JwE = Jwb.copy()
    awE = awb.copy()
    Pp = np.zeros(3)
    JP = np.zeros((3, n))
    aP = np.zeros(3)
    aP[1] = g          # gravity as a uniform upward acceleration of the base (d'Alembert)
    Vg = 0.0
    cvec = np.zeros(n)
    rho = np.zeros((K, 3))
    rhod = np.zeros((K, 3))
    rhodd = np.zeros((K, 3))
    Nmax = dPy.shape[2] + dPz.shape[2]
    Xi = np.zeros((K, 3, Nmax))
    dd = np.zeros((K, 3))
    ddot = np.zeros((K, 3))
    dd0 = np.zeros((K, 3))
    Tq = np.zeros((K, 3, Nmax))
    cum = np.zeros(3)
    cumd = np.zeros(3)
    cumdd = np.zeros(3)
    cumX = np.zeros((3, Nmax))
    v1 = np.zeros(3)
    v2 = np.zeros(3)
    v3 = np.zeros(3)
    for j in range(l):
        ny, nz = Ny[j], Nz[j]
        N = ny + nz
        o = qoff[j]
        aB = 0.0
        aE = 0.0
        bB = 0.0
        bE = 0.0
        aBd = 0.0
        aEd = 0.0
        bBd = 0.0
        bEd = 0.0
        for a in range(n):
            aB += cAB[j, a] * y[a]
            aE += cAE[j, a] * y[a]
            bB += cBB[j, a] * y[a]
            bE += cBE[j, a] * y[a]
            aBd += cAB[j, a] * yd[a]
            aEd += cAE[j, a] * yd[a]
            bBd += cBB[j, a] * yd[a]
            bEd += cBE[j, a] * yd[a]
        # link frame R_j, ω_j, J_ω, α⁰ and the joint axis
        if constrained:
            R = RE.copy()
            w = wE.copy()
            Jw = JwE.copy()
            aw = awE.copy()
            ax0, ax1, ax2 = RE[0, 2], RE[1, 2], RE[2, 2]
            Jprev = JwE.copy()
            for a in range(n):
                cvec[a] = cAB[j, a]
                if j > 0:
                    cvec[a] -= cAE[j - 1, a]
            cvec[thi[j]] += 1.0
            if j > 0:
                cvec[thi[j - 1]] -= 1.0
            gam = 0.0
            gamd = 0.0
            for a in range(n):
                gam += cvec[a] * y[a]
                gamd += cvec[a] * yd[a]
            _rot_step(R, w, Jw, aw, 2, 1.0, gam, gamd, cvec)
            _rot_step(R, w, Jw, aw, 1, 1.0, bB, bBd, cBB[j])
            _rot_step(R, w, Jw, aw, 2, -1.0, aB, aBd, cAB[j])
        else:
            R = Rb.copy()
            w = wb.copy()
            Jw = Jwb.copy()
            aw = awb.copy()
            ax0, ax1, ax2 = Rb[0, 2], Rb[1, 2], Rb[2, 2]
            Jprev = Jwb.copy() if j == 0 else JwE.copy()
            for a in range(n):
                cvec[a] = 0.0
            cvec[thi[j]] = 1.0
            _rot_step(R, w, Jw, aw, 2, 1.0, y[thi[j]], yd[thi[j]], cvec)
        # root section (for the joint torques): R_j R_z(α_B) R_y(−β_B)
        Rr = R.copy()
        wr = w.copy()
        Jwr = Jw.copy()
        awr = aw.copy()
        _rot_step(Rr, wr, Jwr, awr, 2, 1.0, aB, aBd, cAB[j])
        _rot_step(Rr, wr, Jwr, awr, 1, -1.0, bB, bBd, cBB[j])
        col = p0 + j
        for a in range(n):
            Bm[a, col] = (ax0 * (Jwr[0, a] - Jprev[0, a]) + ax1 * (Jwr[1, a] - Jprev[1, a])
                          + ax2 * (Jwr[2, a] - Jprev[2, a]))
        if base and j == 0 and not constrained:
            # the paper: T_ψ acts about the vertical on link 1 at the pin
            for a in range(n):
                Bm[a, 0] = Jwr[1, a]
        # tangent field at the nodes
        for i in range(K):
            al = 0.0
            ald = 0.0
            for c in range(ny):
                al += dPy[j, i, c] * y[o + c]
                ald += dPy[j, i, c] * yd[o + c]
            be = 0.0
            bed = 0.0
            for c in range(nz):
                be += dPz[j, i, c] * y[o + ny + c]
                bed += dPz[j, i, c] * yd[o + ny + c]
            if exact:
                ca, sa, cb, sb = np.cos(al), np.sin(al), np.cos(be), np.sin(be)
                d0, d1, d2 = ca * cb, sa * cb, sb
                da0, da1, da2 = -sa * cb, ca * cb, 0.0
                db0, db1, db2 = -ca * sb, -sa * sb, cb
                daa0, daa1, daa2 = -ca * cb, -sa * cb, 0.0
                dab0, dab1, dab2 = sa * sb, -ca * sb, 0.0
                dbb0, dbb1, dbb2 = -ca * cb, -sa * cb, -sb
            else:
                d0, d1, d2 = 1.0 - 0.5 * al * al - 0.5 * be * be, al, be
                da0, da1, da2 = -al, 1.0, 0.0
                db0, db1, db2 = -be, 0.0, 1.0
                daa0, daa1, daa2 = -1.0, 0.0, 0.0
                dab0, dab1, dab2 = 0.0, 0.0, 0.0
                dbb0, dbb1, dbb2 = -1.0, 0.0, 0.0
            dd[i, 0], dd[i, 1], dd[i, 2] = d0, d1, d2
            ddot[i, 0] = da0 * ald + db0 * bed
            ddot[i, 1] = da1 * ald + db1 * bed
            ddot[i, 2] = da2 * ald + db2 * bed
            dd0[i, 0] = daa0 * ald * ald + 2.0 * dab0 * ald * bed + dbb0 * bed * bed
            dd0[i, 1] = daa1 * ald * ald + 2.0 * dab1 * ald * bed + dbb1 * bed * bed
            dd0[i, 2] = daa2 * ald * ald + 2.0 * dab2 * ald * bed + dbb2 * bed * bed
            for c in range(ny):
                f = dPy[j, i, c]
                Tq[i, 0, c] = da0 * f
                Tq[i, 1, c] = da1 * f
                Tq[i, 2, c] = da2 * f
            for c in range(nz):
                f = dPz[j, i, c]
                Tq[i, 0, ny + c] = db0 * f
                Tq[i, 1, ny + c] = db1 * f
                Tq[i, 2, ny + c] = db2 * f
        # cumulative integrals from the joint end
        for k in range(3):
            cum[k] = 0.0
            cumd[k] = 0.0
            cumdd[k] = 0.0
            for c in range(N):
                cumX[k, c] = 0.0
        for p in range(P):
            b0 = p * G
            for gg in range(G):
                i = b0 + gg
                for k in range(3):
                    s0 = cum[k]
                    s1 = cumd[k]
                    s2 = cumdd[k]
                    for kk in range(G):
                        q_ = Qm[j, gg, kk]
                        s0 += q_ * dd[b0 + kk, k]
                        s1 += q_ * ddot[b0 + kk, k]
                        s2 += q_ * dd0[b0 + kk, k]
                    rho[i, k] = s0
                    rhod[i, k] = s1
                    rhodd[i, k] = s2
                    for c in range(N):
                        s = cumX[k, c]
                        for kk in range(G):
                            s += Qm[j, gg, kk] * Tq[b0 + kk, k, c]
                        Xi[i, k, c] = s
            for k in range(3):
                for kk in range(G):
                    f = Fw[j, kk]
                    cum[k] += f * dd[b0 + kk, k]
                    cumd[k] += f * ddot[b0 + kk, k]
                    cumdd[k] += f * dd0[b0 + kk, k]
                    for c in range(N):
                        cumX[k, c] += f * Tq[b0 + kk, k, c]
        # frame quantities in link coordinates
        wl = np.zeros(3)
        awl = np.zeros(3)
        aPl = np.zeros(3)
        for k in range(3):
            for m_ in range(3):
                wl[k] += R[m_, k] * w[m_]
                awl[k] += R[m_, k] * aw[m_]
                aPl[k] += R[m_, k] * aP[m_]
        # link sums: m, S, I_ρ, X1, X2, X3 and g1, g2, g3
        nb = 6 + N
        MM = np.zeros((nb, nb))
        gg_ = np.zeros(nb)
        last = j == l - 1
        n_nodes = K + (1 if (last and mp > 0.0) else 0)
        Hm = np.zeros((3, nb))
        Hm[0, 0] = 1.0
        Hm[1, 1] = 1.0
        Hm[2, 2] = 1.0
        for i in range(n_nodes):
            if i < K:
                wi = wts[j, i]
                r0, r1, r2 = rho[i, 0], rho[i, 1], rho[i, 2]
                rd0, rd1, rd2 = rhod[i, 0], rhod[i, 1], rhod[i, 2]
                rdd0, rdd1, rdd2 = rhodd[i, 0], rhodd[i, 1], rhodd[i, 2]
            else:
                wi = mp
                r0, r1, r2 = cum[0], cum[1], cum[2]
                rd0, rd1, rd2 = cumd[0], cumd[1], cumd[2]
                rdd0, rdd1, rdd2 = cumdd[0], cumdd[1], cumdd[2]
            # a⁰ = aP + α⁰ × ρ + ω × (ω × ρ) + 2 ω × ρ̇ + ρ̈⁰ (link frame)
            v1[0], v1[1], v1[2] = r0, r1, r2
            _cross(awl, v1, v2)
            a0 = aPl[0] + v2[0] + rdd0
            a1 = aPl[1] + v2[1] + rdd1
            a2 = aPl[2] + v2[2] + rdd2
            _cross(wl, v1, v2)
            _cross(wl, v2, v3)
            a0 += v3[0]
            a1 += v3[1]
            a2 += v3[2]
            v1[0], v1[1], v1[2] = rd0, rd1, rd2
            _cross(wl, v1, v2)
            a0 += 2.0 * v2[0]
            a1 += 2.0 * v2[1]
            a2 += 2.0 * v2[2]
            f0, f1, f2 = wi * a0, wi * a1, wi * a2
            # Jl = [I, −[ρ]×, Ξ] Z: rows of the 3 × nb node matrix
            # [ρ]× = [[0, −r2, r1], [r2, 0, −r0], [−r1, r0, 0]]
            Hm[0, 4], Hm[0, 5] = r2, -r1
            Hm[1, 3], Hm[1, 5] = -r2, r0
            Hm[2, 3], Hm[2, 4] = r1, -r0
            if i < K:
                for c in range(N):
                    Hm[0, 6 + c] = Xi[i, 0, c]
                    Hm[1, 6 + c] = Xi[i, 1, c]
                    Hm[2, 6 + c] = Xi[i, 2, c]
            else:
                for c in range(N):
                    Hm[0, 6 + c] = cumX[0, c]
                    Hm[1, 6 + c] = cumX[1, c]
                    Hm[2, 6 + c] = cumX[2, c]
            for a in range(nb):
                h0, h1, h2 = Hm[0, a], Hm[1, a], Hm[2, a]
                gg_[a] += h0 * f0 + h1 * f1 + h2 * f2
                for b in range(a, nb):
                    MM[a, b] += wi * (h0 * Hm[0, b] + h1 * Hm[1, b] + h2 * Hm[2, b])
            # gravity potential: g × height of the node (inertial y)
            hy = Pp[1] + R[1, 0] * r0 + R[1, 1] * r1 + R[1, 2] * r2
            Vg += wi * g * hy
        for a in range(nb):
            for b in range(a):
                MM[a, b] = MM[b, a]
        # Z = [Rᵀ J_P; Rᵀ J_ω; E]
        Z = np.zeros((nb, n))
        for a in range(n):
            for k in range(3):
                s = 0.0
                t_ = 0.0
                for m_ in range(3):
                    s += R[m_, k] * JP[m_, a]
                    t_ += R[m_, k] * Jw[m_, a]
                Z[k, a] = s
                Z[3 + k, a] = t_
        for c in range(N):
            Z[6 + c, o + c] = 1.0
        Y = MM @ Z
        M += Z.T @ Y
        for a in range(n):
            s = 0.0
            for b in range(nb):
                s += Z[b, a] * gg_[b]
            Gv[a] += s
        # elastic and damping forces
        for c in range(N):
            s = 0.0
            for d in range(N):
                s += Km[j, c, d] * y[o + d] + Cm[j, c, d] * yd[o + d]
            Gv[o + c] += s
        # next joint point P ← P + R ρ_E, its Jacobian and a⁰
        Rr_ = np.zeros(3)
        Rrd = np.zeros(3)
        Rrdd = np.zeros(3)
        for k in range(3):
            for m_ in range(3):
                Rr_[k] += R[k, m_] * cum[m_]
                Rrd[k] += R[k, m_] * cumd[m_]
                Rrdd[k] += R[k, m_] * cumdd[m_]
        _cross(aw, Rr_, v2)
        _cross(w, Rr_, v1)
        _cross(w, v1, v3)
        _cross(w, Rrd, tmp)
        for k in range(3):
            aP[k] += v2[k] + v3[k] + 2.0 * tmp[k] + Rrdd[k]
            Pp[k] += Rr_[k]
        # J_P ← J_P − [Rρ_E]× J_ω + R Ξ_E E
        for a in range(n):
            j0, j1, j2 = Jw[0, a], Jw[1, a], Jw[2, a]
            JP[0, a] -= Rr_[1] * j2 - Rr_[2] * j1
            JP[1, a] -= Rr_[2] * j0 - Rr_[0] * j2
            JP[2, a] -= Rr_[0] * j1 - Rr_[1] * j0
        for c in range(N):
            for k in range(3):
                s = 0.0
                for m_ in range(3):
                    s += R[k, m_] * cumX[m_, c]
                JP[k, o + c] += s
        # end section R_E = R R_z(α_E) R_y(−β_E)
        RE = R.copy()
        wE = w.copy()
        JwE = Jw.copy()
        awE = aw.copy()
        _rot_step(RE, wE, JwE, awE, 2, 1.0, aE, aEd, cAE[j])
        _rot_step(RE, wE, JwE, awE, 1, -1.0, bE, bEd, cBE[j])
        if last and Jp > 0.0:
            # payload rotary inertia diag(0, 0, J) in the end section
            wbz = 0.0
            abz = 0.0
            wbx = 0.0
            wby = 0.0
            for m_ in range(3):
                wbx += RE[m_, 0] * wE[m_]
                wby += RE[m_, 1] * wE[m_]
                wbz += RE[m_, 2] * wE[m_]
                abz += RE[m_, 2] * awE[m_]
            Jz = np.zeros(n)
            for a in range(n):
                Jz[a] = RE[0, 2] * JwE[0, a] + RE[1, 2] * JwE[1, a] + RE[2, 2] * JwE[2, a]
            # I α⁰ + ω × I ω: z row only matters in Jzᵀ(·); x, y rows: ω × (0,0,J ω_z)
            Jx = np.zeros(n)
            Jy = np.zeros(n)
            for a in range(n):
                Jx[a] = RE[0, 0] * JwE[0, a] + RE[1, 0] * JwE[1, a] + RE[2, 0] * JwE[2, a]
                Jy[a] = RE[0, 1] * JwE[0, a] + RE[1, 1] * JwE[1, a] + RE[2, 1] * JwE[2, a]
            tx = wby * Jp * wbz
            ty = -wbx * Jp * wbz
            tz = Jp * abz
            for a in range(n):
                Gv[a] += Jx[a] * tx + Jy[a] * ty + Jz[a] * tz
                for b in range(n):
                    M[a, b] += Jp * Jz[a] * Jz[b]
        if last:
            out[0] = Vg
            out[1], out[2], out[3] = Pp[0], Pp[1], Pp[2]
            # tip deflections in the frame of the last link
        # per-link tip deflection in its frame: φ(x_B)·q + ρ_E
        tyv = cum[1]
        tzv = cum[2]
        for c in range(ny):
            tyv += phiBy[j, c] * y[o + c]
        for c in range(nz):
            tzv += phiBz[j, c] * y[o + ny + c]
        if 4 + 2 * j + 1 < out.shape[0]:
            out[4 + 2 * j] = tyv
            out[5 + 2 * j] = tzv


def evaluate_reference(m: NLChain, y: np.ndarray, yd: np.ndarray) -> dict[str, np.ndarray]:
    """``chain_nl.evaluate`` by ``_case_reference``."""
    y = np.atleast_2d(np.asarray(y, float))
    yd = np.atleast_2d(np.asarray(yd, float))
    B = y.shape[0]
    Ms = np.empty((B, m.n, m.n))
    Gs = np.empty((B, m.n))
    Bs = np.empty((B, m.n, m.n_joints))
    outs = np.zeros((B, 4 + 2 * m.n_links))
    for b in range(B):
        _case_reference(*_scal(m), *m.arrays(), y[b].copy(), yd[b].copy(), Ms[b], Gs[b],
                        Bs[b], outs[b])
    return {"M": Ms, "G": Gs, "B": Bs, "gravity": outs[:, 0], "end": outs[:, 1:4],
            "tip_deflection": outs[:, 4::2], "tip_deflection_out": outs[:, 5::2]}
