r"""``flexsim loop SCENARIO``: the linear analysis of a sampled closed loop about its start
(``flexsim.drivers.loop_map``: the sample-to-sample map of the driver, linearised).

Reported: the spectral radius ρ = max |λ|, the worst eigenvalue's frequency ω = |ln λ|/h and
damping ratio ζ = −Re ln λ/|ln λ|, and stable / marginal / unstable, with the resolution of ρ
and the marginal band |ρ − 1| ≤ max(1e-6, 10 × resolution) (``flexsim.drivers.loop_map``).
A loop that is unstable here diverges from any small disturbance; one that is stable here
may still diverge at large amplitude (the nonlinear plant), which only a run shows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.scenario import Scenario


@dataclass(frozen=True)
class LoopReport:
    name: str
    plant: str
    sample_time: float
    n_states: int
    eigenvalues: np.ndarray     # all, by decreasing modulus
    spectral_radius: float
    worst_frequency: float      # [rad/s]
    worst_damping: float        # [-]
    verdict: str                # stable | marginal | unstable
    resolution: float = 0.0     # of the spectral radius (steps δ and 2δ)
    band: float = 0.0           # marginal where |ρ − 1| <= band

    def as_dict(self) -> dict:
        return {"name": self.name, "plant": self.plant, "sample_time_s": self.sample_time,
                "n_states": self.n_states, "spectral_radius": self.spectral_radius,
                "worst_frequency_rad_s": self.worst_frequency,
                "worst_damping_ratio": self.worst_damping, "verdict": self.verdict,
                "resolution": self.resolution, "marginal_band": self.band}


def build_loop(scenario: Scenario) -> Any:
    """The scenario's closed loop as every entry point builds it
    (``flexsim.drivers.closed_loop_chain.build_chain_closed_loop``, then
    ``flexsim.drivers.loop_map.finish_loop``)."""
    from flexsim.drivers.closed_loop_chain import build_chain_closed_loop
    from flexsim.drivers.loop_map import finish_loop

    return finish_loop(build_chain_closed_loop(scenario))


def loop_analysis(scenario: Scenario, plant: str | None = None, modes: int | None = None,
                  ) -> LoopReport:
    """Linearise the scenario's sampled closed loop about its start; ``plant`` ``modal`` |
    ``exact`` overrides ``model.engine``, ``modes`` every link's ``modes``."""
    from flexsim.drivers.loop_map import analyse

    spec = scenario.spec
    if spec.controller is None:
        raise ScenarioError("controller", "flexsim loop needs a closed-loop scenario")
    if plant not in (None, "modal", "exact"):
        raise ScenarioError("--plant", f"modal or exact, got {plant!r}")
    if modes is not None and modes < 0:
        raise ScenarioError("--modes", f"must be >= 0, got {modes}")
    if plant is not None or modes is not None:
        import yaml

        from flexsim.scenario import validate

        data = yaml.safe_load(scenario.text) if scenario.text else spec.model_dump(
            exclude_none=True)
        if plant is not None:
            data.setdefault("model", {})["engine"] = plant
        if modes is not None:
            for lk in data["links"]:
                lk["modes"] = int(modes)
        scenario = validate(data, scenario.base_dir, scenario.name)
    lm = analyse(build_loop(scenario))
    s = lm.s()[0]
    freq = float(abs(s.imag)) if np.isfinite(s.real) else 0.0
    zeta = float(-s.real / abs(s)) if np.isfinite(s.real) and abs(s) > 0 else 1.0
    return LoopReport(scenario.name, plant or scenario.spec.model.engine, lm.h, lm.n_states,
                      lm.eigenvalues, lm.spectral_radius, freq, zeta, lm.verdict,
                      lm.resolution, lm.band)


def format_report(rep: LoopReport) -> str:
    rho = rep.spectral_radius
    return "\n".join([
        f"closed loop {rep.name} on the {rep.plant} plant, h = {rep.sample_time:g} s, "
        f"{rep.n_states} states",
        f"  spectral radius max|z| = {rho:.6f} = 1 {_signed(rho - 1)}  ({rep.verdict}; "
        f"|max|z| - 1| <= {rep.band:.1g} counts as marginal, resolution {rep.resolution:.1g})",
        f"  worst eigenvalue: z = {rep.eigenvalues[0]:.6g}, frequency "
        f"{rep.worst_frequency:.4g} rad/s, damping ratio {rep.worst_damping:.4g}"])


def _signed(x: float) -> str:
    return f"{'+' if x >= 0 else '-'} {abs(x):.3g}"
