"""The kind of run of a validated scenario: the one dispatch of flexsim.

Every caller that needs to know whether a scenario runs the closed form of Eqs. 54-55 or a
chain, the paper's reduced chain or the nonlinear one, the exact engine, a prescribed motion or
a closed loop asks here (``kind_name``, ``needs_chain``, ``paper_model``) and nowhere else.
The predicates read the validated spec only (no physics, no build), so this module imports
nothing but ``flexsim.scenario``.

=====================  =====================================================================
``closed-loop``        a controller, on any arm and either engine
``exact``              ``model.engine: exact`` without a controller, open loop
``prescribed``         ``input.prescribe`` on any engine (the one prescribed driver)
``chain``              open loop on the modal chain (paper's or nonlinear, ``paper_model``)
``single-link``        open loop on the closed form of Eqs. 54-55
=====================  =====================================================================
"""

from __future__ import annotations

from flexsim.scenario.schema import MODEL_ENGINES, ScenarioSpec, one_input

#: the values of ``kind_name``
KINDS = ("single-link", "chain", "closed-loop", "prescribed", "exact")
#: the values of ``engine_name``: the physics engines (``flexsim.build.ENGINES``), named as
#: their plants name themselves (``Plant.engine``): the three modal engines, then those a
#: scenario selects by name (``model.engine``, ``MODEL_ENGINES``)
ENGINES = ("single-link", "modal-chain", "nonlinear-chain", *MODEL_ENGINES[1:])


def paper_model(spec: ScenarioSpec) -> bool:
    """The paper's reduced model: second-order field, kinetic energy truncated to quadratic
    order, no orientation constraints (``flexsim.model.chain``, Eqs. 35-38, below Eq. 49).
    Anything else runs on ``flexsim.model.chain_nl``."""
    m = spec.model
    return (m.kinematics == "second-order" and m.kinetic_energy == "quadratic"
            and not m.orientation_constraints)


def beyond_single_link(spec: ScenarioSpec) -> bool:
    """The arm is more than one link in a horizontal plane with in-plane modes: several links,
    base rotation, a payload, out-of-plane modes or gravity in the plane of motion.  These are
    the runs where only a chain model represents the arm (and where the monitors' fitted
    small-motion rule, made on one planar link, is blind)."""
    return (len(spec.links) > 1 or spec.base_rotation or spec.payload is not None
            or any(L.modes_out > 0 for L in spec.links)
            or (spec.plane == "vertical" and spec.gravity > 0))


def needs_chain(spec: ScenarioSpec, *, undamped: bool = False) -> bool:
    """True unless the scenario is the paper's model (``paper_model``) of one undamped link,
    in-plane modes only, horizontal plane (or no gravity), no payload, hub inertia or joint
    friction: the closed form of Eqs. 54-55 (with the link's own ``shape``).  ``undamped``:
    the modal damping left out (the undamped frequencies of ``flexsim campbell`` do not
    depend on it)."""
    link = spec.links[0]
    return (beyond_single_link(spec) or (link.damping > 0 and not undamped)
            or link.hub_inertia > 0 or link.joint_damping > 0
            or not paper_model(spec))


def loop_closed_form(spec: ScenarioSpec) -> bool:
    """A closed loop whose plant is the single link's closed form (Eqs. 54-55): the modal
    engine on the paper's single link (``needs_chain`` false), the joint torquer only (no
    ``actuators``) and a control model other than ``full`` (which is the modal chain's)."""
    return (not needs_chain(spec) and not spec.actuators and spec.controller.model != "full"
            and not exact_engine(spec))


def prescribes_motion(spec: ScenarioSpec) -> bool:
    """Whether the scenario's input prescribes the joint motion (``input.prescribe``)."""
    return getattr(one_input(spec), "prescribe", None) is not None


def exact_engine(spec: ScenarioSpec) -> bool:
    """Whether the scenario runs the geometrically exact engine (``model.engine: exact``)."""
    return getattr(spec.model, "engine", "modal") == "exact"


def engine_name(spec: ScenarioSpec, *, loop: bool = False, modal: bool = False,
                closed_form: bool = True, undamped: bool = False) -> str:
    """The engine whose plant runs a scenario (``ENGINES``; ``flexsim.build.ENGINES`` holds
    each one's builder): ``exact`` for ``model.engine: exact`` (unless ``modal``: the modal
    model of the scenario, which the exact engine's closed loop controls with and ``flexsim
    verify`` compares), the closed form ``single-link`` where it applies (``needs_chain``
    false; in a closed loop, ``loop``: ``loop_closed_form``), else the paper's ``modal-chain``
    or the ``nonlinear-chain`` (``paper_model``).  ``closed_form=False``: never the closed
    form (the modal chain of the same link, which cross-checks it); ``undamped``: as
    ``needs_chain``'s (the undamped frequencies of ``flexsim campbell``)."""
    chosen = getattr(spec.model, "engine", "modal")
    if chosen != "modal" and not modal:          # an engine selected by name (exact)
        return chosen
    if closed_form and (loop_closed_form(spec) if loop
                        else not needs_chain(spec, undamped=undamped)):
        return "single-link"
    return "modal-chain" if paper_model(spec) else "nonlinear-chain"


def kind_name(spec: ScenarioSpec) -> str:
    """The kind of run of a scenario (module docstring); the only dispatch in flexsim."""
    if spec.controller is not None:  # any plant: the closed-loop driver builds it
        return "closed-loop"
    if prescribes_motion(spec):  # (None, a list, a torque input: none); on either engine
        return "prescribed"
    if exact_engine(spec):
        return "exact"
    return "chain" if needs_chain(spec) else "single-link"
