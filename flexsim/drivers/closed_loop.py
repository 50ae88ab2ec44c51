"""The paper's single link in the closed-loop driver (Section III, Section V Figs. 9-12).

Every closed loop runs in ``flexsim.drivers.closed_loop_chain`` (sense → estimate → control model →
law → held torque; its module docstring) on the ``flexsim.model.plant.Plant`` of the built
system.  On the paper's single link — one undamped link in a horizontal plane, in-plane modes
only, no point torquers (``flexsim.scenario.kind.loop_closed_form``) — that is the closed form
``SingleLinkPlant`` (Eqs. 54-55 with all N modes; encoder q = θ + φ'_a(0) u_a, Eq. 27, and
distributed readings y = C u: its ``readings``) beside the rigid comparison link I_1 θ̈ = T
(``flexsim.build.System.rigid_plant``, stepped by the same RK4 under the held torque).  What is
particular to it lives here: the control models on the link's own integrals with its
``stiffening``/``softening`` flags (``single_link_control``, ``flexsim.controllers.models``):
``rigid`` I_1 θ̈ = T; ``modal`` = the driver's ``reduced`` (Eq. 28; on pinned-free functions
f = 0 and it is Eq. 54 on N_c modes, Eq. 61 for one); ``top-row`` (Eq. 29).

The single-link log is the open-loop plant log (``flexsim.drivers.simulate_chain.plant_log``)
plus what the driver adds to every closed-loop log: ``reference/*`` (``reference/torque_rigid``
= I_1 θ̈_a, Fig. 12), ``tracking_error`` (θ_a − θ), ``tracking_error_rate``, ``estimate/*``,
``measurement/*``, ``control/torque_computed`` and the attributes ``closed_loop``, ``law``,
``control_model``, ``feedback``, ``modes_estimated``, ``sample_time``, ``C1``..``C4``,
``extraction_cond``, ...  Its summary is ``flexsim.results.summary.summary``.

This module imports nothing of the driver (it sits below it).
"""

from __future__ import annotations

from flexsim.build import System
from flexsim.controllers.models import ModalControlModel, RigidControlModel, modal_control_model
from flexsim.model.beam import BeamModes
from flexsim.model.integrals import modal_integrals
from flexsim.scenario import ScenarioSpec


def single_link_control(spec: ScenarioSpec, system: System, kind: str,
                        modes_c: BeamModes) -> RigidControlModel | ModalControlModel:
    """The control model ``kind`` (rigid | reduced | top-row) of the link on the N_c modes
    ``modes_c`` (module docstring)."""
    if kind == "rigid":
        return RigidControlModel(system.integrals.I_origin)
    link = spec.links[0]
    return modal_control_model(modal_integrals(modes_c), link.length, modes_c.n,
                               spec.model.stiffening, spec.model.softening, kind == "top-row")


