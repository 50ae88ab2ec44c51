"""Scenario -> the built open-loop run of its engine: the one builder (``build``) and the
engine registry (``ENGINES``, issue 22).

An engine is one record (``Engine``): its name (its plant's ``engine``), its builder (Scenario
-> a built run with ``plant``, ``rigid_plant``, ``torque``, ``x0``, the step grid and the
warnings: ``flexsim.run_setup.RunSetup``), the builder of the system a closed loop controls
with (``loop_system``) and the system whose plant that loop drives (``loop_plant``), the
sensors' rate step, and whether its first use compiles kernels.  Everything else a reader
needs of an engine it asks the built run (``monitors``) or its plant (the Plant protocol,
``flexsim.model.plant``): no reader branches on the engine.  ``flexsim.scenario.kind.
engine_name`` picks the engine of a scenario.

=====================  =====================================================================
``single-link``        the paper's closed form (Eqs. 54-55), built here (``build_single_link``)
``modal-chain``        the paper's reduced chain (Eqs. 35-38), ``flexsim.build_chain``
``nonlinear-chain``    the modal chain off the paper's model (``flexsim.model.chain_nl``),
                       ``flexsim.build_chain``
``exact``              rigid finite elements on Pinocchio, ``flexsim.drivers.exact_run``
=====================  =====================================================================

A new engine: its plant module (the Plant protocol, its builder and, where it has them, its
Campbell diagram and its prescribed start and run) and its record here; the one builder, the
drivers (open loop, closed loop, prescribed), ``flexsim modes``, the monitors and the summary
ask the record, the built run or its plant (``tests/test_engines.py`` registers a toy engine).
The inputs of every engine are read by ``flexsim.inputs``.

Checks that need the physics live in the builders: the RK4 stability limit dt·ω_max ≤ 2√2 for
the highest elastic mode (ω_max at rest; rotation only raises it through stiffening, so a run
that spins fast should keep a margin), and warnings for profile switching times off the step
grid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from flexsim.errors import ScenarioError, check_finite  # noqa: F401  (re-exported)
from flexsim.inputs import build_input, input_warnings  # (also flexsim.sweep.plan's)
from flexsim.model.beam import BeamModes, beam_modes, tip_deflection_coordinates
from flexsim.model.integrals import ModalIntegrals, integrals_row
from flexsim.model.linalg import eigvalsh_pair
from flexsim.model.link_arms import link_arms
from flexsim.model.single_link import SingleLinkModel
from flexsim.model.tableau import RK4_IMAG_LIMIT
from flexsim.run_setup import RunSetup
from flexsim.scenario import Scenario, check_tip_deflection, steps_for
from flexsim.scenario.kind import engine_name


@dataclass(frozen=True)
class System(RunSetup):
    """A built single run (Eqs. 54-55).  ``x0`` : (1, 2N+3) initial state [θ, u, θ̇, u̇, W];
    ``torque`` a ``Profile``, ``TableProfile`` or ``NoInput``."""

    modes: BeamModes
    integrals: ModalIntegrals
    model: SingleLinkModel

    @property
    def plant(self):
        """The link as a ``flexsim.model.plant.SingleLinkPlant`` (the open-loop driver's)."""
        from flexsim.model.plant import SingleLinkPlant

        return SingleLinkPlant(self.model)

    @cached_property
    def rigid_plant(self):
        """The rigid comparison link I_1 θ̈ = T (``single_link.rigid_single_link``), made once
        per system (a closed loop steps it and reads its terms and outputs)."""
        from flexsim.model.plant import SingleLinkPlant
        from flexsim.model.single_link import without_modes

        return SingleLinkPlant(without_modes(self.model))

    @property
    def joint_names(self) -> tuple[str, ...]:
        return ("theta",)

    @property
    def plane_modes(self) -> list[BeamModes]:
        """The in-plane functions per link (one link)."""
        return [self.modes]

    @property
    def sensor_index(self) -> tuple[np.ndarray, ...]:
        """The in-plane modal coordinates of y per link that distributed sensors read."""
        return (np.arange(1, self.model.n_modes + 1),)

    def monitors(self, log, joint: str = "free"):
        """The validity monitors of a run of this link
        (``flexsim.results.monitors.check_system``)."""
        from flexsim.results.monitors import check_system

        return check_system(log, self, joint)


def linear_frequencies(integrals: ModalIntegrals) -> np.ndarray:
    """Elastic natural frequencies [rad/s] of the link linearised at rest, (N,).

    The generalised eigenvalues of K = diag(0, k) against M = [[I_1, fᵀ], [f, m]] (Eqs. 54-55
    at u = 0, θ̇ = 0), rigid mode dropped.  For pinned-free functions (f = 0) these are the ω_a
    of the shapes; clamped-free functions couple to θ through f and the pinned link's
    frequencies come out much higher than the clamped ones (167 vs 63 rad/s for mode 3 of the
    seed link): using the shapes' own ω would underestimate the RK4 stability limit.
    """
    N = integrals.m.shape[0]
    M = np.zeros((N + 1, N + 1))
    M[0, 0], M[0, 1:], M[1:, 0], M[1:, 1:] = (integrals.I_origin, integrals.f, integrals.f,
                                              integrals.m)
    K = np.zeros((N + 1, N + 1))
    K[1:, 1:] = integrals.k
    lam = eigvalsh_pair(K, M)
    return np.sqrt(np.clip(lam[1:], 0.0, None))


def link_warnings(spec: Any) -> list[str]:
    """The warnings of a single link that do not depend on its input."""
    if spec.gravity:
        return ["gravity: the single link moves in a horizontal plane; gravity is normal to it "
                "and does not enter the equations"]
    return []


def build_single_link(scenario: Scenario) -> System:
    """Assemble the paper's single link (Eqs. 54-55); raises ``ScenarioError`` for inputs that
    validate but cannot run."""
    spec = scenario.spec
    link = spec.links[0]
    shape = link.shape or "pinned-free"
    modes = beam_modes(shape, link.modes, link.length, link.mass_per_length, link.EI)
    # the sweep's one evaluation of its arms (``flexsim.model.link_arms``), here with one arm
    arms = link_arms(modes.unit, np.array([modes.length]), np.array([modes.mass_per_length]),
                     np.array([modes.EI]), spec.model.stiffening, spec.model.softening)
    integrals = integrals_row(arms.integrals, 0)
    check_finite(integrals, "links[0]")
    model = arms.model
    dt = spec.simulation.dt
    warnings: list[str] = []
    if modes.n:
        w_max = float(arms.omega_max[0])
        if dt * w_max > RK4_IMAG_LIMIT:
            raise ScenarioError(
                "simulation.dt", f"{dt:g} s is beyond the RK4 stability limit of the highest "
                f"mode (ω = {w_max:.1f} rad/s at rest): need dt ≤ {RK4_IMAG_LIMIT / w_max:.3g} s")
    warnings += link_warnings(spec)
    torque, theta_f, T = build_input(scenario, integrals.I_origin)
    warnings += input_warnings(torque, dt)
    ini = spec.initial
    N = modes.n
    x0 = np.zeros((1, 2 * N + 3))
    x0[0, 0] = ini.theta[0]
    x0[0, N + 1] = ini.theta_dot[0]
    if ini.modal is not None:
        x0[0, 1:N + 1] = ini.modal
    tip = check_tip_deflection(spec)
    if tip is not None and N:
        x0[0, 1:N + 1] = tip_deflection_coordinates(modes, tip[0])
    if ini.modal_dot is not None:
        x0[0, N + 2:2 * N + 2] = ini.modal_dot
    return System(scenario=scenario, torque=torque, x0=x0, dt=dt,
                  n_steps=steps_for(spec.simulation.duration, dt),
                  record_every=spec.simulation.log_every, theta_final=theta_f, maneuver_time=T,
                  warnings=tuple(warnings), modes=modes, integrals=integrals, model=model)


# ------------------------------------------------------------------- the engine registry ---

def _build_chain(scenario: Scenario):
    """``flexsim.build_chain.build_chain`` (the chain's modules load with the first chain)."""
    from flexsim.build_chain import build_chain

    return build_chain(scenario)


def _build_exact(scenario: Scenario):
    """``flexsim.drivers.exact_run.build_exact_plant`` (Pinocchio loads with the first)."""
    from flexsim.drivers.exact_run import build_exact_plant

    return build_exact_plant(scenario)


def _own_plant(scenario: Scenario, system: Any) -> Any:
    """A modal engine's closed loop drives the plant of the system it controls with."""
    return system


def _exact_plant(scenario: Scenario, system: Any) -> Any:
    """The exact engine's closed loop drives the exact plant (``build_exact_plant``) and
    controls with the modal chain's model (``system``)."""
    return _build_exact(scenario)


def _modal_chain_compiles(system: Any, stepped: bool) -> bool:
    """Whether the paper chain's compiled kernels are not in numba's disk cache yet."""
    if system.model.packed is None:
        return False
    from flexsim.model.chain_numba import first_use_compiles

    return first_use_compiles(stepped=stepped)


def _nonlinear_chain_compiles(system: Any, stepped: bool) -> bool:
    """Whether the nonlinear chain's compiled kernels are not in numba's disk cache yet."""
    from flexsim.model.chain_nl import _planar, first_use_compiles

    return first_use_compiles(stepped=stepped, planar=_planar(system.nl) is not None)


def _link_campbell(scenario: Scenario, *args: Any) -> Any:
    """``flexsim.analysis.linear_modes.link_campbell`` (the closed form's Campbell diagram)."""
    from flexsim.analysis.linear_modes import link_campbell

    return link_campbell(scenario, *args)


def _chain_campbell(scenario: Scenario, *args: Any) -> Any:
    """``flexsim.analysis.linear_modes.chain_campbell`` (both chain engines)."""
    from flexsim.analysis.linear_modes import chain_campbell

    return chain_campbell(scenario, *args)


def _exact_campbell(scenario: Scenario, *args: Any) -> Any:
    """``flexsim.analysis.linear_modes.exact_campbell`` (the exact engine linearised)."""
    from flexsim.analysis.linear_modes import exact_campbell

    return exact_campbell(scenario, *args)


def _prescribe_link(scenario: Scenario, own_build: Callable[[Scenario], Any]) -> Any:
    """``flexsim.drivers.prescribed_engines.start_link``."""
    from flexsim.drivers.prescribed_engines import start_link

    return start_link(scenario, own_build)


def _run_link(ps: Any) -> Any:
    """``flexsim.drivers.prescribed_engines.run_link``."""
    from flexsim.drivers.prescribed_engines import run_link

    return run_link(ps)


def _prescribe_nonlinear(scenario: Scenario, own_build: Callable[[Scenario], Any]) -> Any:
    """``flexsim.drivers.prescribed_engines.start_nonlinear``."""
    from flexsim.drivers.prescribed_engines import start_nonlinear

    return start_nonlinear(scenario, own_build)


def _run_nonlinear(ps: Any) -> Any:
    """``flexsim.drivers.prescribed_engines.run_nonlinear``."""
    from flexsim.drivers.prescribed_engines import run_nonlinear

    return run_nonlinear(ps)


def _prescribe_exact(scenario: Scenario, own_build: Callable[[Scenario], Any]) -> Any:
    """The exact engine started on its law: its own build, whose plant carries the law as a
    constraint of its joint (``flexsim.drivers.exact_run.ExactPrescribedPlant``)."""
    from flexsim.drivers.prescribed_engines import PrescribedSystem

    system = own_build(scenario)
    return PrescribedSystem(system, system.plant.motion, tuple(system.warnings))


def _run_exact_prescribed(ps: Any) -> Any:
    """``flexsim.drivers.exact_run.simulate_exact``: converged over its segment levels, as the
    exact engine's open loop."""
    from flexsim.drivers.exact_run import simulate_exact

    return simulate_exact(ps.system)


@dataclass(frozen=True)
class Engine:
    """One physics engine (module docstring): ``build`` (Scenario -> its built open-loop run),
    ``loop_system`` (the system a closed loop on it controls with: its control model, its
    modes and sensor layout), ``loop_plant`` ((scenario, that system) -> the built run whose
    ``plant`` and ``rigid_plant`` the loop drives), ``rate_eps`` (the ``Sensors.rate_eps`` of
    its readings: the exact engine's central difference [s], None where the readings are
    linear), ``compiles`` ((built run, stepped) -> whether its first use compiles kernels into
    numba's cache; None: nothing worth a note), ``kernels`` (the note's words), ``campbell``
    ((scenario, speeds, joint, n_modes) -> its ``flexsim.analysis.linear_modes.Campbell``, what
    ``flexsim modes`` shows; None: refused naming ``model.engine``), ``prescribe`` ((scenario,
    its ``build``) -> a ``flexsim.drivers.prescribed_engines.PrescribedSystem`` started on the
    law of ``input.prescribe``; None: refused naming ``input.prescribe``) and
    ``run_prescribed`` (that system -> the log: the prescribed driver's integration)."""

    name: str
    build: Callable[[Scenario], Any]
    loop_system: Callable[[Scenario], Any]
    loop_plant: Callable[[Scenario, Any], Any] = _own_plant
    rate_eps: float | None = None
    compiles: Callable[[Any, bool], bool] | None = None
    kernels: str = ""
    campbell: Callable[..., Any] | None = None
    prescribe: Callable[[Scenario, Callable[[Scenario], Any]], Any] | None = None
    run_prescribed: Callable[[Any], Any] | None = None


#: every engine, by the name its plant carries (``Plant.engine``, ``engine_name``)
ENGINES: dict[str, Engine] = {e.name: e for e in (
    Engine("single-link", build_single_link, build_single_link, campbell=_link_campbell,
           prescribe=_prescribe_link, run_prescribed=_run_link),
    Engine("modal-chain", _build_chain, _build_chain, compiles=_modal_chain_compiles,
           kernels="the modal chain's", campbell=_chain_campbell),
    Engine("nonlinear-chain", _build_chain, _build_chain, compiles=_nonlinear_chain_compiles,
           kernels="the nonlinear chain's", campbell=_chain_campbell,
           prescribe=_prescribe_nonlinear, run_prescribed=_run_nonlinear),
    Engine("exact", _build_exact, _build_chain, loop_plant=_exact_plant, rate_eps=1e-6,
           campbell=_exact_campbell, prescribe=_prescribe_exact,
           run_prescribed=_run_exact_prescribed),
)}


def engine_of(system: Any) -> Engine:
    """The ``Engine`` record of a built run (by its plant's ``engine``)."""
    return ENGINES[system.plant.engine]


def build(scenario: Scenario, *, modal: bool = False) -> Any:
    """Assemble the open-loop run of a scenario on its engine (``engine_name``, ``ENGINES``);
    raises ``ScenarioError`` for inputs that validate but cannot run.  ``modal``: the modal
    model even where ``model.engine: exact`` (what ``flexsim linearize`` and the sweep's
    plots read).

    Returns a ``System`` (the paper's single link, Eqs. 54-55), a
    ``flexsim.build_chain.ChainSystem`` (the chains) or a
    ``flexsim.drivers.exact_run.ExactSystem``.
    """
    return ENGINES[engine_name(scenario.spec, modal=modal)].build(scenario)
