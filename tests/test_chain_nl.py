"""The modal chain beyond the paper's simplifications (``flexsim.model.chain_nl``, issue 15):
exact kinematics, the full kinetic energy, orientation constraints, clamped-loaded functions.

References, each independent of the kernel under test:
- the kinetic and gravity energies of the exact (or second-order) field evaluated on a fine
  trapezoid grid with rotation matrices from scipy, velocities by central differences;
- Lagrange's equations from numerical derivatives of M(y) and V(y) (the kernel uses Kane's
  form, node accelerations);
- an Euler-Bernoulli finite-element model (Hermite cubics) of the straight Fig. 2 arm, joints
  locked (a stepped cantilever) and free (hinges), written here;
- the large-deflection elastica of a cantilever under its own weight by shooting;
- energy conservation; the rigid arm of the paper's engine; the paper's model itself in the
  small-deflection limit.
"""

from __future__ import annotations

import numpy as np
import pytest
from fe_reference import fe_chain
from scipy.integrate import solve_ivp
from scipy.linalg import eigh, null_space
from scipy.optimize import brentq, fsolve
from scipy.spatial.transform import Rotation

from flexsim.build_chain import link_data, nonlinear_chain
from flexsim.model import chain_nl as nl
from flexsim.model.chain import chain_model, dynamics
from flexsim.scenario import load_scenario

FIG2 = "scenarios/fig2_arm.yaml"
PAPER = ["model.kinematics=second-order", "model.kinetic_energy=quadratic",
         "model.orientation_constraints=false"]
COMBOS = [(k, c) for k in ("exact", "second-order") for c in ("true", "false")]
# the shipped Fig. 2 scenario sets the paper's model; these are flexsim's defaults
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]


def _Rz(a):
    return Rotation.from_rotvec([0.0, 0.0, a]).as_matrix()


def _Ry(a):
    return Rotation.from_rotvec([0.0, a, 0.0]).as_matrix()


def _build(overrides=()):
    spec = load_scenario(FIG2, DEFAULTS + list(overrides)).spec
    modes, ints = link_data(spec)
    return spec, modes, ints, nonlinear_chain(spec, modes, ints)


def _field(spec, modes, y, exact, constrained, npts=4001):
    """Node positions and masses on a fine grid, the end point and the last end section's
    rotation — written from the module docstring's definitions, with scipy rotations."""
    p0 = 1 if spec.base_rotation else 0
    Rb = _Ry(y[0]) if p0 else np.eye(3)
    RE, P, off = Rb, np.zeros(3), p0 + len(modes)
    pts, wts = [], []
    th_prev = aE_prev = 0.0
    for j, (my, mz) in enumerate(modes):
        lo, hi = my.x_range
        x = np.linspace(lo, hi, npts)
        qy = y[off:off + my.n]
        off += my.n
        nz = mz.n if mz is not None else 0
        qz = y[off:off + nz]
        off += nz
        al = qy @ my.phi(x, 1) if my.n else 0.0 * x
        be = qz @ mz.phi(x, 1) if nz else 0.0 * x
        if exact:
            d = np.stack([np.cos(al) * np.cos(be), np.sin(al) * np.cos(be), np.sin(be)], 1)
        else:
            d = np.stack([1 - al**2 / 2 - be**2 / 2, al, be], 1)
        rho = np.concatenate([[np.zeros(3)],
                              np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(x)[:, None], 0)])
        th = y[p0 + j]
        if constrained:
            R = RE @ _Rz(th + al[0] - th_prev - aE_prev) @ _Ry(be[0]) @ _Rz(-al[0])
        else:
            R = Rb @ _Rz(th)
        pts.append(P + rho @ R.T)
        w = np.full(npts, (hi - lo) / (npts - 1))
        w[[0, -1]] *= 0.5
        wts.append(my.mass_per_length * w)
        P = pts[-1][-1]
        RE = R @ _Rz(al[-1]) @ _Ry(-be[-1])
        th_prev, aE_prev = th, al[-1]
    return np.concatenate(pts), np.concatenate(wts), P, RE


