"""The chain engine (substructure synthesis, Eqs. 12-22, 31-53) against independent references."""

import numpy as np
import pytest
import sympy as sp

from flexsim.build import build
from flexsim.build_chain import chain_frequencies
from flexsim.drivers.simulate_chain import simulate_chain
from flexsim.model import single_link as sl
from flexsim.model.beam import beam_modes
from flexsim.model.chain import (
    accelerations,
    chain_model,
    dynamics,
    energy,
    link_integrals,
    mass_matrix,
    outputs,
    rhs,
)
from flexsim.model.integrals import G, modal_integrals
from flexsim.rk4 import integrate
from flexsim.scenario import load_scenario

RNG = np.random.default_rng(11)


@pytest.mark.parametrize("shape, stiffening, softening", [
    ("pinned-free", True, True), ("clamped-free", True, True), ("pinned-free", False, True),
    ("clamped-free", False, True)])
def test_single_link_equals_eqs_54_55(shape, stiffening, softening):
    my = beam_modes(shape, 4, 3.657, 4.015, 756.65)
    chain = chain_model([[link_integrals(my, None, None, stiffening=stiffening)]], False, 0.0)
    oracle = sl.single_link_model([modal_integrals(my)], [3.657], stiffening, softening)
    y, yd = 0.3 * RNG.normal(size=(5, 5)), RNG.normal(size=(5, 5))
    T = 50 * RNG.normal(size=(5, 1))
    ydd = accelerations(chain, y, yd, T)
    th_dd, u_dd = sl.accelerations(oracle, y[:, 1:], yd[:, 0], yd[:, 1:], T[:, 0])
    np.testing.assert_allclose(ydd[:, 0], th_dd, rtol=1e-11, atol=1e-11 * np.abs(th_dd).max())
    np.testing.assert_allclose(ydd[:, 1:], u_dd, rtol=1e-11, atol=1e-11 * np.abs(u_dd).max())


def _two_links(n1=3, n2=3, base=False, g=0.0, out=0, payload=0.0, J=0.0, L=(1.0, 0.8)):
    m1 = (beam_modes("pinned-free", n1, L[0], 2.0, 200.0),
          beam_modes("pinned-free", out, L[0], 2.0, 200.0) if out else None)
    m2 = (beam_modes("free-free", n2, L[1], 1.5, 150.0),
          beam_modes("free-free", out, L[1], 1.5, 150.0) if out else None)
    l1 = link_integrals(*m1, 300.0)
    l2 = link_integrals(*m2, 200.0, payload_mass=payload, payload_inertia=J)
    return chain_model([[l1, l2]], base, g), (m1, m2), (l1, l2)


def test_two_link_coefficients_of_eqs_52_53():
    """θ̈_1 bracket, [m_ij + m2 φ_1i(L1) φ_1j(L1)], [f_1i + m2 L1 φ_1i(L1)] and the stiffening
    bracket of u_1j (Eqs. 52-53), with link 2 undeformed, ψ = 0, gravity in the plane.

    Our θ is measured from the horizontal, the paper's from the vertical: its g cos θ_1 is our
    −g sin θ_1.  The paper's θ̈_1 bracket omits m2 (φ_1(L1)·u_1)², which the kinetic energy of
    link 2's mass carried by the deflected tip of link 1 contains (the same term gives the
    −m2 φ_1i(L1) φ_1j(L1) θ̇_1² softening printed in Eq. 53); we include it.
    """
    g = 9.81
    model, (m1, m2), (l1, l2) = _two_links(g=g)
    I1 = modal_integrals(m1[0])
    mass2, L1, L2 = 1.5 * 0.8, 1.0, 0.8
    u = 0.01 * RNG.normal(size=3)
    th1, th2, thd1, thd2 = 0.4, 1.1, 0.9, -1.3
    y = np.zeros((1, model.n))
    yd = np.zeros((1, model.n))
    y[0, :2] = th1, th2
    y[0, 2:5] = u
    yd[0, :2] = thd1, thd2
    M, Gv, _ = dynamics(model, y, yd)
    pL = I1.phi_tip
    GL = G(m1[0], L1)[0]
    S = I1.m - I1.h
    bracket = (I1.I_origin + mass2 * L1**2 + u @ S @ u - mass2 * L1 * u @ GL @ u
               + mass2 * (pL @ u) ** 2)
    assert M[0, 0, 0] == pytest.approx(bracket, rel=1e-12)
    # at u = 0: the mass coupling and the modal mass of link 1
    y0 = y.copy()
    y0[0, 2:5] = 0.0
    M0, _, _ = dynamics(model, y0, yd)
    np.testing.assert_allclose(M0[0, 2:5, 2:5], I1.m + mass2 * np.outer(pL, pL), atol=1e-12)
    np.testing.assert_allclose(M0[0, 2:5, 0], I1.f + mass2 * L1 * pL, atol=1e-12)
    # stiffening bracket: ∂G_u1 / ∂u_1 at u̇ = 0 (G is affine in u_1 at this order)
    C = np.empty((3, 3))
    for j in range(3):
        yp, ym = y0.copy(), y0.copy()
        yp[0, 2 + j] += 1e-3
        ym[0, 2 + j] -= 1e-3
        C[:, j] = (dynamics(model, yp, yd)[1][0, 2:5] - dynamics(model, ym, yd)[1][0, 2:5]) / 2e-3
    expected = (I1.k + (I1.h - I1.m) * thd1**2
                + mass2 * GL * (L1 * thd1**2 + 0.5 * L2 * thd2**2 * np.cos(th2 - th1)
                                - g * np.sin(th1))
                - mass2 * np.outer(pL, pL) * thd1**2 - g * np.sin(th1) * I1.e)
    np.testing.assert_allclose(C, expected, rtol=1e-7, atol=1e-7 * np.abs(expected).max())


