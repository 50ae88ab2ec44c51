"""The exact engine (flexsim.model.exact) against independent references.

References: Euler-Bernoulli closed forms (cantilever, pinned-free), a Hermite finite-element
beam written here (stepped cantilever / hinged chain of the Fig. 2 arm), Hamza-Cherif & Houmat
(2004) Table 2 (rotating cantilever), linear modal theory of the pinned beam (small amplitude),
the rigid rod (rigid limit), Pinocchio's own kinematics and energies, and the headline numbers
of issue 11 (two independent geometrically exact codes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from fe_reference import fe_chain

from flexsim.model import exact as ex
from flexsim.model.beam import beam_modes
from flexsim.rk4 import integrate as rk4_integrate
from flexsim.scenario import load_scenario
from tests.oracles.exact_rk4 import integrate, make_rhs

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
FIG2 = ROOT / "scenarios" / "fig2_arm.yaml"


def _seed_spec(**link_update):
    spec = load_scenario(SEED).spec
    if link_update:
        spec = spec.model_copy(update={"links": [spec.links[0].model_copy(update=link_update)]})
    return spec


def _fig2_straight(gravity: float = 0.0):
    spec = load_scenario(FIG2).spec
    return spec.model_copy(update={"gravity": gravity, "initial": spec.initial.model_copy(
        update={"theta": [0.0, 0.0]})})


def _sine(L, m, theta_f, T):
    A = 2 * np.pi * (m * L**3 / 3) * theta_f / T**2

    def torque(t, t_mid):
        return (A * np.sin(2 * np.pi * t / T),) if t_mid < T else (0.0,)

    return torque


def _maneuver(N, theta_f, T, duration, dt=1e-3):
    """Seed link, sine torque; substeps from the stability limit (dt·ω_max ≤ 2.5)."""
    spec = _seed_spec()
    mo = ex.exact_model(spec, segments=N)
    sub = max(1, int(np.ceil(dt * ex.max_frequency(mo) / 2.5)))
    lk = spec.links[0]
    t, X = integrate(mo, _sine(lk.length, lk.mass_per_length, theta_f, T),
                        ex.initial_state(mo, spec), dt, int(round(duration / dt)), substeps=sub)
    return t, ex.outputs(mo, X), mo


# the independent Euler-Bernoulli finite-element model: tests/fe_reference.py


# --- model consistency ---------------------------------------------------------------------

def test_kinematics_and_energy_match_pinocchio():
    spec = load_scenario(FIG2).spec
    lk = [spec.links[0].model_copy(update={"GJ": 300.0}), spec.links[1]]
    spec = spec.model_copy(update={"links": lk})
    mo = ex.exact_model(spec, segments=[3, 2])
    assert mo.links[0].spring_axis.tolist() == [2, 1, 0] * 3
    assert mo.links[1].spring_axis.tolist() == [2, 1] * 2
    rng = np.random.default_rng(1)
    Q, V = rng.normal(size=(4, mo.nv)), rng.normal(size=(4, mo.nv))
    R, p, w, pd = ex.kinematics(mo, Q, V)
    E = ex.energies(mo, Q, V)
    d = mo.pin_model.createData()
    for t in range(4):
        pin.forwardKinematics(mo.pin_model, d, Q[t], V[t])
        for i in range(mo.nv):
            np.testing.assert_allclose(d.oMi[i + 1].rotation, R[t, i], atol=1e-13)
            np.testing.assert_allclose(d.oMi[i + 1].translation, p[t, i], atol=1e-13)
            vw = pin.getVelocity(mo.pin_model, d, i + 1, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(vw.angular, w[t, i], atol=1e-12)
            np.testing.assert_allclose(vw.linear, pd[t, i], atol=1e-12)
        M = pin.crba(mo.pin_model, d, Q[t])
        M = np.triu(M) + np.triu(M, 1).T
        assert E["kinetic"][t] == pytest.approx(0.5 * V[t] @ M @ V[t], rel=1e-12)
        assert E["potential_gravity"][t] == pytest.approx(
            pin.computePotentialEnergy(mo.pin_model, d, Q[t]), rel=1e-12, abs=1e-12)
        pin.updateFramePlacements(mo.pin_model, d)
        tip = d.oMf[mo.links[-1].tip_frame].translation
        out = ex.outputs(mo, np.concatenate([Q[t], V[t]]))
        np.testing.assert_allclose(out["tip_position"][0], tip, atol=1e-13)
    # the batch-last rhs equals the single-state rhs; flexsim.rk4 drives make_rhs
    x = np.concatenate([Q, V], axis=1).T
    tau = rng.normal(size=(ex.n_joints(mo), 4))
    dx = ex.rhs(mo, 0.0, x, tau)
    for b in range(4):
        np.testing.assert_allclose(dx[:, b], ex.rhs(mo, 0.0, x[:, b].copy(), tau[:, b]),
                                   rtol=1e-13, atol=1e-12)


def test_rhs_is_newton_euler():
    """M ẍ + h(α, α̇) = B τ − K α − C α̇ with Pinocchio's RNEA (a second algorithm)."""
    spec = load_scenario(FIG2).spec
    lk = [spec.links[0].model_copy(update={"damping": 0.02}), spec.links[1]]
    mo = ex.exact_model(spec.model_copy(update={"links": lk}), segments=[3, 3])
    rng = np.random.default_rng(2)
    x = rng.normal(size=2 * mo.nv)
    tau = rng.normal(size=3)
    a = ex.rhs(mo, 0.0, x, tau)[mo.nv:]
    q, v = x[:mo.nv], x[mo.nv:]
    d = mo.pin_model.createData()
    lhs = pin.rnea(mo.pin_model, d, q, v, a)
    f = -mo.stiffness * q
    s = mo.links[0].spring_slice
    f[s] -= mo.links[0].damping_matrix @ v[s]
    f[mo.actuated] += tau
    np.testing.assert_allclose(lhs, f, rtol=1e-10, atol=1e-12 * np.max(np.abs(f)))