def _random_state(m, modes, slope, seed):
    """Random angles and rates, modal coordinates scaled to a max in-plane slope ``slope``."""
    rng = np.random.default_rng(seed)
    y, yd = rng.normal(size=m.n), rng.normal(size=m.n)
    qi = nl.modal_index(m)
    y[qi] *= 0.01
    s = max(np.abs(y[m.qoff[j]:m.qoff[j] + my.n]
                   @ my.phi(np.linspace(*my.x_range, 200), 1)).max()
            for j, (my, _) in enumerate(modes))
    y[qi] *= slope / s
    return y, yd


@pytest.mark.parametrize("shapes", ["paper", "clamped-loaded"])
@pytest.mark.parametrize("kin,cons", COMBOS)
def test_kinetic_and_gravity_energy_against_the_field(kin, cons, shapes):
    """½ ẏᵀ M ẏ and the gravity potential equal ½∫|ṙ|² dm (+ payload mass and rotary
    inertia) and ∫ g y dm of the field by fine quadrature, at tip slopes of 0.5 rad, with the
    paper's functions (pinned-free / free-free: frames tilted by the root slopes under the
    constraints) and with the clamped-loaded ones."""
    shape = [f"links.{j}.shape=clamped-loaded" for j in (0, 1)] if shapes != "paper" else []
    spec, modes, ints, m = _build([f"model.kinematics={kin}",
                                   f"model.orientation_constraints={cons}", *shape])
    mp, Jp = spec.payload.mass, spec.payload.inertia
    exact, constrained = kin == "exact", cons == "true"
    for seed in (1, 2):
        y, yd = _random_state(m, modes, 0.5, seed)
        ev = nl.evaluate(m, y[None], yd[None])
        eps = 1e-6
        pa, w, Pa, Ra = _field(spec, modes, y + eps * yd, exact, constrained)
        pb, _, Pb, Rb = _field(spec, modes, y - eps * yd, exact, constrained)
        pts, _, P, R = _field(spec, modes, y, exact, constrained)
        v, vp = (pa - pb) / (2 * eps), (Pa - Pb) / (2 * eps)
        W = (Ra - Rb) / (2 * eps) @ R.T
        omega_z = np.array([W[2, 1], W[0, 2], W[1, 0]]) @ R[:, 2]
        K_ref = 0.5 * np.sum(w * np.sum(v * v, 1)) + 0.5 * mp * vp @ vp + 0.5 * Jp * omega_z**2
        K = 0.5 * yd @ ev["M"][0] @ yd
        assert K == pytest.approx(K_ref, rel=1e-6)
        V_ref = spec.gravity * (np.sum(w * pts[:, 1]) + mp * P[1])
        assert ev["gravity"][0] == pytest.approx(V_ref, rel=1e-6, abs=1e-9)
        assert np.allclose(ev["end"][0], P, atol=1e-9)


@pytest.mark.parametrize("kin,cons", COMBOS)
def test_bias_forces_are_lagranges_equations(kin, cons):
    """G(y, ẏ) = Ṁ ẏ − ½ ∂(ẏᵀMẏ)/∂y + ∂V/∂y + k q + c q̇, with the partials of M and V by
    central differences of the kernel's own M and V."""
    _, modes, _, m = _build([f"model.kinematics={kin}", f"model.orientation_constraints={cons}",
                             "links.0.damping=0.02"])
    y, yd = _random_state(m, modes, 0.5, 3)
    n, h = m.n, 1e-6
    dM, dV = np.zeros((n, n, n)), np.zeros(n)
    for c in range(n):
        e = np.zeros(n)
        e[c] = h
        a, b = nl.evaluate(m, (y + e)[None], yd[None]), nl.evaluate(m, (y - e)[None], yd[None])
        dM[c] = (a["M"][0] - b["M"][0]) / (2 * h)
        dV[c] = (a["gravity"][0] - b["gravity"][0]) / (2 * h)
    G_ref = (np.einsum("cab,c,b->a", dM, yd, yd) - 0.5 * np.einsum("aij,i,j->a", dM, yd, yd)
             + dV + nl.stiffness_matrix(m) @ y)
    C = np.zeros((n, n))
    for j in range(m.n_links):
        o, N = int(m.qoff[j]), int(m.Ny[j] + m.Nz[j])
        C[o:o + N, o:o + N] = m.C[j, :N, :N]
    G_ref += C @ yd
    G = nl.evaluate(m, y[None], yd[None])["G"][0]
    assert np.abs(G - G_ref).max() < 1e-6 * np.abs(G_ref).max()


