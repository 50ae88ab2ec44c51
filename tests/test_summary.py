"""The one summary (``flexsim.results.summary.summary``, issue 22): every kind of run's log
gets its kind's headline numbers from the log alone, and the numbers are the log's.

References: the rigid arm's rest-to-rest design (θ_rigid(T) = θ_f exactly for the designed
bang-bang, ``flexsim.controllers.profiles.design_amplitude``), the log's own datasets (peak
torque, end energies) and the kind decided from the scenario (``flexsim.scenario.kind``).
"""

from __future__ import annotations

import numpy as np
import pytest

import flexsim
from flexsim.results.log import Log
from flexsim.results.summary import summary
from flexsim.scenario.kind import kind_name
from tests.conftest import ROOT

SHORT = ["simulation.duration=0.3"]

#: (scenario, overrides, kind, keys that only that kind's summary has)
CASES = [
    ("seed_bang_bang", ["simulation.duration=1.0"], "single-link",
     {"theta_end_rad", "rigid_theta_at_T_rad"}),
    ("planar_two_link", [], "chain", {"theta1_end_rad", "max_abs_tip_deflection_link2_m"}),
    ("spinup_6_stiffening", [], "prescribed", {"theta_dot_end_rad_s", "strain_energy_end_J"}),
    ("closed_loop_fig10_modal1", [], "closed-loop", {"rms_tracking_error_rad"}),
    ("seed_open_loop", ["model.engine=exact"], "exact", {"exact_segments"}),
]


@pytest.mark.parametrize("name, extra, kind, keys", CASES)
def test_one_summary_for_every_kind(name, extra, kind, keys):
    path = ROOT / "scenarios" / f"{name}.yaml"
    sc = flexsim.load_scenario(path, SHORT + extra)
    assert kind_name(sc.spec) == kind
    res = flexsim.run(sc)
    assert res.diverged is None
    s = summary(res.log)
    assert keys <= s.keys()
    # the run's summary is this summary (plus the monitors' and estimates' entries)
    assert {k: res.summary[k] for k in s} == s
    log = res.log
    assert s["max_abs_torque_Nm"] == float(np.max(np.abs(log["torque"])))
    if "residual_vibration_energy_J" in s:
        assert s["residual_vibration_energy_J"] == float(log["energy/vibration"][-1])


def test_single_link_summary_against_the_rigid_design():
    # bang-bang designed for the rigid link: θ_rigid(T) = θ_f to the RK4 error of a
    # piecewise-constant torque with switching times on the grid (exact for a double integrator)
    sc = flexsim.load_scenario(ROOT / "scenarios" / "seed_bang_bang.yaml")
    s = summary(flexsim.simulate(sc))
    theta_f = sc.spec.input.theta_final
    assert s["theta_final_rad"] == theta_f
    assert s["rigid_theta_at_T_rad"] == pytest.approx(theta_f, rel=1e-12)


def test_dispatch_reads_the_log_attributes():
    # the same datasets read as a chain once the log names its coordinates
    t = np.linspace(0.0, 1.0, 5)
    data = {"time": t, "theta": np.c_[t], "rigid/theta": np.c_[2 * t], "torque": np.c_[-3 * t],
            "tip_deflection": np.c_[0.1 * t], "tip_deflection_out": np.zeros((5, 1)),
            "energy/work": t, "energy/vibration": t**2}
    single = summary(Log(data, {}, {"maneuver_time": 0.5}))
    chain = summary(Log(data, {}, {"maneuver_time": 0.5, "coordinates": "theta1"}))
    assert single["theta_at_T_rad"] == 0.5 and single["rigid_theta_at_T_rad"] == 1.0
    assert chain["theta1_at_T_rad"] == 0.5 and chain["rigid_theta1_end_rad"] == 2.0
    assert single["max_abs_torque_Nm"] == chain["max_abs_torque_Nm"] == 3.0
    assert "theta1_at_T_rad" not in single and "theta_at_T_rad" not in chain
