"""flexsim sweep beyond the single open-loop link: chains (batched along the batch axis, per-case
link integrals), closed loops (list-valued ``sensors`` cases), prescribed motion, histories and
the planning shortcut.  Every sweep row is checked against the single-case run of its scenario
(``simulate_chain`` / ``simulate_chain_closed_loop`` / ``simulate_prescribed`` and their
summaries).  The sweeps here run ``estimates=False``: the rows' own error estimates are
tested in tests/test_estimates.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from flexsim.build import build
from flexsim.drivers.closed_loop_chain import build_chain_closed_loop, simulate_chain_closed_loop
from flexsim.drivers.prescribed import build_prescribed, simulate_prescribed
from flexsim.drivers.simulate_chain import simulate_chain
from flexsim.drivers.trajectory import DivergenceError
from flexsim.results.log import read_log
from flexsim.results.summary import chain_summary, closed_loop_summary, prescribed_summary
from flexsim.scenario import load_scenario, validate
from flexsim.sweep import load_sweep, plan_cases, read_summary, run_sweep

ROOT = Path(__file__).resolve().parents[1] / "scenarios"
TWO = ROOT / "planar_two_link.yaml"
SHORT2 = ["simulation.duration=0.12", "simulation.dt=0.0005"]
CHAIN_KEYS = ("theta1_end_rad", "theta2_end_rad", "max_abs_tip_deflection_link1_m",
              "max_abs_tip_deflection_link2_m", "max_abs_tip_deflection_m", "max_abs_torque_Nm",
              "work_end_J", "residual_vibration_energy_J")


def close(a, b, rtol=1e-12):
    """Equal to rtol relative to the size of the reference."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(np.max(np.abs(b)), 1e-300)
    return np.max(np.abs(a - b)) <= rtol * scale


def _row(rows: dict, i: int) -> int:
    return int(np.flatnonzero(rows["case"] == i)[0])


def _chain_ref(overrides: list[str]) -> dict:
    return chain_summary(simulate_chain(build(load_scenario(TWO, SHORT2 + overrides))))


# ------------------------------------------------------------------------------ chains ---

def test_chain_shared_arm_batched_equals_single(tmp_path):
    """Varied joint inputs on one arm: one batch, every row equals simulate_chain's summary."""
    sw = load_sweep(TWO, ["input.0.amplitude=40,60", "input.1.amplitude=5,15"], SHORT2)
    rep = run_sweep(sw, tmp_path, workers=1, plots=False, estimates=False)
    assert rep.n_batches == 1 and rep.n_run == 4
    rows = read_summary(tmp_path / "summary.h5")
    assert not rows["diverged"].any()
    for i, (a0, a1) in enumerate(sw.cases):
        ref = _chain_ref([f"input.0.amplitude={a0}", f"input.1.amplitude={a1}"])
        j = _row(rows, i)
        for k in CHAIN_KEYS:
            assert close(rows[k][j], ref[k]), (i, k, rows[k][j], ref[k])
        # sine torque A sin(2πt/T), T = 1 s: rising over the 0.12-s run, peak at its end
        assert rows["max_abs_torque_theta1_Nm"][j] == pytest.approx(
            a0 * np.sin(2 * np.pi * 0.12), rel=1e-12)


def test_chain_per_case_links_batched_equals_single(tmp_path):
    """Link-2 stiffness and payload mass vary: each case gets its own modes and integrals, the
    cases of one structure share one batch, and rows equal the single-case runs; a second
    structure (vertical plane, gravity on) forms its own batch."""
    sw = load_sweep(TWO, ["links.1.EI=400,756.65", "payload.mass=0,0.5",
                          "plane=horizontal,vertical"], SHORT2 + ["gravity=9.81"])
    rep = run_sweep(sw, tmp_path, workers=1, plots=False, estimates=False)
    assert rep.n_batches == 2 and rep.n_run == 8
    rows = read_summary(tmp_path / "summary.h5")
    for i, (EI, pm, plane) in enumerate(sw.cases):
        ref = _chain_ref([f"links.1.EI={EI}", f"payload.mass={pm}", f"plane={plane}",
                          "gravity=9.81"])
        j = _row(rows, i)
        for k in CHAIN_KEYS:
            assert close(rows[k][j], ref[k]), (i, k, rows[k][j], ref[k])
    tip2 = rows["max_abs_tip_deflection_link2_m"][np.argsort(rows["case"])]
    assert abs(tip2[0] - tip2[4]) > 1e-3 * tip2[0]     # the EI really changed link 2's modes