def test_rigid_limit_is_the_paper_engine():
    """Without modes every option combination is the rigid arm of ``flexsim.model.chain``."""
    rigid = [f"links.{j}.{k}=0" for j in (0, 1) for k in ("modes", "modes_out")]
    spec = load_scenario(FIG2, PAPER + rigid).spec
    _, ints = link_data(spec)
    ref = chain_model([ints], spec.base_rotation, 9.81)
    rng = np.random.default_rng(0)
    y, yd = rng.normal(size=(2, ref.n)), rng.normal(size=(2, ref.n))
    M0, G0, B0 = dynamics(ref, y, yd)
    for kin, cons in COMBOS:
        _, _, _, m = _build(rigid + [f"model.kinematics={kin}",
                                     f"model.orientation_constraints={cons}"])
        ev = nl.evaluate(m, y, yd)
        assert np.abs(ev["M"] - M0).max() < 1e-12
        assert np.abs(ev["G"] - G0).max() < 1e-11
        assert np.abs(ev["B"] - B0).max() < 1e-14


def test_small_deflection_limit_is_the_second_order_model():
    """The exact field differs from the second-order one at third order in the deflection,
    so M differs by O(q²) (ratio 100 for a tenfold amplitude); the second-order field with
    the full energy differs from the paper's truncated model (Eq. 38, the planar two-link
    arm) in the kinetic energy at third order in the elastic amplitude (q and q̇ scaled
    together: ratio 1000)."""
    _, modes, ints, ex = _build()
    so = _build(["model.kinematics=second-order"])[3]
    y0, _ = _random_state(ex, modes, 1.0, 4)
    qi = nl.modal_index(ex)
    dM = []
    for amp in (1e-3, 1e-2):
        y = y0.copy()
        y[qi] *= amp
        z = np.zeros((1, y.size))
        dM.append(np.abs(nl.evaluate(ex, y[None], z)["M"]
                         - nl.evaluate(so, y[None], z)["M"]).max())
    assert dM[1] / dM[0] == pytest.approx(100.0, rel=0.05)
    planar = "scenarios/planar_two_link.yaml"
    spec = load_scenario(planar, PAPER).spec
    pm, pints = link_data(spec)
    paper = chain_model([pints], False, 0.0)
    so_free = nonlinear_chain(load_scenario(planar, ["model.kinetic_energy=full"]).spec,
                              pm, pints)
    y0, yd0 = _random_state(so_free, pm, 1.0, 4)
    qi = nl.modal_index(so_free)
    dK = []
    for amp in (1e-4, 1e-3):
        y, yd = y0.copy(), yd0.copy()
        y[qi] *= amp
        yd[qi] *= amp * 100.0
        M_p = dynamics(paper, y[None], yd[None])[0][0]
        M_f = nl.evaluate(so_free, y[None], yd[None])["M"][0]
        dK.append(abs(0.5 * yd @ (M_f - M_p) @ yd))
    assert dK[1] / dK[0] == pytest.approx(1000.0, rel=0.05)