def test_flexsim_rk4_drives_make_rhs():
    spec = _seed_spec()
    mo = ex.exact_model(spec, segments=4)
    torque = _sine(spec.links[0].length, spec.links[0].mass_per_length, 2.0, 1.0)
    x0 = ex.initial_state(mo, spec)
    t, X = integrate(mo, torque, x0, 1e-3, 200)
    _, X2, n = rk4_integrate(make_rhs(mo, lambda t, tm: np.array(torque(t, tm))),
                             x0[:, None].copy(), 1e-3, 200)
    assert n == 200
    np.testing.assert_allclose(X2[:, :, 0], X, rtol=1e-12, atol=1e-13)


def test_frame_definitions_by_quadrature():
    """θ_j makes ∫ m x W dx = 0 (x material), links j ≥ 2 also ∫ m W dx = 0; the principal
    variant makes ∫ X W dm = 0; tips, rates by finite differences."""
    spec = load_scenario(FIG2).spec
    mo = ex.exact_model(spec, segments=[5, 4])
    rng = np.random.default_rng(3)
    x = ex.initial_state(mo, spec)
    x[:mo.nv] += 0.15 * rng.normal(size=mo.nv)
    x[mo.nv:] = rng.normal(size=mo.nv)
    out = ex.outputs(mo, x)
    Q = x[None, :mo.nv]
    R, p, _, _ = ex.kinematics(mo, np.concatenate([[0.0], Q[0, 1:]])[None])   # F_ψ
    sig, wq = np.polynomial.legendre.leggauss(6)
    for j, lk in enumerate(mo.links):
        pts, ss, ws = [], [], []
        s0 = 0.0
        for jj, ell in zip(lk.element_joint, lk.element_length):
            loc = 0.5 * ell * (sig + 1)
            pts.append(p[0, jj] + loc[:, None] * R[0, jj, :, 0])
            ss.append(s0 + loc)
            ws.append(0.5 * ell * wq * lk.mass_per_length)
            s0 += ell
        r, s, wgt = np.concatenate(pts), np.concatenate(ss), np.concatenate(ws)
        th = out["theta"][0, 1 + j]
        e1, e2 = np.array([np.cos(th), np.sin(th), 0]), np.array([-np.sin(th), np.cos(th), 0])
        o = np.zeros(3) if j == 0 else (wgt @ r) / wgt.sum()
        W = (r - o) @ e2
        assert abs(np.sum(wgt * s * W)) < 1e-12 * np.sum(wgt * s * s)
        if j:
            assert abs(np.sum(wgt * W)) < 1e-12
        assert out["tip_deflection"][0, j] == pytest.approx((r[-1] * 0 + (
            p[0, lk.element_joint[-1]] + lk.element_length[-1] * R[0, lk.element_joint[-1], :, 0])
            - o) @ e2, abs=1e-13)
        thp = out["theta_principal"][0, j]
        e1, e2 = np.array([np.cos(thp), np.sin(thp), 0]), np.array([-np.sin(thp), np.cos(thp), 0])
        assert abs(np.sum(wgt * ((r - o) @ e1) * ((r - o) @ e2))) < 1e-12 * np.sum(wgt * s * s)
    # multi-turn: θ follows the joint angle continuously (no wrap to (−π, π])
    xt = x.copy()
    xt[mo.links[0].joint] += 4 * np.pi
    np.testing.assert_allclose(ex.outputs(mo, xt)["theta"][0, 1:] - out["theta"][0, 1:],
                               4 * np.pi, rtol=1e-12)
    # θ̇ analytic = d/dt θ(α + α̇ t)
    h = 1e-6
    xp, xm = x.copy(), x.copy()
    xp[:mo.nv] += h * x[mo.nv:]
    xm[:mo.nv] -= h * x[mo.nv:]
    fd = (ex.outputs(mo, xp)["theta"] - ex.outputs(mo, xm)["theta"]) / (2 * h)
    np.testing.assert_allclose(out["theta_dot"], fd, rtol=1e-6, atol=1e-7)


