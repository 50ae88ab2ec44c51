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
    # 16 segments: the engine's default; its own error at this N is ~3e-5 rad / 2e-4 m
    assert abs(s["theta_at_T_rad"] - 1.00144) < 2e-4
    assert abs(s["max_abs_tip_deflection_m"] - 0.0813) < 5e-4
    assert res.log.attrs["engine"] == "exact"
    # Richardson's estimate of its own error from N and N/2 (the true error at N = 16 against
    # the converged 1.0014371 rad is 2.8e-5)
    assert 1e-5 < s["exact_error_estimate_theta_rad"] < 5e-5
    # the work of the joint torque equals the energy change (free of damping): conservation
    log = res.log
    E = log["energy/kinetic"] + (log["energy/strain"] + log["energy/gravity"])
    assert np.max(np.abs(log["energy/work"] - (E - E[0]))) < 1e-4 * np.max(log["energy/work"])


def test_verify_gentle_maneuver_within_tolerance_and_seed_maneuver_not(tmp_path):
    v = verify(SEED, GENTLE)
    assert v.within_tolerance, [d.as_json() for d in v.deviations]
    theta = next(d for d in v.deviations if d.quantity.startswith("theta"))
    assert theta.max < 2e-4          # both engines track the same frame angle
    r = CliRunner().invoke(app, ["verify", str(SEED), "--set", "simulation.duration=1.5",
                                 "--out", str(tmp_path / "v"), "--no-plots", "--json"])
    assert r.exit_code == 4, r.output
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["within_tolerance"] is False
    dev = {d["quantity"]: d for d in out["deviations"]}
    # the paper's model overshoots the exact θ(T) = 2.347 rad by less, and its tip deflection
    # (1.008 m against 0.813 m) by 24 %
    assert dev["theta[theta1]"]["max"] > 0.05
    assert dev["tip_deflection[link1]"]["relative"] > 0.2
    assert (tmp_path / "v" / "modal.h5").is_file() and (tmp_path / "v" / "exact.h5").is_file()


@pytest.mark.parametrize("overrides, warns", [([], True), (GENTLE, False)])
def test_small_motion_monitor_predicts_the_geometric_error(overrides, warns):
    res = flexsim.run(SEED, overrides)
    pred = res.summary["monitor_predicted_modal_deviation"]
    assert (pred > GEOMETRIC_DEVIATION_LIMIT) == warns
    assert any("small motion:" in w for w in res.monitor_warnings) == warns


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
    ex = flexsim.run(path, ["model.engine=exact", *fast])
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
                       ["model.engine=exact", "simulation.duration=8.0"])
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
    fixed = ["input.maneuver_time=2.0", "simulation.duration=3.0"]
    r = CliRunner().invoke(app, ["sweep", str(SEED), "--vary", vary[0], "--set", fixed[0],
                                 "--set", fixed[1], "--verify", "--out", str(tmp_path / "s"),
                                 "--no-plots", "--workers", "1"])
    assert r.exit_code == 0, r.output
    rows = flexsim.read_summary(tmp_path / "s" / "summary.h5")
    for i, tf in enumerate((0.5, 2.0)):
        j = int(np.flatnonzero(np.asarray(rows["case"]) == i)[0])
        v = verify(SEED, [*fixed, f"input.theta_final={tf}"])
        assert rows["verify_within_tolerance"][j] == float(v.within_tolerance)
        assert rows["verify_max_scaled_deviation"][j] == max(d.relative for d in v.deviations)
    # θ_f = 0.5 rad in 2 s is within 5 %, 2 rad (0.047 L of tip deflection) is not
    assert list(rows["verify_within_tolerance"][np.argsort(rows["case"])]) == [1.0, 0.0]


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