@pytest.mark.parametrize("kin,cons", COMBOS)
def test_energy_conserved_free_motion(kin, cons):
    """No input, gravity, base rotation, payload: K + V is conserved to RK4's accuracy and
    the drift falls at fourth order."""
    _, modes, _, m = _build([f"model.kinematics={kin}", f"model.orientation_constraints={cons}"])
    y0, yd0 = _random_state(m, modes, 0.3, 5)
    yd0 *= 0.5
    K = nl.stiffness_matrix(m)

    def energy(y, yd):
        ev = nl.evaluate(m, y[None], yd[None])
        return 0.5 * yd @ ev["M"][0] @ yd + 0.5 * y @ K @ y + ev["gravity"][0]

    drifts = []
    for dt in (2e-5, 1e-5):
        y, yd = y0.copy(), yd0.copy()
        f = lambda yy, vv: nl.accelerations(m, yy[None], vv[None], np.zeros((1, 3)))[0][0]  # noqa
        for _ in range(int(round(0.01 / dt))):
            k1y, k1v = yd, f(y, yd)
            k2y, k2v = yd + 0.5 * dt * k1v, f(y + 0.5 * dt * k1y, yd + 0.5 * dt * k1v)
            k3y, k3v = yd + 0.5 * dt * k2v, f(y + 0.5 * dt * k2y, yd + 0.5 * dt * k2v)
            k4y, k4v = yd + dt * k3v, f(y + dt * k3y, yd + dt * k3v)
            y = y + dt / 6 * (k1y + 2 * k2y + 2 * k3y + k4y)
            yd = yd + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        drifts.append(abs(energy(y, yd) - energy(y0, yd0)))
    E0 = abs(energy(y0, yd0))
    assert drifts[0] < 1e-6 * E0
    assert drifts[0] / max(drifts[1], 1e-300) > 10.0   # 16 for fourth order


# --- frequencies against an Euler-Bernoulli FE model -----------------------------------------

def fe_references(li, lo, mp, Jp):
    """FE frequencies (locked in, locked out, free in, free out), the first three elastic
    ones each, of the straight arm with in-plane link data ``li`` and out-of-plane ``lo``
    [(L, m, EI)], payload mass mp and (in plane) rotary inertia Jp (``fe_reference``)."""
    def first3(w):
        return w[w > 1.0][:3]   # the hinges' rigid-body modes are ~1e-3 numerically

    return [first3(fe_chain(li, True, False, mp, Jp)), first3(fe_chain(lo, True, False, mp)),
            first3(fe_chain(li, False, True, mp, Jp)), first3(fe_chain(lo, False, False, mp))]


def _nl_frequencies(m):
    """(locked in, locked out, free in, free out) lowest three each, classified by content."""
    n = m.n
    ev = nl.evaluate(m, np.zeros((1, n)), np.zeros((1, n)))
    M, K, B = ev["M"][0], nl.stiffness_matrix(m), ev["B"][0]
    iny = np.zeros(n, bool)
    iny[m.theta_idx] = True
    for j in range(m.n_links):
        iny[m.qoff[j]:m.qoff[j] + m.Ny[j]] = True
    out = []
    for T in (null_space(B.T), np.eye(n)):
        lam, V = eigh(T.T @ K @ T, T.T @ M @ T)
        V = T @ V
        w = np.sqrt(np.clip(lam, 0, None))
        share = np.sum(V[iny] ** 2, 0) / np.sum(V**2, 0)
        out.append(w[(w > 1e-3) & (share > 0.5)][:3])
        out.append(w[(w > 1e-3) & (share <= 0.5)][:3])
    return out[0], out[1], out[2], out[3]


def test_fig2_arm_frequencies_against_finite_elements():
    """The straight Fig. 2 arm at rest, no gravity, default functions and joints (clamped-
    loaded, orientation constraints), 6 modes per direction and link: locked joints (a
    stepped cantilever) and free joints (base hinge about y out of plane, hinges about z in
    plane, the elbow rigid out of plane), within 1 % of the FE model (in fact ~0.05 %)."""
    spec = load_scenario(FIG2, DEFAULTS + [f"links.{j}.{k}=6" for j in (0, 1)
                                           for k in ("modes", "modes_out")]
                         + ["gravity=0", "links.0.shape=clamped-loaded",
                            "links.1.shape=clamped-loaded"]).spec
    modes, ints = link_data(spec)
    m = nonlinear_chain(spec, modes, ints)
    li = [(L.length, L.mass_per_length, L.EI) for L in spec.links]
    lo = [(L.length, L.mass_per_length, L.EI_out) for L in spec.links]
    mp, Jp = spec.payload.mass, spec.payload.inertia
    ref = fe_references(li, lo, mp, Jp)
    got = _nl_frequencies(m)
    for g, r in zip(got, ref):
        assert np.all(np.abs(g / r - 1.0) < 0.01), (g, r)
    # the published FE numbers of issue 15 (locked in-plane 13.93, 85.50, 247.7 rad/s)
    assert np.allclose(ref[0], [13.93, 85.50, 247.7], rtol=5e-4)
    # the paper's model misses the out-of-plane ones by 40-218 % (no orientation constraints)
    paper = nonlinear_chain(load_scenario(FIG2, ["model.kinetic_energy=full",
                                                 "gravity=0"]).spec,
                            *link_data(load_scenario(FIG2, PAPER + ["gravity=0"]).spec))
    free_out = _nl_frequencies(paper)[3]
    assert free_out[0] / ref[3][0] > 2.0


