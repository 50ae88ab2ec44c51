"""The fields every built open-loop run holds (``RunSetup``), below the builders that fill
them (the engines of ``flexsim.build.ENGINES``: ``flexsim.build`` the single link,
``flexsim.build_chain`` the modal chains, ``flexsim.drivers.exact_run`` the exact engine), so
that none of them imports another for it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsim.scenario import Scenario


@dataclass(frozen=True)
class RunSetup:
    """What every built open-loop run holds (``System``, ``flexsim.build_chain.ChainSystem``,
    ``flexsim.drivers.exact_run.ExactSystem``): the scenario, the torque input, the initial
    state x0 (1, n_state), the RK4 step dt [s] and steps, the record stride, the designed final
    angle(s) θ_f [rad] and manoeuvre time [s] (None where they do not apply) and the build's
    warnings."""

    scenario: Scenario
    torque: object
    x0: np.ndarray
    dt: float
    n_steps: int
    record_every: int
    theta_final: float | tuple[float | None, ...] | None
    maneuver_time: float | None
    warnings: tuple[str, ...]
