"""The one dispatch (``flexsim.scenario.kind``, issue 22): the kind of run of every shipped
scenario and each predicate's rule, against what the scenario files say.

Reference: the scenarios' own keys (a ``controller`` section, ``input.prescribe``, several
links or a base rotation, the paper's explicit ``model`` keys or the defaults) and the rules of
the paper's closed form (Eqs. 54-55: one undamped link in a horizontal plane, in-plane modes,
pinned-free functions, no hub or joint friction, the paper's reduced model).
"""

from __future__ import annotations

import pytest

from flexsim.scenario import load_scenario
from flexsim.scenario.kind import (
    beyond_single_link,
    exact_engine,
    kind_name,
    loop_closed_form,
    needs_chain,
    paper_model,
    prescribes_motion,
)
from flexsim.system import kind_name as system_kind_name
from tests.conftest import ROOT

SCEN = ROOT / "scenarios"

#: name -> (kind, the paper's model)
SHIPPED = {
    **{n: ("closed-loop", True) for n in (
        "closed_loop_fig10_modal1", "closed_loop_fig11_modal3", "closed_loop_fig9_rigid_frame",
        "closed_loop_full_actuation", "closed_loop_gentle_one_sensor",
        "closed_loop_gentle_three_sensors", "closed_loop_rigid_joint", "closed_loop_two_link")},
    "fig2_arm": ("chain", True), "planar_two_link": ("chain", True),
    "two_link_large_motion": ("chain", False),
    **{n: ("single-link", True) for n in ("seed_bang_bang", "seed_open_loop",
                                          "seed_open_loop_linear", "seed_resonant",
                                          "seed_versine")},
    **{f"spinup_{k}_{m}": ("prescribed", True) for k in (4, 6, 10)
       for m in ("conventional", "stiffening")},
}


def test_every_shipped_scenario_is_listed():
    assert set(SHIPPED) == {p.stem for p in SCEN.glob("*.yaml")}


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_kind_of_every_shipped_scenario(name):
    spec = load_scenario(SCEN / f"{name}.yaml").spec
    kind, paper = SHIPPED[name]
    assert kind_name(spec) == kind
    assert system_kind_name is kind_name          # the one function, re-used by system
    assert paper_model(spec) is paper
    assert prescribes_motion(spec) is (kind == "prescribed")
    assert not exact_engine(spec)


def _spec(name: str, *overrides: str):
    return load_scenario(SCEN / f"{name}.yaml", list(overrides)).spec


def test_closed_form_rules():
    assert not needs_chain(_spec("seed_open_loop"))
    # each departure from Eqs. 54-55 needs the chain
    for ov in ("links.0.damping=0.01", "links.0.hub_inertia=0.1", "links.0.joint_damping=0.1",
               "links.0.modes_out=1 links.0.EI_out=700", "model.kinetic_energy=full",
               "payload.mass=1.0"):
        assert needs_chain(_spec("seed_open_loop", *ov.split())), ov
    vertical = _spec("seed_open_loop", "plane=vertical", "gravity=9.81")
    assert needs_chain(vertical) and beyond_single_link(vertical)
    # gravity normal to a horizontal plane does not enter the equations
    assert not needs_chain(_spec("seed_open_loop", "gravity=9.81"))
    # the Campbell diagram's undamped frequencies ignore the modal damping only
    damped = _spec("seed_open_loop", "links.0.damping=0.01")
    assert not needs_chain(damped, undamped=True) and not beyond_single_link(damped)
    assert needs_chain(_spec("seed_open_loop", "links.0.damping=0.01", "links.0.modes_out=1",
                             "links.0.EI_out=700"),
                       undamped=True)


def test_dispatch_order_and_engines():
    assert kind_name(_spec("seed_open_loop", "model.engine=exact")) == "exact"
    assert exact_engine(_spec("spinup_6_stiffening", "model.engine=exact"))
    # prescribed motion on the exact engine: the one prescribed driver (its engine record)
    assert kind_name(_spec("spinup_6_stiffening", "model.engine=exact")) == "prescribed"
    # a controller decides first, whatever the engine
    assert kind_name(_spec("closed_loop_fig11_modal3", "model.engine=exact")) == "closed-loop"
    assert kind_name(_spec("seed_open_loop", "model.kinematics=exact",
                           "model.kinetic_energy=full")) == "chain"


def test_loop_closed_form_rules():
    assert loop_closed_form(_spec("closed_loop_fig11_modal3"))
    assert not loop_closed_form(_spec("closed_loop_full_actuation"))   # point torquers
    assert not loop_closed_form(_spec("closed_loop_two_link"))         # a chain
    assert not loop_closed_form(_spec("closed_loop_fig11_modal3", "model.engine=exact"))


@pytest.mark.parametrize("name, overrides, what", [
    ("two_link_large_motion", [], "the nonlinear chain's"),
    ("planar_two_link", [], "the modal chain's"),
    ("closed_loop_two_link", [], "the modal chain's"),
    ("seed_open_loop", ["simulation.estimates=false"], None),
])
def test_compile_note_names_the_engine_its_plant_runs(name, overrides, what, monkeypatch):
    # the note reads the built plant's engine (no probing of the built system's fields)
    import flexsim
    from flexsim.model import chain_nl, chain_numba
    from flexsim.system import build_system

    for mod in (chain_nl, chain_numba):
        monkeypatch.setattr(mod, "first_use_compiles", lambda stepped=False, planar=False: True)
    note = build_system(flexsim.load_scenario(SCEN / f"{name}.yaml", overrides)).compile_note()
    assert (note is None) if what is None else note.startswith(f"compiling {what} kernels")


@pytest.mark.parametrize("overrides, key", [
    (["model.softening=false"], "model.softening"),
    (["model.kinematics=exact"], "model.kinematics"),                  # quadratic energy kept
    (["model.orientation_constraints=true"], "model.orientation_constraints"),
    (["model.kinetic_energy=full", "model.stiffening=false"], "model.stiffening"),
])
def test_chain_model_rules_apply_to_the_run_and_to_campbell_alike(overrides, key):
    # one rule (flexsim.scenario.checks.check_chain_model), the builder's and campbell's
    from flexsim.analysis.modes import chain_for_modes
    from flexsim.errors import ScenarioError
    from flexsim.system import build_system

    sc = load_scenario(SCEN / "planar_two_link.yaml", overrides)
    for call in (lambda: build_system(sc), lambda: chain_for_modes(sc.spec)):
        with pytest.raises(ScenarioError) as e:
            call()
        assert e.value.key == key
    # the paper's model and the full energy in both fields pass
    for ok in ([], ["model.kinetic_energy=full"], ["model.kinematics=exact",
                                                    "model.kinetic_energy=full"]):
        chain_for_modes(load_scenario(SCEN / "planar_two_link.yaml", ok).spec)