def _brute_kinetic(links, modes, model, y, yd, nx=3001):
    """½ ∫ |ṙ|² dm of the exact displacement field (Eqs. 35, 42, 50) by quadrature."""
    def positions(yy):
        off = 1 if model.base_rotation else 0
        th = yy[off:off + 2]
        qi, origin, pts = off + 2, np.zeros(3), []
        for j, (L, (my, mz)) in enumerate(zip(links, modes)):
            q = yy[qi:qi + L.N_y + L.N_z]
            qi += L.N_y + L.N_z

            def p(x):
                uy = q[:L.N_y] @ my.phi(x)
                uz = q[L.N_y:] @ mz.phi(x) if L.N_z else 0 * x
                ux = -0.5 * np.einsum("a,pab,b->p", q[:L.N_y], G(my, x), q[:L.N_y])
                if L.N_z:
                    ux = ux - 0.5 * np.einsum("a,pab,b->p", q[L.N_y:], G(mz, x), q[L.N_y:])
                return np.stack([x + ux, uy, uz], -1)
            x = np.linspace(L.x_B, L.x_E, nx)
            c, s = np.cos(th[j]), np.sin(th[j])
            Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
            PB, PE = p(np.array([L.x_B]))[0], p(np.array([L.x_E]))[0]
            pts.append((origin + (p(x) - PB) @ Rz.T, x, my.mass_per_length))
            origin = origin + Rz @ (PE - PB)
        if model.base_rotation:
            c, s = np.cos(yy[0]), np.sin(yy[0])
            Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
            pts = [(r @ Ry.T, x, rho) for r, x, rho in pts]
        return pts
    h = 1e-6
    K = 0.0
    for (rp, x, rho), (rm, _, _) in zip(positions(y + h * yd), positions(y - h * yd)):
        K += 0.5 * rho * np.trapezoid((((rp - rm) / (2 * h)) ** 2).sum(-1), x)
    return K


@pytest.mark.parametrize("base, out", [(False, 0), (True, 2)])
def test_kinetic_energy_against_displacement_field(base, out):
    # truncated K (quadratic in modal coordinates) vs the exact field: the difference is cubic
    model, modes, links = _two_links(base=base, out=out)
    errs = []
    for eps in (1e-2, 1e-3):
        y, yd = eps * RNG.normal(size=model.n), eps * RNG.normal(size=model.n)
        y[model.theta_index], yd[model.theta_index] = [0.4, 1.1], [0.7, -0.5]
        if base:
            y[0], yd[0] = 0.3, 0.9
        K = 0.5 * yd @ mass_matrix(model, y[None])[0] @ yd
        errs.append(abs(K - _brute_kinetic(links, modes, model, y, yd)) / K)
    assert errs[1] < 2e-6 and errs[0] / errs[1] > 200  # ≥ cubic decrease (1000 ideal)