def test_chain_final_angle_error_and_maneuver(tmp_path):
    """A rest-to-rest θ_f = 0.2 rad on joint 1: per-joint error columns equal θ_end − θ_f of the
    single-case run, θ(T) and the recorded T too."""
    inp = "input.0={profile: versine, theta_final: 0.2, maneuver_time: 0.45}"
    fixed = ["simulation.duration=0.5", "simulation.dt=0.0005", inp,
             "input.1.maneuver_time=0.45"]
    sw = load_sweep(TWO, ["input.1.amplitude=0,5"], fixed)
    run_sweep(sw, tmp_path, workers=1, plots=False, estimates=False)   # not about estimates
    rows = read_summary(tmp_path / "summary.h5")
    for i, (a1,) in enumerate(sw.cases):
        ref = chain_summary(simulate_chain(build(load_scenario(
            TWO, fixed + [f"input.1.amplitude={a1}"]))))
        j = _row(rows, i)
        assert rows["theta1_final_rad"][j] == 0.2
        assert close(rows["theta1_error_end_rad"][j], ref["theta1_end_rad"] - 0.2)
        assert close(rows["theta1_at_T_rad"][j], ref["theta1_at_T_rad"])
        assert close(rows["theta2_at_T_rad"][j], ref["theta2_at_T_rad"])
        assert rows["maneuver_time_s"][j] == pytest.approx(ref["maneuver_time_s"], abs=1e-15)
        assert np.isnan(rows["theta2_final_rad"][j])


def test_chain_histories_match_run_logs(tmp_path):
    sw = load_sweep(TWO, ["input.1.amplitude=5,15"], SHORT2)
    run_sweep(sw, tmp_path, workers=1, keep_histories=True, plots=False, estimates=False)
    for i, a1 in enumerate([5, 15]):
        log = read_log(tmp_path / "histories" / f"case_{i:06d}.h5")
        ref = simulate_chain(build(load_scenario(TWO, SHORT2 + [f"input.1.amplitude={a1}"])))
        for k in ("theta", "modal", "tip_deflection", "torque", "energy/work",
                  "energy/vibration", "rigid/theta"):
            assert log[k].shape == ref[k].shape, k
            assert close(log[k], ref[k]), k
        assert log.attrs["scenario"] == ref.attrs["scenario"]


# ------------------------------------------------------------------------- closed loops ---

def _cl_file(tmp_path: Path, sweep: dict, duration: float = 0.3) -> Path:
    data = yaml.safe_load((ROOT / "sweeps" / "sensor_count.yaml").read_text())
    data["simulation"]["duration"] = duration
    data["sweep"] = sweep
    path = tmp_path / "cl.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _cl_ref(path: Path, values: dict) -> dict | float:
    """closed_loop_summary of the single-case run, or the divergence time."""
    data = yaml.safe_load(path.read_text())
    data.pop("sweep")
    for k, v in values.items():
        node = data
        *head, last = k.split(".")
        for h in head:
            node = node.setdefault(h, {})
        node[last] = v
    cl = build_chain_closed_loop(validate(data, path.parent, "x"))
    try:
        return closed_loop_summary(simulate_chain_closed_loop(cl))
    except DivergenceError as exc:      # the time it names ("by t = ... s", 4 digits)
        return float(str(exc).split("by t = ")[1].split(" s")[0])