# --- frequencies ---------------------------------------------------------------------------

def test_cantilever_and_pinned_free_frequencies_converge_second_order():
    spec = _seed_spec()
    lk = spec.links[0]
    scale = np.sqrt(lk.EI / (lk.mass_per_length * lk.length**4))
    pinned = np.array([3.9266023, 7.0685827, 10.2101761])**2 * scale
    clamped = np.array([1.8751041, 4.6940911, 7.8547574])**2 * scale
    f = {N: ex.exact_model(spec, segments=N) for N in (8, 16, 32)}
    free = {N: ex.frequencies(m)[:3] for N, m in f.items()}
    lock = {N: ex.frequencies(m, locked=True)[:3] for N, m in f.items()}
    # the cantilever converges at second order, pinned-free faster (about fourth)
    order_c = ex.convergence_order(lock[8], lock[16], lock[32])
    order_p = ex.convergence_order(free[8], free[16], free[32])
    assert np.all(np.abs(order_c - 2.0) < 0.02), order_c
    assert np.all(order_p > 3.8), order_p
    np.testing.assert_allclose(free[32], pinned, rtol=1e-5)
    np.testing.assert_allclose(lock[32], clamped, rtol=1.5e-3)
    np.testing.assert_allclose(ex.richardson(lock[16], lock[32]), clamped, rtol=3e-6)
    # pinned-free: the leading error is O(N⁻⁴), so extrapolate with order 4
    np.testing.assert_allclose(ex.richardson(free[16], free[32], order=4), pinned, rtol=2e-7)
    # the error estimate brackets the true error of the 2N result
    err = np.abs(lock[32] - clamped)
    est = ex.richardson_error(lock[16], lock[32])
    np.testing.assert_allclose(est, err, rtol=1e-2)


@pytest.mark.parametrize("part, locked, issue15", [
    ("in", True, [13.93, 85.50, 247.7]),
    ("out", True, [13.93, 86.26, 253.7]),
    ("in", False, [190.4, 312.4, 701.0]),
    ("out", False, [59.52, 201.9, 440.8]),
])
def test_fig2_arm_frequencies_against_fe(part, locked, issue15):
    """Straight Fig. 2 arm, no gravity; payload mass 0.5 kg and (in plane) 0.002 kg m².
    Joints free out of plane = the base rotation ψ free: a pin about y at the base, the elbow
    rigid out of plane (the issue-15 numbers are reproduced only so, by the FE model too)."""
    spec = _fig2_straight()
    arm = [(lk.length, lk.mass_per_length, lk.EI) for lk in spec.links]
    J = spec.payload.inertia if part == "in" else 0.0
    clamped_base = locked
    hinge = (part == "in") and not locked
    fe = fe_chain(arm, clamped_base, hinge, spec.payload.mass, J)
    n_rigid = 0 if locked else (2 if part == "in" else 1)
    fe = fe[n_rigid:n_rigid + 3]
    np.testing.assert_allclose(fe, issue15, rtol=6e-4)   # issue 15 gives 4 digits
    w = {N: ex.frequencies(ex.exact_model(spec, segments=N), locked=locked, part=part)[:3]
         for N in (16, 32)}
    np.testing.assert_allclose(w[32], fe, rtol=1.5e-3)
    np.testing.assert_allclose(ex.richardson(w[16], w[32]), fe, rtol=5e-6)


