"""Closed loop on the chain engine (issue #4 for chains; flexsim.drivers.closed_loop_chain).

Independent references: the single-link closed loop of flexsim.drivers.closed_loop (Eq. 54 kernel),
the deadbeat error dynamics of the sampled loop (tests/test_closed_loop.py, ρ = 4: e(1) = e(0)/2,
then zero up to the frozen-model defect, which is second order in the error), and the plant's
own coordinates for the estimator.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from flexsim.cli import app
from flexsim.drivers.closed_loop_chain import (
    build_chain_closed_loop,
    estimate,
    measure,
    simulate_chain_closed_loop,
)
from flexsim.errors import ScenarioError
from flexsim.scenario import validate

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
SHORT = {"length": 1.8, "mass_per_length": 4.015, "EI": 756.65}


def _fig11(duration: float = 0.2) -> dict:
    d = yaml.safe_load((SCEN / "closed_loop_fig11_modal3.yaml").read_text())
    d["simulation"]["duration"] = duration
    return d


@pytest.mark.parametrize("model", ["reduced", "top-row"])
def test_single_link_reduced_and_top_row_equal_the_modal_loop(model, tmp_path):
    # pinned-free: M_θv = f = 0, so Eqs. 28 and 29 are the single-link modal model (Eq. 54)
    d = _fig11()
    ref = simulate_chain_closed_loop(build_chain_closed_loop(validate(d, tmp_path, "a")))
    d["controller"]["model"] = model
    got = simulate_chain_closed_loop(build_chain_closed_loop(validate(d, tmp_path, "b"),
                                                             modal_chain=True))
    np.testing.assert_allclose(got["theta"], ref["theta"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["modal"], ref["modal"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(got["torque"], ref["torque"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got["tracking_error"], ref["tracking_error"], atol=1e-12)


def test_clamped_free_single_link_closed_form_equals_the_chain_engine(tmp_path):
    # f ≠ 0: the single link's modal model (Eq. 28, B' = 1 − f·m⁻¹φ'(0) included) on the
    # Eqs. 54-55 plant against the modal chain's plant and its reduced model
    d = _fig11(0.1)
    d["links"][0]["shape"] = "clamped-free"
    d["sensors"][1]["at"] = 0.5
    ref = simulate_chain_closed_loop(build_chain_closed_loop(validate(d, tmp_path, "c")))
    got = simulate_chain_closed_loop(build_chain_closed_loop(validate(d, tmp_path, "d"),
                                                             modal_chain=True))
    assert got.attrs["control_model_used"] == ref.attrs["control_model_used"]
    np.testing.assert_allclose(got["theta"], ref["theta"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(got["torque"], ref["torque"], rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(got["tracking_error"], ref["tracking_error"], atol=1e-11)


def _rigid_two_link(tmp_path: Path, e0: float, h: float = 0.01):
    d = {"links": [dict(SHORT, modes=0), dict(SHORT, modes=0)],
         "simulation": {"duration": 0.06, "dt": h / 5},
         "initial": {"theta": [e0, 0.2 - e0], "theta_dot": [0.0, 0.0]},
         "controller": {"law": "pointwise-optimal", "sample_time": h,
                        "weights": {"position": 4.0 / h**2, "velocity": 1.0},
                        "model": "rigid", "feedback": "joint"},
         "reference": [{"shape": "triangular-velocity", "peak_rate": 1.5, "duration": 0.3},
                       {"shape": "triangular-velocity", "peak_rate": 3.0, "duration": 0.3,
                        "start": 0.2}]}
    log = simulate_chain_closed_loop(build_chain_closed_loop(validate(d, tmp_path, "r2")))
    return log["tracking_error"][::5]


def test_rigid_two_link_exact_model_is_deadbeat(tmp_path):
    e0 = 0.01
    e = _rigid_two_link(tmp_path, e0)
    # first sample: E(1) = A E(0), A = 1/2 [[1, h/2], [-2/h, -1]] (ρ = 4) -> e_q(1) = e0/2
    np.testing.assert_allclose(np.abs(e[1]), e0 / 2, rtol=5e-3)
    # then zero but for the frozen-model defect (M', G' move over a sample) ...
    assert np.abs(e[2:]).max() < 1e-2 * e0
    # ... which is second order in the error: halving e0 quarters it
    e_half = _rigid_two_link(tmp_path, e0 / 2)
    ratio = np.abs(e[2]).max() / np.abs(e_half[2]).max()
    assert 3.5 < ratio < 4.5


def test_frame_angles_and_modes_estimated_exactly_on_a_two_link_chain(tmp_path):
    # as many sensors as modes on each link (link 2 free-free, frame at its mass centre):
    # Eqs. 62-63 and Eq. 27 inverted give the plant's own coordinates
    d = {"links": [dict(SHORT, modes=1), dict(SHORT, modes=1)],
         "model": {"kinematics": "second-order", "kinetic_energy": "quadratic",
                   "orientation_constraints": False},
         "simulation": {"duration": 0.01, "dt": 0.001},
         "initial": {"theta": [0.1, 0.3], "modal": [0.02, -0.03], "modal_dot": [0.1, 0.2]},
         "controller": {"law": "pointwise-optimal", "sample_time": 0.001,
                        "weights": {"position": 1e6, "velocity": 1.0}, "model": "reduced"},
         "reference": [{"shape": "triangular-velocity"}, None],
         "sensors": [{"kind": "slope", "link": 0, "at": 0.9},
                     {"kind": "deflection", "link": 1, "at": 1.8}]}
    cl = build_chain_closed_loop(validate(d, tmp_path, "est"))
    x = cl.chain.x0.T
    est = estimate(cl, *measure(cl, x, np.random.default_rng(0)))
    n = cl.chain.model.n
    np.testing.assert_allclose(est.y[0], x[:n, 0], atol=1e-14)
    np.testing.assert_allclose(est.y_d[0], x[n:2 * n, 0], atol=1e-14)


def test_cli_runs_a_closed_loop_chain(tmp_path):
    d = {"name": "two-link-cl", "links": [dict(SHORT, modes=0), dict(SHORT, modes=0)],
         "simulation": {"duration": 0.05, "dt": 0.002},
         "controller": {"law": "computed-torque", "sample_time": 0.002,
                        "gains": {"C1": 40.0, "C2": 400.0}, "model": "rigid",
                        "feedback": "joint"},
         "reference": [{"shape": "triangular-velocity"}, None]}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(d))
    res = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "o.h5"),
                                   "--no-plots", "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout.strip().splitlines()[-1])
    # exact rigid model, computed torque from zero error: the error stays at the ZOH defect
    assert s["max_abs_tracking_error_theta1_rad"] < 1e-4
    assert s["max_abs_tracking_error_theta2_rad"] < 1e-4


@pytest.mark.parametrize("edit, key", [
    (lambda d: d["reference"].append(None), "reference"),
    (lambda d: d.update(reference={"shape": "triangular-velocity"}), "reference"),
    (lambda d: d["reference"][0].update(file="x.csv"), "reference[0].file"),
])
def test_per_joint_reference_keys(edit, key, tmp_path):
    d = {"links": [dict(SHORT, modes=0), dict(SHORT, modes=0)],
         "simulation": {"duration": 0.05, "dt": 0.002},
         "controller": {"law": "computed-torque", "sample_time": 0.002,
                        "gains": {"C1": 40.0, "C2": 400.0}, "feedback": "joint"},
         "reference": [{"shape": "triangular-velocity"}, None]}
    d = copy.deepcopy(d)
    edit(d)
    with pytest.raises(ScenarioError) as exc:
        validate(d, tmp_path, "bad")
    assert exc.value.key == key
