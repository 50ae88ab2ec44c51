"""Open-loop runs on the geometrically exact plant (``model.engine: exact``, issue 11).

The exact engine (``flexsim.model.exact``: rigid finite elements on Pinocchio) runs the same
scenario files as the modal engine and writes the same log layout with the same definitions
(frame angles, encoders, tip deflections, tip position, energies, work), so that the two can be
compared (``flexsim verify``).  It is driven by the one open-loop driver of every plant
(``flexsim.simulate_chain.simulate_plant``) with the same joint torques, designed on the same
rigid arm (``flexsim.build_chain.joint_inputs``), and the same rigid comparison arm.

Step.  The highest segment frequency of the exact model grows like N² with the segments per
link; the run keeps the scenario's dt as its record grid and takes ``substeps`` RK4 steps per
dt so that (dt/substeps)·ω_max ≤ ``EXACT_RK4_MARGIN`` (2.5, inside RK4's 2√2 limit).  The log's
``dt`` attribute is the RK4 step used; ``substeps`` and ``segments`` are attributes too.

Not (yet) on the exact engine: closed loops and prescribed motion (refused naming
``model.engine``), initial modal deformation (``initial.modal``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.log import Log
from flexsim.model import exact
from flexsim.model.plant import COMMON_UNITS, ChainPlant, Torque
from flexsim.scenario import Scenario, one_input, steps_for

EXACT_RK4_MARGIN = 2.5


@dataclass(frozen=True)
class ExactPlant:
    """The exact engine as a ``flexsim.model.plant.Plant``: x = [α, α̇, W] (2nv + 1 rows)."""

    model: exact.ExactModel
    engine: str = "exact"

    @property
    def coordinates(self) -> tuple[str, ...]:
        return (("psi",) if self.model.base_rotation else ()) + tuple(
            f"theta{j + 1}" for j in range(len(self.model.links)))

    @property
    def n_state(self) -> int:
        return 2 * self.model.nv + 1

    def dynamics(self, torque: Torque):
        model = self.model
        nv = model.nv
        act = model.actuated
        work = exact.workspace(model)

        def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
            T = np.atleast_2d(torque(t, t_mid))                     # (B|1, p)
            T = np.broadcast_to(T, (x.shape[1], act.size)).T        # (p, B)
            out = np.empty_like(x)
            out[:2 * nv] = exact.rhs(model, t, x[:2 * nv], T, work)
            out[2 * nv] = np.einsum("pb,pb->b", T, x[nv + act])
            return out

        return f

    def outputs(self, X: np.ndarray) -> dict[str, np.ndarray]:
        nv = self.model.nv
        data = exact.outputs(self.model, X[:, :2 * nv])
        data["energy/work"] = X[:, 2 * nv]
        return data

    def units(self) -> dict[str, str]:
        return {**COMMON_UNITS, "tip_deflection_out_mean": "m", "theta_principal": "rad",
                "tip_deflection_principal": "m"}


@dataclass(frozen=True)
class ExactSystem:
    """A built exact-engine run (open loop).  ``x0`` : (1, 2nv+1); ``dt`` the RK4 step."""

    scenario: Scenario
    plant: ExactPlant
    rigid_plant: ChainPlant
    torque: object
    x0: np.ndarray
    dt: float
    n_steps: int
    record_every: int
    theta_final: tuple[float | None, ...]
    maneuver_time: float | None
    joint_names: tuple[str, ...]
    segments: tuple[int, ...]
    substeps: int
    warnings: tuple[str, ...]


def segments_of(spec) -> list[int]:
    """Segments per link: ``links[j].segments``, else ``model.segments``, else the engine's
    default (``flexsim.model.exact.default_segments``)."""
    default = exact.default_segments(spec)
    return [L.segments or spec.model.segments or default[j] for j, L in enumerate(spec.links)]


def build_exact(scenario: Scenario) -> ExactSystem:
    """Assemble an exact-engine run; raises ``ScenarioError`` for what it cannot run."""
    from flexsim.build_chain import gravity_of, joint_inputs, joint_names, link_data
    from flexsim.model.chain import chain_model

    spec = scenario.spec
    if spec.controller is not None:
        raise ScenarioError("model.engine", "closed loops run on the modal engine only so far "
                                            "(engine: exact is open loop)")
    inp = one_input(spec)
    if inp is not None and not isinstance(inp, list) and inp.prescribe is not None:
        raise ScenarioError("model.engine", "prescribed motion runs on the modal engine only "
                                            "so far")
    for key in ("modal", "modal_dot"):
        val = getattr(spec.initial, key)
        if val is not None and np.any(np.asarray(val) != 0.0):
            raise ScenarioError(f"initial.{key}", "the exact engine starts undeformed; give "
                                                  "no initial modal coordinates")
    segs = segments_of(spec)
    model = exact.exact_model(spec, segs)
    plant = ExactPlant(model)
    _, rigid_ints = link_data(spec, rigid=True)
    rigid = chain_model([rigid_ints], spec.base_rotation, gravity_of(spec))
    x0 = np.zeros((1, plant.n_state))
    x0[0, :2 * model.nv] = exact.initial_state(model, spec)
    xr = np.zeros((1, 2 * rigid.n + 1))
    if spec.base_rotation:
        xr[0, 0] = spec.initial.psi
    xr[0, rigid.theta_index] = spec.initial.theta
    torque, theta_f, T_max, warnings = joint_inputs(scenario, rigid, xr)
    dt = spec.simulation.dt
    sub = max(1, math.ceil(dt * model.omega_max / EXACT_RK4_MARGIN - 1e-12))
    warnings = list(warnings)
    if spec.gravity and gravity_of(spec) == 0.0:
        warnings.append("gravity: the arm moves in a horizontal plane; gravity does not act "
                        "(plane: vertical or base_rotation: true to include it)")
    return ExactSystem(scenario, plant, ChainPlant(rigid), torque, x0, dt / sub,
                       steps_for(spec.simulation.duration, dt) * sub,
                       spec.simulation.log_every * sub, theta_f, T_max, joint_names(spec),
                       tuple(segs), sub, tuple(warnings))


def simulate_exact(system: ExactSystem) -> Log:
    """Run one exact-engine scenario (the open-loop driver of every plant)."""
    from flexsim.simulate_chain import simulate_plant

    log = simulate_plant(system)
    log.attrs.update({"engine": "exact", "segments": np.array(system.segments),
                      "substeps": system.substeps})
    tf = log.attrs.get("theta_final")
    if tf is not None and np.size(tf) == 1:  # one coordinate: a number, as the single link's
        log.attrs["theta_final"] = float(np.ravel(tf)[0])
    return log


def exact_summary(log: Log) -> dict[str, float]:
    """The summary the modal engine reports for the same scenario (single link: the Eqs.
    54-55 summary; chains: the chain summary), so the two compare key by key."""
    from flexsim.simulate import summary
    from flexsim.simulate_chain import chain_summary

    if log["theta"].shape[1] == 1 and log["tip_deflection"].shape[1] == 1:
        return summary(log)
    return chain_summary(log)