def test_frequency_parts_need_decoupling():
    spec = load_scenario(FIG2).spec     # raised arm in its plane: still decoupled
    mo = ex.exact_model(spec, segments=3)
    w_all = ex.frequencies(mo)
    w_parts = np.sort(np.concatenate([ex.frequencies(mo, part="in"),
                                      ex.frequencies(mo, part="out")]))
    np.testing.assert_allclose(w_parts, w_all, rtol=1e-9)
    q = mo.q_rest.copy()
    q[mo.links[0].spring_index[1]] = 0.2   # bent out of plane: coupled
    with pytest.raises(ValueError, match="coupled"):
        ex.frequencies(mo, part="in", q=q)


def test_rotating_cantilever_hamza_cherif():
    """λ = ω sqrt(m L⁴/EI) at μ = Ω sqrt(m L⁴/EI): Hamza-Cherif & Houmat (2004) Table 2
    (out of plane, flapwise); in plane λ_in² = λ_out² − μ².  Converged here (N = 32/64):
    4.137317, 5.584995, 7.360363, 9.256825, 11.20231: within one unit of the table's last digit
    (μ = 6: the table has 7.3603, Banerjee (2000) and Wright et al. (1982) 7.3604)."""
    lk0 = _seed_spec().links[0]
    spec = _seed_spec(EI_out=lk0.EI)
    s = np.sqrt(lk0.EI / (lk0.mass_per_length * lk0.length**4))
    table = {2: 4.1373, 4: 5.5850, 6: 7.3603, 8: 9.2568, 10: 11.2023}
    models = ex.exact_model(spec, segments=32), ex.exact_model(spec, segments=64)
    for mu, lam in table.items():
        out = [ex.frequencies(m, locked=True, speed=mu * s, part="out")[0] / s for m in models]
        inp = [ex.frequencies(m, locked=True, speed=mu * s, part="in")[0] / s for m in models]
        lo, li = ex.richardson(*out), ex.richardson(*inp)
        assert lo == pytest.approx(lam, abs=1e-4), (mu, lo)    # table: 5 digits
        assert li**2 == pytest.approx(lo**2 - mu**2, rel=2e-5), (mu, li)


def _damped_modes(mo, locked):
    M, _, K, idx = ex.linearized(mo, locked=locked)
    C = np.zeros((mo.nv, mo.nv))
    for lk in mo.links:
        C[lk.spring_slice, lk.spring_slice] = lk.damping_matrix
    C = C[np.ix_(idx, idx)]
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    lam = np.linalg.eigvals(np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ C]]))
    lam = lam[lam.imag > 1e-6]
    lam = lam[np.argsort(np.abs(lam))]
    return np.abs(lam), -lam.real / np.abs(lam)


def test_damping_ratios_of_link_modes():
    """One link, pinned in plane (the modal engine's pinned-free functions), clamped out of
    plane and in torsion: every elastic mode has ratio ζ; likewise the clamped variant."""
    zeta = 0.03
    spec = _seed_spec(EI_out=500.0, GJ=300.0, damping=zeta, shape_out="clamped-free")
    mo = ex.exact_model(spec, segments=6, polar_radius=0.02)
    w, z = _damped_modes(mo, locked=False)
    assert w.size == mo.nv - 1
    np.testing.assert_allclose(z, zeta, rtol=1e-8)
    np.testing.assert_allclose(w, ex.frequencies(mo), rtol=1e-8)
    mo = ex.exact_model(spec, segments=6, polar_radius=0.02, damping_modes="clamped")
    w, z = _damped_modes(mo, locked=True)
    np.testing.assert_allclose(z, zeta, rtol=1e-8)
    # the pinned-free damping seen by the locked link (cantilever modes) is smaller
    mo = ex.exact_model(_seed_spec(damping=zeta), segments=6)
    z = _damped_modes(mo, locked=True)[1]
    assert np.all(z < zeta) and z[0] < 0.2 * zeta


# --- time responses ------------------------------------------------------------------------

