"""Sweep planning without per-case pydantic (issue 26, item 5): ``flexsim.sweep.values``.

The reference is the old planning, every case validated on its own (``plan_cases(...,
fast=False)``): the new planning gives the same cases, batches, warnings and summary rows bit
for bit, and for a bad value in any case the same one-line error.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import flexsim
from flexsim.errors import ScenarioError
from flexsim.sweep import (
    Batch,
    ChainBatch,
    GroupBatch,
    load_sweep,
    make_batches,
    plan_batches,
    plan_cases,
    read_summary,
)

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
FIG11 = ROOT / "scenarios" / "closed_loop_fig11_modal3.yaml"
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]
SHORT = ["simulation.duration=0.05"]


def old_warnings(cases) -> list[str]:
    """The sweep's warnings as ``flexsim.sweep.execute`` counted them before issue 26: case by
    case (an independent reference for ``count_warnings``)."""
    out: dict[str, int] = {}
    for c in cases:
        mine = {w.split(":")[0] + ": " + ("switching time not a multiple of dt; RK4 loses "
                                          "accuracy in that step" if "switching" in w
                                          else w.split(":", 1)[-1].strip())
                for w in c.system.warnings}
        for w in sorted(mine):
            out[w] = out.get(w, 0) + 1
    return [f"{w} ({n} of {len(cases)} cases)" for w, n in out.items()]


def same(a, b, where: str = "") -> None:
    """Bit-for-bit equality of planned objects: arrays by their bytes (NaN equal to NaN),
    dataclasses field by field, pydantic models by value and by their JSON."""
    if a is b:
        return
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert a.tobytes() == b.tobytes(), where
    elif hasattr(a, "model_dump_json"):
        assert a == b and a.model_dump_json() == b.model_dump_json(), where
        assert a.model_fields_set == b.model_fields_set, where
    elif dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, (tuple, list)):
        assert type(a) is type(b) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{where}[{k}]")
    elif isinstance(a, dict):
        assert type(a) is type(b) and a.keys() == b.keys(), where
        for k in a:
            same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, float) and np.isnan(a):
        assert isinstance(b, float) and np.isnan(b), where
    else:
        assert a == b, (where, a, b)


def _check_plan(sw, indices=None, batch_size=7, keep=False) -> list:
    """New planning (``plan_cases``, ``plan_batches``) against the old, bit for bit."""
    order = list(range(len(sw.cases))) if indices is None else indices
    old = plan_cases(sw, order, fast=False)
    new = plan_cases(sw, order)
    assert [c.index for c in new] == [c.index for c in old]
    for co, cn in zip(old, new):
        assert co.kind == cn.kind
        same(cn.system, co.system, f"case {co.index}")
    ob = make_batches(old, batch_size, keep)
    warnings, nb = plan_batches(sw, order, batch_size, keep)
    assert warnings == old_warnings(old)
    assert len(nb) == len(ob)
    for x, y in zip(nb, ob):
        assert type(x) is type(y)
        if isinstance(x, (Batch, ChainBatch)):
            same(x, y, "batch")
        else:
            assert isinstance(x, GroupBatch)
            same(x.case_ids, y.case_ids)
            same(x.systems, y.systems, "systems")
    return old


@pytest.mark.parametrize("vary, overrides", [
    # the seed link (Eqs. 54-55, the batch stacked straight from the arrays): maneuver times
    # off the 1 ms grid (warnings) and targets
    (["input.maneuver_time=0.8:1.5:7", "input.theta_final=0.5:2.5:3"], []),
    (["input.amplitude=1:40:5"], ["input.theta_final=null", "input.profile=bang-bang"]),
    # the defaults (one-link nonlinear chain), the paper's chain (a payload)
    (["input.maneuver_time=0.5:1.5:5", "input.theta_final=-1,2"], DEFAULTS),
    (["input.maneuver_time=0.5:1.5:4"], ["payload.mass=0.5"]),
    (["input.maneuver_time=0.5:1.5:4"], [*DEFAULTS, "links.0.hub_inertia=0.1"]),
    # off-grid switching times (the first one named in the warning): T, T/2 of bang-bang
    (["input.maneuver_time=0.5:1.5:7"], DEFAULTS),
    (["input.maneuver_time=0.5,0.5005,0.501"], ["input.profile=bang-bang"]),
    (["input.maneuver_time=0.5,0.5005,0.501"], [*DEFAULTS, "input.profile=bang-bang"]),
    # link data: every case its own arm
    (["links.0.EI=600,756.65", "links.0.length=3,3.657"], []),
    (["links.0.mass_per_length=3.5,4.015", "links.0.damping=0,0.01"], []),
    # inputs and link data: an arm per distinct link, shared by its cases
    (["links.0.EI=600,756.65", "input.maneuver_time=0.8:1.5:7"], []),
    (["input.theta_final=1,2", "links.0.length=3,3.657,3", "links.0.EI=700,700,756.65"], []),
    (["links.0.EI=600,756.65", "input.maneuver_time=0.5,0.75"], DEFAULTS),
    (["input.maneuver_time=0.5,0.75", "links.0.EI=600,756.65"], DEFAULTS),  # arms interleaved
    # link data on the defaults: the arms scaled at once (``build_chain.scaled_arms``)
    (["links.0.EI=600,756.65", "links.0.length=3,3.657"], DEFAULTS),
    (["links.0.mass_per_length=3.5,4.015,3.5", "links.0.EI=700,800,900"],
     [*DEFAULTS, "payload.mass=0.5", "links.0.hub_inertia=0.1", "links.0.damping=0.01"]),
    (["links.0.length=3,3.657", "input.theta_final=1,2", "links.0.EI=700,800"],
     [*DEFAULTS, "initial.modal=[0.001, 0, 0]"]),
    (["links.0.EI=600,756.65"], [*DEFAULTS, "plane=vertical"]),   # gravity: arm by arm
    (["input.maneuver_time=0.5,0.75", "payload.mass=0.1,0.5"], []),
    (["links.0.hub_inertia=0,0.1", "input.maneuver_time=0.5,0.75"], []),   # two kinds
    # ``input`` as a list of one profile (the key through the list index)
    (["input.0.maneuver_time=0.9,1.1", "input.0.theta_final=1,2"],
     ["input=[{profile: versine, theta_final: 2.0, maneuver_time: 1.0}]"]),
    (["input.0.maneuver_time=0.9,1.1"],
     [*DEFAULTS, "input=[{profile: sine, theta_final: 2.0, maneuver_time: 1.0}]"]),
    # two joints (the Fig. 2 arm's designed torques): the numbers put in, inputs built per case
    (["input.1.maneuver_time=0.9,1.1", "links.1.EI=100,120"],
     ["links=[{length: 1.0, mass_per_length: 1.0, EI: 100.0, modes: 1}, "
      "{length: 1.0, mass_per_length: 1.0, EI: 100.0, modes: 1}]",
      "input=[{profile: sine, theta_final: 1.0, maneuver_time: 1.0}, "
      "{profile: bang-bang, amplitude: 0.5, maneuver_time: 1.0}]",
      "initial.theta=[0.0, 0.0]", "initial.theta_dot=[0.0, 0.0]"]),
])
def test_plan_equals_per_case_validation(vary, overrides):
    sw = load_sweep(SEED, vary, [*overrides, *SHORT])
    old = _check_plan(sw)
    if "input.maneuver_time=0.8:1.5:7" in vary:
        assert any("switching time" in w for c in old for w in c.system.warnings)
    _check_plan(sw, indices=[len(sw.cases) - 1, 1, 0])   # --resume plans a subset


def test_plan_keeps_text_and_histories():
    """--keep-histories: every case its own system and YAML text, as validated."""
    sw = load_sweep(SEED, ["input.maneuver_time=0.9,1.0,1.1"], SHORT)
    old = plan_cases(sw, keep_text=True, fast=False)
    new = plan_cases(sw, keep_text=True)
    for co, cn in zip(old, new):
        assert cn.system.scenario.text == co.system.scenario.text != ""
    _check_plan(sw, keep=True)
    # link data on the defaults: the arms scaled at once, each case's text its own
    sw = load_sweep(SEED, ["links.0.EI=700,800", "links.0.length=3.5,3.7"], [*DEFAULTS, *SHORT])
    old = plan_cases(sw, keep_text=True, fast=False)
    new = plan_cases(sw, keep_text=True)
    for co, cn in zip(old, new):
        same(cn.system, co.system, f"case {co.index}")
        assert cn.system.scenario.text != ""
    _check_plan(sw, keep=True)


def test_plan_of_gain_sweep():
    """Closed loops (Fig. 11): the weights put in without validation, the loops as before."""
    sw = load_sweep(FIG11, ["controller.weights.position=1e5,2.5e5",
                            "controller.weights.velocity=0,1"], ["simulation.duration=0.02"])
    _check_plan(sw)


def _error(sw, fast: bool) -> str:
    with pytest.raises(ScenarioError) as exc:
        plan_cases(sw, fast=fast)
    return str(exc.value)


@pytest.mark.parametrize("path, vary, overrides", [
    (SEED, ["input.maneuver_time=1,-1"], []),                     # bound
    (SEED, ["input.maneuver_time=1,0.0015"], []),                 # < 2 steps of dt
    (SEED, ["input.maneuver_time=1,1e10"], []),                   # upper bound
    (SEED, ["input.theta_final=1,2e6"], []),
    (SEED, ["input.theta_final=1,true"], []),                     # strict: not a bool
    (SEED, ["input.theta_final=1,abc"], []),                      # nor a string
    (SEED, ["input.theta_final=1,null"], []),                     # one of theta_final, A
    (SEED, ["input.theta_final=1,.inf"], []),                     # finite
    (SEED, ["input.amplitude=1,-2e15"], ["input.theta_final=null"]),
    (SEED, ["input.maneuver_time=1,2,-3"], DEFAULTS),             # the nonlinear chain
    (SEED, ["links.0.EI=700,-3"], []),
    (SEED, ["links.0.EI=700,-3"], DEFAULTS),
    (SEED, ["links.0.EI=700,1e9"], DEFAULTS),                     # beyond the RK4 limit
    (SEED, ["links.0.mass_per_length=4,0"], []),
    (SEED, ["links.0.damping=0,1"], []),                          # lt 1
    (SEED, ["links.0.hub_inertia=0,-1"], []),
    (SEED, ["payload.mass=0.1,-1"], []),
    (FIG11, ["links.0.length=3.657,3.0"], []),                    # a sensor beyond the tip
    (FIG11, ["controller.weights.position=1,0"],                  # not both weights 0
     ["controller.weights.velocity=0"]),
    (FIG11, ["controller.weights.effort=0,-1"], []),
    (FIG11, ["controller.gains.C1=1,-1"],
     ["controller.law=computed-torque", "controller.weights=null",
      "controller.gains.C2=1"]),
])
def test_bad_value_same_message(path, vary, overrides):
    """A bad value in a later case: the one-line error of per-case validation, naming the key
    and the case."""
    sw = load_sweep(path, vary, overrides)
    msg = _error(sw, fast=False)
    assert "sweep case 1" in msg or "sweep case 2" in msg, msg
    assert _error(sw, fast=True) == msg
    with pytest.raises(ScenarioError) as exc:
        plan_batches(sw, list(range(len(sw.cases))), 4)
    assert str(exc.value) == msg


def test_flagged_valid_case_is_planned():
    """A flagged but valid value (a weight 0 beside a nonzero one) is validated on its own
    and planned as before."""
    sw = load_sweep(FIG11, ["controller.weights.velocity=1,0"], ["simulation.duration=0.02"])
    _check_plan(sw)


def _rows(path, vary, overrides, tmp_path, name, monkeypatch=None):
    rep = flexsim.run_sweep(path, tmp_path / name, vary, overrides, workers=1)
    return read_summary(rep.out_dir / "summary.h5")


def test_rows_bit_identical_to_per_case_planning(tmp_path, monkeypatch):
    """Whole sweeps: the summary rows of the new planning equal the old one's bit for bit,
    and a case's row agrees with ``flexsim.run`` of the same scenario."""
    import flexsim.sweep.execute as ex

    sweeps = [(SEED, ["input.maneuver_time=0.8:1.2:3", "input.theta_final=1,2"], SHORT),
              (SEED, ["links.0.EI=700,756.65"], SHORT),
              (SEED, ["input.maneuver_time=0.02,0.03"], [*DEFAULTS, "input.theta_final=0.01",
                                                      "simulation.duration=0.03"]),
              # link data on the defaults: the arms scaled at once, 40 cases in lanes
              (SEED, ["links.0.EI=700:800:40"], [*DEFAULTS, "simulation.duration=0.03"])]
    new = [_rows(p, v, o, tmp_path, f"new{k}") for k, (p, v, o) in enumerate(sweeps)]

    def old_plan(sweep, todo, bs, keep, keep_text=False):
        cases = plan_cases(sweep, todo, keep_text=keep_text, fast=False)
        return old_warnings(cases), make_batches(cases, bs, keep)

    monkeypatch.setattr(ex, "plan_batches", old_plan)
    old = [_rows(p, v, o, tmp_path, f"old{k}") for k, (p, v, o) in enumerate(sweeps)]
    for a, b in zip(new, old):
        assert a.keys() == b.keys()
        for k in a:
            same(a[k], b[k], k)
    res = flexsim.run(SEED, ["input.maneuver_time=1.2", "input.theta_final=2", *SHORT])
    row = {k: v[5] for k, v in new[0].items() if np.ndim(v) == 1}
    assert row["input.maneuver_time"] == 1.2 and row["input.theta_final"] == 2
    for k in ("max_abs_tip_deflection_m", "max_abs_torque_Nm", "theta_end_rad"):
        np.testing.assert_allclose(row[k], res.summary[k], rtol=1e-9, atol=1e-12, err_msg=k)
    row = {k: v[17] for k, v in new[3].items() if np.ndim(v) == 1}
    res = flexsim.run(SEED, [*DEFAULTS, "simulation.duration=0.03",
                             f"links.0.EI={float(row['links.0.EI'])!r}"])
    for k, r in (("max_abs_tip_deflection_m",) * 2, ("max_abs_torque_Nm",) * 2,
                 ("theta_end_rad", "theta1_end_rad")):     # (the chain's name per coordinate)
        assert row[k] == res.summary[r], (k, row[k], res.summary[r])   # (lanes: the bits)


