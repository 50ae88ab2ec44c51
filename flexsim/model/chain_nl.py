"""The modal chain beyond the paper's simplifications (issue 15): exact kinematics, the full
kinetic energy and the orientation constraints of Eq. 13 at every revolute joint.

Same links, admissible functions, coordinates y = [ψ?, θ_1..θ_l, q_1, .., q_l] and stiffness
½ qᵀ k q (Eq. 41) as ``flexsim.model.chain``; what changes is how a material point moves.

**Field** (``kinematics``).  The modes describe the rotation of the cross-sections relative to
the link frame, α(x) = φ'_y(x)·q_y in the plane and β(x) = φ'_z(x)·q_z out of it, and the
inextensible centre line is placed by integrating its tangent from the joint end B:

    ρ(x) = ∫_{x_B}^{x} d(α, β) dξ,  d = (cos α cos β, sin α cos β, sin β)        ("exact")
    d = (1 − ½α² − ½β², α, β)                                              ("second-order")

The second-order tangent is the paper's field (Eqs. 35-37: x e1 + φ q e2 − ½ G q q e1); the
exact one adds the third-order term −⅙∫α³ and everything above it.  The cross-section at x is
rotated by Q(x) = R_z(α) R_y(−β) from the link frame (Q e_x = d).

**Frames and joints** (``orientation_constraints``).  Link j's frame R_j has its origin at the
joint point P_j (the previous link's end, Eq. 50).  With the constraints (Eq. 13, Section II:
"the coordinates to be eliminated should be the corresponding rotation angles of the j + 1th
body frame") the root section of link j is the previous end section turned about that
section's joint axis z by the joint angle, Q_B,j = R_E,j−1 R_z(γ_j), so

    R_j = R_E,j−1 R_z(γ_j) R_y(β_B) R_z(−α_B),   R_E,j = R_j R_z(α_E) R_y(−β_E),
    γ_j = θ_j + α_B,j − θ_j−1 − α_E,j−1                                          (Eq. 27)

(R_E,0 the base: R_y(ψ) with a base rotation, else I).  The joint then passes every rotation
of the previous end section — out-of-plane slope and the twist it becomes on an angled next
link — but the one about its own axis.  In the plane R_j = R_z(θ_j): θ_j keeps its meaning of
absolute frame angle, and the encoder reading γ_j is exactly the joint rotation.  Without the
constraints (the paper's simplification, below Eq. 49) R_j = R_y(ψ) R_z(θ_j).

**Kinetic energy** (always the full one here): K = ½ Σ_j ∫ |ṙ|² dm + the payload's rotary
term, exact for the field.  The equations are Kane's form of Lagrange's equations,

    Σ_nodes w_i J_iᵀ (J_i ÿ + a⁰_i + g e_y) + Σ_payload J_ωᵀ (I_b α⁰ + ω × I_b ω)
        + k q + c q̇ = B(y) T,                                                    (Eqs. 18-22)

with J_i = ∂r_i/∂y, a⁰_i = J̇_i ẏ the velocity-product acceleration of node i, by quadrature
over fixed Gauss-Legendre nodes per link (``quadrature``: panels × 6 points; positions at the
nodes from the panel's Lagrange integration matrix, so ρ, its partials Ξ = ∂ρ/∂q and a⁰ cost
O(nodes × points × modes)).  Per link the node sums reduce to a (6+N)² generalised mass of the
frame translation, rotation and modal rates (the floating-frame form with the deformation
field evaluated exactly), assembled as Zᵀ 𝕄 Z.  The payload is a point mass at the last end E
plus a rotary inertia J about that section's z axis (as in ``flexsim.model.exact``).

**Joint torques** act between the bodies about the joint axis: B(y) column j is
axis_jᵀ (J_ω,root_j − J_ω,prev_j) — with the constraints exactly ∂γ_j/∂y (constant); the base
torque T_ψ about the vertical y (with the constraints on the turntable: ∂ψ/∂y).

Everything per case is one compiled function (``_case``, numba ``cache=True``); the same
Python function is the fallback when numba is missing.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from flexsim.model.beam import BeamModes

try:  # pragma: no cover - exercised when numba is present
    from numba import njit, prange
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

#: Gauss points per quadrature panel.
POINTS_PER_PANEL = 6


def default_panels(n_modes: int) -> int:
    """Quadrature panels per link for a link with ``n_modes`` modes per direction: the
    kinetic energy to ~5e-7 relative at tip slopes of 0.5 rad with 3 modes (tested against a
    fine quadrature; 8 panels: 6e-9) — far below the modal truncation error."""
    return max(4, n_modes + 1)


# --- constants -----------------------------------------------------------------------------

def _panel_rules(G: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Legendre points t (G,), weights w (G,) on [−1, 1] and the integration matrix
    Q (G, G): ∫_{−1}^{t_g} f ≈ Σ_k Q_gk f(t_k), exact for polynomials of degree G − 1."""
    from numpy.polynomial import legendre as leg

    t, w = leg.leggauss(G)
    V = leg.legvander(t, G - 1)
    C = np.linalg.inv(V)                     # column k: Legendre coefficients of ℓ_k
    Q = np.empty((G, G))
    for k in range(G):
        Q[:, k] = leg.legval(t, leg.legint(C[:, k], lbnd=-1.0))
    return t, w, Q


