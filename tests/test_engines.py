"""The engine registry (``flexsim.build.ENGINES``, issue 22): one builder for every engine, and
the readers that ask the record, the built run or its plant instead of branching on the engine.

References: the scenario files' own keys (``tests/test_kind.py``'s table of the shipped
scenarios: the closed form, the paper's chain, the nonlinear chain), the builders each engine
had before the registry (``build_chain``, ``build_exact_plant``: the registry's build must be
theirs, bit for bit), and the monitors' functions themselves (``check_system``,
``check_chain``).
"""

from __future__ import annotations

import numpy as np
import pytest

from flexsim.build import ENGINES, System, build, build_single_link, engine_of
from flexsim.build_chain import ChainSystem, build_chain
from flexsim.results.monitors import check_chain, check_system
from flexsim.scenario import load_scenario
from flexsim.scenario.kind import ENGINES as ENGINE_NAMES
from flexsim.scenario.kind import engine_name
from tests.conftest import ROOT
from tests.test_kind import SHIPPED

SCEN = ROOT / "scenarios"

#: the engine each open-loop shipped scenario's file asks for (its kind and model keys)
OPEN = {n: ("single-link" if k == "single-link" else
            "modal-chain" if paper else "nonlinear-chain")
        for n, (k, paper) in SHIPPED.items() if k in ("single-link", "chain")}


def _sc(name: str, *overrides: str):
    return load_scenario(SCEN / f"{name}.yaml", list(overrides))


def test_every_engine_has_one_record_by_its_plant_name():
    assert tuple(ENGINES) == ENGINE_NAMES
    assert all(rec.name == name for name, rec in ENGINES.items())


@pytest.mark.parametrize("name", sorted(OPEN))
def test_the_one_builder_builds_every_open_loop_shipped_scenario_on_its_engine(name):
    sc = _sc(name)
    assert engine_name(sc.spec) == OPEN[name]
    system = build(sc)
    assert system.plant.engine == OPEN[name]
    assert engine_of(system) is ENGINES[OPEN[name]]
    # the registry's build is the engine's own builder, bit for bit
    own = build_single_link(sc) if OPEN[name] == "single-link" else build_chain(sc)
    assert type(own) is type(system)
    assert own.x0.tobytes() == system.x0.tobytes() and own.warnings == system.warnings


def test_the_modal_model_of_an_exact_scenario_is_the_modal_engines_build():
    exact = _sc("seed_open_loop", "model.engine=exact")
    assert engine_name(exact.spec) == "exact"
    assert engine_name(exact.spec, modal=True) == "single-link"
    a, b = build(exact, modal=True), build(_sc("seed_open_loop"))
    assert isinstance(a, System)
    assert a.x0.tobytes() == b.x0.tobytes()
    assert a.integrals.m.tobytes() == b.integrals.m.tobytes()


def test_the_exact_engine_builds_through_the_registry():
    from flexsim.drivers.exact_run import ExactSystem, build_exact_plant

    sc = _sc("seed_open_loop", "model.engine=exact", "model.segments=4",
             "simulation.duration=0.01")
    system = build(sc)
    assert isinstance(system, ExactSystem) and system.plant.engine == "exact"
    own = build_exact_plant(sc)
    assert own.x0.tobytes() == system.x0.tobytes() and own.dt == system.dt
    assert system.monitors(None) is None          # the judge has no validity monitors
    rec = ENGINES["exact"]
    assert rec.rate_eps == 1e-6 and rec.compiles is None


def test_loop_engines_choose_the_closed_form_only_where_it_applies():
    assert engine_name(_sc("closed_loop_fig11_modal3").spec, loop=True) == "single-link"
    assert engine_name(_sc("closed_loop_fig11_modal3").spec, loop=True,
                       closed_form=False) == "modal-chain"
    # point torquers: the closed form has none, so the loop runs the chain
    assert engine_name(_sc("closed_loop_full_actuation").spec, loop=True) == "modal-chain"
    assert engine_name(_sc("closed_loop_full_actuation").spec) == "single-link"
    ex = _sc("closed_loop_fig11_modal3", "model.engine=exact")
    assert engine_name(ex.spec, loop=True) == "exact"
    assert ENGINES["exact"].loop_system is ENGINES["modal-chain"].loop_system


