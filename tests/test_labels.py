"""Labels a user can read without the source (issue 24, item 2): what the tip deflection is
measured from, a run that ends before T, torques by joint, warnings in ``--json``."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

import flexsim
from flexsim.cli import app
from tests.conftest import ROOT, SEED

SHORT = "simulation.duration=0.05"


def _defaults_file(tmp_path):
    """The seed link with flexsim's defaults: no shape, no model keys (clamped-loaded)."""
    keep = [ln for ln in SEED.read_text().splitlines()
            if not ln.strip().startswith(("shape:", "kinematics:", "kinetic_energy:",
                                          "orientation_constraints:"))]
    p = tmp_path / "defaults.yaml"
    p.write_text("\n".join(keep) + "\n")
    return p


def _run(tmp_path, *sets, as_json=True, path=SEED):
    args = ["run", str(path), "--out", str(tmp_path / "r.h5"), "--no-plots"]
    for s in sets:
        args += ["--set", s]
    r = CliRunner().invoke(app, args + (["--json"] if as_json else []))
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout.strip().splitlines()[-1]) if as_json else r.stdout


@pytest.mark.parametrize("defaults, frame", [(False, "mean-axis"), (True, "root-tangent")])
def test_log_and_summary_name_the_tip_deflection_frame(tmp_path, defaults, frame):
    """The seed's pinned-free functions measure from the mean axis, the defaults'
    clamped-loaded ones from the root tangent: the log, --json and the table say which."""
    path = _defaults_file(tmp_path) if defaults else SEED
    d = _run(tmp_path, SHORT, path=path)
    assert d["tip_deflection_frame"] == frame
    assert flexsim.read_log(tmp_path / "r.h5").attrs["tip_deflection_frame"] == frame
    text = _run(tmp_path, SHORT, as_json=False, path=path)
    assert "tip deflection measured from" in text and frame.replace("-", " ") in text


def test_mixed_links_name_one_frame_each():
    log = flexsim.simulate(ROOT / "scenarios" / "planar_two_link.yaml",
                           [SHORT, "links.0.shape=clamped-free", "links.1.shape=pinned-free"])
    assert log.attrs["tip_deflection_frame"] == "root-tangent,mean-axis"


def test_run_ending_before_T_warns_and_reports_the_end(tmp_path):
    """T = 1 s, the run stops at 0.5 s: no 'maneuver time' or θ(T) in the summary, a warning
    (also in --json) that the values are the end of the run's."""
    d = _run(tmp_path, "simulation.duration=0.5")
    assert "maneuver_time_s" not in d and "theta_at_T_rad" not in d and "work_at_T_J" not in d
    assert any("before the maneuver time T = 1 s" in w for w in d["warnings"])
    assert len(d["warnings"]) >= 2          # the monitors' (or the error estimates') too
    text = _run(tmp_path, "simulation.duration=0.5", as_json=False)
    assert "θ at end of run" in text and "maneuver time T" not in text
    full = _run(tmp_path, "simulation.duration=1.0")
    assert full["maneuver_time_s"] == 1.0
    assert not any("before the maneuver time" in w for w in full["warnings"])


def test_closed_loop_chain_torques_named_by_joint():
    res = flexsim.run(ROOT / "scenarios" / "closed_loop_two_link.yaml",
                      ["simulation.duration=0.02"])
    keys = [k for k in res.summary
            if k.startswith("max_abs_torque_") and k != "max_abs_torque_Nm"]
    assert keys == ["max_abs_torque_theta1_Nm", "max_abs_torque_theta2_Nm"]
    tau = res.log["torque"]
    assert res.summary["max_abs_torque_theta2_Nm"] == float(abs(tau[:, 1]).max())


def test_set_accepts_the_path_form_the_errors_print(tmp_path):
    """``links[0].EI=800`` is ``links.0.EI=800`` (issue 24, item 5), in --set and --vary."""
    from flexsim.scenario import normalize_key
    from flexsim.sweep.spec import parse_vary

    assert normalize_key("links[0].EI") == "links.0.EI"
    assert normalize_key("input[1].amplitude") == "input.1.amplitude"
    assert parse_vary("links[0].EI=700,800").key == "links.0.EI"
    a = _run(tmp_path, SHORT, "links[0].EI=800")
    b = _run(tmp_path, SHORT, "links.0.EI=800")
    c = _run(tmp_path, SHORT)
    assert a["max_abs_tip_deflection_m"] == b["max_abs_tip_deflection_m"]
    assert a["max_abs_tip_deflection_m"] != c["max_abs_tip_deflection_m"]   # EI did change
    r = CliRunner().invoke(app, ["run", str(SEED), "--set", "links[x].EI=1", "--no-plots",
                                 "--out", str(tmp_path / "x.h5")])
    assert r.exit_code == 2 and "links[x].EI" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "x.h5").exists()