def test_energy_conservation_3d_with_gravity_torsion_payload():
    spec = load_scenario(FIG2).spec
    lk = [spec.links[0].model_copy(update={"GJ": 300.0}), spec.links[1]]
    spec = spec.model_copy(update={"links": lk})
    mo = ex.exact_model(spec, segments=[3, 3], polar_radius=0.02)
    x0 = ex.initial_state(mo, spec)
    nv = mo.nv
    for lk, a in zip(mo.links, (0.04, -0.03)):   # smooth bends and twist: the low modes
        x0[lk.spring_index] = a
    x0[nv + mo.actuated] = (1.5, -2.0, 3.0)
    drift = {}
    for k in (1, 2):
        dt = 0.2 / ex.max_frequency(mo) / k
        n = int(0.15 / dt)
        _, X = integrate(mo, lambda t, tm: (0.0, 0.0, 0.0), x0, dt, n)
        E = _total(ex.outputs(mo, X))
        drift[k] = np.max(np.abs(E - E[0])) / np.max(ex.outputs(mo, X)["energy/kinetic"])
    print("energy drift", drift)
    assert drift[1] < 3e-6, drift
    assert drift[2] < drift[1] / 16, drift      # RK4's energy error: O(dt⁵) here


def _total(out):
    return out["energy/kinetic"] + out["energy/strain"] + out["energy/gravity"]


def test_work_of_joint_torques_is_energy_change():
    """Fig. 2 arm (ψ, gravity, payload, out of plane), three sine torques: ΔE = ∫ τ·q̇ dt,
    so the torques are the generalised forces of [ψ, q_1, q_2] (T_2 reacts on link 1)."""
    spec = load_scenario(FIG2).spec
    mo = ex.exact_model(spec, segments=[3, 3])
    amp = (4.0, 8.0, 2.0)

    def torque(t, t_mid):
        return tuple(a * np.sin(2 * np.pi * t) for a in amp)

    dt = 1e-4
    t, X = integrate(mo, torque, ex.initial_state(mo, spec), dt, 5000)
    out = ex.outputs(mo, X)
    P = np.einsum("tp,tp->t", np.array([torque(ti, ti) for ti in t]), out["q_dot"])
    W = np.concatenate([[0.0], np.cumsum(0.5 * (P[1:] + P[:-1]) * dt)])
    E = _total(out) - _total(out)[0]
    assert np.max(np.abs(E - W)) < 1e-6 * np.max(np.abs(W))   # trapezoid rule: 2e-7


def test_damping_dissipates():
    spec = _seed_spec(damping=0.05)
    mo = ex.exact_model(spec, segments=6)
    x0 = ex.initial_state(mo, spec)
    x0[mo.links[0].spring_slice] = 0.05
    _, X = integrate(mo, lambda t, tm: (0.0,), x0, 1e-3, 1000)
    E = _total(ex.outputs(mo, X))
    assert np.all(np.diff(E) < 1e-12)
    # the slowest elastic mode (ω₁, ratio ζ) bounds the decay: E ≲ E0 exp(−2 ζ ω₁ t)
    w1 = ex.frequencies(mo)[0]
    assert E[-1] < 1.02 * np.exp(-2 * 0.05 * w1 * 1.0) * E[0]


def test_rigid_limit():
    """Very stiff link = rigid rod: θ(T) = θ_f for the sine torque; the residual falls ∝ 1/EI."""
    res = {}
    for fac in (1e3, 1e4):
        spec = _seed_spec(EI=756.65 * fac)
        lk = spec.links[0]
        mo = ex.exact_model(spec, segments=2)
        sub = int(np.ceil(1e-3 * ex.max_frequency(mo) / 2.5))
        _, X = integrate(mo, _sine(lk.length, lk.mass_per_length, 2.0, 1.0),
                            ex.initial_state(mo, spec), 1e-3, 1000, substeps=sub,
                            record_every=1000)
        out = ex.outputs(mo, X)
        res[fac] = out["theta"][-1, 0] - 2.0
        assert abs(out["theta_dot"][-1, 0]) < 1e-4
    assert abs(res[1e4]) < 1e-8, res
    assert res[1e3] / res[1e4] == pytest.approx(100.0, rel=0.01)   # ∝ 1/EI² = 1/ω₁⁴