def _rigid_reference(base: bool, g: float, mp: float, Jp: float):
    """Hand Lagrangian of two uniform slender rods (+ tip mass, rotary inertia) with sympy."""
    L1, L2, r1, r2 = 1.0, 0.8, 2.0, 1.5
    psi, t1, t2, s = sp.symbols("psi t1 t2 s")
    dpsi, dt1, dt2 = sp.symbols("dpsi dt1 dt2")
    qs, dqs = ([psi, t1, t2], [dpsi, dt1, dt2]) if base else ([t1, t2], [dt1, dt2])
    c = sp.cos

    def inertial(v):
        if not base:
            return v
        return sp.Matrix([c(psi) * v[0] + sp.sin(psi) * v[2], v[1],
                          -sp.sin(psi) * v[0] + c(psi) * v[2]])
    p1 = inertial(sp.Matrix([s * c(t1), s * sp.sin(t1), 0]))
    p2 = inertial(sp.Matrix([L1 * c(t1) + s * c(t2), L1 * sp.sin(t1) + s * sp.sin(t2), 0]))
    tip = p2.subs(s, L2)

    def vel(p):
        return sp.Matrix([sum(sp.diff(p[i], q) * dq for q, dq in zip(qs, dqs))
                          for i in range(3)])
    v1, v2, vt = vel(p1), vel(p2), vel(tip)
    K = (sp.integrate(r1 * v1.dot(v1) / 2, (s, 0, L1)) + sp.integrate(r2 * v2.dot(v2) / 2,
                                                                     (s, 0, L2))
         + mp * vt.dot(vt) / 2 + Jp * dt2**2 / 2)
    V = g * (sp.integrate(r1 * p1[1], (s, 0, L1)) + sp.integrate(r2 * p2[1], (s, 0, L2))
             + mp * tip[1])
    M = sp.hessian(K, dqs)
    # Lagrange: M q̈ + c(q, q̇) + ∂V/∂q = τ
    L = K - V
    cvec = [sum(sp.diff(sp.diff(L, dq), q2) * dq2 for q2, dq2 in zip(qs, dqs))
            - sp.diff(L, q) for q, dq in zip(qs, dqs)]
    return sp.lambdify(qs + dqs, M, "numpy"), sp.lambdify(qs + dqs, cvec, "numpy")


@pytest.mark.parametrize("base, g, mp, Jp", [(False, 0.0, 0.0, 0.0), (False, 9.81, 0.4, 0.01),
                                             (True, 9.81, 0.4, 0.01)])
def test_rigid_limit_against_hand_lagrangian(base, g, mp, Jp):
    model, _, _ = _two_links(n1=0, n2=0, base=base, g=g, payload=mp, J=Jp)
    Mref, cref = _rigid_reference(base, g, mp, Jp)
    for _ in range(3):
        y, yd = RNG.normal(size=(1, model.n)), RNG.normal(size=(1, model.n))
        M, Gv, _ = dynamics(model, y, yd)
        args = list(y[0]) + list(yd[0])
        np.testing.assert_allclose(M[0], np.array(Mref(*args), float), atol=1e-12)
        np.testing.assert_allclose(Gv[0], np.array(cref(*args), float), atol=1e-11)


