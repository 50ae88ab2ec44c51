"""Scenario -> everything one run needs: modes, modal integrals, model, input, initial state.

Checks that need the physics live here: the RK4 stability limit dt·ω_max ≤ 2√2 for the highest
elastic mode (ω_max at rest; rotation only raises it through stiffening, so a run that spins fast
should keep a margin), and warnings for profile switching times off the step grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from flexsim.controllers.profiles import (
    NoInput,
    Profile,
    TableProfile,
    design_amplitude,
    read_torque_table,
    torque_table_warning,
)
from flexsim.errors import ScenarioError, check_finite  # noqa: F401  (re-exported)
from flexsim.model.beam import BeamModes, beam_modes, tip_deflection_coordinates
from flexsim.model.integrals import ModalIntegrals, modal_integrals
from flexsim.model.linalg import eigvalsh_pair
from flexsim.model.single_link import SingleLinkModel, single_link_model
from flexsim.model.tableau import RK4_IMAG_LIMIT
from flexsim.run_setup import RunSetup
from flexsim.scenario import Scenario, check_tip_deflection, one_input, steps_for
from flexsim.scenario.kind import needs_chain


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


def build_input(scenario: Scenario, I1: float) -> tuple[Profile | TableProfile | NoInput,
                                                        float | None, float | None]:
    """The torque profile, θ_f and T of a scenario's ``input`` (None where they do not apply)."""
    inp = one_input(scenario.spec)
    if inp is None or getattr(inp, "prescribe", None) is not None:  # kinematic: no torque input
        return NoInput(), None, None  # (flexsim.drivers.prescribed drives the joint, issue #6)
    if inp.profile == "table":
        t, tau = read_torque_table(scenario.base_dir / inp.file)
        return TableProfile(t, tau), None, float(t[-1])
    T = np.array([inp.maneuver_time])
    if inp.amplitude is not None:
        A = np.array([inp.amplitude])
        theta_f = None
    else:
        A = design_amplitude(inp.profile, I1, inp.theta_final, T)
        theta_f = float(inp.theta_final)
    return Profile(inp.profile, A, T), theta_f, float(T[0])


def input_warnings(torque: Profile | TableProfile | NoInput, dt: float) -> list[str]:
    """The warnings of a single link's built input (a torque table's, a switching time off the
    step grid); ``ScenarioError`` for a designed amplitude that is not finite.  A sweep
    calls it for every case (its warnings are counted per case)."""
    warnings: list[str] = []
    if isinstance(torque, TableProfile):
        w = torque_table_warning(torque.time, torque.torque, "input.file")
        return [w] if w else []
    if isinstance(torque, Profile):
        if torque.A.size == 1 and torque.T.size == 1:   # one case (a sweep plans 10⁴): floats
            if not math.isfinite(float(torque.A[0])):
                raise ScenarioError("input", "the designed torque amplitude is not finite; "
                                             "check the magnitudes of the link data and "
                                             "theta_final")
            T = float(torque.T[0])
            bp = [0.5 * T, T] if torque.kind == "bang-bang" else [T]
            off = [b for b in bp if abs(b / dt - round(b / dt)) > 1e-6]
        else:
            if not np.all(np.isfinite(torque.A)):
                raise ScenarioError("input", "the designed torque amplitude is not finite; "
                                             "check the magnitudes of the link data and "
                                             "theta_final")
            arr = torque.breakpoints.ravel()
            off = arr[np.abs(arr / dt - np.round(arr / dt)) > 1e-6].tolist()
        if off:
            warnings.append(f"input: switching time {off[0]:g} s is not a multiple of dt; RK4 "
                            "loses accuracy in that step")
    return warnings


def link_warnings(spec: Any) -> list[str]:
    """The warnings of a single link that do not depend on its input."""
    if spec.gravity:
        return ["gravity: the single link moves in a horizontal plane; gravity is normal to it "
                "and does not enter the equations"]
    return []


def build(scenario: Scenario):
    """Assemble the run; raises ``ScenarioError`` for inputs that validate but cannot run.

    Returns a ``System`` (the paper's single link, Eqs. 54-55) or, for anything more, a
    ``flexsim.build_chain.ChainSystem``.
    """
    spec = scenario.spec
    if needs_chain(spec):
        from flexsim.build_chain import build_chain  # (the chain's modules: not for one link)

        return build_chain(scenario)
    link = spec.links[0]
    shape = link.shape or "pinned-free"
    modes = beam_modes(shape, link.modes, link.length, link.mass_per_length, link.EI)
    integrals = modal_integrals(modes)
    check_finite(integrals, "links[0]")
    model = single_link_model([integrals], [link.length], spec.model.stiffening,
                              spec.model.softening)
    dt = spec.simulation.dt
    warnings: list[str] = []
    if modes.n:
        w_max = float(linear_frequencies(integrals)[-1])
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
