"""Prescribed joint motion (flexsim.drivers.prescribed): the spin-up benchmark and the drive
torque."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from flexsim.drivers.prescribed import SpinUp, build_prescribed, simulate_prescribed
from flexsim.drivers.trajectory import DivergenceError
from flexsim.model.beam import beam_modes
from flexsim.model.integrals import modal_integrals
from flexsim.results.log import read_log
from flexsim.scenario import load_scenario
from tests.conftest import ROOT

SC = ROOT / "scenarios"
OMEGA_1 = 3.7977  # first clamped bending frequency of the KRB beam [rad/s]


def _run(name: str, *overrides: str):
    return simulate_prescribed(build_prescribed(load_scenario(SC / name, list(overrides))))


def test_spin_up_law_closed_form():
    law = SpinUp(6.0, 15.0)
    t = np.linspace(0.0, 20.0, 200001)
    q, qd, qdd = law(t)
    np.testing.assert_allclose(np.gradient(q, t)[1:-1], qd[1:-1], atol=1e-7)
    np.testing.assert_allclose(np.gradient(qd, t)[1:-1], qdd[1:-1], atol=1e-4)
    assert law(15.0)[1] == pytest.approx(6.0) and law(15.0)[0] == pytest.approx(45.0)
    assert law(0.0)[2] == 0.0 and law(20.0)[0] == pytest.approx(75.0)


def _quasi_static(omega_s: float, t: np.ndarray, stiffening: bool = True,
                  n: int = 10) -> np.ndarray:
    """Second method: the quasi-static tip deflection φ(L)·u of m ü + (k − S Ω²) u = −f Ω̇
    with ü dropped (T_s = 15 s is nine periods of the first mode); S = m − h or m."""
    ints = modal_integrals(beam_modes("clamped-free", n, 10.0, 1.2, 14000.0))
    S = ints.m - ints.h if stiffening else ints.m
    _, W, Wd = SpinUp(omega_s, 15.0)(t)
    return np.array([ints.phi_tip @ np.linalg.solve(ints.k - S * a**2, -ints.f * b)
                     for a, b in zip(W, Wd)])


def _quasi_static_peak(omega_s: float) -> float:
    w = _quasi_static(omega_s, np.linspace(0.0, 15.0, 3001))
    return float(w[int(np.argmax(np.abs(w)))])


@pytest.mark.parametrize("omega_s", [4, 6, 10])
def test_spin_up_with_stiffening_bounded_and_converged(omega_s):
    name = f"spinup_{omega_s}_stiffening.yaml"
    peaks, after = [], []
    for n in (2, 4, 6):
        log = _run(name, f"links.0.modes={n}", "simulation.dt=0.004")
        assert log.attrs["complete"]
        w, t = log["tip_deflection"][:, 0], log["time"]
        peaks.append(w[np.argmax(np.abs(w))])
        after.append(np.max(np.abs(w[t >= 15.0])))
    # converges with the mode count (4 -> 6 modes: 1e-3 relative)
    assert abs(peaks[1] / peaks[2] - 1) < 1e-3
    # agrees with the quasi-static deflection to the dynamic overshoot (< 3 %)
    qs = _quasi_static_peak(omega_s)
    assert peaks[2] == pytest.approx(qs, rel=0.03)
    # bounded and small after the spin-up: below 1 cm on the 10 m beam (tip/L < 1e-3)
    assert after[2] < 0.01
    assert abs(peaks[2]) < 0.1 * 10.0


def test_drive_work_equals_energy_change_and_rigid_torque():
    """W = ∫ T q̇ dt (Eq. 57) equals the change of K + V; after the spin-up T ≈ 0."""
    log = _run("spinup_6_stiffening.yaml")
    E = log["energy/kinetic"] + (log["energy/strain"] + log["energy/gravity"])
    np.testing.assert_allclose(log["energy/work"], E - E[0], atol=1e-6 * E.max())
    I1 = 1.2 * 10.0**3 / 3.0
    assert E[-1] == pytest.approx(0.5 * I1 * 36.0, rel=2e-3)
    t, T = log["time"], log["torque"][:, 0]
    _, _, qdd = SpinUp(6.0, 15.0)(t)
    i = np.argmin(np.abs(t - 7.5))  # peak acceleration: the rigid torque I_1 q̈ to 1 %
    assert T[i] == pytest.approx(I1 * qdd[i], rel=0.01)
    assert np.max(np.abs(T[t > 15.5])) < 0.01 * np.max(np.abs(T))


@pytest.mark.parametrize("omega_s", [4, 6, 10])
def test_conventional_model_diverges_after_omega_1(omega_s):
    with pytest.raises(DivergenceError) as exc:
        _run(f"spinup_{omega_s}_conventional.yaml")
    log = exc.value.log
    assert log.attrs["complete"] is False or log.attrs["complete"] == 0
    assert "runaway" in str(exc.value) and "t = " in str(exc.value)
    t_div = float(log["time"][-1])
    # the divergence starts only once Ω exceeds ω_1 (instability of k − m Ω², test_modes)
    t = np.linspace(0, 15, 150001)
    t_cross = t[np.argmax(SpinUp(float(omega_s), 15.0)(t)[1] > OMEGA_1)]
    assert t_div > t_cross
    # below ω_1 the conventional model softens: quasi-static (k − mΩ²)⁻¹ response, to 5 %,
    # checked where Ω = ω_1/2
    t_half = t[np.argmax(SpinUp(float(omega_s), 15.0)(t)[1] > 0.5 * OMEGA_1)]
    i = int(np.argmin(np.abs(log["time"] - t_half)))
    w_qs = _quasi_static(float(omega_s), log["time"][i:i + 1], stiffening=False)[0]
    assert log["tip_deflection"][i, 0] == pytest.approx(w_qs, rel=0.05)


def test_table_law_reproduces_the_torque_driven_run(tmp_path):
    """Second method: record q(t) of a torque-driven seed run, prescribe it as a table; the drive
    torque must be the sine torque that produced it."""
    from flexsim.build import build
    from flexsim.drivers.simulate import simulate

    log = simulate(build(load_scenario(SC / "seed_open_loop.yaml")))
    t, q = log["time"], log["q"][:, 0]
    keep = t <= 1.5
    csv = tmp_path / "q.csv"
    np.savetxt(csv, np.c_[t[keep], q[keep]], delimiter=",", header="time,angle", comments="")
    sc = load_scenario(SC / "seed_open_loop.yaml", [
        "input={prescribe: table, file: " + str(csv) + "}", "simulation.duration=1.2"],
        allow_outside=True)  # the table lies in pytest's tmp folder
    plog = simulate_prescribed(build_prescribed(sc))
    tp, Tp = plog["time"], plog["torque"][:, 0]
    T0 = log["torque"][: tp.size, 0]
    inner = (tp > 0.05) & (tp < 0.95)
    assert np.max(np.abs(Tp - T0)[inner]) < 0.01 * np.max(np.abs(T0))
    # the joint follows the table exactly; the elastic motion is the torque-driven one
    np.testing.assert_allclose(plog["q"][:, 0], q[: tp.size], atol=1e-6)
    np.testing.assert_allclose(plog["tip_deflection"][:, 0], log["tip_deflection"][: tp.size, 0],
                               atol=2e-3 * np.max(np.abs(log["tip_deflection"])))


def test_rest_to_rest_pinned_free_keeps_the_constraint():
    sc = load_scenario(SC / "seed_open_loop.yaml", [
        "input={prescribe: rest-to-rest, profile: versine, theta_final: 2.0, maneuver_time: 1.0}"])
    log = simulate_prescribed(build_prescribed(sc))
    t = log["time"]
    from flexsim.controllers.references import RestToRest
    q_ref = RestToRest("versine", np.array([2.0]), np.array([1.0]), np.array([0.0]))(t)[0]
    np.testing.assert_allclose(log["q"][:, 0], q_ref, atol=1e-8)
    E = log["energy/kinetic"] + (log["energy/strain"] + log["energy/gravity"])
    np.testing.assert_allclose(log["energy/work"], E - E[0], atol=1e-6 * E.max())


def _cli(*args: str, cwd=None):
    return subprocess.run([sys.executable, "-m", "flexsim.cli", *args], capture_output=True,
                          text=True, cwd=cwd)


def test_cli_conventional_spin_up_exits_3_with_partial_log(tmp_path):
    out = tmp_path / "div.h5"
    r = _cli("run", str(SC / "spinup_10_conventional.yaml"), "--out", str(out), "--no-plots")
    assert r.returncode == 3
    errs = [x for x in r.stderr.splitlines() if x.startswith("error:")]
    assert len(errs) == 1 and "runaway" in errs[0] and "t = 7.06" in errs[0]
    log = read_log(out)
    assert not log.attrs["complete"] and log.attrs["diverged_check"].startswith("runaway")
    assert log["time"][-1] == pytest.approx(7.065)


@pytest.mark.parametrize("override, key", [
    ("input.omega_s=null", "input.omega_s"),
    ("input.profile=sine", "input.profile"),
    ("input.prescribe=wobble", "input.prescribe"),
    ("input.t_s=-1", "input.t_s"),
    ("initial.theta_dot=[1.0]", "initial.theta_dot"),
])
def test_cli_bad_prescribed_input_exits_2(tmp_path, override, key):
    out = tmp_path / "x.h5"
    r = _cli("run", str(SC / "spinup_6_stiffening.yaml"), "--set", override, "--out", str(out))
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith(f"error: {key}:") and len(r.stderr.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("name, sets, re", [
    ("spinup_6_stiffening.yaml", ["simulation.duration=6.0"], 1),
    ("spinup_10_conventional.yaml", ["simulation.duration=20.0"], 7),     # stops: runaway
    ("seed_open_loop.yaml", ["input={prescribe: rest-to-rest, profile: sine, theta_final: 2.0, "
                             "maneuver_time: 1.0}", "simulation.log_every=3"], 3),
    ("seed_open_loop.yaml", ["input={prescribe: rest-to-rest, profile: bang-bang, "
                             "theta_final: 1.0, maneuver_time: 1.0}"], 1),
    ("seed_open_loop.yaml", ["input={prescribe: rest-to-rest, profile: versine, "
                             "theta_final: 2.0, maneuver_time: 1.0}"], 1),
])
def test_compiled_prescribed_motion_equals_the_numpy_loop(name, sets, re):
    """Second method: the compiled whole integration (flexsim.model.prescribed_numba, its own
    Gaussian elimination) against the numpy loop (LAPACK's solve per stage): the same records,
    stopping step and reason, to round-off."""
    from flexsim.drivers.prescribed import run_prescribed

    ps = build_prescribed(load_scenario(SC / name, sets))
    s = ps.system
    n_steps = s.n_steps
    a = run_prescribed(s.model, ps.motion, s.x0, s.dt, n_steps, re, compiled=True)
    b = run_prescribed(s.model, ps.motion, s.x0, s.dt, n_steps, re, compiled=False)
    assert a[2] == b[2] and a[0].n_done == b[0].n_done
    if "conventional" in name:
        assert a[2] is not None and "runaway" in a[2]
    np.testing.assert_array_equal(a[0].t, b[0].t)
    scale = np.maximum(np.max(np.abs(b[0].X), axis=(0, 1)), 1e-300)   # per state variable
    err = np.max(np.abs(a[0].X - b[0].X), axis=(0, 1)) / scale
    assert err.max() < 1e-10, err
    np.testing.assert_allclose(a[0].torque, b[0].torque, rtol=0,
                               atol=1e-9 * np.abs(b[0].torque).max())


def test_the_run_entry_on_a_prescribed_rest_to_rest_law():
    """``flexsim.run`` (the path of ``flexsim run``: labels, notes, summary) on a prescribed
    rest-to-rest law, whose end time is an array of one: the joint angle is the law's rigid
    trajectory, so q(T) = θ_f (to the constraint solve's round-off), and a run shorter than T
    says that its summary is not at T (it raised a TypeError on that array before)."""
    import flexsim

    law = "input={prescribe: rest-to-rest, profile: versine, theta_final: 1.0, maneuver_time: 1.0}"
    res = flexsim.run(SC / "seed_open_loop.yaml", [law, "simulation.duration=1.2"])
    t = res.log["time"]
    iT = int(np.argmin(np.abs(t - 1.0)))
    assert t[iT] == pytest.approx(1.0, abs=1e-12)
    assert res.log["q"][iT, 0] == pytest.approx(1.0, abs=1e-8)
    assert not any("before the maneuver time" in w for w in res.monitor_warnings)
    short = flexsim.run(SC / "seed_open_loop.yaml", [law, "simulation.duration=0.5"])
    assert any("before the maneuver time T = 1 s" in w for w in short.monitor_warnings)
