"""Single-link dynamics (Eqs. 54-57) against closed forms, conservation laws and definitions."""

import numpy as np
import pytest
from scipy.linalg import eigh

from flexsim.build import build
from flexsim.controllers.profiles import KAPPA
from flexsim.drivers.simulate import run_batch, simulate
from flexsim.model.beam import beam_modes
from flexsim.model.integrals import G, modal_integrals
from flexsim.model.single_link import accelerations, energy, mass_matrix, matvec, single_link_model
from flexsim.scenario import load_scenario


def seed(path, *sets):
    return build(load_scenario(path, list(sets)))


@pytest.mark.parametrize("profile", list(KAPPA))
def test_rigid_limit_reaches_theta_final_at_T(seed_path, profile):
    # modes: 0 is the rigid link I1 θ̈ = F; the profile is designed for rest-to-rest.
    log = simulate(seed(seed_path, "links.0.modes=0", f"input.profile={profile}",
                        "simulation.duration=1.0"))
    assert log["time"][-1] == pytest.approx(1.0)
    assert log["theta"][-1, 0] == pytest.approx(2.0, abs=1e-9)
    assert log["theta_dot"][-1, 0] == pytest.approx(0.0, abs=1e-9)


def test_free_motion_conserves_energy_to_rk4_accuracy(seed_path):
    drifts = []
    for dt in (1e-3, 5e-4):
        s = seed(seed_path, "input=null", f"simulation.dt={dt}", "simulation.duration=2.0",
                 "initial.theta_dot=[1.5]", "initial.modal_dot=[0.8, -0.5, 0.3]")
        log = simulate(s)
        E = log["energy/kinetic"] + (log["energy/strain"] + log["energy/gravity"])
        drifts.append(np.abs(E - E[0]).max() / E[0])
    assert drifts[0] < 1e-7
    assert drifts[0] / drifts[1] > 12  # fourth order: ideally 16


@pytest.mark.parametrize("profile", list(KAPPA))
def test_work_equals_energy_change(seed_path, profile):
    log = simulate(seed(seed_path, f"input.profile={profile}", "simulation.duration=1.5",
                        "simulation.dt=0.0005"))
    E = log["energy/kinetic"] + (log["energy/strain"] + log["energy/gravity"])
    W = log["energy/work"]
    assert W.max() > 50.0
    assert np.abs(W - (E - E[0])).max() < 1e-6 * W.max()


def test_rk4_order_is_four(seed_path):
    ys = []
    for n in (1000, 2000, 4000, 8000):
        s = seed(seed_path, f"simulation.dt={1.0 / n}", "simulation.duration=1.0")
        traj = run_batch(s.model, s.torque, s.x0, s.dt, s.n_steps, s.n_steps)
        ys.append(traj.X[-1, 0])
    d = [np.linalg.norm(ys[i] - ys[i + 1]) for i in range(3)]
    order = np.log2(d[1] / d[2])
    assert abs(order - 4.0) < 0.1, order


def _forced(omega2, p, A, Om, t, T):
    """y'' + ω² y = p A sin(Ω t) on [0, T], free after; zero initial state (closed form)."""
    y = np.empty_like(t)
    if omega2 < 1e-9:  # rigid mode
        y_in = lambda s: p * A * (s / Om - np.sin(Om * s) / Om**2)  # noqa: E731
        yd_T = p * A * (1 - np.cos(Om * T)) / Om
        y[t <= T] = y_in(t[t <= T])
        y[t > T] = y_in(T) + yd_T * (t[t > T] - T)
        return y
    w = np.sqrt(omega2)
    c = p * A / (omega2 - Om**2)
    y_in = lambda s: c * (np.sin(Om * s) - Om / w * np.sin(w * s))  # noqa: E731
    yd_T = c * Om * (np.cos(Om * T) - np.cos(w * T))
    y[t <= T] = y_in(t[t <= T])
    tt = t[t > T] - T
    y[t > T] = y_in(T) * np.cos(w * tt) + yd_T / w * np.sin(w * tt)
    return y