@dataclass(frozen=True)
class NLChain:
    """Constant data of the nonlinear chain (one arm; links padded to common sizes)."""

    n: int
    n_links: int
    base_rotation: bool
    exact: bool
    constrained: bool
    gravity: float
    panels: int
    points: int
    Ny: np.ndarray          # (l,) in-plane modes per link
    Nz: np.ndarray          # (l,) out-of-plane modes
    qoff: np.ndarray        # (l,) index of the link's first modal coordinate in y
    theta_idx: np.ndarray   # (l,)
    dPy: np.ndarray         # (l, K, Nymax) φ'_y at the nodes
    dPz: np.ndarray         # (l, K, Nzmax)
    wts: np.ndarray         # (l, K) node masses [kg]
    Qm: np.ndarray          # (l, G, G) panel integration matrices [m]
    Fw: np.ndarray          # (l, G) full-panel weights [m]
    cAB: np.ndarray         # (l, n) α_B = cAB·y, α_E, β_B, β_E likewise
    cAE: np.ndarray
    cBB: np.ndarray
    cBE: np.ndarray
    phiBy: np.ndarray       # (l, Nymax) φ_y(x_B), for the tip deflection in the frame
    phiBz: np.ndarray
    K: np.ndarray           # (l, Nmax, Nmax) stiffness, C damping
    C: np.ndarray
    payload_mass: float
    payload_inertia: float

    @property
    def n_joints(self) -> int:
        return self.n_links + (1 if self.base_rotation else 0)

    def arrays(self) -> tuple:
        return (self.Ny, self.Nz, self.qoff, self.theta_idx, self.dPy, self.dPz, self.wts,
                self.Qm, self.Fw, self.cAB, self.cAE, self.cBB, self.cBE, self.phiBy,
                self.phiBz, self.K, self.C)