def test_closed_loop_sensor_sets_equal_single(tmp_path):
    """The shipped sensor-count study (shortened): labelled list-valued ``sensors`` cases zipped
    with controller.modes; max/RMS tracking error equal the single-case closed_loop_summary."""
    base = yaml.safe_load((ROOT / "sweeps" / "sensor_count.yaml").read_text())["sweep"]
    path = _cl_file(tmp_path, base)
    sw = load_sweep(path)
    rep = run_sweep(sw, tmp_path / "o", workers=1, estimates=False)
    assert rep.n_run == 3 and rep.n_batches == 3
    rows = read_summary(tmp_path / "o" / "summary.h5")
    labels = list(base["vary"]["sensors"])
    assert list(rows["sensors"][np.argsort(rows["case"])]) == labels
    for i, (sens, modes) in enumerate(sw.cases):
        ref = _cl_ref(path, {"sensors": sens, "controller.modes": modes})
        j = _row(rows, i)
        assert isinstance(ref, dict) and not rows["diverged"][j]
        assert close(rows["max_abs_tracking_error_rad"][j], ref["max_abs_tracking_error_rad"])
        assert close(rows["rms_tracking_error_rad"][j], ref["rms_tracking_error_rad"])
        assert close(rows["max_abs_torque_Nm"][j], ref["max_abs_torque_Nm"])
        assert close(rows["theta_error_end_rad"][j],
                     ref["theta_end_rad"] - ref["reference_end_rad"])
    csv = (tmp_path / "o" / "summary.csv").read_text()
    assert '"3 (pin, middle, tip)"' in csv
    assert (tmp_path / "o" / "max_abs_tracking_error_rad_vs_sensors.png").exists()


def test_closed_loop_initial_states_share_a_batch(tmp_path):
    """Cases that differ in the initial state only run as one batch of the closed-loop driver
    and still equal their single-case runs."""
    sweep = {"vary": {"initial.theta": [[0.0], [0.002], [-0.001]]}}
    path = _cl_file(tmp_path, sweep)
    rep = run_sweep(load_sweep(path), tmp_path / "o", workers=1, plots=False, estimates=False)
    assert rep.n_batches == 1
    rows = read_summary(tmp_path / "o" / "summary.h5")
    assert not rows["diverged"].any()
    for i, th in enumerate([[0.0], [0.002], [-0.001]]):
        ref = _cl_ref(path, {"initial.theta": th})
        j = _row(rows, i)
        # the error θ_a − θ (~1e-6 rad) is a difference of angles ~0.45 rad: 1e-12 of those
        # (a batch of 3 evaluates the sensor/estimator products with other BLAS kernels)
        ang = ref["reference_end_rad"]
        for k, r in (("max_abs_tracking_error_rad", "max_abs_tracking_error_rad"),
                     ("rms_tracking_error_rad", "rms_tracking_error_rad")):
            assert abs(rows[k][j] - ref[r]) <= 1e-12 * ang, (i, k, rows[k][j], ref[r])
        assert close(rows["max_abs_tip_deflection_m"][j], ref["max_abs_tip_deflection_m"])
        assert close(rows["theta_end_rad"][j], ref["theta_end_rad"])


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_closed_loop_diverged_case_isolated(tmp_path):
    """θ(0) = 0.02 rad makes this loop diverge (single-case run: DivergenceError); in a batch
    with θ(0) = 0 it is flagged, at the time its single-case run names (the driver ends that
    case alone), and the other case still equals its single-case run."""
    sweep = {"vary": {"initial.theta": [[0.0], [0.02]]}}
    path = _cl_file(tmp_path, sweep)
    run_sweep(load_sweep(path), tmp_path / "o", workers=1, plots=False, estimates=False)
    rows = read_summary(tmp_path / "o" / "summary.h5")
    ref0 = _cl_ref(path, {"initial.theta": [0.0]})
    ref1 = _cl_ref(path, {"initial.theta": [0.02]})
    assert isinstance(ref0, dict) and isinstance(ref1, float)
    assert list(rows["diverged"][np.argsort(rows["case"])]) == [False, True]
    assert np.isnan(rows["max_abs_tracking_error_rad"][_row(rows, 1)])
    assert rows["diverged_at_s"][_row(rows, 1)] == pytest.approx(ref1, rel=5e-4)  # its own
    assert close(rows["max_abs_tracking_error_rad"][_row(rows, 0)],
                 ref0["max_abs_tracking_error_rad"])
    assert close(rows["rms_tracking_error_rad"][_row(rows, 0)], ref0["rms_tracking_error_rad"])


