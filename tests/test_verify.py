"""``model.engine: exact`` through the product, ``flexsim verify`` and the monitors that predict
the modal engine's geometric error (issue 11).

References: issue 11's two independent geometrically exact codes (a finite-element beam code
and a chain of rigid segments with bending springs, agreeing to 1e-4): the seed link at
θ_f = 1 rad, T = 2 s gives θ(T) = 1.00144 rad and max |tip deflection| 0.0813 m; at θ_f = 2 rad,
T = 1 s, θ(T) = 2.347 rad and 0.813 m where the paper's model gives 2.260 rad and 1.008 m.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import flexsim
from flexsim.analysis.verify import verify
from flexsim.cli import app
from flexsim.results.monitors import GEOMETRIC_DEVIATION_LIMIT
from tests.conftest import ROOT

SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
GENTLE = ["input.theta_final=1.0", "input.maneuver_time=2.0", "simulation.duration=4.0"]


def test_exact_engine_through_the_api_meets_the_independent_codes():
    res = flexsim.run(SEED, ["model.engine=exact", *GENTLE])
    assert res.diverged is None
    s = res.summary
    # the default answer is converged (issue 23): the Richardson extrapolation of 16 and 32
    # segments; against the converged 1.0014371 rad (Richardson 32/64, issue 11's codes: 1.00144)
    # it is off by 2e-8, where the raw 16-segment run was off by 2.8e-5
    assert abs(s["theta_at_T_rad"] - 1.0014371) < 1e-6
    assert abs(s["max_abs_tip_deflection_m"] - 0.0813) < 1e-4
    assert res.log.attrs["engine"] == "exact"
    # its own estimate (the largest over the run, so larger than the error at T) meets the
    # default model.tolerance, 1e-3 rad, 1 % of the peak tip deflection
    assert 1e-6 < s["exact_error_estimate_angle_rad"] < 1e-3
    assert s["exact_error_estimate_tip_relative"] < 0.01
    assert s["exact_tolerance_met"] == 1.0 and s["exact_segments"] == 32
    # the work of the joint torque equals the energy change (free of damping): conservation
    log = res.log
    E = log["energy/kinetic"] + (log["energy/strain"] + log["energy/gravity"])
    assert np.max(np.abs(log["energy/work"] - (E - E[0]))) < 1e-4 * np.max(log["energy/work"])


def test_verify_gentle_maneuver_and_seed_maneuver_not(tmp_path):
    v = verify(SEED, GENTLE)
    dev = {d.quantity: d for d in v.deviations}
    theta = dev["theta[theta1]"]
    assert theta.max < 2e-4          # both engines track the same frame angle
    # the paper's model on the gentle maneuver (0.023 L): every trajectory within 5 % whatever
    # the judge's error, but the residual vibration energy, scaled by itself (issue 23), is
    # 36 % off (0.0118 of 0.0327 J; 1.9 % at θ_f = 0.25 rad: it grows with the amplitude)
    for name, d in dev.items():
        want = "not within" if name == "residual_vibration_energy" else "within"
        assert d.verdict(v.tolerance) == want, (name, d.as_json())
    assert 0.25 < dev["residual_vibration_energy"].relative < 0.5
    assert v.verdict == "not within" and not v.within_tolerance
    r = CliRunner().invoke(app, ["verify", str(SEED), "--set", "simulation.duration=1.5",
                                 "--set", "model.segments=16", "--out", str(tmp_path / "v"),
                                 "--no-plots", "--json"])
    assert r.exit_code == 4, r.output
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["within_tolerance"] is False
    dev = {d["quantity"]: d for d in out["deviations"]}
    # the paper's model overshoots the exact θ(T) = 2.347 rad by less, and its tip deflection
    # (1.008 m against 0.813 m) by 24 %
    assert dev["theta[theta1]"]["max"] > 0.05
    assert dev["tip_deflection[link1]"]["relative"] > 0.2
    assert (tmp_path / "v" / "modal.h5").is_file() and (tmp_path / "v" / "exact.h5").is_file()


@pytest.mark.parametrize("extra, verdict, code", [
    # a stiff link (EI x 100): the models agree to 0.4 % of the tip deflection (the judge at
    # 16 segments, levels 4/8/16: its stiff segments need 10x the substeps)
    (["links.0.EI=75665", "model.segments=16"], "within", 0),
    # a judge of 4 segments: its own error (4 % of the tip) is too large to tell a 2.7 %
    # deviation from the 5 % tolerance; at the default segments the same case is "within"
    # (measured: tip 0.41 %, residual vibration energy 1.9 %)
    (["input.theta_final=0.25", "links.0.modes=6", "model.segments=4"], "undecided", 5),
])
def test_verify_verdict_carries_the_judge_error(tmp_path, extra, verdict, code):
    args = ["verify", str(SEED), "--out", str(tmp_path / "v"), "--no-plots", "--json"]
    for o in [*GENTLE, *extra]:
        args += ["--set", o]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == code, r.output
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["verdict"] == verdict
    for d in out["deviations"]:   # each quantity's verdict follows from its numbers
        lo, hi = d["relative"] - d["judge_relative"], d["relative"] + d["judge_relative"]
        want = "within" if hi <= 0.05 else "not within" if lo > 0.05 else "undecided"
        assert d["verdict"] == want


@pytest.mark.parametrize("overrides, warns", [([], True), (GENTLE, False)])
def test_small_motion_monitor_predicts_the_geometric_error(overrides, warns):
    """The fitted prediction 40 (max |tip|/L)² (what a sweep flags), where the run does not
    measure the paper model's deviation (``simulation.estimates: false``)."""
    res = flexsim.run(SEED, [*overrides, "simulation.estimates=false"])
    pred = res.summary["monitor_predicted_modal_deviation"]
    assert (pred > GEOMETRIC_DEVIATION_LIMIT) == warns
    assert any("small motion:" in w for w in res.monitor_warnings) == warns