def nl_chain(modes: list[tuple[BeamModes, BeamModes | None]], stiffness: list[np.ndarray],
             damping: list[np.ndarray], base_rotation: bool, gravity: float,
             payload_mass: float = 0.0, payload_inertia: float = 0.0, exact: bool = True,
             constrained: bool = True, panels: int | None = None) -> NLChain:
    """Build the constants from each link's in-plane and out-of-plane modes and its k, c
    (``flexsim.model.chain.link_integrals``: the same Eq. 41 stiffness and modal damping)."""
    l = len(modes)
    p0 = 1 if base_rotation else 0
    Ny = np.array([my.n for my, _ in modes], np.int64)
    Nz = np.array([(mz.n if mz is not None else 0) for _, mz in modes], np.int64)
    n = p0 + l + int(Ny.sum() + Nz.sum())
    qoff = (p0 + l + np.concatenate([[0], np.cumsum(Ny + Nz)[:-1]])).astype(np.int64)
    P = panels or default_panels(int(max(Ny.max(), Nz.max(), 1)))
    G = POINTS_PER_PANEL
    t, w, Q = _panel_rules(G)
    K = P * G
    nym, nzm = max(int(Ny.max()), 1), max(int(Nz.max()), 1)
    Nm = max(int((Ny + Nz).max()), 1)
    dPy = np.zeros((l, K, nym))
    dPz = np.zeros((l, K, nzm))
    wts = np.zeros((l, K))
    Qm = np.zeros((l, G, G))
    Fw = np.zeros((l, G))
    cAB, cAE, cBB, cBE = (np.zeros((l, n)) for _ in range(4))
    phiBy, phiBz = np.zeros((l, nym)), np.zeros((l, nzm))
    Km, Cm = np.zeros((l, Nm, Nm)), np.zeros((l, Nm, Nm))
    for j, (my, mz) in enumerate(modes):
        lo, hi = my.x_range
        h = (hi - lo) / P
        x = (lo + h * (np.arange(P)[:, None] + 0.5 * (t[None, :] + 1.0))).ravel()
        wts[j] = my.mass_per_length * np.tile(0.5 * h * w, P)
        Qm[j] = 0.5 * h * Q
        Fw[j] = 0.5 * h * w
        o = qoff[j]
        if my.n:
            dPy[j, :, :my.n] = my.phi(x, 1).T
            cAB[j, o:o + my.n] = my.phi(lo, 1)[:, 0]
            cAE[j, o:o + my.n] = my.phi(hi, 1)[:, 0]
            phiBy[j, :my.n] = my.phi(lo)[:, 0]
        if mz is not None and mz.n:
            oz = o + my.n
            dPz[j, :, :mz.n] = mz.phi(x, 1).T
            cBB[j, oz:oz + mz.n] = mz.phi(lo, 1)[:, 0]
            cBE[j, oz:oz + mz.n] = mz.phi(hi, 1)[:, 0]
            phiBz[j, :mz.n] = mz.phi(lo)[:, 0]
        N = int(Ny[j] + Nz[j])
        Km[j, :N, :N] = stiffness[j]
        Cm[j, :N, :N] = damping[j]
    return NLChain(
        n=n, n_links=l, base_rotation=base_rotation, exact=exact, constrained=constrained,
        gravity=float(gravity), panels=P, points=G, Ny=Ny, Nz=Nz, qoff=qoff,
        theta_idx=np.arange(p0, p0 + l, dtype=np.int64), dPy=dPy, dPz=dPz, wts=wts, Qm=Qm,
        Fw=Fw, cAB=cAB, cAE=cAE, cBB=cBB, cBE=cBE, phiBy=phiBy, phiBz=phiBz, K=Km, C=Cm,
        payload_mass=float(payload_mass), payload_inertia=float(payload_inertia))


# --- the per-case kernel (plain Python that numba compiles) ---------------------------------

def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


def _rot_step(R, w, Jw, aw, axis, sgn, ang, rate, cvec, tmp):
    """R ← R R_axis(sgn·ang) for an angle ang = cvec·y with rate anġ: the angular velocity,
    its Jacobian and the velocity-product angular acceleration follow (module docstring)."""
    u0, u1, u2 = R[0, axis], R[1, axis], R[2, axis]
    r = sgn * rate
    # aw += r (w × u) with the angular velocity before this rotation
    aw[0] += r * (w[1] * u2 - w[2] * u1)
    aw[1] += r * (w[2] * u0 - w[0] * u2)
    aw[2] += r * (w[0] * u1 - w[1] * u0)
    w[0] += r * u0
    w[1] += r * u1
    w[2] += r * u2
    n = cvec.shape[0]
    for a in range(n):
        ca = sgn * cvec[a]
        if ca != 0.0:
            Jw[0, a] += u0 * ca
            Jw[1, a] += u1 * ca
            Jw[2, a] += u2 * ca
    c, s = np.cos(sgn * ang), np.sin(sgn * ang)
    i1, i2 = (axis + 1) % 3, (axis + 2) % 3
    for r_ in range(3):
        a1, a2 = R[r_, i1], R[r_, i2]
        tmp[r_] = a1
        R[r_, i1] = c * a1 + s * a2
        R[r_, i2] = -s * a1 + c * a2


def _case(n, l, base, exact, constrained, g, P, G, mp, Jp,
          Ny, Nz, qoff, thi, dPy, dPz, wts, Qm, Fw, cAB, cAE, cBB, cBE, phiBy, phiBz, Km, Cm,
          y, yd, M, Gv, Bm, out):
    """M (n, n), G (n,), B (n, p) of one case into the given arrays; out (8,): gravity
    potential [J], tip position (3) [m] and spare slots."""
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
        _rot_step(Rb, wb, Jwb, awb, 1, 1.0, y[0], yd[0], cpsi, tmp)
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
            _rot_step(R, w, Jw, aw, 2, 1.0, gam, gamd, cvec, tmp)
            _rot_step(R, w, Jw, aw, 1, 1.0, bB, bBd, cBB[j], tmp)
            _rot_step(R, w, Jw, aw, 2, -1.0, aB, aBd, cAB[j], tmp)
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
            _rot_step(R, w, Jw, aw, 2, 1.0, y[thi[j]], yd[thi[j]], cvec, tmp)
        # root section (for the joint torques): R_j R_z(α_B) R_y(−β_B)
        Rr = R.copy()
        wr = w.copy()
        Jwr = Jw.copy()
        awr = aw.copy()
        _rot_step(Rr, wr, Jwr, awr, 2, 1.0, aB, aBd, cAB[j], tmp)
        _rot_step(Rr, wr, Jwr, awr, 1, -1.0, bB, bBd, cBB[j], tmp)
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
        _rot_step(RE, wE, JwE, awE, 2, 1.0, aE, aEd, cAE[j], tmp)
        _rot_step(RE, wE, JwE, awE, 1, -1.0, bE, bEd, cBE[j], tmp)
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


