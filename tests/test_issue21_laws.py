"""Issue 21, items 3 and 5: laws beyond the paper's, the PPF damping layer, a Python law, and
the linearised sampled loop (``flexsim loop``).

References: the deadbeat analysis of ``flexsim.controllers.laws`` (error map eigenvalues 0 and
(4 − ρ)/(4 + ρ) on a rigid link), the sampled double integrator under PD with a zero-order hold
(closed form), the step response of the PPF filter (closed form), the built-in computed-torque
law written again as a Python callable, and the issue's measurements (encoder PD on a bare
pinned beam is unstable sampled, a 10 % hub makes it stable; the two-link loop on the exact
plant is unstable by two orders of magnitude).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

import flexsim
from flexsim.errors import ScenarioError
from flexsim.scenario import validate

ROOT = Path(__file__).resolve().parents[1]
L, RHO, EI = 3.657, 4.015, 756.65
I1 = RHO * L**3 / 3
PAPER = {"kinematics": "second-order", "kinetic_energy": "quadratic",
         "orientation_constraints": False}


def _single(controller: dict, link: dict | None = None, model: dict | None = None,
            duration: float = 0.3, sensors=None, reference=None):
    data = {"links": [{"length": L, "mass_per_length": RHO, "EI": EI, "modes": 2,
                       **(link or {})}],
            "model": {**PAPER, **(model or {})},
            "simulation": {"duration": duration, "dt": 1e-3},
            "controller": {"sample_time": 0.002, "model": "rigid", **controller},
            "reference": reference or {"shape": "triangular-velocity", "peak_rate": 0.5,
                                       "duration": 0.2},
            "sensors": sensors or [{"kind": "encoder"}, {"kind": "slope", "at": 0.0}]}
    return validate(yaml.safe_load(yaml.safe_dump(data)), Path("."), "t")


def _loop(sc):
    from flexsim.analysis.loop import build_loop
    from flexsim.drivers.loop_map import analyse

    return analyse(build_loop(sc))


def test_loop_of_the_deadbeat_law_on_a_rigid_link():
    """Eq. 26 on I_1 θ̈ = T (modes 0), rho = Q1 h²/Q2: eigenvalues 0 and (4 − ρ)/(4 + ρ)."""
    for rho in (1.0, 4.0, 0.5):
        h = 0.002
        sc = _single({"law": "pointwise-optimal", "feedback": "joint",
                      "weights": {"position": rho / h**2, "velocity": 1.0}},
                     link={"modes": 0}, sensors=[{"kind": "encoder"}])
        lam = np.sort(np.abs(_loop(sc).eigenvalues))
        expect = abs((4 - rho) / (4 + rho))
        assert lam[-1] == pytest.approx(expect, abs=1e-6)
        assert lam[0] == pytest.approx(0.0, abs=1e-4)


def test_loop_of_pd_on_a_rigid_link_with_hub():
    """Sampled PD on (I_1 + J) θ̈ = T, zero-order hold: Φ = A − b k with A = [[1, h], [0, 1]],
    b = [h²/2, h]/I; the modal chain with hub and no modes gives exactly its eigenvalues."""
    J, kp, kd, h = 6.5, 4000.0, 300.0, 0.002
    sc = _single({"law": "pd", "kp": kp, "kd": kd, "feedforward": "none",
                  "feedback": "encoder"}, link={"modes": 0, "hub_inertia": J},
                 sensors=[{"kind": "encoder"}])
    It = I1 + J
    Phi = np.array([[1, h], [0, 1]]) - np.outer([h * h / (2 * It), h / It], [kp, kd])
    expect = np.sort_complex(np.linalg.eigvals(Phi))
    lam = _loop(sc).eigenvalues
    lam = np.sort_complex(lam[np.abs(lam) > 1e-9])
    np.testing.assert_allclose(lam, expect, atol=1e-7)


def test_encoder_pd_on_the_exact_plant_needs_a_hub():
    """The issue: encoder PD on the bare pinned beam is unstable sampled (the root admittance
    does not roll off); 6.5 kg m² of hub (10 % of I_1) makes it stable."""
    ctl = {"law": "pd", "omega": 10.0, "feedback": "encoder", "feedforward": "rigid"}
    bare = _loop(_single(ctl, model={"engine": "exact", "segments": 8},
                         sensors=[{"kind": "encoder"}]))
    hub = _loop(_single(ctl, link={"hub_inertia": 6.5}, model={"engine": "exact",
                                                                 "segments": 8},
                        sensors=[{"kind": "encoder"}]))
    assert bare.verdict == "unstable" and bare.spectral_radius > 2.0
    assert hub.spectral_radius < 1.0


def test_two_link_loop_on_the_exact_plant_is_unstable():
    from flexsim.analysis.loop import loop_analysis

    sc = flexsim.load_scenario(ROOT / "scenarios" / "closed_loop_two_link.yaml",
                               ["model.segments=6"])
    rep = loop_analysis(sc, plant="exact")
    assert rep.verdict == "unstable" and rep.spectral_radius > 50
    # flexsim run's warning: the e-folding time h / ln ρ, and divergence expected in a 3 s run
    from flexsim.analysis.loop import build_loop
    from flexsim.drivers.loop_map import loop_warnings

    sc = flexsim.load_scenario(ROOT / "scenarios" / "closed_loop_two_link.yaml",
                               ["model.segments=6", "model.engine=exact"])
    (w,) = loop_warnings(build_loop(sc), 3.0)
    t_e = 0.002 / np.log(rep.spectral_radius)
    assert f"grow by e every {t_e:.3g} s; expect divergence" in w


def test_computed_torque_bandwidth_is_the_gains():
    a = _single({"law": "computed-torque", "omega": 30.0, "zeta": 0.7, "feedback": "frame"})
    b = _single({"law": "computed-torque", "gains": {"C1": 2 * 0.7 * 30.0, "C2": 900.0},
                 "feedback": "frame"})
    la, lb = flexsim.simulate(a), flexsim.simulate(b)
    np.testing.assert_array_equal(la["torque"], lb["torque"])


def test_pd_law_closed_form():
    from flexsim.controllers.designs import PDLaw, relative_map

    D = relative_map(2, False)
    law = PDLaw(np.array([10.0, 20.0]), np.array([1.0, 2.0]), D,
                lambda r, rd, rdd: 5.0 * rdd)
    th, thd = np.array([[0.1, 0.3]]), np.array([[0.0, 1.0]])
    r, rd, rdd = np.array([[0.2, 0.2]]), np.array([[0.5, 0.5]]), np.array([[1.0, 2.0]])
    # relative errors: joint 1: 0.1, joint 2: (0.2 - 0.2) - (0.3 - 0.1) = -0.2; rates 0.5, -1
    expect = [10 * 0.1 + 1 * 0.5 + 5.0, 20 * -0.2 + 2 * -1.0 + 10.0]
    np.testing.assert_allclose(law(th, thd, r, rd, rdd)[0], expect)


def test_ppf_filter_is_exact_for_a_held_input():
    """ξ̈ + 2ζω ξ̇ + ω² ξ = ω² e, e = 1 held: ξ(t) = 1 − e^{−ζωt}(cos ω_d t + ζ/√(1−ζ²) sin ω_d t)."""
    from flexsim.controllers.designs import ppf_layer

    w, z, h = 15.0, 0.3, 0.002
    lay = ppf_layer(0, np.array([0.5]), 0, w, z, 0.4, False, h)
    xi = lay.init(1)
    for _ in range(100):
        T, xi = lay(xi, np.ones((1, 1)), np.zeros((1, 1)))
    t = 100 * h
    wd = w * np.sqrt(1 - z * z)
    exact = 1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / np.sqrt(1 - z * z) * np.sin(wd * t))
    assert xi[0, 0] == pytest.approx(exact, rel=1e-12)
    assert T[0, 0] == pytest.approx(0.4 / 0.5 * exact, rel=1e-12)


def test_ppf_damps_the_first_mode_on_the_exact_plant():
    """Frame computed torque leaves the first pinned mode undamped; PPF of the pin's slope
    (static part removed, frame compensation on) damps it, at the same frame bandwidth."""
    ctl = {"law": "computed-torque", "omega": 30.0, "feedback": "frame"}
    ex = {"engine": "exact", "segments": 8}

    def first_mode(lm):
        w, z = lm.oscillatory()
        near = (w > 8) & (w < 25)
        return w[near], z[near]

    w0, z0 = first_mode(_loop(_single(ctl, model=ex)))
    w1, z1 = first_mode(_loop(_single({**ctl, "damping": {"kind": "ppf", "sensor": 1,
                                                          "gain": 0.5}}, model=ex)))
    assert np.max(np.abs(z0)) < 1e-3
    assert np.min(z1) > 0.15


def test_python_law_equals_the_built_in_law():
    """The computed-torque law written as a callable gives the built-in law's torques, on
    the closed-form single link and on the exact plant."""
    C1, C2 = 60.0, 900.0

    def ct(t, m, r):
        return I1 * (r["theta_ddot"] + C1 * (r["theta_dot"] - m["theta_hat_dot"])
                     + C2 * (r["theta"] - m["theta_hat"]))

    # (the exact plant's sensor rates are central differences over 1e-6 s, which turn the
    # 1-ulp difference of the two sums into ~1e-10 rad/s: hence its looser tolerance)
    for model, rtol in (({}, 1e-12), ({"engine": "exact", "segments": 6}, 1e-7)):
        sc = _single({"law": "computed-torque", "gains": {"C1": C1, "C2": C2},
                      "feedback": "frame"}, model=model, duration=0.1)
        a = flexsim.simulate(sc)
        b = flexsim.simulate(sc, law=ct)
        np.testing.assert_allclose(b["torque"], a["torque"], rtol=rtol)
        assert b.attrs["law"] == "python"


def test_python_law_bad_output_and_bad_keys():
    sc = _single({"law": "computed-torque", "omega": 10.0})
    with pytest.raises(ScenarioError) as e:
        flexsim.run(sc, law=lambda t, m, r: [1.0, 2.0])
    assert e.value.key == "law"
    with pytest.raises(ScenarioError) as e:
        flexsim.run(sc, law=3)
    assert e.value.key == "law"
    with pytest.raises(ScenarioError) as e:
        _single({"law": "pd", "kp": -1.0, "kd": 1.0})
    assert e.value.key == "controller.kp"
    with pytest.raises(ScenarioError) as e:
        _single({"law": "pd", "omega": 10.0, "gain": 1.0})
    assert "controller" in e.value.key and "gain" in str(e.value)
    with pytest.raises(ScenarioError) as e:
        _single({"law": "computed-torque", "omega": 10.0,
                 "damping": {"kind": "ppf", "sensor": 1, "gain": 1.5}})
    assert e.value.key.startswith("controller.damping")


def test_paper_law_warns_on_a_plant_that_is_not_the_papers():
    from flexsim.analysis.loop import build_loop

    po = {"law": "pointwise-optimal", "weights": {"position": 250000.0, "velocity": 1.0}}
    assert not any("paper's pointwise-optimal" in w for w in build_loop(_single(po)).warnings)
    w = build_loop(_single(po, model={"engine": "exact", "segments": 4})).warnings
    assert any("paper's pointwise-optimal" in x and "exact engine" in x for x in w)


LQG_LINK = {"hub_inertia": 6.5, "shape": "clamped-free", "modes": 3}
LQG_SENSORS = [{"kind": "encoder"}, {"kind": "slope", "at": 0.9}]


def _lqg(weights: dict, model: dict | None = None, duration: float = 0.3):
    return _single({"law": "lqg", "feedback": "joint",
                    "lqg": {"position": 1e6, "rate": 1e3, "effort": 1e-3,
                            "process_noise": 0.1, **weights}},
                   link=LQG_LINK, model=model, sensors=LQG_SENSORS, duration=duration)


def test_lqg_gains_are_python_controls():
    """K and L of ``flexsim.controllers.lqg.design`` against python-control's dlqr and dlqe
    on the same discrete model."""
    control = pytest.importorskip("control")
    from flexsim.analysis.loop import build_loop

    cl = build_loop(_lqg({"modal": 1e3, "modal_rate": 10.0}))
    g = cl.lqg
    n2 = g.Phi.shape[0]
    spec = cl.scenario.spec.controller.lqg
    n = g.n
    qd = np.zeros(n2)
    r, v = g.rigid, np.setdiff1d(np.arange(n), g.rigid)
    qd[r], qd[v], qd[n + r], qd[n + v] = spec.position, spec.modal, spec.rate, spec.modal_rate
    qd = np.maximum(qd, 1e-9 * qd.max())
    K, _, _ = control.dlqr(g.Phi, g.Gam, np.diag(qd), spec.effort * np.eye(1))
    np.testing.assert_allclose(g.K, K, rtol=1e-6, atol=1e-9 * np.abs(K).max())
    W = spec.process_noise**2 * g.Gam @ g.Gam.T
    W = W + 1e-9 * np.abs(W).max() * np.eye(n2)
    V = np.diag([spec.encoder_noise**2, spec.sensor_noise**2])
    # python-control's gain is the predictor's, Φ P Cᵀ (C P Cᵀ + V)⁻¹ = Φ L
    Lp, _, _ = control.dlqe(g.Phi, np.eye(n2), g.C, W, V)
    np.testing.assert_allclose(g.Phi @ g.L, Lp, rtol=1e-6, atol=1e-9 * np.abs(Lp).max())


def test_lqg_on_the_exact_plant_is_stable_and_damps_the_first_mode():
    ex = {"engine": "exact", "segments": 8}

    def first(lm):
        w, z = lm.oscillatory()
        i = np.argmin(np.abs(w - 3.6))
        return w[i], z[i]

    plain = _loop(_lqg({}, ex))
    damped = _loop(_lqg({"modal": 1e3, "modal_rate": 10.0}, ex))
    assert plain.spectral_radius < 1.0 and damped.spectral_radius < 1.0
    assert first(plain)[1] < 0.03 < 0.1 < first(damped)[1]
    log = flexsim.simulate(_lqg({"modal": 1e3, "modal_rate": 10.0}, ex, duration=0.6))
    assert np.max(np.abs(log["tracking_error"])) < 0.05
    with pytest.raises(ScenarioError) as e:
        _single({"law": "lqg", "lqg": {"position": 1.0, "effort": 1.0}, "delay_steps": 1})
    assert e.value.key == "controller.delay_steps"


CONTROL = ROOT / "scenarios" / "control"


def test_shipped_control_scenarios_build_and_their_loops():
    """The study's scenarios build; exact_single's frozen shaper brackets the plant's own
    frequencies (the seed link's pinned-free 15.83, 51.29 rad/s, each also × 2^±1/2); its
    loop is stable on the modes it reaches, the undamped elastic modes that frame feedback
    leaves alone named as unreached, |z| = 1 to 1e-6 (third pass: it was "marginal"), the
    two-link design's stable, the two-link loop without the rotors unstable."""
    from flexsim.analysis.loop import build_loop, loop_analysis
    from flexsim.drivers.closed_loop_chain import plant_frequencies
    from flexsim.sweep.spec import load_sweep

    sc = flexsim.load_scenario(CONTROL / "exact_single.yaml", ["model.segments=16"])
    cl = build_loop(sc)
    w = np.array(cl.references[0].omegas)
    for wp in plant_frequencies(cl.system, cl.plant)[:2]:
        for f in (2**-0.5, 1.0, 2**0.5):
            assert np.min(np.abs(w / (f * wp) - 1)) < 1e-3
    rep = loop_analysis(sc, span=0.0)
    assert rep.verdict == "stable" and abs(rep.spectral_radius - 1) < 1e-9
    assert rep.n_unreached >= 2 and rep.unreached_deviation < 1e-6
    assert rep.reached_radius < 1 - rep.band
    two = flexsim.load_scenario(CONTROL / "exact_two_link.yaml", ["model.segments=8"])
    assert loop_analysis(two).verdict == "stable"
    bare = flexsim.load_scenario(CONTROL / "exact_two_link.yaml",
                                 ["model.segments=8", "links.0.hub_inertia=0",
                                  "links.1.hub_inertia=0", "links.0.joint_damping=0",
                                  "links.1.joint_damping=0", "controller.zeta=1"])
    assert loop_analysis(bare).verdict == "unstable"
    sw = load_sweep(CONTROL / "which_controller.yaml")
    assert len(sw.cases) == 9