@pytest.mark.parametrize("name, overrides, warns, measured", [
    # verify's largest scaled trajectory deviation, measured against the converged exact engine
    ("seed_open_loop", ["simulation.duration=1.5"], True, 1.56),
    ("seed_open_loop", GENTLE, False, 0.035),
    # the stiffened spin-up: the fit predicted 127 % (13 % at T_s = 15 s); verify measures 1.2 %
    ("spinup_6_stiffening", ["input.t_s=5.0", "simulation.duration=5.0"], False, 0.0122),
    # the Fig. 2 arm: ψ off by 0.82 rad past the vertical, out-of-plane bending across the joint
    # (the fit predicted 0.02 %)
    ("fig2_arm", [], True, 3.7),
])
def test_paper_model_deviation_is_measured_by_the_defaults(name, overrides, warns, measured):
    """The paper's model against flexsim's defaults with the same functions and modes (the
    ``model`` estimate; a planar link well inside the fit keeps the fit): it warns exactly where
    ``flexsim verify`` finds the paper's model out of its 5 % tolerance, and is within a factor
    4 of what verify measures (measured 0.79, 0.60 (the fit), 0.99 and 3.3 of it)."""
    res = flexsim.run(ROOT / "scenarios" / f"{name}.yaml", overrides)
    if name == "seed_open_loop" and not warns:   # a planar link well inside the fit: no variant,
        assert "error_estimate_model_scaled" not in res.summary     # the fit holds there
    est = res.summary.get("error_estimate_model_scaled",
                          res.summary["monitor_predicted_modal_deviation"])
    assert (est > 0.05) == warns
    assert any(w.startswith("paper's model:") for w in res.monitor_warnings) == warns
    assert not any(w.startswith("small motion:") for w in res.monitor_warnings)
    assert measured / 4 < est < 4 * measured, est


def test_exact_engine_refuses_what_it_cannot_run():
    path = ROOT / "scenarios" / "closed_loop_full_actuation.yaml"   # point torquers, Eq. 30
    r = CliRunner().invoke(app, ["run", str(path), "--set", "model.engine=exact", "--no-plots"])
    assert r.exit_code == 2
    assert "actuators" in r.output
    r = CliRunner().invoke(app, ["run", str(SEED), "--set", "model.engine=exact", "--set",
                                 "initial.modal=[0.01, 0.0, 0.0]", "--no-plots"])
    assert r.exit_code == 2 and "initial.modal" in r.output


def test_exact_spin_up_confirms_the_stiffening_model():
    """Kane, Ryan & Banerjee's spin-up (the cantilever on a hub, prescribed joint): the exact
    engine has no stiffening terms to get right or wrong, so it judges them: the modal model
    with stiffening agrees with it; the conventional model (no stiffening) runs away."""
    path = ROOT / "scenarios" / "spinup_6_stiffening.yaml"
    fast = ["input.t_s=5.0", "simulation.duration=5.0"]
    ex = flexsim.run(path, ["model.engine=exact", "model.segments=16", *fast])
    mo = flexsim.run(path, fast)
    assert ex.diverged is None and mo.diverged is None
    a, b = ex.summary, mo.summary
    assert a["max_abs_tip_deflection_m"] > 0.1
    # measured: 1.4 % at this faster spin-up (max |tip|/L = 0.18), 0.4 % with T_s = 15 s
    assert abs(a["max_abs_tip_deflection_m"] / b["max_abs_tip_deflection_m"] - 1) < 0.02
    assert abs(a["max_abs_torque_Nm"] / b["max_abs_torque_Nm"] - 1) < 0.01
    assert abs(a["work_end_J"] / b["work_end_J"] - 1) < 1e-3
    # flexsim's defaults (exact kinematics, full energy) on the same prescribed spin-up
    nl = flexsim.run(path, ["model.kinematics=exact", "model.kinetic_energy=full",
                            "model.orientation_constraints=true", *fast])
    c = nl.summary
    assert nl.diverged is None
    assert abs(a["max_abs_tip_deflection_m"] / c["max_abs_tip_deflection_m"] - 1) < 0.02
    assert abs(a["max_abs_torque_Nm"] / c["max_abs_torque_Nm"] - 1) < 0.01
    assert abs(a["work_end_J"] / c["work_end_J"] - 1) < 1e-3
    conv = flexsim.run(ROOT / "scenarios" / "spinup_6_conventional.yaml",
                       ["model.engine=exact", "model.segments=8", "simulation.duration=8.0"])
    assert conv.diverged is None   # physics does not run away; the conventional model does