def _batch(n, l, base, exact, constrained, g, P, G, mp, Jp, arrs, Y, YD, Ms, Gs, Bs, outs):
    (Ny, Nz, qoff, thi, dPy, dPz, wts, Qm, Fw, cAB, cAE, cBB, cBE, phiBy, phiBz, Km,
     Cm) = arrs
    for b in range(Y.shape[0]):
        _case(n, l, base, exact, constrained, g, P, G, mp, Jp, Ny, Nz, qoff, thi, dPy, dPz,
              wts, Qm, Fw, cAB, cAE, cBB, cBE, phiBy, phiBz, Km, Cm, Y[b], YD[b], Ms[b],
              Gs[b], Bs[b], outs[b])


def _accel_batch(n, l, base, exact, constrained, g, P, G, mp, Jp, arrs, Y, YD, T, Fx, Acc,
                 Pw):
    """ÿ (B, n) = M⁻¹ (B T + F_x − G) and the power (B T + F_x)ᵀ ẏ for each case."""
    (Ny, Nz, qoff, thi, dPy, dPz, wts, Qm, Fw, cAB, cAE, cBB, cBE, phiBy, phiBz, Km,
     Cm) = arrs
    p = T.shape[1]
    for b in prange(Y.shape[0]):
        M = np.empty((n, n))
        Gv = np.empty(n)
        Bm = np.empty((n, p))
        out = np.empty(4 + 2 * l)
        _case(n, l, base, exact, constrained, g, P, G, mp, Jp, Ny, Nz, qoff, thi, dPy, dPz,
              wts, Qm, Fw, cAB, cAE, cBB, cBE, phiBy, phiBz, Km, Cm, Y[b], YD[b], M, Gv, Bm,
              out)
        rhs = np.empty(n)
        pw = 0.0
        for a in range(n):
            s = Fx[b, a]
            for k in range(p):
                s += Bm[a, k] * T[b, k]
            pw += s * YD[b, a]
            rhs[a] = s - Gv[a]
        Pw[b] = pw
        # Cholesky solve (NaN when M is not positive definite)
        Lc = np.zeros((n, n))
        ok = True
        for i in range(n):
            for k in range(i + 1):
                s = M[i, k]
                for m_ in range(k):
                    s -= Lc[i, m_] * Lc[k, m_]
                if i == k:
                    if s <= 0.0:
                        ok = False
                        s = 1.0
                    Lc[i, i] = np.sqrt(s)
                else:
                    Lc[i, k] = s / Lc[k, k]
        z = np.empty(n)
        for i in range(n):
            s = rhs[i]
            for m_ in range(i):
                s -= Lc[i, m_] * z[m_]
            z[i] = s / Lc[i, i]
        for i in range(n - 1, -1, -1):
            s = z[i]
            for m_ in range(i + 1, n):
                s -= Lc[m_, i] * Acc[b, m_]
            Acc[b, i] = s / Lc[i, i]
        if not ok:
            for i in range(n):
                Acc[b, i] = np.nan


if HAVE_NUMBA and os.environ.get("FLEXSIM_NO_NUMBA", "").strip() in ("", "0"):
    _cross = njit(cache=True, inline="always")(_cross)
    _rot_step = njit(cache=True)(_rot_step)
    _case = njit(cache=True)(_case)
    _batch = njit(cache=True)(_batch)
    _accel_batch_par = njit(cache=True, parallel=True)(_accel_batch)
    _accel_batch = njit(cache=True)(_accel_batch)
else:  # pragma: no cover
    _accel_batch_par = _accel_batch


# --- batch entry points --------------------------------------------------------------------