def test_plants_declare_point_torquers_and_the_loop_hands_them_only_there():
    from flexsim.drivers.closed_loop_chain import build_chain_closed_loop

    fig11 = build_chain_closed_loop(_sc("closed_loop_fig11_modal3"))
    assert not fig11.plant.point_torquers and not fig11.rigid_plant.point_torquers
    assert fig11.act is None and fig11.rigid_act is None and fig11.exact_system is None
    full = build_chain_closed_loop(_sc("closed_loop_full_actuation"))
    assert full.plant.point_torquers and full.rigid_plant.point_torquers
    # the full actuation scenario's point torquers: one column each on the plant
    assert full.act.shape[1] == len(full.scenario.spec.actuators) > 0
    assert full.rigid_act.shape[1] == full.act.shape[1]


def test_the_monitors_are_the_built_runs():
    from flexsim.system import build_system, run_system

    for name, check in (("seed_open_loop", check_system), ("planar_two_link", check_chain)):
        sc = _sc(name, "simulation.duration=0.05", "simulation.estimates=false")
        built = build_system(sc)
        log = run_system(built).log
        rep = built.system.monitors(log)
        ref = check(log, built.system)
        assert repr(rep) == repr(ref)                   # (nan where a check does not apply)
        assert isinstance(built.system, System if check is check_system else ChainSystem)
        for k, v in rep.values().items():               # what the run's log carries
            assert np.array_equal(log.attrs[k], v, equal_nan=True), k
        assert np.isfinite(rep.omega_max) and rep.omega_max > 0


def test_every_engine_has_a_campbell_diagram_and_the_dispatch_is_engine_name():
    from flexsim.analysis.modes import campbell, chain_campbell, link_campbell

    assert all(rec.campbell is not None for rec in ENGINES.values())
    # the modal damping does not decide the engine of the undamped frequencies
    damped = _sc("seed_open_loop", "links.0.damping=0.01")
    assert engine_name(damped.spec) == "modal-chain"
    assert engine_name(damped.spec, undamped=True) == "single-link"
    speeds = np.array([0.0, 5.0])
    a, b = campbell(damped, speeds), link_campbell(_sc("seed_open_loop"), speeds)
    assert a.in_plane.tobytes() == b.in_plane.tobytes()
    c = chain_campbell(_sc("planar_two_link"), speeds)
    assert campbell(_sc("planar_two_link"), speeds).in_plane.tobytes() == c.in_plane.tobytes()


def test_prescribed_motion_is_the_records_and_refused_where_an_engine_has_none():
    from flexsim.drivers.prescribed import build_prescribed, simulate_prescribed

    assert {n for n, r in ENGINES.items() if r.prescribe is not None} == {
        "single-link", "nonlinear-chain", "exact"}
    assert all((r.prescribe is None) == (r.run_prescribed is None) for r in ENGINES.values())
    spin = ("simulation.duration=0.05",)
    ps = build_prescribed(_sc("spinup_4_stiffening", *spin))
    assert engine_of(ps.system) is ENGINES["single-link"]
    nl = build_prescribed(_sc("spinup_4_stiffening", *spin, "model.kinematics=exact",
                              "model.kinetic_energy=full"))
    assert engine_of(nl.system) is ENGINES["nonlinear-chain"]
    # the drive torque at t = 0: the law starts at rest (q̈(0) = 0) on an undeformed link
    ex = build_prescribed(_sc("spinup_4_stiffening", *spin, "model.engine=exact",
                              "model.segments=4"))
    assert engine_of(ex.system) is ENGINES["exact"]
    for p in (ps, nl, ex):
        assert abs(float(np.asarray(simulate_prescribed(p)["torque"])[0, 0])) < 1e-12
    # the paper's modal chain has no prescribed motion: refused naming the key
    from flexsim.errors import ScenarioError

    with pytest.raises(ScenarioError, match="input.prescribe"):
        build_prescribed(_sc("spinup_4_stiffening", *spin, "links.0.damping=0.01"))