@pytest.mark.parametrize("name", ["closed_loop_fig9_rigid_frame",
                                  "closed_loop_gentle_three_sensors"])
def test_closed_loop_on_the_exact_plant_in_the_stiff_limit(name):
    """The controller keeps its control model (rigid, or three extracted modes) while the plant
    it senses and drives is exact.  With the link 100x stiffer both plants are nearly rigid and
    the loops must agree; on the paper's
    flexible link the exact plant's joint compliance and unmodelled modes destabilise these
    sampled loops (README), which the modal plant with as many modes as the controller hides.
    Measured at 100x: max error, RMS error and peak torque equal to 2.6e-4 relative or better
    (the stiff arm still bends a little, differently in the two plants)."""
    path = ROOT / "scenarios" / f"{name}.yaml"
    stiff = ["links.0.EI=75665.0", "simulation.duration=0.4"]
    ex = flexsim.run(path, [*stiff, "model.engine=exact", "model.segments=8"])
    mo = flexsim.run(path, stiff)
    assert ex.diverged is None and mo.diverged is None
    assert ex.log.attrs["engine"] == "exact" and ex.log.attrs["closed_loop"]
    for k in ("max_abs_tracking_error_rad", "rms_tracking_error_rad", "max_abs_torque_Nm"):
        assert abs(ex.summary[k] / mo.summary[k] - 1) < 1e-3, k


def test_sweep_verify_adds_the_deviation_columns(tmp_path):
    """``flexsim sweep --verify``: each case also on the exact engine; the columns are
    ``flexsim verify``'s numbers for that case (the same comparison, case by case)."""
    vary = ["input.theta_final=0.5,2.0"]
    fixed = ["input.maneuver_time=2.0", "simulation.duration=3.0", "model.segments=16"]
    r = CliRunner().invoke(app, ["sweep", str(SEED), "--vary", vary[0], "--set", fixed[0],
                                 "--set", fixed[1], "--set", fixed[2], "--verify", "--out",
                                 str(tmp_path / "s"),
                                 "--no-plots", "--workers", "1"])
    assert r.exit_code == 0, r.output
    rows = flexsim.read_summary(tmp_path / "s" / "summary.h5")
    for i, tf in enumerate((0.5, 2.0)):
        j = int(np.flatnonzero(np.asarray(rows["case"]) == i)[0])
        v = verify(SEED, [*fixed, f"input.theta_final={tf}"])
        assert rows["verify_within_tolerance"][j] == float(v.within_tolerance)
        assert rows["verify_max_scaled_deviation"][j] == max(d.relative for d in v.deviations)
    # θ_f = 0.5 rad in 2 s is within 5 % but for the residual vibration energy (scaled by
    # itself), 2 rad (0.047 L of tip deflection) is not within at all
    assert list(rows["verify_within_tolerance"][np.argsort(rows["case"])]) == [0.0, 0.0]
    assert list(rows["verify_undecided"]) == [0.0, 0.0]


def test_modes_on_the_exact_engine_match_the_stiffened_modal_model():
    """``flexsim modes`` with ``model.engine: exact``: the rotating cantilever of the spin-up
    scenarios, in-plane and out-of-plane, against the modal engine's stiffened frequencies
    (k + (h − m)Ω², k + hΩ²; Hamza-Cherif's table is checked on both engines elsewhere)."""
    from flexsim.analysis.modes import campbell

    path = ROOT / "scenarios" / "spinup_6_stiffening.yaml"
    speeds = np.array([0.0, 3.0, 6.0])
    mo = campbell(flexsim.load_scenario(path, ["links.0.EI_out=14000.0"]), speeds)
    ex = campbell(flexsim.load_scenario(path, ["links.0.EI_out=14000.0", "model.engine=exact"]),
                  speeds)
    assert ex.model == "exact" and ex.in_plane.shape == mo.in_plane.shape
    # measured: +0.09, +0.31 % at rest (the exact engine's own error at 16 segments), up to
    # +0.51 % in plane at 6 rad/s
    np.testing.assert_allclose(ex.in_plane[:, :2], mo.in_plane[:, :2], rtol=6e-3)
    np.testing.assert_allclose(ex.out_of_plane[:, :2], mo.out_of_plane[:, :2], rtol=6e-3)
    assert ex.out_of_plane[2, 0] > ex.in_plane[2, 0] * 1.5    # out of plane stiffens more
