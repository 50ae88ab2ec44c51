"""Closed-loop control (issue #4): laws, sampling and delay, modal extraction, shipped scenarios.

References are independent of the code under test: the one-step index minimised numerically,
the closed-form error dynamics of the sampled rigid loop (written out here from the gain
formulas of the issue), the plant's own modal coordinates, and the paper's statements.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import PAPER_MODEL
from scipy.integrate import cumulative_trapezoid
from scipy.optimize import minimize_scalar
from typer.testing import CliRunner

from flexsim.cli import app
from flexsim.controllers.laws import pointwise_optimal_gains, pointwise_optimal_torque
from flexsim.controllers.profiles import Profile, design_amplitude
from flexsim.controllers.references import RestToRest, TriangularVelocity
from flexsim.drivers.closed_loop_chain import (
    build_chain_closed_loop,
    run_chain_closed_loop,
    simulate_chain_closed_loop,
)
from flexsim.drivers.trajectory import DivergenceError
from flexsim.errors import ScenarioError
from flexsim.model.beam import beam_modes
from flexsim.results.summary import closed_loop_summary
from flexsim.scenario import load_scenario, validate

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
LINK = {"length": 3.657, "mass_per_length": 4.015, "EI": 756.65, "modes": 3,
        "shape": "pinned-free"}
I1 = 4.015 * 3.657**3 / 3


def rigid_case(tmp_path: Path, rho: float, h: float = 0.01, delay: int = 0,
               predict: bool = False, theta0: float = 0.05, omega0: float = 0.3,
               regulate: bool = False, duration: float = 0.3):
    """A rigid link (no modes) with the exact rigid control model and joint feedback."""
    data = {
        "links": [dict(LINK, modes=0)],
        "simulation": {"duration": duration, "dt": 0.001},
        "initial": {"theta": [theta0], "theta_dot": [omega0]},
        "controller": {"law": "pointwise-optimal", "sample_time": h,
                       "weights": {"position": rho / h**2, "velocity": 1.0, "effort": 0.0},
                       "model": "rigid", "feedback": "joint", "delay_steps": delay,
                       "predict": predict},
        "reference": {"shape": "triangular-velocity"},
    }
    if regulate:
        (tmp_path / "zero.csv").write_text("time,theta,theta_dot\n0,0,0\n10,0,0\n")
        data["reference"] = {"shape": "table", "file": "zero.csv"}
    return build_chain_closed_loop(validate(data, tmp_path, "rigid"))


def sampled_errors(cl):
    log = simulate_chain_closed_loop(cl)
    k = round(cl.h / cl.system.dt)
    return log["tracking_error"][::k, 0], log["tracking_error_rate"][::k, 0], log


# --- the law --------------------------------------------------------------------------------

@pytest.mark.parametrize("h, Q1, Q2, R", [(0.01, 3e4, 1.0, 0.0), (0.005, 1e5, 2.0, 3e-9),
                                          (0.02, 0.0, 1.0, 1e-4)])
def test_pointwise_optimal_minimises_the_one_step_index(h, Q1, Q2, R):
    rng = np.random.default_rng(1)
    q, qd, qa, qad = rng.normal(size=4)
    M, G = 65.0, 12.0  # frozen model; d' = G/M
    T = pointwise_optimal_torque(pointwise_optimal_gains(h, Q1, Q2, R), np.array([[[M]]]),
                                 np.array([[G]]), np.array([[q]]), np.array([[qd]]),
                                 np.array([[qa]]), np.array([[qad]]))[0, 0]

    def J(a):  # Eq. 25 prediction with F' = a − G/M, the index of the issue
        F = a - G / M
        eq = qa - (q + h * qd + 0.5 * h * h * F)
        ev = qad - (qd + h * F)
        return 0.5 * Q1 * eq**2 + 0.5 * Q2 * ev**2 + 0.5 * R * a**2

    a_star = minimize_scalar(J, bracket=(-1e4, 1e4), tol=1e-14).x
    assert T / M == pytest.approx(a_star, rel=1e-6, abs=1e-6)


def test_deadbeat_after_two_samples(tmp_path):
    e, ed, _ = sampled_errors(rigid_case(tmp_path, rho=4.0, duration=0.6))
    assert abs(e[0]) == pytest.approx(0.05) and abs(e[1]) > 1e-3
    assert np.max(np.abs(e[2:])) < 1e-12 and np.max(np.abs(ed[2:])) < 1e-10


@pytest.mark.parametrize("rho", [1.0, 0.5, 9.0])
def test_error_decays_by_4_minus_rho_over_4_plus_rho(tmp_path, rho):
    e, ed, _ = sampled_errors(rigid_case(tmp_path, rho=rho))
    lam = (4 - rho) / (4 + rho)
    np.testing.assert_allclose(e[2:8] / e[1:7], lam, rtol=1e-7)
    np.testing.assert_allclose(ed[2:8] / ed[1:7], lam, rtol=1e-7)


def _delayed_matrix(rho: float, h: float) -> np.ndarray:
    """Regulation with the torque applied one sample late, z = (q, q̇, a_applied)."""
    Q2 = 1.0
    Q1 = rho * Q2 / h**2
    W = h**4 * Q1 / 4 + h**2 * Q2
    C1, C2 = h * Q2 / W, 0.5 * h**2 * Q1 / W
    C3 = -h * C2
    return np.array([[1.0, h, 0.5 * h * h], [0.0, 1.0, h], [-C2, -C1 + C3, 0.0]])


def test_delay_without_prediction_is_unstable(tmp_path):
    rho, h = 4.0, 0.01
    cl = rigid_case(tmp_path, rho=rho, h=h, delay=1, regulate=True, duration=0.2)
    _, _, log = sampled_errors(cl)
    k = round(h / 0.001)
    z = np.stack([log["theta"][::k, 0], log["theta_dot"][::k, 0],
                  log["torque"][::k, 0] / I1], axis=1)
    A = _delayed_matrix(rho, h)
    np.testing.assert_allclose(z[2:15], z[1:14] @ A.T, rtol=1e-9, atol=1e-12)
    radius = np.max(np.abs(np.linalg.eigvals(A)))
    assert radius == pytest.approx(1.5246, abs=1e-3)  # root of λ³ − 2λ² + 3λ − 1
    assert np.abs(z[-1, 0]) > 100 * 0.05


@pytest.mark.parametrize("rho", [4.0, 1.0])
def test_prediction_recovers_the_undelayed_loop(tmp_path, rho):
    e, ed, _ = sampled_errors(rigid_case(tmp_path, rho=rho, delay=1, predict=True,
                                         regulate=True))
    free = 0.05 + 0.3 * 0.01  # no torque in the first sample: θ(h) = θ0 + h θ̇0
    e0, _, _ = sampled_errors(rigid_case(tmp_path, rho=rho, regulate=True, theta0=free))
    if rho == 4.0:
        assert abs(e[2]) > 1e-3 and np.max(np.abs(e[3:])) < 1e-12
    lam = (4 - rho) / (4 + rho)
    if rho != 4.0:
        np.testing.assert_allclose(e[3:9] / e[2:8], lam, rtol=1e-7)
    # from sample 1 on the predicted loop is the undelayed loop started one sample later
    np.testing.assert_allclose(-e[1], free, rtol=1e-12)
    np.testing.assert_allclose(e[1:12], e0[0:11], rtol=1e-9, atol=1e-14)


def test_computed_torque_follows_the_second_order_error_equation(tmp_path):
    data = {"links": [dict(LINK, modes=0)], "simulation": {"duration": 0.5, "dt": 0.001},
            "initial": {"theta": [0.1], "theta_dot": [0.0]},
            "controller": {"law": "computed-torque", "sample_time": 0.001,
                           "gains": {"C1": 20.0, "C2": 100.0}, "model": "rigid",
                           "feedback": "joint"},
            "reference": {"shape": "triangular-velocity"}}
    log = simulate_chain_closed_loop(build_chain_closed_loop(validate(data, tmp_path, "ct")))
    t = log["time"]
    e = log["tracking_error"][:, 0]
    exact = -0.1 * (1 + 10 * t) * np.exp(-10 * t)  # ë + 20ė + 100e = 0, e0 = −0.1, ė0 = 0
    assert np.max(np.abs(e - exact)) < 0.02 * 0.1


# --- references -----------------------------------------------------------------------------

def test_triangular_reference_is_the_papers():
    ref = TriangularVelocity(np.array([1.5]), np.array([0.6]), np.array([0.0]))
    t = np.linspace(0, 1.0, 1001)[:, None]
    th, thd, thdd = ref(t)
    paper = np.where(t <= 0.3, 5 * t, np.where(t <= 0.6, 5 * (0.6 - t), 0.0))
    np.testing.assert_allclose(thd, paper, atol=1e-12)
    np.testing.assert_allclose(th[:, 0], cumulative_trapezoid(paper[:, 0], t[:, 0], initial=0),
                               atol=1e-5)
    assert th[-1, 0] == pytest.approx(0.45) and thdd[100, 0] == 5.0 and thdd[400, 0] == -5.0


@pytest.mark.parametrize("profile", ["sine", "versine", "bang-bang"])
def test_rest_to_rest_reference_is_the_rigid_open_loop_trajectory(profile):
    T, thf = 0.8, 1.3
    ref = RestToRest(profile, np.array([thf]), np.array([T]), np.array([0.0]))
    prof = Profile(profile, design_amplitude(profile, I1, thf, np.array([T])), np.array([T]))
    t = np.linspace(0, 1.0, 20001)
    dt = t[1] - t[0]
    acc = np.array([prof(ti, ti + 0.5 * dt)[0] for ti in t]) / I1  # over [t, t + dt)
    th, thd, thdd = (v[:, 0] for v in ref(t[:, None]))
    mask = np.abs(t - 0.5 * T) > 1e-4
    np.testing.assert_allclose(thdd[mask], acc[mask], rtol=1e-6, atol=1e-6)
    acc_mid = np.array([prof(ti + 0.5 * dt, ti + 0.5 * dt)[0] for ti in t[:-1]]) / I1
    np.testing.assert_allclose(thd, np.concatenate([[0], np.cumsum(acc_mid) * dt]), atol=1e-6)
    np.testing.assert_allclose(th, cumulative_trapezoid(thd, t, initial=0), atol=1e-7)
    assert th[-1] == pytest.approx(thf, abs=1e-12) and thd[-1] == pytest.approx(0, abs=1e-12)


# --- sensing --------------------------------------------------------------------------------

def flexible(tmp_path, sensors, model="modal", modes=None, **ctrl):
    data = {"links": [LINK], "simulation": {"duration": 0.3, "dt": 0.001},
            "model": PAPER_MODEL,
            "controller": {"law": "pointwise-optimal", "sample_time": 0.002,
                           "weights": {"position": 250000.0, "velocity": 1.0},
                           "model": model, "modes": modes, **ctrl},
            "reference": {"shape": "triangular-velocity"}, "sensors": sensors}
    if modes is None:
        del data["controller"]["modes"]
    return validate(data, tmp_path, "flex")


def slopes(*xs):
    return [{"kind": "encoder"}] + [{"kind": "slope", "at": x} for x in xs]


def test_modal_extraction_exact_with_as_many_sensors_as_modes(tmp_path):
    sens = [{"kind": "encoder"}, {"kind": "slope", "at": 0.0},
            {"kind": "deflection", "at": 1.7}, {"kind": "curvature", "at": 2.9}]
    log = simulate_chain_closed_loop(build_chain_closed_loop(flexible(tmp_path, sens, modes=3)))
    u, uh = log["modal"], log["estimate/modal"]
    assert np.max(np.abs(u)) > 0.1
    np.testing.assert_allclose(uh[::2], u[::2], atol=1e-10 * np.max(np.abs(u)))
    np.testing.assert_allclose(log["estimate/theta"][::2], log["theta"][::2], atol=1e-12)


def test_modal_extraction_error_is_eq63(tmp_path):
    log = simulate_chain_closed_loop(build_chain_closed_loop(flexible(tmp_path, slopes(0.0, 2.0),
                                                          model="rigid", modes=2)))
    modes = beam_modes("pinned-free", 3, 3.657, 4.015, 756.65)
    B = modes.phi(np.array([0.0, 2.0]), 1).T  # rows sensors, columns modes
    u = log["modal"][::2]
    expected = u[:, :2] + (np.linalg.inv(B[:, :2]) @ B[:, 2:] @ u[:, 2:].T).T
    np.testing.assert_allclose(log["estimate/modal"][::2], expected, atol=1e-12)
    assert np.max(np.abs(expected - u[:, :2])) > 1e-3  # the residual mode does leak in


def test_least_squares_extraction_with_more_sensors(tmp_path):
    log = simulate_chain_closed_loop(build_chain_closed_loop(
        flexible(tmp_path, slopes(0.0, 1.0, 2.0, 3.0), modes=3)))
    np.testing.assert_allclose(log["estimate/modal"][::2], log["modal"][::2], atol=1e-10)


@pytest.mark.parametrize("sensors, modes, key", [
    ([{"kind": "curvature", "at": 0.0}], 1, "sensors[0].at"),
    (slopes(1.0, 1.0), 2, "sensors"),
    (slopes(1.0), 2, "controller.modes"),
])
def test_singular_extraction_is_an_error_naming_the_sensors(tmp_path, sensors, modes, key):
    with pytest.raises(ScenarioError) as ei:
        build_chain_closed_loop(flexible(tmp_path, sensors, modes=modes))
    assert ei.value.key == key


def test_ill_conditioned_extraction_warns(tmp_path):
    cl = build_chain_closed_loop(flexible(tmp_path, slopes(1.0, 1.0005), modes=2))
    assert any("ill-conditioned" in w and "1.0005" in w for w in cl.warnings)


def test_noise_is_seeded_and_encoder_quantised(tmp_path):
    sens = [{"kind": "encoder", "resolution": 1e-4, "rate_noise": 1e-3},
            {"kind": "slope", "at": 0.0, "noise": 1e-5, "rate_noise": 1e-4}]
    logs = [simulate_chain_closed_loop(build_chain_closed_loop(
        flexible(tmp_path, sens, model="rigid", noise_seed=s))) for s in (3, 3, 4)]
    q = logs[0]["measurement/q"][:, 0]
    np.testing.assert_allclose(q / 1e-4, np.round(q / 1e-4), atol=1e-6)
    np.testing.assert_array_equal(logs[0]["torque"], logs[1]["torque"])
    assert np.max(np.abs(logs[0]["torque"] - logs[2]["torque"])) > 1e-3
    dev = logs[0]["measurement/s0_slope"][::2, 0] - (logs[0]["modal"][::2]
                                                      @ beam_modes("pinned-free", 3, 3.657,
                                                                   4.015, 756.65).phi(
                                                          np.array([0.0]), 1)[:, 0])
    assert 0.7e-5 < np.std(dev) < 1.3e-5


def test_batch_equals_single_runs(tmp_path):
    cl = build_chain_closed_loop(flexible(tmp_path, slopes(0.0, 1.8, 3.6), modes=3))
    x0 = np.zeros((3, 9))
    x0[:, 0] = [0.0, 0.02, -0.01]
    x0[:, 1] = [0.0, 0.1, 0.3]
    batch = run_chain_closed_loop(cl, x0, 100)
    for b in range(3):
        one = run_chain_closed_loop(cl, x0[b:b + 1], 100)
        np.testing.assert_allclose(batch.traj.X[:, b], one.traj.X[:, 0], rtol=1e-9,
                                   atol=1e-12)


# --- the paper's cases (shipped scenarios) --------------------------------------------------

def summ(name: str) -> dict:
    return closed_loop_summary(simulate_chain_closed_loop(build_chain_closed_loop(
        load_scenario(SCEN / f"closed_loop_{name}.yaml"))))


def test_rigid_model_with_joint_feedback_is_unstable():
    with pytest.raises(DivergenceError):
        simulate_chain_closed_loop(build_chain_closed_loop(load_scenario(SCEN /
                                                             "closed_loop_rigid_joint.yaml")))


def test_figs_9_to_11_ordering():
    fig9, fig10, fig11 = summ("fig9_rigid_frame"), summ("fig10_modal1"), summ("fig11_modal3")
    key = "max_abs_tracking_error_rad"
    assert fig9[key] < 2e-4  # "vast improvement over the open-loop case"
    assert fig10[key] > 1.5 * fig9[key]  # "the results of Fig. 9 are more accurate"
    assert fig11[key] < 0.3 * fig9[key]  # "greatly improved"
    for s in (fig9, fig10, fig11):
        assert s["reference_end_rad"] == pytest.approx(0.45)
        assert abs(s["theta_end_rad"] - 0.45) < 1e-4


def test_gentle_reference_followed_closely():
    one, three = summ("gentle_one_sensor"), summ("gentle_three_sensors")
    assert one["max_abs_tracking_error_rad"] < 1e-4 and three["max_abs_tracking_error_rad"] < 1e-5


# --- scenario keys and the CLI --------------------------------------------------------------

BASE = yaml.safe_load((SCEN / "closed_loop_fig9_rigid_frame.yaml").read_text())


@pytest.mark.parametrize("edit, key", [
    (lambda d: d["sensors"][1].update(at=4.0), "sensors[1].at"),
    (lambda d: d["sensors"][1].update(at=-0.1), "sensors[1].at"),
    (lambda d: d["controller"].update(sample_time=0.0025), "controller.sample_time"),
    (lambda d: d.pop("reference"), "reference"),
    (lambda d: d["controller"].pop("weights"), "controller.weights"),
    (lambda d: d["controller"].update(model="modal"), "controller.modes"),
    (lambda d: d["controller"].update(model="top row"), "controller.model"),
    (lambda d: d["controller"].update(law="computed-torque"), "controller.gains"),
    (lambda d: d.update(sensors=[{"kind": "encoder"}]), "sensors"),
    (lambda d: d["sensors"][1].pop("at"), "sensors[1].at"),
    (lambda d: d["reference"].update(profile="sine"), "reference.profile"),
    (lambda d: d["controller"].update(gain=3), "controller.gain"),
    (lambda d: d.update(input={"profile": "sine", "theta_final": 1.0, "maneuver_time": 1.0}),
     "input"),
])
def test_bad_closed_loop_keys(tmp_path, edit, key):
    data = copy.deepcopy(BASE)
    edit(data)
    with pytest.raises(ScenarioError) as ei:
        validate(data, tmp_path, "bad")
    assert ei.value.key == key


runner = CliRunner()


def test_cli_closed_loop_run_and_errors(tmp_path):
    out = tmp_path / "fig9.h5"
    r = runner.invoke(app, ["run", str(SCEN / "closed_loop_fig9_rigid_frame.yaml"), "--out",
                            str(out), "--json", "--set", "simulation.duration=0.7"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    # theta, theta_dot, torque, error, and (issue 14) tip, energy, estimated-vs-true modes
    assert s["max_abs_tracking_error_rad"] < 2e-4 and len(s["plots"]) == 7
    assert all(Path(p).exists() for p in s["plots"])
    bad = tmp_path / "bad.h5"
    r = runner.invoke(app, ["run", str(SCEN / "closed_loop_fig9_rigid_frame.yaml"), "--out",
                            str(bad), "--set", "sensors.1.at=9"])
    assert r.exit_code == 2 and "sensors[1].at" in r.stderr and "Traceback" not in r.output
    assert not bad.exists()
    r = runner.invoke(app, ["run", str(SCEN / "closed_loop_rigid_joint.yaml"), "--out",
                            str(bad), "--no-plots"])
    assert r.exit_code == 3 and bad.exists()