def test_large_deflection_statics_against_the_elastica():
    """A clamped link bending under its own weight (w L³/EI = 3, tip slope ~0.45 rad): the
    static equilibrium of exact kinematics (G = 0 at rest) converges to the elastica
    EI θ'' = w (L − s) cos θ solved by shooting; the second-order field does not."""
    L, mass, EI, g = 1.0, 1.0, 1.0, 3.0
    w = mass * g

    def shoot(k0):
        sol = solve_ivp(lambda s, u: [u[1], w * (L - s) * np.cos(u[0]) / EI], (0, L),
                        [0.0, k0], rtol=1e-12, atol=1e-12, dense_output=True)
        return sol

    k0 = brentq(lambda k: shoot(k).y[1, -1], -10.0, 0.0)
    sol = shoot(k0)
    s = np.linspace(0, L, 20001)
    th = sol.sol(s)[0]
    tip_y = np.trapezoid(np.sin(th), s)
    tips = {}
    for kin in ("exact", "second-order"):
        for N in (4, 8):
            sc = load_scenario("scenarios/seed_open_loop.yaml", [
                f"model.kinematics={kin}", "model.kinetic_energy=full",
                f"links.0.modes={N}", "links.0.shape=clamped-free",
                f"links.0.length={L}", f"links.0.mass_per_length={mass}", f"links.0.EI={EI}",
                "plane=vertical", f"gravity={g}", "initial.theta=[0.0]"])
            modes, ints = link_data(sc.spec)
            m = nonlinear_chain(sc.spec, modes, ints)
            qi = nl.modal_index(m)

            def res(q):
                y = np.zeros(m.n)
                y[qi] = q
                return nl.evaluate(m, y[None], np.zeros((1, m.n)))["G"][0][qi]

            q = fsolve(res, np.zeros(qi.size), xtol=1e-13)
            y = np.zeros(m.n)
            y[qi] = q
            tips[kin, N] = nl.evaluate(m, y[None], np.zeros((1, m.n)))["end"][0, 1]
    assert abs(tips["exact", 8] - tip_y) < 2e-5 * L
    assert abs(tips["exact", 8] - tip_y) < abs(tips["exact", 4] - tip_y) + 1e-9
    assert abs(tips["second-order", 8] - tip_y) > 1e-3 * L


@pytest.mark.parametrize("name", ["closed_loop_fig9_rigid_frame",
                                  "closed_loop_gentle_three_sensors"])
def test_closed_loop_on_the_nonlinear_plant_in_the_stiff_limit(name):
    """The paper's sampled loops driving the nonlinear chain (defaults, the scenario's
    pinned-free functions): with the link 100× stiffer the plant's nonlinear terms vanish and
    the loop gives the paper-plant loop's tracking error and torques (measured 1e-7
    relative); on the paper's flexible link they diverge (README)."""
    import flexsim

    path = f"scenarios/{name}.yaml"
    stiff = ["links.0.EI=75665.0", "simulation.estimates=false"]   # not about estimates
    a = flexsim.run(path, stiff)
    b = flexsim.run(path, stiff + DEFAULTS + ["links.0.shape=pinned-free"])
    assert a.diverged is None and b.diverged is None
    for k in ("max_abs_tracking_error_rad", "max_abs_torque_Nm"):
        assert b.summary[k] == pytest.approx(a.summary[k], rel=1e-5)