def test_closed_loop_batch_ends_a_diverging_case_alone(tmp_path, monkeypatch):
    """The paper's law on the defaults' plant over its weights: at 1e6 it runs away by
    0.22 s.  The batch ends that case where its run alone ends (same divergence time) and
    goes on with the others, without rerunning anything; the other rows equal the cases run
    alone (--batch-size 1) to 1e-4 of their tracking error (this loop, at the edge of
    stability, amplifies round-off: 2e-5 relative measured)."""
    import flexsim.sweep.kernel as K

    fig11 = ROOT / "closed_loop_fig11_modal3.yaml"
    sw = load_sweep(fig11, ["controller.weights.position=1e3,1e5,1e6"],
                    ["simulation.duration=0.3", "model.kinematics=exact",
                     "model.kinetic_energy=full", "model.orientation_constraints=true"])
    alone = run_sweep(sw, tmp_path / "alone", workers=1, plots=False, batch_size=1,
                      estimates=False)
    assert alone.n_batches == 3

    def no_rerun(*a, **k):
        raise AssertionError("the batch was rerun")

    monkeypatch.setattr(K, "_rerun_parts", no_rerun)
    rep = run_sweep(sw, tmp_path / "batched", workers=1, plots=False, estimates=False)
    assert rep.n_batches == 1 and rep.diverged == 1
    a = read_summary(tmp_path / "batched" / "summary.h5")
    b = read_summary(tmp_path / "alone" / "summary.h5")
    oa, ob = np.argsort(a["case"]), np.argsort(b["case"])
    assert a["diverged"][oa].tolist() == b["diverged"][ob].tolist() == [False, False, True]
    assert a["diverged_at_s"][oa][2] == b["diverged_at_s"][ob][2]
    e_a, e_b = a["max_abs_tracking_error_rad"][oa][:2], b["max_abs_tracking_error_rad"][ob][:2]
    assert np.all(np.abs(e_a - e_b) <= 1e-4 * e_b)


# ---------------------------------------------------------------------------- prescribed ---

def test_prescribed_spin_up_equals_single(tmp_path):
    spin = ROOT / "spinup_4_stiffening.yaml"
    short = ["simulation.duration=2.0", "input.t_s=1.5"]
    sw = load_sweep(spin, ["input.omega_s=2,4"], short)
    run_sweep(sw, tmp_path, workers=1, plots=False, estimates=False)
    rows = read_summary(tmp_path / "summary.h5")
    for i, (w,) in enumerate(sw.cases):
        log = simulate_prescribed(build_prescribed(load_scenario(spin,
                                                                 short + [f"input.omega_s={w}"])))
        ref = prescribed_summary(log)
        j = _row(rows, i)
        for k in ("theta_end_rad", "max_abs_tip_deflection_m", "max_abs_torque_Nm",
                  "work_end_J"):
            assert close(rows[k][j], ref[k]), k
        assert close(rows["residual_vibration_energy_J"][j], log["energy/vibration"][-1])


# ------------------------------------------------------------------------------ planning ---

def test_planning_skips_the_text_unless_histories():
    seed = ROOT / "seed_open_loop.yaml"
    sw = load_sweep(seed, ["input.maneuver_time=0.8,1.2"], ["simulation.duration=1.2"])
    fast = plan_cases(sw)
    kept = plan_cases(sw, keep_text=True)
    assert all(c.system.scenario.text == "" for c in fast)
    ref = load_scenario(seed, ["simulation.duration=1.2", "input.maneuver_time=1.2"])
    assert kept[1].system.scenario.text == ref.text


# ------------------------------------------------------------- the nonlinear chain ---

SEED = ROOT / "seed_open_loop.yaml"
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]