@pytest.mark.parametrize("vary, overrides, arrays", [
    (["input.maneuver_time=0.8:1.5:7", "input.theta_final=0.5:2.5:3"], [], True),
    (["links.0.EI=600,756.65", "input.maneuver_time=0.8:1.5:7"], [], True),
    (["input.maneuver_time=0.5:1.5:5"], DEFAULTS, True),
    (["links.0.hub_inertia=0,0.1"], [], False),              # single link and chain
    (["links.0.modes=2,3"], [], None),                       # not a number of FAST_FIELDS
    (["input.maneuver_time=0.0015,1"], [], None),           # the first case is refused
])
def test_path_taken(vary, overrides, arrays):
    """Which planning the sweeps above take: the numbers put in (``_fast_plan``), designed as
    arrays (``_input_arrays``), or case by case."""
    from flexsim.sweep.plan import _fast_plan, _input_arrays

    sw = load_sweep(SEED, vary, [*overrides, *SHORT])
    order = list(range(len(sw.cases)))
    if "0.0015" in vary[0]:
        with pytest.raises(ScenarioError, match="sweep case 0"):
            _fast_plan(sw, order, False)
        return
    plan = _fast_plan(sw, order, False)
    assert (plan is None) == (arrays is None)
    if plan is not None:
        assert not plan.suspect.any()
        assert (_input_arrays(plan, order, sw, False) is not None) == arrays
