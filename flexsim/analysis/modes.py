"""The Campbell diagram of a scenario (``flexsim modes``): natural frequencies of the elastic
motion linearised about steady rotation, on the scenario's engine.

``campbell`` is the one entry: it checks the speeds, modes and joint condition, then asks the
engine's record (``flexsim.build.ENGINES``, its ``campbell`` field) for the diagram.  The
diagrams themselves (the closed form of Eqs. 54-55, the chains, the exact engine) and the
equations are in ``flexsim.analysis.linear_modes``; their names are re-exported here.
"""

from __future__ import annotations

import numpy as np

from flexsim.analysis.linear_modes import (  # noqa: F401  (re-exported)
    DEFAULT_SPEEDS,
    JOINTS,
    MAX_SPEED,
    MAX_SPEEDS,
    Campbell,
    ChainLinearisation,
    NLForModes,
    _freq,
    _inputs,
    _mass,
    _model_name,
    _split_eig,
    chain_campbell,
    chain_for_modes,
    chain_jacobians,
    chain_linearisation,
    default_joint,
    exact_campbell,
    in_plane_frequencies,
    layout,
    link_campbell,
    locked_basis,
    modal_integrals,
    nondim_scale,
    out_of_plane_frequencies,
    out_of_plane_integrals,
    parse_speeds,
    plot_campbell,
    reduced_mass,
    steady_rates,
    stiffening_matrix,
    uses_chain,
)
from flexsim.build import ENGINES
from flexsim.errors import ScenarioError
from flexsim.scenario import Scenario
from flexsim.scenario.bounds import check_modes, check_speeds
from flexsim.scenario.kind import engine_name


def campbell(scenario: Scenario, speeds: np.ndarray | None = None, joint: str | None = None,
             n_modes: int | None = None) -> Campbell:
    """Frequencies of the scenario's first link against speed (default speeds: 0 to the
    spin-up's Ω_s, or to 3 ω_1 at rest, 51 values) on its engine: the ``campbell`` of its
    ``ENGINES`` record (``engine_name`` with the modal damping left out: it does not change the
    undamped frequencies).  ``speeds`` and ``n_modes`` have the bounds of ``flexsim modes``
    (``flexsim.scenario.bounds``); outside them ``ScenarioError``; an engine without a diagram
    is refused naming ``model.engine``."""
    if speeds is not None:
        speeds = check_speeds(speeds, "--speed")
    if n_modes is not None:
        n_modes = check_modes(n_modes, "--modes")
    if joint is not None and joint not in JOINTS:
        raise ScenarioError("--joint", f"must be one of {', '.join(JOINTS)}, got {joint!r}")
    engine = engine_name(scenario.spec, undamped=True)
    diagram = ENGINES[engine].campbell
    if diagram is None:
        raise ScenarioError("model.engine", f"no Campbell diagram on the {engine} engine")
    return diagram(scenario, speeds, joint, n_modes)