def _linear_pinned_beam(lk, theta_f, T, t, n_modes=40):
    """Linear Euler-Bernoulli pinned beam under the sine root torque, by modal superposition:
    frame angle (rigid mode) and tip deflection, exact in time."""
    L, m = lk.length, lk.mass_per_length
    I1 = m * L**3 / 3
    A = 2 * np.pi * I1 * theta_f / T**2
    w = 2 * np.pi / T
    th = np.where(t <= T, A / I1 * (t / w - np.sin(w * t) / w**2), theta_f)
    bm = beam_modes("pinned-free", n_modes, L, m, lk.EI)
    tip = np.zeros_like(t)
    for a in range(n_modes):
        wa = bm.omega[a]
        b = bm.phi(np.array([0.0]), 1)[a, 0] * A
        c = b / (wa**2 - w**2)
        eta = lambda s: c * (np.sin(w * s) - (w / wa) * np.sin(wa * s))      # noqa: E731
        etad = lambda s: c * w * (np.cos(w * s) - np.cos(wa * s))           # noqa: E731
        tau = t - T
        free = eta(T) * np.cos(wa * tau) + etad(T) / wa * np.sin(wa * tau)
        tip += bm.phi(np.array([L]))[a, 0] * np.where(t <= T, eta(t), free)
    return th, tip


def test_small_amplitude_limit_is_linear_theory():
    theta_f, T = 1e-4, 1.0
    lk = _seed_spec().links[0]
    runs = {N: _maneuver(N, theta_f, T, 2.0)[:2] for N in (16, 32)}
    t = runs[16][0]
    th_lin, tip_lin = _linear_pinned_beam(lk, theta_f, T, t)
    th = ex.richardson(runs[16][1]["theta"][:, 0], runs[32][1]["theta"][:, 0])
    tip = ex.richardson(runs[16][1]["tip_deflection"][:, 0], runs[32][1]["tip_deflection"][:, 0])
    scale = np.max(np.abs(tip_lin))
    # measured: N = 16: 2.4e-3, 32: 6.2e-4 of the peak; Richardson 1.4e-4
    assert np.max(np.abs(runs[32][1]["tip_deflection"][:, 0] - tip_lin)) < 1e-3 * scale
    assert np.max(np.abs(tip - tip_lin)) < 2e-4 * scale
    assert np.max(np.abs(th - th_lin)) < 1e-8 * theta_f
    # the encoder reads frame angle + root slope; tangent and frame differ by O(tip/L)
    q = runs[32][1]["q"][:, 0]
    assert np.max(np.abs(q - th)) > 10 * np.max(np.abs(th - th_lin))


def test_headline_theta_f_1():
    """Seed link, θ_f = 1 rad, T = 2 s (issue 11: exact θ(T) = 1.00144 rad, max tip 0.0813 m)."""
    r = {N: _maneuver(N, 1.0, 2.0, 4.0) for N in (8, 16)}
    iT = 2000
    th = ex.richardson(*(r[N][1]["theta"][iT, 0] for N in (8, 16)))
    tip = ex.richardson(*(np.max(np.abs(r[N][1]["tip_deflection"][:, 0])) for N in (8, 16)))
    assert round(float(th), 5) == 1.00144
    assert round(float(tip), 4) == 0.0813
    # θ(T) converged to 1e-5 (the value of N = 32/64 by Richardson: 1.0014371)
    assert abs(th - 1.0014371) < 1e-6


@pytest.mark.slow
def test_headline_theta_f_2():
    """Seed link, θ_f = 2 rad, T = 1 s, 3 s (issue 11: exact θ(T) = 2.347 rad, max tip 0.813 m).
    Reproduced with the modal engine's frame (∫ m x W dx = 0, x the material coordinate); the
    principal-axis frame of the deformed link gives 2.3433 rad and 0.8205 m instead."""
    r = {N: _maneuver(N, 2.0, 1.0, 3.0) for N in (16, 32)}
    iT = 1000
    th = ex.richardson(*(r[N][1]["theta"][iT, 0] for N in (16, 32)))
    tip = ex.richardson(*(np.max(np.abs(r[N][1]["tip_deflection"][:, 0])) for N in (16, 32)))
    assert round(float(th), 3) == 2.347
    assert round(float(tip), 3) == 0.813
    thp = ex.richardson(*(r[N][1]["theta_principal"][iT, 0] for N in (16, 32)))
    tipp = ex.richardson(*(np.max(np.abs(r[N][1]["tip_deflection_principal"][:, 0]))
                           for N in (16, 32)))
    assert round(float(thp), 3) == 2.343
    assert round(float(tipp), 3) == 0.821
