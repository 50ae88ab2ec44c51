"""The sweep's figures (``plot_sweep``, drawn by ``flexsim.plots.sweep_figures``; matplotlib is
imported only when they are drawn)."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flexsim.build import System, build
from flexsim.errors import ScenarioError
from flexsim.scenario import Scenario, validate
from flexsim.sweep.spec import SweepDef

if TYPE_CHECKING:
    from flexsim.sweep.store import SummaryStore

# ------------------------------------------------------------------------------- plots ---

def _first_period(sweep: SweepDef) -> float | None:
    """T₁ = 2π/ω₁ of the base link, when the link itself is not varied."""
    if any(k.startswith("links") for k in sweep.keys):
        return None
    try:
        sc: Scenario = validate(copy.deepcopy(sweep.base), sweep.base_dir, sweep.name,
                                allow_outside=sweep.allow_outside)
        system = build(sc, modal=True)   # the modal model (T₁) of any engine
    except ScenarioError:
        return None
    if not isinstance(system, System) or not system.modes.n:
        return None
    return float(2 * np.pi / system.modes.omega[0])


def plot_sweep(out_dir: Path, sweep: SweepDef, store: SummaryStore) -> list[Path]:
    """Metric against one varied key (lines, or bars for a categorical key), or a heatmap for a
    two-key grid (``flexsim.plots.sweep_figures``: units on the axes, diverged and small-motion
    cases marked, T₁ on a maneuver-time axis); PNG paths."""
    from flexsim.plots.base import save_figure
    from flexsim.plots.sweep import sweep_figures

    T1 = _first_period(sweep) if "input.maneuver_time" in sweep.keys else None
    return [save_figure(fig, out_dir / name) for name, fig in sweep_figures(sweep, store, T1)]
