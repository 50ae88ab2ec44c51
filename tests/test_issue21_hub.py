"""Issue 21, item 1: hub (rotor) inertia and joint friction in every engine.

References: the rigid arm with a hub, (I_1 + J_h) θ̈ = T − c θ̇ in closed form; the pinned
beam with a hub, against a Hermite finite-element model written here; the energy balance
dE/dt = T q̇ − c q̇² (friction dissipates exactly what the encoder rate says).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
import yaml

from flexsim.scenario import validate

L, RHO, EI = 3.657, 4.015, 756.65
I1 = RHO * L**3 / 3
PAPER = {"kinematics": "second-order", "kinetic_energy": "quadratic",
         "orientation_constraints": False}


def _scenario(link: dict, model: dict | None = None, **extra):
    data = {"links": [{"length": L, "mass_per_length": RHO, "EI": EI, **link}],
            "simulation": {"duration": 1.0, "dt": 1e-3}}
    if model:
        data["model"] = model
    data.update(extra)
    return validate(yaml.safe_load(yaml.safe_dump(data)), Path("."), "t")


def fe_pinned_hub(J: float, n_el: int = 60) -> np.ndarray:
    """ω [rad/s] of the uniform pinned-free beam whose root slope carries a rotary inertia J
    (Hermite cubics, w(0) = 0, the root slope free); the rigid rotation (ω = 0) dropped."""
    n = 2 * (n_el + 1)
    h = L / n_el
    hh = h * h
    k = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * hh, -6 * h, 2 * hh],
                              [-12, -6 * h, 12, -6 * h], [6 * h, 2 * hh, -6 * h, 4 * hh]])
    me = RHO * h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * hh, 13 * h, -3 * hh],
                                   [54, 13 * h, 156, -22 * h],
                                   [-13 * h, -3 * hh, -22 * h, 4 * hh]])
    K, M = np.zeros((n, n)), np.zeros((n, n))
    for e in range(n_el):
        idx = np.arange(2 * e, 2 * e + 4)
        K[np.ix_(idx, idx)] += k
        M[np.ix_(idx, idx)] += me
    M[1, 1] += J
    keep = np.arange(1, n)
    w2 = np.sort(sla.eigh(K[np.ix_(keep, keep)], M[np.ix_(keep, keep)], eigvals_only=True))
    return np.sqrt(np.clip(w2[1:], 0.0, None))


@pytest.mark.parametrize("model", [PAPER, None], ids=["paper-chain", "nonlinear-chain"])
def test_modal_chain_pinned_beam_with_hub_matches_fe(model):
    from flexsim.build_chain import build_chain, chain_frequencies
    from flexsim.model.chain_nl import frequencies as nl_frequencies

    J = 0.1 * I1
    ref = fe_pinned_hub(J)

    def freqs(shape, n):
        cs = build_chain(_scenario({"modes": n, "shape": shape, "hub_inertia": J}, model))
        y0 = cs.x0[:, :cs.model.n]
        return chain_frequencies(cs.model, y0) if cs.nl is None else nl_frequencies(cs.nl, y0)

    # joint-tangent (clamped-free) functions carry the root moment the hub needs
    assert freqs("clamped-free", 8)[:3] == pytest.approx(ref[:3], rel=1e-6)
    # pinned-free functions have no root curvature: Rayleigh-Ritz bounds from above, slowly
    w4, w8 = freqs("pinned-free", 4)[:3], freqs("pinned-free", 8)[:3]
    assert np.all(w4 > w8) and np.all(w8 > ref[:3]) and w8[0] < 1.03 * ref[0]
    # the hub moves the frequencies: 15.83 rad/s without it
    assert fe_pinned_hub(0.0)[0] == pytest.approx(15.83, abs=0.01)
    assert ref[0] < 0.85 * fe_pinned_hub(0.0)[0]


def test_exact_pinned_beam_with_hub_matches_fe():
    from flexsim.model import exact

    J = 0.1 * I1
    sc = _scenario({"modes": 1, "hub_inertia": J}, {"engine": "exact"})
    errs = []
    for N in (16, 32):
        w = exact.frequencies(exact.exact_model(sc.spec, segments=N))
        errs.append(np.abs(w[:2] / fe_pinned_hub(J)[:2] - 1.0))
    assert np.all(errs[1] < 2e-3)
    assert np.all(errs[1] < errs[0])   # converging to the FE value


def _table_scenario(tmp_path, link, model, T, duration=1.0, dt=1e-3, engine=None):
    (tmp_path / "torque.csv").write_text(f"time,torque\n0,{T}\n{duration + 1},{T}\n")
    data = {"links": [{"length": L, "mass_per_length": RHO, "EI": EI, **link}],
            "simulation": {"duration": duration, "dt": dt},
            "input": {"profile": "table", "file": "torque.csv"}}
    if model or engine:
        data["model"] = {**(model or {}), **({"engine": engine} if engine else {})}
    return validate(yaml.safe_load(yaml.safe_dump(data)), tmp_path, "t")


@pytest.mark.parametrize("model", [PAPER, None], ids=["paper-chain", "nonlinear-chain"])
def test_rigid_arm_with_hub_and_friction_closed_form(tmp_path, model):
    """(I_1 + J) θ̈ = T − c θ̇ from rest under a constant T on the rigid link (modes: 0):
    θ̇ = (T/c)(1 − e^{−ct/I}), θ = (T/c)(t − (I/c)(1 − e^{−ct/I}))."""
    from flexsim import simulate

    J, c, T = 6.5, 20.0, 50.0
    Itot = I1 + J
    log = simulate(_table_scenario(tmp_path, {"modes": 0, "hub_inertia": J,
                                              "joint_damping": c}, model, T))
    t = log["time"]
    th_d = T / c * (1 - np.exp(-c * t / Itot))
    th = T / c * (t - Itot / c * (1 - np.exp(-c * t / Itot)))
    np.testing.assert_allclose(log["theta_dot"][:, 0], th_d, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(log["theta"][:, 0], th, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(log["rigid/theta"][:, 0], th, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("engine,model", [(None, PAPER), (None, None), ("exact", None)],
                         ids=["paper-chain", "nonlinear-chain", "exact"])
def test_friction_dissipates_c_qdot_squared(tmp_path, engine, model):
    """A flexible link with hub and joint friction under a constant torque: the work of the
    torque minus ∫ c q̇² dt equals the change of the arm's energy."""
    from flexsim import simulate

    J, c, T = 6.5, 30.0, 40.0
    log = simulate(_table_scenario(tmp_path, {"modes": 2, "hub_inertia": J, "joint_damping": c},
                                   model, T, duration=0.5, dt=2e-4, engine=engine))
    t, qd = log["time"], log["q_dot"][:, 0]
    E = log["energy/kinetic"] + log["energy/strain"] + log["energy/gravity"]
    # trapezoidal rule on the recorded rates: O(dt²) ~ 1e-7 relative
    work = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(t) * (T * (qd[1:] + qd[:-1])))])
    diss = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(t) * c * (qd[1:]**2 + qd[:-1]**2))])
    assert diss[-1] > 0.05 * work[-1]                    # friction matters here
    np.testing.assert_allclose(E - E[0], work - diss, atol=2e-5 * work[-1])


def test_linearize_carries_hub_and_friction():
    """``flexsim linearize``: the rigid link's pole −c/(I_1 + J) and the elastic poles ±iω of
    the FE pinned beam with hub."""
    from flexsim.analysis.linearize import linearize

    J, c = 6.5, 20.0
    lm = linearize(_scenario({"modes": 0, "hub_inertia": J, "joint_damping": c}, PAPER))
    assert np.sort(lm.poles().real) == pytest.approx([-c / (I1 + J), 0.0], abs=1e-12)
    lm = linearize(_scenario({"modes": 6, "shape": "clamped-free", "hub_inertia": J}, PAPER))
    w = np.sort(np.abs(lm.poles().imag))
    w = w[w > 1e-6][::2]
    assert w[:2] == pytest.approx(fe_pinned_hub(J)[:2], rel=1e-6)