def _scal(m: NLChain) -> tuple:
    return (m.n, m.n_links, m.base_rotation, m.exact, m.constrained, m.gravity, m.panels,
            m.points, m.payload_mass, m.payload_inertia)


def evaluate(m: NLChain, y: np.ndarray, yd: np.ndarray) -> dict[str, np.ndarray]:
    """M (B, n, n), G (B, n), B (B, n, p), the gravity potential (B,) [J], the end point of
    the last link (B, 3) in F_ψ... inertial [m] and the tip deflections in each link's frame
    (B, l) in and out of plane, for y, ẏ (B, n)."""
    y = np.ascontiguousarray(np.atleast_2d(y), float)
    yd = np.ascontiguousarray(np.atleast_2d(yd), float)
    B = y.shape[0]
    Ms = np.empty((B, m.n, m.n))
    Gs = np.empty((B, m.n))
    Bs = np.empty((B, m.n, m.n_joints))
    outs = np.zeros((B, 4 + 2 * m.n_links))
    _batch(*_scal(m), m.arrays(), y, yd, Ms, Gs, Bs, outs)
    return {"M": Ms, "G": Gs, "B": Bs, "gravity": outs[:, 0], "end": outs[:, 1:4],
            "tip_deflection": outs[:, 4::2], "tip_deflection_out": outs[:, 5::2]}


def accelerations(m: NLChain, y: np.ndarray, yd: np.ndarray, T: np.ndarray,
                  F: np.ndarray | None = None, parallel: bool = False,
                  ) -> tuple[np.ndarray, np.ndarray]:
    """ÿ (B, n) from M ÿ = B T + F − G and the input power (B T + F)ᵀ ẏ (B,) [W]; joint
    torques T (B, p) [N m], further generalised forces F (B, n) (point torquers, Eq. 30).
    NaN rows where M is not positive definite."""
    y = np.ascontiguousarray(y, float)
    yd = np.ascontiguousarray(yd, float)
    B = y.shape[0]
    T = np.ascontiguousarray(np.broadcast_to(T, (B, m.n_joints)), float)
    F = (np.zeros((B, m.n)) if F is None
         else np.ascontiguousarray(np.broadcast_to(F, (B, m.n)), float))
    acc = np.empty_like(y)
    pw = np.empty(B)
    fn = _accel_batch_par if parallel else _accel_batch
    fn(*_scal(m), m.arrays(), y, yd, T, F, acc, pw)
    return acc, pw


def stiffness_matrix(m: NLChain) -> np.ndarray:
    """The block-diagonal elastic stiffness (n, n) of all links (Eq. 41)."""
    K = np.zeros((m.n, m.n))
    for j in range(m.n_links):
        o, N = int(m.qoff[j]), int(m.Ny[j] + m.Nz[j])
        K[o:o + N, o:o + N] = m.K[j, :N, :N]
    return K


def frequencies(m: NLChain, y: np.ndarray) -> np.ndarray:
    """Elastic frequencies [rad/s] linearised at rest at configuration y (n,), joints free,
    no gravity stiffness (as ``flexsim.build_chain.chain_frequencies``)."""
    from scipy.linalg import eigh

    y = np.atleast_2d(y)
    M = evaluate(m, y, np.zeros_like(y))["M"][0]
    lam = eigh(stiffness_matrix(m), M, eigvals_only=True)
    n_rigid = m.n_joints
    return np.sqrt(np.clip(lam[n_rigid:], 0.0, None))


def encoder_matrix(m: NLChain) -> np.ndarray:
    """E (p, n): the encoder readings q = E y, [ψ?, γ_1, .., γ_l] (Eq. 27; with the
    orientation constraints γ_j is exactly the joint's rotation)."""
    p0 = 1 if m.base_rotation else 0
    E = np.zeros((m.n_joints, m.n))
    if p0:
        E[0, 0] = 1.0
    for j in range(m.n_links):
        E[p0 + j] += m.cAB[j]
        E[p0 + j, m.theta_idx[j]] += 1.0
        if j > 0:
            E[p0 + j] -= m.cAE[j - 1]
            E[p0 + j, m.theta_idx[j - 1]] -= 1.0
    return E


def modal_index(m: NLChain) -> np.ndarray:
    """The coordinates of y that are modal (link 1 in-plane, out-of-plane, link 2, ...)."""
    return np.concatenate([np.arange(int(o), int(o + ny + nz)) for o, ny, nz in
                           zip(m.qoff, m.Ny, m.Nz)]).astype(int)
