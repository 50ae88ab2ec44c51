"""Scenario -> a chain run (issue #3): per-link modes and integrals, the ChainModel, inputs.

Used by ``flexsim.build.build`` whenever the scenario is more than the paper's single link in a
horizontal plane (several links, base rotation, vertical plane with gravity, out-of-plane
modes, payload or damping); the single horizontal link keeps its closed-form kernel of Eqs.
54-55, which the chain engine reproduces to round-off (tested).

Rest-to-rest design for a chain (``theta_final`` of one joint's profile): the amplitude is
designed as for a single rigid body whose inertia is the diagonal entry of the rigid arm's mass
matrix for that coordinate in the initial configuration.  This is exact for one joint and only
a first guess for coupled joints; give ``amplitude`` for full control.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from flexsim.build import check_finite
from flexsim.controllers.profiles import (
    NoInput,
    Profile,
    TableProfile,
    design_amplitude,
    read_torque_table,
    torque_table_warning,
)
from flexsim.errors import ScenarioError
from flexsim.model.beam import BeamModes, beam_modes
from flexsim.model.chain import ChainModel, LinkIntegrals, chain_model, link_integrals, mass_matrix
from flexsim.rk4 import RK4_IMAG_LIMIT
from flexsim.scenario import Scenario, ScenarioSpec, n_joints, steps_for


def needs_chain(spec: ScenarioSpec) -> bool:
    """True unless the scenario is one undamped link, in-plane modes only, horizontal plane."""
    link = spec.links[0]
    return (len(spec.links) > 1 or spec.base_rotation or spec.payload is not None
            or link.modes_out > 0 or link.damping > 0
            or (spec.plane == "vertical" and spec.gravity > 0))


@dataclass(frozen=True)
class JointInputs:
    """One open-loop profile per actuated coordinate; ``__call__`` returns (B, p) [N m]."""

    profiles: tuple

    def __call__(self, t: float, t_mid: float) -> np.ndarray:
        return np.stack([p(t, t_mid) for p in self.profiles], axis=-1)

    @property
    def breakpoints(self) -> np.ndarray:
        return np.concatenate([p.breakpoints.ravel() for p in self.profiles])[None, :]


@dataclass(frozen=True)
class ChainSystem:
    """A built chain run.  x0 : (1, 2n+1) initial state [y, ẏ, W]."""

    scenario: Scenario
    modes: tuple[tuple[BeamModes, BeamModes | None], ...]
    integrals: tuple[LinkIntegrals, ...]
    model: ChainModel
    rigid_model: ChainModel
    torque: JointInputs
    x0: np.ndarray
    dt: float
    n_steps: int
    record_every: int
    theta_final: tuple[float | None, ...]
    maneuver_time: float | None
    joint_names: tuple[str, ...]
    warnings: tuple[str, ...]

    @property
    def plant(self):
        """The modal chain as a ``flexsim.model.plant.Plant``."""
        from flexsim.model.plant import ChainPlant

        return ChainPlant(self.model)

    @property
    def rigid_plant(self):
        """The rigid arm (all modes removed) as a ``Plant``."""
        from flexsim.model.plant import ChainPlant

        return ChainPlant(self.rigid_model)


def link_data(spec: ScenarioSpec, rigid: bool = False,
           ) -> tuple[list[tuple[BeamModes, BeamModes | None]], list[LinkIntegrals]]:
    modes, ints = [], []
    pay = spec.payload
    for j, link in enumerate(spec.links):
        shape = link.shape or ("pinned-free" if j == 0 else "free-free")
        shape_out = link.shape_out or shape
        n_y, n_z = (0, 0) if rigid else (link.modes, link.modes_out)
        my = beam_modes(shape, n_y, link.length, link.mass_per_length, link.EI)
        mz = (beam_modes(shape_out, n_z, link.length, link.mass_per_length, link.EI_out)
              if n_z else None)
        last = j == len(spec.links) - 1
        ints.append(link_integrals(
            my, mz, link.EI_out, link.damping,
            payload_mass=pay.mass if (pay and last) else 0.0,
            payload_inertia=pay.inertia if (pay and last) else 0.0,
            stiffening=spec.model.stiffening))
        check_finite(ints[-1], f"links[{j}]")
        modes.append((my, mz))
    return modes, ints


def gravity_of(spec: ScenarioSpec) -> float:
    return spec.gravity if (spec.base_rotation or spec.plane == "vertical") else 0.0


def initial_state(spec: ScenarioSpec, model: ChainModel) -> np.ndarray:
    n = model.n
    x0 = np.zeros((1, 2 * n + 1))
    ini = spec.initial
    if spec.base_rotation:
        x0[0, 0], x0[0, n] = ini.psi, ini.psi_dot
    x0[0, model.theta_index] = ini.theta
    x0[0, n + model.theta_index] = ini.theta_dot
    qi = np.concatenate([L.q_index for L in model.links]) if model.links else np.zeros(0, int)
    if ini.modal is not None:
        x0[0, qi] = ini.modal
    if ini.modal_dot is not None:
        x0[0, n + qi] = ini.modal_dot
    return x0


def chain_frequencies(model: ChainModel, y: np.ndarray) -> np.ndarray:
    """Elastic frequencies [rad/s] of the chain linearised at configuration y (1, n), at rest."""
    M = mass_matrix(model, y)[0]
    K = np.zeros_like(M)
    for L in model.links:
        K[np.ix_(L.q_index, L.q_index)] = L.k[0]
    lam = eigh(K, M, eigvals_only=True)
    n_rigid = model.n - model.n_modes
    return np.sqrt(np.clip(lam[n_rigid:], 0.0, None))


def build_chain(scenario: Scenario) -> ChainSystem:
    """Assemble a chain run; raises ``ScenarioError`` for inputs that validate but cannot run."""
    spec = scenario.spec
    if spec.model.softening is False:
        raise ScenarioError("model.softening", "false (the fully linear model) exists for the "
                                               "single link only; chains keep the softening "
                                               "terms")
    modes, ints = link_data(spec)
    g = gravity_of(spec)
    model = chain_model([ints], spec.base_rotation, g)
    _, rigid_ints = link_data(spec, rigid=True)
    rigid = chain_model([rigid_ints], spec.base_rotation, g)
    x0 = initial_state(spec, model)
    dt = spec.simulation.dt
    warnings: list[str] = []
    if spec.gravity and g == 0.0:
        warnings.append("gravity: the arm moves in a horizontal plane; gravity does not act "
                        "(plane: vertical or base_rotation: true to include it)")
    M0 = mass_matrix(model, x0[:, :model.n])[0]
    if not np.all(np.isfinite(M0)) or np.linalg.eigvalsh(M0)[0] <= 0.0:
        if spec.initial.modal is not None and np.any(np.asarray(spec.initial.modal) != 0.0):
            raise ScenarioError("initial.modal", "the initial deformation is outside the range "
                                                 "of the small-motions model: the mass matrix "
                                                 "is not positive definite there")
        raise ScenarioError("links", "the link and payload data give a mass matrix that is not "
                                     "finite and positive definite; check the magnitudes of "
                                     "length, mass_per_length, EI and payload")
    if model.n_modes:
        w = chain_frequencies(model, x0[:, :model.n])
        if dt * w[-1] > RK4_IMAG_LIMIT:
            raise ScenarioError("simulation.dt", f"{dt:g} s is beyond the RK4 stability limit "
                                f"of the highest mode (ω = {w[-1]:.1f} rad/s in the initial "
                                f"configuration): need dt ≤ {RK4_IMAG_LIMIT / w[-1]:.3g} s")
    torque, theta_f, T_max, w = joint_inputs(scenario, rigid, x0)
    warnings += w
    return ChainSystem(scenario, tuple(modes), tuple(ints), model, rigid, torque, x0, dt,
                       steps_for(spec.simulation.duration, dt), spec.simulation.log_every,
                       theta_f, T_max, joint_names(spec), tuple(warnings))


def joint_names(spec: ScenarioSpec) -> tuple[str, ...]:
    """The actuated coordinates: ``psi`` (with a base rotation), ``theta1``, ``theta2``, ..."""
    return (("psi",) if spec.base_rotation else ()) + tuple(
        f"theta{j + 1}" for j in range(len(spec.links)))


def joint_inputs(scenario: Scenario, rigid: ChainModel, x0: np.ndarray,
                 ) -> tuple[JointInputs, tuple[float | None, ...], float | None, list[str]]:
    """The open-loop joint torques of a scenario's ``input`` (one profile per actuated
    coordinate), their targets θ_f, the longest maneuver time and warnings.

    ``rigid`` is the rigid arm (its mass matrix in the initial configuration ``x0`` designs
    the rest-to-rest amplitudes, module docstring).  Shared by every plant (modal, exact)."""
    spec = scenario.spec
    dt = spec.simulation.dt
    warnings: list[str] = []
    p = n_joints(spec)
    items = spec.input if isinstance(spec.input, list) else [spec.input] * (p if spec.input
                                                                             else 0)
    items = list(items) + [None] * (p - len(items))
    yr = np.zeros((1, rigid.n))
    yr[0, :rigid.n] = x0[0, :rigid.n]
    yr[0, rigid.theta_index] = spec.initial.theta
    Mr = mass_matrix(rigid, yr)[0]
    profiles, theta_f, T_max = [], [], None
    for i, inp in enumerate(items):
        key = f"input[{i}]" if isinstance(spec.input, list) else "input"
        if inp is None:
            profiles.append(NoInput())
            theta_f.append(None)
            continue
        if inp.profile == "table":
            t, tau = read_torque_table(scenario.base_dir / inp.file, f"{key}.file")
            profiles.append(TableProfile(t, tau))
            w = torque_table_warning(t, tau, f"{key}.file")
            warnings += [w] if w else []
            theta_f.append(None)
            T = float(t[-1])
        else:
            T = float(inp.maneuver_time)
            A = (inp.amplitude if inp.amplitude is not None
                 else float(design_amplitude(inp.profile, Mr[i, i], inp.theta_final, T)))
            profiles.append(Profile(inp.profile, np.array([A]), np.array([T])))
            theta_f.append(None if inp.theta_final is None else float(inp.theta_final))
        T_max = T if T_max is None else max(T_max, T)
    torque = JointInputs(tuple(profiles))
    bp = torque.breakpoints.ravel()
    off = bp[np.abs(bp / dt - np.round(bp / dt)) > 1e-6]
    if off.size and not any(isinstance(pr, TableProfile) for pr in profiles):
        warnings.append(f"input: switching time {off[0]:g} s is not a multiple of dt; RK4 "
                        "loses accuracy in that step")
    return torque, tuple(theta_f), T_max, warnings
