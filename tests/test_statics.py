"""``initial.equilibrium: static`` (issue 24, item 6; ``flexsim.model.statics``): the arm starts
in its static shape under gravity, the holding torques reported."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import flexsim
from flexsim.errors import ScenarioError
from flexsim.system import build_system
from tests.conftest import ROOT

M, EI, L, G = 1.5, 400.0, 1.0, 9.81
CANTILEVER = {
    "name": "cantilever",
    "links": [{"length": L, "mass_per_length": M, "EI": EI, "modes": 4,
               "shape": "clamped-free"}],
    "plane": "vertical", "gravity": G,
    "simulation": {"duration": 0.002, "dt": 1e-4},
    "initial": {"theta": [0.0], "equilibrium": "static"},
    "input": None,
}


@pytest.fixture
def cantilever(tmp_path):
    p = tmp_path / "cantilever.yaml"
    p.write_text(yaml.safe_dump(CANTILEVER))
    return p


@pytest.mark.parametrize("engine, rel", [("modal", 1e-4), ("exact", 5e-3)])
def test_clamped_beam_under_its_own_weight(cantilever, engine, rel):
    """Horizontal cantilever, clamped (root-tangent frame held at 0): tip deflection
    −q L⁴/(8 EI) with q = m g (0.0045984 m; modal 4 clamped-free modes: 5e-5 off, exact engine
    with its 16 default segments: 0.2 %), holding torque m g L²/2 = 7.3575 N m (less by the
    foreshortening of the sag, ~1e-5)."""
    res = flexsim.run(cantilever, [f"model.engine={engine}"])
    w0 = float(res.log["tip_deflection"][0, 0])
    assert w0 == pytest.approx(-M * G * L**4 / (8 * EI), rel=rel)
    T = res.log.attrs["holding_torque"]
    assert T.shape == (1,) and T[0] == pytest.approx(M * G * L**2 / 2, rel=2e-5)
    key = [k for k in res.summary if k.startswith("holding_torque_")]
    assert len(key) == 1 and res.summary[key[0]] == T[0]
    assert any("static equilibrium start" in w for w in res.monitor_warnings
               + tuple(res.log.attrs["warnings"].split("\n")))
    # it starts at rest in that shape: its vibration energy is the strain energy of the sag,
    # ∫ EI w''² / 2 = q² L⁵ / (40 EI)
    assert res.log["energy/vibration"][0] == pytest.approx(
        (M * G) ** 2 * L**5 / (40 * EI), rel=20 * rel)


@pytest.mark.parametrize("model", [[], ["model.kinematics=exact", "model.kinetic_energy=full"]])
def test_fig2_arm_starts_at_rest_under_its_holding_torques(model):
    """The raised Fig. 2 arm (ψ, two links, payload, gravity): with the holding torques
    applied, the accelerations at the static shape vanish (the dynamics' own right-hand side:
    the statics solve with the plant's terms, this checks it through ``dynamics``)."""
    sc = flexsim.load_scenario(ROOT / "scenarios" / "fig2_arm.yaml",
                               ["initial.equilibrium=static", *model])
    built = build_system(sc)
    T = np.array(built.holding_torque)
    plant = built.system.plant
    x0 = np.ascontiguousarray(built.system.x0.T)
    f = plant.dynamics(lambda t, tm: T[None, :])
    n = (plant.n_state - 1) // 2
    acc = f(0.0, x0, 0.0)[n:2 * n, 0]
    assert np.max(np.abs(acc)) < 1e-7
    # undeformed, the same torques do not hold it
    x_und = x0.copy()
    x_und[n:2 * n] = 0.0
    rig = [0, 1, 2]
    x_und[[i for i in range(n) if i not in rig]] = 0.0
    assert np.max(np.abs(f(0.0, x_und, 0.0)[n:2 * n, 0])) > 1.0
    assert T[0] == pytest.approx(0.0, abs=1e-9)          # ψ about the vertical: no gravity
    # θ1 carries both links and the payload: more than θ2
    assert abs(T[1]) > abs(T[2]) > 0


def test_static_start_refusals(cantilever):
    with pytest.raises(ScenarioError, match="initial.equilibrium"):
        build_system(flexsim.load_scenario(cantilever, ["initial.modal=[0.01, 0, 0, 0]"]))
    with pytest.raises(ScenarioError, match="initial.equilibrium"):
        build_system(flexsim.load_scenario(
            ROOT / "scenarios" / "closed_loop_two_link.yaml", ["initial.equilibrium=static"]))


def test_sweep_starts_static_as_run_does(cantilever, tmp_path):
    """The sweep's batched chain kernel gets the static initial state of every case (the same
    tip deflection at t = 0 and the same vibration energy at the end as ``flexsim run``)."""
    from flexsim.sweep import read_summary

    rep = flexsim.run_sweep(cantilever, tmp_path / "sw", ["links.0.EI=300,400"], workers=1)
    rows = read_summary(rep.out_dir / "summary.h5")
    for j, EI in enumerate(rows["links.0.EI"]):
        ref = flexsim.run(cantilever, [f"links.0.EI={EI}"])
        assert rows["residual_vibration_energy_J"][j] == pytest.approx(
            ref.summary["residual_vibration_energy_J"], rel=1e-9)
        assert rows["max_abs_tip_deflection_m"][j] == pytest.approx(
            ref.summary["max_abs_tip_deflection_m"], rel=1e-9)