@pytest.mark.parametrize("path,vary,sets", [
    (SEED, ["input.theta_final=0.5,1.5,2.5", "input.maneuver_time=0.8,1.2"],
     ["simulation.duration=0.3", "links.0.hub_inertia=0.5"]),
    (TWO, ["input.0.amplitude=40,60", "input.1.amplitude=5,15"], SHORT2),
])
def test_nonlinear_chain_cases_of_one_arm_share_a_batch(tmp_path, path, vary, sets):
    """The modal defaults (the nonlinear chain; the seed link on its planar kernel): cases
    that differ in their input run as one batch, and every column equals the same sweep run
    case by case (--batch-size 1: each case through ``run_system`` alone) bit for bit, and
    ``flexsim.run``'s summary of the case."""
    import flexsim

    sw = load_sweep(path, vary, DEFAULTS + sets)
    rep = run_sweep(sw, tmp_path / "batched", workers=1, plots=False, estimates=False)
    assert rep.n_batches == 1 and rep.n_run == len(sw.cases)
    one = run_sweep(sw, tmp_path / "alone", workers=1, plots=False, batch_size=1, estimates=False)
    assert one.n_batches == len(sw.cases)
    a = read_summary(tmp_path / "batched" / "summary.h5")
    b = read_summary(tmp_path / "alone" / "summary.h5")
    assert a.keys() == b.keys()
    for k in a:
        if np.asarray(a[k]).dtype.kind == "f":
            assert np.array_equal(a[k], b[k], equal_nan=True), k
    i = len(sw.cases) - 1
    keys = [f"{kk}={v}" for kk, v in zip(sw.keys, sw.cases[i])]
    ref = flexsim.run(load_scenario(path, DEFAULTS + sets + keys)).summary
    j = _row(a, i)
    assert a["max_abs_tip_deflection_m"][j] == ref["max_abs_tip_deflection_m"]
    assert a["work_end_J"][j] == ref["work_end_J"]


def test_link_data_sweep_on_the_defaults_shares_a_batch(tmp_path, monkeypatch):
    """A sweep over the seed link's EI and mass per length on the defaults: one batch in
    lanes whose cases carry their own arms (``single_link_lanes.PER_CASE``), its estimate
    variants batched alike; every column, the estimates included, equals the same sweep run
    case by case (--batch-size 1) bit for bit, the arms change the answer, and a sweep too
    small for the lanes runs per arm with the same columns."""
    from flexsim.sweep import kernel

    sw = load_sweep(SEED, ["links.0.EI=500,700,900,1100,1300",
                           "links.0.mass_per_length=3,4,5,6,7,8,9"],
                    DEFAULTS + ["simulation.duration=0.2", "links.0.hub_inertia=0.5"])
    monkeypatch.setattr(kernel, "_lanes_for", lambda B, n_steps, n: B >= 32)
    rep = run_sweep(sw, tmp_path / "batched", workers=1, plots=False)
    assert rep.n_batches == 1 and rep.n_run == 35
    one = run_sweep(sw, tmp_path / "alone", workers=1, plots=False, batch_size=1)
    a = read_summary(tmp_path / "batched" / "summary.h5")
    b = read_summary(tmp_path / "alone" / "summary.h5")
    assert a.keys() == b.keys() and one.n_batches == 35
    for k in a:
        if np.asarray(a[k]).dtype.kind == "f":
            assert np.array_equal(a[k], b[k], equal_nan=True), k
    assert np.isfinite(a["error_estimate_modes_scaled"]).all()
    tip = a["max_abs_tip_deflection_m"]
    assert tip.max() > 1.2 * tip.min()
    monkeypatch.setattr(kernel, "_lanes_for", lambda B, n_steps, n: False)
    few = run_sweep(sw, tmp_path / "per-arm", workers=1, plots=False, estimates=False)
    c = read_summary(tmp_path / "per-arm" / "summary.h5")
    assert few.n_batches == 1
    assert np.array_equal(c["max_abs_tip_deflection_m"], tip)