@pytest.mark.parametrize("shape, dt", [("pinned-free", 5e-4), ("clamped-free", 1e-4)])
def test_linear_model_matches_closed_form_modal_response(seed_path, shape, dt):
    # stiffening: false is linear: M ÿ + K y = b T with constant M = [[I1, fᵀ], [f, m]],
    # K = diag(0, k), b = [1, φ'(0)].  Its modal decomposition gives each coordinate in closed
    # form for the sine torque (f ≠ 0 couples θ and u for clamped-free modes).
    s = seed(seed_path, "model.stiffening=false", f"links.0.shape={shape}", "links.0.modes=3",
             f"simulation.dt={dt}", "simulation.duration=2.0")
    # (clamped-free functions on a pinned link couple to 167 rad/s for mode 3: smaller dt)
    log = simulate(s)
    I = s.integrals
    n = 4
    M = np.zeros((n, n))
    M[0, 0], M[0, 1:], M[1:, 0], M[1:, 1:] = I.I_origin, I.f, I.f, I.m
    K = np.zeros((n, n))
    K[1:, 1:] = I.k
    b = np.concatenate([[1.0], I.dphi_root])
    lam, V = eigh(K, M)
    A, T = float(s.torque.A[0]), 1.0
    t = log["time"]
    eta = np.stack([_forced(lam[r], V[:, r] @ b, A, 2 * np.pi / T, t, T) for r in range(n)])
    y = (V @ eta).T
    scale = np.abs(y).max(axis=0)
    np.testing.assert_allclose(log["theta"][:, 0], y[:, 0], atol=2e-8 * scale[0])
    np.testing.assert_allclose(log["modal"], y[:, 1:], atol=2e-7 * scale[1:].max())
    if shape == "clamped-free":
        assert np.abs(I.f).min() > 0.1  # the coupling is really exercised


def _link(shape="pinned-free", n=3, stiffening=True, softening=None):
    modes = beam_modes(shape, n, 3.657, 4.015, 756.65)
    I = modal_integrals(modes)
    return modes, I, single_link_model([I], [3.657], stiffening, softening)


@pytest.mark.parametrize("shape", ["pinned-free", "clamped-free"])
def test_kinetic_energy_equals_direct_integral_of_velocity_field(shape):
    # Eq. 38 (ψ = 0) against ½ ∫ |ṙ|² dm of the displacement field of Eqs. 31-36, with
    # u_y = φ_a u_a and the foreshortening u_x = -½ G_ab(x) u_a u_b, by quadrature.
    modes, I, model = _link(shape)
    rng = np.random.default_rng(1)
    eps = 1e-3
    u, ud = eps * rng.normal(size=3), rng.normal(size=3)
    th_d = 2.0
    x = np.linspace(0, 3.657, 4001)
    uy, uyd = u @ modes.phi(x), ud @ modes.phi(x)
    Gx = G(modes, x)
    ux = -0.5 * np.einsum("a,pab,b->p", u, Gx, u)
    uxd = -np.einsum("a,pab,b->p", ud, Gx, u)
    v1 = uxd - th_d * uy
    v2 = uyd + th_d * (x + ux)
    K_direct = 0.5 * 4.015 * np.trapezoid(v1**2 + v2**2, x)
    E = energy(model, u[None], np.array([th_d]), ud[None])
    # agreement up to the cubic terms the paper drops, O(eps^3), and trapezoid error
    assert E.kinetic[0] == pytest.approx(K_direct, rel=1e-6)