def test_small_motion_warnings_concern_the_paper_model_only():
    """The seed maneuver (max |tip|/L 0.27): the paper's model warns that it is expected to
    deviate from the exact engine (the fit of README's table) and reports the prediction; on
    the defaults (exact kinematics, full energy) neither, since that fit is not theirs."""
    import flexsim

    seed = "scenarios/seed_open_loop.yaml"
    paper = flexsim.run(seed)
    assert paper.summary["monitor_predicted_modal_deviation"] > 1.0
    # measured by the run on the defaults (issue 23), which supersedes the fitted warning
    assert paper.summary["error_estimate_model_scaled"] > 1.0
    assert any(w.startswith("paper's model:") for w in paper.monitor_warnings)
    assert not any(w.startswith("small motion:") for w in paper.monitor_warnings)
    fitted = flexsim.run(seed, ["simulation.estimates=false"])
    assert any(w.startswith("small motion:") for w in fitted.monitor_warnings)
    nl_run = flexsim.run(seed, DEFAULTS + ["links.0.shape=clamped-loaded"])
    assert "monitor_predicted_modal_deviation" not in nl_run.summary
    assert "error_estimate_model_scaled" not in nl_run.summary
    assert not any(w.startswith(("small motion", "paper's model")) for w in
                   nl_run.monitor_warnings)
    assert nl_run.summary["monitor_max_tip_ratio"] > 0.2       # the same large maneuver


def _elastica_tip_load(alpha):
    """The elastica of a cantilever under a dead tip load P (α = PL²/EI) in closed form: with
    φ the slope, φ'² = (2P/EI)(sin φ_L − sin φ), so L√(2α)/L = ∫₀^φ_L dφ/√(sin φ_L − sin φ)
    fixes the tip slope φ_L and the tip displacements are the same integrals of sin φ and
    cos φ (Bisshopp & Drucker 1945: α = 1 → 0.30172 L down, 0.05643 L in).  Returns (φ_L,
    vertical, horizontal) / L.  The integrals by quadrature after φ = φ_L − u²."""
    from scipy.integrate import quad

    def integral(fl, f):
        return quad(lambda u: 2 * u * f(fl - u * u) / np.sqrt(np.sin(fl) - np.sin(fl - u * u)),
                    0.0, np.sqrt(fl), limit=200)[0]

    s = np.sqrt(2 * alpha)
    with np.errstate(divide="ignore", invalid="ignore"):
        fl = brentq(lambda f: integral(f, lambda p: 1.0) - s, 1e-6, np.pi / 2 - 1e-9)
        return fl, integral(fl, np.sin) / s, 1.0 - integral(fl, np.cos) / s


@pytest.mark.parametrize("alpha", [1.0, 2.0])
def test_large_deflection_tip_load_against_the_elastica_closed_form(alpha):
    """A clamped link (massless in effect: 1e-6 kg/m) with a 1 kg payload under gravity α:
    the static equilibrium of exact kinematics (G = 0 at rest; tip slope 0.46 and 0.78 rad)
    against the elastica's closed form, 8 modes within 1e-6 L; the second-order field is off by
    more than 1e-3 L."""
    fl, dv, dh = _elastica_tip_load(alpha)
    if alpha == 1.0:
        assert dv == pytest.approx(0.30172, abs=1e-5) and dh == pytest.approx(0.05643, abs=1e-5)
    tips = {}
    for kin in ("exact", "second-order"):
        sc = load_scenario("scenarios/seed_open_loop.yaml", DEFAULTS + [
            f"model.kinematics={kin}", "links.0.modes=8", "links.0.length=1.0",
            "links.0.mass_per_length=1e-6", "links.0.EI=1.0", "links.0.shape=clamped-loaded",
            "plane=vertical", f"gravity={alpha}", "payload.mass=1.0", "initial.theta=[0.0]"])
        modes, ints = link_data(sc.spec)
        m = nonlinear_chain(sc.spec, modes, ints)
        qi = nl.modal_index(m)
        z = np.zeros((1, m.n))

        def res(q):
            y = np.zeros(m.n)
            y[qi] = q
            return nl.evaluate(m, y[None], z)["G"][0][qi]

        y = np.zeros(m.n)
        y[qi] = fsolve(res, np.zeros(qi.size), xtol=1e-12)
        tips[kin] = nl.evaluate(m, y[None], z)["end"][0]
    ex = tips["exact"]
    assert abs(ex[1] + dv) < 1e-6 and abs((1.0 - ex[0]) - dh) < 1e-6
    assert abs(tips["second-order"][1] + dv) > 1e-3