def _free_run(model, x0, dt, steps, torque=None):
    p = model.n_joints
    tq = torque or (lambda t, tm: np.zeros((1, p)))
    t, X, _ = integrate(rhs(model, tq), x0, dt, steps, steps // 10)
    n = model.n
    Es = []
    for k in range(len(t)):
        e = energy(model, X[k, :n].T, X[k, n:2 * n].T)
        Es.append(e["kinetic"][0] + e["strain"][0] + e["gravity"][0])
    return np.array(Es), X[:, 2 * n, 0]


@pytest.mark.parametrize("base, g", [(False, 0.0), (True, 9.81)])
def test_energy_conserved_without_input(base, g):
    rng = np.random.default_rng(3)
    model, _, _ = _two_links(n1=2, n2=2, base=base, g=g, out=1 if base else 0, payload=0.2,
                             J=0.005, L=(1.0, 1.0))
    n = model.n
    x0 = np.zeros((2 * n + 1, 1))
    x0[model.theta_index, 0] = [0.3, 0.9]
    x0[n + model.theta_index, 0] = [1.0, -0.7]
    x0[n:2 * n, 0] += 0.05 * rng.normal(size=n)
    drift = []
    for dt in (4e-4, 2e-4):
        E, _ = _free_run(model, x0, dt, int(0.2 / dt))
        drift.append(np.abs(E - E[0]).max() / np.abs(E).max())
    assert drift[1] < 1e-7 and drift[0] / drift[1] > 12


def test_work_equals_energy_change_fig2_arm():
    # the balance closes to the integrator's accuracy: halving dt shrinks the mismatch ≥ 8×
    # (the highest mode, 2232 rad/s, sits at ω dt = 1.1 for dt = 0.5 ms)
    errs = []
    for dt in (5e-4, 2.5e-4):
        s = build(load_scenario("scenarios/fig2_arm.yaml", ["simulation.duration=0.2",
                                                            f"simulation.dt={dt}"]))
        log = simulate_chain(s)
        E = log["energy/kinetic"] + (log["energy/strain"] + log["energy/gravity"])
        W = log["energy/work"]
        assert np.abs(W).max() > 0.02
        errs.append(np.abs(W - (E - E[0])).max() / np.abs(E).max())
    assert errs[1] < 2e-8 and errs[0] / errs[1] > 8
    # the encoder reads ψ and θ_j − θ_{j−1} + slopes (Eq. 27)
    q = log["q"]
    assert q.shape == (log["time"].size, 3)
    np.testing.assert_allclose(q[0], [0.0, 0.6, 0.3 - 0.6], atol=1e-12)


def test_tip_position_of_straight_rigid_arm():
    model, _, _ = _two_links(n1=0, n2=0, base=True)
    y = np.array([[0.5, 0.3, -0.2]])
    r = outputs(model, y)["tip_position"][0]
    xF = np.array([np.cos(0.3) + 0.8 * np.cos(-0.2), np.sin(0.3) + 0.8 * np.sin(-0.2), 0.0])
    # ψ about y turns x towards −z
    np.testing.assert_allclose(r, [xF[0] * np.cos(0.5), xF[1], -xF[0] * np.sin(0.5)],
                               atol=1e-14)


def test_frequencies_converge_with_modes():
    """Straight planar two-link arm at rest: the linearised frequencies decrease monotonically
    towards their limit as modes are added (Rayleigh-Ritz with admissible functions)."""
    table = []
    for n in (1, 2, 3, 4, 6, 8):
        model, _, _ = _two_links(n1=n, n2=n, L=(1.0, 1.0))
        table.append(chain_frequencies(model, np.zeros((1, model.n)))[:2])
    table = np.array(table)
    assert np.all(np.diff(table[:, 0]) <= 1e-9) and np.all(np.diff(table[2:, 1]) <= 1e-9)
    assert abs(table[-2, 0] - table[-1, 0]) / table[-1, 0] < 2e-3


@pytest.mark.parametrize("path", ["scenarios/fig2_arm.yaml", "scenarios/planar_two_link.yaml"])
def test_invariant_evaluation_equals_dense_reference(path):
    # three evaluations of the same equations: the compiled kernel (chain_numba) and the numpy
    # invariants (chain_fast) against the dense slot partials; and the compiled ÿ against a
    # dense solve at states inside the model's range
    from dataclasses import replace

    from flexsim.model.chain_numba import accelerations_numba
    from tests.oracles.chain_dense import dynamics_reference
    rng = np.random.default_rng(5)
    m = build(load_scenario(path)).model
    assert m.packed is not None  # numba is a dependency: the compiled path is the default
    y, yd = 0.1 * rng.normal(size=(6, m.n)), rng.normal(size=(6, m.n))
    M2, G2, B2 = dynamics_reference(m, y, yd)
    for model in (m, replace(m, packed=None)):
        M1, G1, B1 = dynamics(model, y, yd)
        np.testing.assert_allclose(M1, M2, rtol=0, atol=1e-13 * np.abs(M2).max())
        np.testing.assert_allclose(G1, G2, rtol=0, atol=1e-13 * np.abs(G2).max())
    y = 1e-3 * rng.normal(size=(6, m.n))
    y[:, m.theta_index] = rng.normal(size=(6, len(m.theta_index)))
    F = rng.normal(size=(6, m.n))
    M2, G2, _ = dynamics_reference(m, y, yd)
    ref = np.linalg.solve(M2, (F - G2)[..., None])[..., 0]
    np.testing.assert_allclose(accelerations_numba(m.packed, y, yd, F), ref, rtol=0,
                               atol=1e-12 * np.abs(ref).max())