@pytest.mark.parametrize("shape", ["pinned-free", "clamped-free"])
def test_equations_follow_from_lagrangian(shape):
    # Euler-Lagrange residual of L = K - V (flexsim.model.single_link.energy) by finite
    # differences at a random state must vanish for the accelerations of Eqs. 54-55.
    # L is exactly quadratic in the rates, so central differences in q̇ with a unit step are
    # exact; in q it is quartic, and a step of 1e-4 leaves an O(1e-8) error.
    modes, I, model = _link(shape, 3)
    rng = np.random.default_rng(7)
    q = np.concatenate([[0.3], 0.2 * rng.normal(size=3)])
    qd = np.concatenate([[1.7], rng.normal(size=3)])
    T = 40.0

    def Lag(q, qd):
        E = energy(model, q[None, 1:], qd[:1], qd[None, 1:])
        return E.kinetic[0] - E.strain[0]

    th_dd, u_dd = accelerations(model, q[None, 1:], qd[:1], qd[None, 1:], np.array([T]))
    qdd = np.concatenate([th_dd, u_dd[0]])
    hq, hv, n = 1e-4, 1.0, 4
    e = np.eye(n)

    def p(q, qd):  # ∂L/∂q̇
        return np.array([(Lag(q, qd + hv * e[i]) - Lag(q, qd - hv * e[i])) / (2 * hv)
                         for i in range(n)])

    dLdq = np.array([(Lag(q + hq * e[i], qd) - Lag(q - hq * e[i], qd)) / (2 * hq)
                     for i in range(n)])
    Mfd = np.array([(p(q, qd + hv * e[j]) - p(q, qd - hv * e[j])) / (2 * hv) for j in range(n)])
    dp = sum((p(q + hq * e[j], qd) - p(q - hq * e[j], qd)) / (2 * hq) * qd[j]
             for j in range(n)) + Mfd @ qdd
    Q = T * np.concatenate([[1.0], I.dphi_root])
    np.testing.assert_allclose(dp - dLdq, Q, atol=1e-6 * np.abs(Mfd @ qdd).max())
    np.testing.assert_allclose(mass_matrix(model, q[None, 1:])[0], Mfd, atol=1e-10)


def test_linear_and_conventional_switches():
    _, I, full = _link()
    _, _, lin = _link(stiffening=False)
    _, _, conv = _link(stiffening=False, softening=True)
    np.testing.assert_allclose(full.S[0], I.m - I.h)
    np.testing.assert_allclose(lin.S, 0.0)
    np.testing.assert_allclose(conv.S[0], I.m)
    u = np.array([[0.1, -0.2, 0.05]])
    np.testing.assert_allclose(matvec(full.S, u), u @ (I.m - I.h).T)


def test_batch_equals_single_cases(seed_path):
    # two links of different stiffness integrated together equal their separate runs
    cases = [seed(seed_path, f"links.0.EI={ei}", "simulation.duration=0.5") for ei in (756.65, 900)]
    model = single_link_model([c.integrals for c in cases], [3.657, 3.657])
    from flexsim.controllers.profiles import Profile
    prof = Profile("sine", np.concatenate([c.torque.A for c in cases]), np.array([1.0, 1.0]))
    x0 = np.concatenate([c.x0 for c in cases])
    both = run_batch(model, prof, x0, 1e-3, 500, 500)
    for i, c in enumerate(cases):
        one = run_batch(c.model, c.torque, c.x0, 1e-3, 500, 500)
        np.testing.assert_allclose(both.X[-1, i], one.X[-1, 0], rtol=1e-12, atol=1e-13)


def test_foreshortening_keeps_arc_length():
    # Eq. 35: with u_x = -½ G_ab(x) u_a u_b the deformed centre line (x + u_x, u_y) keeps its
    # length L to fourth order in u (an inextensible link), whereas u_x = 0 stretches it.
    modes, I, _ = _link("pinned-free", 3)
    u = 0.02 * np.array([1.0, -0.6, 0.3])
    x = np.linspace(0, 3.657, 20001)
    ux = -0.5 * np.einsum("a,pab,b->p", u, G(modes, x), u)
    uy = u @ modes.phi(x)
    arc = np.sum(np.hypot(np.diff(x + ux), np.diff(uy)))
    stretched = np.sum(np.hypot(np.diff(x), np.diff(uy)))
    assert abs(arc - 3.657) < 1e-3 * abs(stretched - 3.657)
