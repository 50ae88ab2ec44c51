"""The paper's third approach (Eq. 30): point torquers along the link, ``model: full``.

References: the deadbeat error dynamics of the sampled loop (ρ = 4: e(1) = e(0)/2, then zero up
to the frozen-model defect, O(h²) for the elastic forces k u that move over a sample), the
single-link modal loop of Fig. 11 (which leaves the link vibrating), and the rank of B.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import PAPER_MODEL
from typer.testing import CliRunner

from flexsim.cli import app
from flexsim.drivers.closed_loop_chain import build_chain_closed_loop, simulate_chain_closed_loop
from flexsim.errors import ScenarioError
from flexsim.scenario import validate

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
LINK = {"length": 3.657, "mass_per_length": 4.015, "EI": 756.65, "shape": "pinned-free"}


def _case(h: float, u0: float = 0.01, acts=(1.5, 3.657)) -> dict:
    return {"links": [dict(LINK, modes=2)], "model": PAPER_MODEL,
            "simulation": {"duration": 12 * h, "dt": h / 5},
            "initial": {"modal": [u0, 0.0]},
            "controller": {"law": "pointwise-optimal", "sample_time": h,
                           "weights": {"position": 4.0 / h**2, "velocity": 1.0},
                           "model": "full", "modes": 2},
            "reference": {"shape": "triangular-velocity"},
            "sensors": [{"kind": "encoder"}, {"kind": "slope", "at": 1.2},
                        {"kind": "slope", "at": 3.657}],
            "actuators": [{"link": 0, "at": a} for a in acts]}


def _modal_at_samples(d: dict, tmp_path: Path) -> np.ndarray:
    log = simulate_chain_closed_loop(build_chain_closed_loop(validate(d, tmp_path, "fa")))
    return np.abs(log["modal"][::5]).max(axis=1), log


def test_full_actuation_drives_the_modes_to_zero_deadbeat(tmp_path):
    u0 = 0.01
    m, log = _modal_at_samples(_case(0.002, u0), tmp_path)
    np.testing.assert_allclose(m[1], u0 / 2, rtol=1e-3)  # E(1) = A E(0)
    assert m[2:].max() < 1e-3 * u0                         # E(2) = A² E(0) = 0 ...
    m_half, _ = _modal_at_samples(_case(0.001, u0), tmp_path)
    assert 3.5 < m[2:].max() / m_half[2:].max() < 4.5      # ... but for an O(h²) defect
    assert np.abs(log["tracking_error"]).max() < 1e-9      # the frame angle tracks too


def test_full_actuation_scenario_leaves_no_vibration_where_fig11_does(tmp_path):
    d = yaml.safe_load((SCEN / "closed_loop_full_actuation.yaml").read_text())
    d["simulation"]["duration"] = 0.7
    full = simulate_chain_closed_loop(build_chain_closed_loop(validate(d, tmp_path, "f")))
    d11 = yaml.safe_load((SCEN / "closed_loop_fig11_modal3.yaml").read_text())
    d11["simulation"]["duration"] = 0.7
    m11 = simulate_chain_closed_loop(build_chain_closed_loop(validate(d11, tmp_path, "m")))
    after = full["time"] >= 0.6
    assert np.abs(m11["tip_deflection"][after]).max() > 0.1
    assert np.abs(full["tip_deflection"]).max() < 1e-9
    # the frame angle is tracked as well as by the three-mode model (delay-limited)
    e_full, e11 = np.abs(full["tracking_error"]).max(), np.abs(m11["tracking_error"]).max()
    assert e_full <= 1.01 * e11


def test_singular_input_matrix_is_an_error_naming_the_actuators(tmp_path):
    # a torquer at the pin of a pinned-free link duplicates the joint torquer: rank B = 1
    d = _case(0.002)
    d["links"][0]["modes"] = 1
    d["controller"]["modes"] = 1
    d["initial"]["modal"] = [0.01]
    d["sensors"] = [{"kind": "slope", "at": 3.657}]
    d["actuators"] = [{"link": 0, "at": 0.0}]
    with pytest.raises(ScenarioError) as exc:
        build_chain_closed_loop(validate(d, tmp_path, "sing"))
    assert exc.value.key == "actuators"
    assert "actuators[0] (link 0 at 0 m)" in exc.value.message
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(d))
    res = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "o.h5")])
    assert res.exit_code == 2
    assert "actuators" in res.output


@pytest.mark.parametrize("edit, key", [
    (lambda d: d["actuators"].pop(), "actuators"),                     # 2 inputs, 3 coords
    (lambda d: d["controller"].update(model="reduced"), "actuators"),  # torquers need full
    (lambda d: d["actuators"][0].update(at=4.0), "actuators[0].at"),
    (lambda d: d["actuators"][0].update(link=1), "actuators[0].link"),
    (lambda d: (d.pop("controller"), d.pop("reference"), d.pop("sensors")), "actuators"),
])
def test_bad_actuator_keys(edit, key, tmp_path):
    d = copy.deepcopy(_case(0.002))
    edit(d)
    with pytest.raises(ScenarioError) as exc:
        build_chain_closed_loop(validate(d, tmp_path, "bad"))
    assert exc.value.key == key