def test_closed_loop_gain_sweep_shares_a_batch(tmp_path):
    """The paper's law (Eq. 26) over its weights: one batch of the closed-loop driver, each
    case with its own gains along the batch axis; every row equals the case run alone
    (--batch-size 1) to the batch contract above (1e-12 of the angles), and the weights do
    change the answer."""
    fig11 = ROOT / "closed_loop_fig11_modal3.yaml"
    sw = load_sweep(fig11, ["controller.weights.position=1e4,1e5,2.5e5,1e6"],
                    ["simulation.duration=0.3"])
    rep = run_sweep(sw, tmp_path / "batched", workers=1, plots=False, estimates=False)
    assert rep.n_batches == 1 and rep.n_run == 4
    one = run_sweep(sw, tmp_path / "alone", workers=1, plots=False, batch_size=1, estimates=False)
    assert one.n_batches == 4
    a = read_summary(tmp_path / "batched" / "summary.h5")
    b = read_summary(tmp_path / "alone" / "summary.h5")
    ang = np.abs(b["theta_end_rad"]).max()
    for k in ("max_abs_tracking_error_rad", "rms_tracking_error_rad", "theta_end_rad"):
        assert np.abs(a[k] - b[k]).max() <= 1e-12 * ang, k
    for k in ("max_abs_tip_deflection_m", "work_end_J", "max_abs_torque_Nm"):
        assert close(a[k], b[k]), k
    err = b["max_abs_tracking_error_rad"]
    assert err.max() > 1.2 * err.min()          # the gains really differ per case


def test_nonlinear_chain_batch_with_a_diverging_case(tmp_path):
    """A case of a nonlinear-chain batch that diverges (θ_f = 40 rad in 0.2 s: it runs away
    by 0.05 s): flagged with its own divergence time as when run alone, and the other cases'
    rows equal the sweep run case by case bit for bit (the batch reruns in parts)."""
    import warnings

    sw = load_sweep(SEED, ["input.theta_final=0.5,1.0,40.0"],
                    DEFAULTS + ["simulation.duration=0.4", "input.maneuver_time=0.2"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_sweep(sw, tmp_path / "b", workers=1, plots=False, estimates=False)
        run_sweep(sw, tmp_path / "a", workers=1, plots=False, batch_size=1, estimates=False)
    a = read_summary(tmp_path / "a" / "summary.h5")
    b = read_summary(tmp_path / "b" / "summary.h5")
    assert np.array_equal(a["diverged"], b["diverged"])
    assert np.array_equal(a["diverged_at_s"], b["diverged_at_s"], equal_nan=True)
    assert a["diverged"][np.argsort(a["case"])].tolist() == [False, False, True]
    ok = ~a["diverged"]
    for k in ("theta_end_rad", "max_abs_tip_deflection_m", "work_end_J"):
        assert np.array_equal(a[k][ok], b[k][ok]), k


def test_link_data_batch_with_diverging_cases(tmp_path, monkeypatch):
    """A lanes batch of arms of their own (EI) in which the θ_f = 40 rad cases run away: each
    flagged with its own divergence time as when run alone, the other rows equal the sweep
    run case by case bit for bit (the batch reruns in parts, the parts per arm)."""
    import warnings

    from flexsim.sweep import kernel

    monkeypatch.setattr(kernel, "_lanes_for", lambda B, n_steps, n: B >= 32)
    sw = load_sweep(SEED, ["links.0.EI=500:1300:11", "input.theta_final=0.5,1.0,40.0"],
                    DEFAULTS + ["simulation.duration=0.3", "input.maneuver_time=0.2"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rep = run_sweep(sw, tmp_path / "b", workers=1, plots=False, estimates=False)
        run_sweep(sw, tmp_path / "a", workers=1, plots=False, batch_size=1, estimates=False)
    assert rep.n_batches == 1 and rep.n_run == 33
    a = read_summary(tmp_path / "a" / "summary.h5")
    b = read_summary(tmp_path / "b" / "summary.h5")
    assert np.array_equal(a["diverged"], b["diverged"]) and a["diverged"].sum() == 11
    assert np.array_equal(a["diverged_at_s"], b["diverged_at_s"], equal_nan=True)
    ok = ~a["diverged"]
    for k in ("theta_end_rad", "max_abs_tip_deflection_m", "work_end_J"):
        assert np.array_equal(a[k][ok], b[k][ok]), k
