r"""``flexsim loop SCENARIO``: the linear analysis of a sampled closed loop about its start
(``flexsim.drivers.loop_map``: the sample-to-sample map of the driver, linearised).

Reported, about the start (the reference held there): the spectral radius ρ = max |λ|, the
worst eigenvalue's frequency ω = |ln λ|/h and damping ratio ζ = −Re ln λ/|ln λ|, with the
resolution of ρ and the marginal band |ρ − 1| ≤ max(1e-6, 10 × resolution); which modes near
the circle the feedback does not move (the plant's own, ``LoopModes.unreached``) and the
spectral radius of those it does.  Along the run (``span`` seconds, default ``SPAN``): the
loop linearised along its own noise-free closed-loop trajectory, the growth of the worst small
error over the span (``flexsim.drivers.loop_map.along_run``).  The verdict is the start's,
unless the loop is unstable along the run: then "unstable (along the run)" — a linearisation
about rest cannot see a divergence that grows with amplitude (the paper's deadbeat laws on
the exact plant), the loop linearised on its own trajectory does.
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
    start_verdict: str = ""     # about the start alone
    reached_radius: float = 0.0  # max |z| of the modes the feedback moves
    n_unreached: int = 0        # modes near the circle it does not move (the plant's own)
    unreached_frequencies: tuple = ()  # [rad/s], ascending
    unreached_deviation: float = 0.0   # max ||z| − 1| of those
    run: object = None          # flexsim.drivers.loop_map.RunGrowth, or None (span 0)

    def as_dict(self) -> dict:
        out = {"name": self.name, "plant": self.plant, "sample_time_s": self.sample_time,
               "n_states": self.n_states, "spectral_radius": self.spectral_radius,
               "worst_frequency_rad_s": self.worst_frequency,
               "worst_damping_ratio": self.worst_damping, "verdict": self.verdict,
               "resolution": self.resolution, "marginal_band": self.band,
               "start_verdict": self.start_verdict,
               "reached_spectral_radius": self.reached_radius,
               "unreached_modes": self.n_unreached,
               "unreached_frequencies_rad_s": list(self.unreached_frequencies),
               "unreached_max_abs_z_minus_1": self.unreached_deviation}
        r = self.run
        if r is not None:
            out.update({"run_span_s": r.n_samples * r.h, "run_samples": r.n_samples,
                        "run_growth": r.growth, "run_growth_per_sample": r.rate,
                        "run_resolution": r.resolution, "run_verdict": r.verdict})
        return out


def build_loop(scenario: Scenario) -> Any:
    """The scenario's closed loop as every entry point builds it
    (``flexsim.drivers.closed_loop_chain.build_chain_closed_loop``, then
    ``flexsim.drivers.loop_map.finish_loop``)."""
    from flexsim.drivers.closed_loop_chain import build_chain_closed_loop
    from flexsim.drivers.loop_map import finish_loop

    return finish_loop(build_chain_closed_loop(scenario))


SPAN = 0.05   # [s] the run's start-up the loop is linearised along (``loop_analysis``)


def loop_analysis(scenario: Scenario, plant: str | None = None, modes: int | None = None,
                  span: float = SPAN) -> LoopReport:
    """Linearise the scenario's sampled closed loop about its start and along the first
    ``span`` seconds of its run (0: the start only); ``plant`` ``modal`` | ``exact``
    overrides ``model.engine``, ``modes`` every link's ``modes``."""
    from flexsim.drivers.loop_map import along_run, analyse

    spec = scenario.spec
    if spec.controller is None:
        raise ScenarioError("controller", "flexsim loop needs a closed-loop scenario")
    if plant not in (None, "modal", "exact"):
        raise ScenarioError("--plant", f"modal or exact, got {plant!r}")
    if modes is not None and modes < 0:
        raise ScenarioError("--modes", f"must be >= 0, got {modes}")
    if not (np.isfinite(span) and 0.0 <= span <= 1.0):
        raise ScenarioError("--along", f"seconds in [0, 1], got {span}")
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
    cl = build_loop(scenario)
    lm = analyse(cl)
    s = lm.s()[0]
    freq = float(abs(s.imag)) if np.isfinite(s.real) else 0.0
    zeta = float(-s.real / abs(s)) if np.isfinite(s.real) and abs(s) > 0 else 1.0
    un = lm.unreached
    lam_u = lm.eigenvalues[un]
    w_u = np.sort(np.abs(lm.s()[un & (lm.eigenvalues.imag >= 0)]))
    run = along_run(cl, span) if span > 0 else None
    verdict = lm.verdict
    if run is not None and run.verdict == "unstable":
        verdict = "unstable"
    return LoopReport(scenario.name, plant or scenario.spec.model.engine, lm.h, lm.n_states,
                      lm.eigenvalues, lm.spectral_radius, freq, zeta, verdict,
                      lm.resolution, lm.band, lm.verdict, lm.reached_radius, lm.n_unreached,
                      tuple(float(w) for w in w_u),
                      float(np.max(np.abs(np.abs(lam_u) - 1.0))) if lam_u.size else 0.0, run)


def format_report(rep: LoopReport) -> str:
    rho = rep.spectral_radius
    lines = [
        f"closed loop {rep.name} on the {rep.plant} plant, h = {rep.sample_time:g} s, "
        f"{rep.n_states} states",
        f"  about the start: spectral radius max|z| = {rho:.6f} = 1 {_signed(rho - 1)}  "
        f"({rep.start_verdict}; |max|z| - 1| <= {rep.band:.1g} counts as marginal, "
        f"resolution {rep.resolution:.1g})",
        f"  worst eigenvalue: z = {rep.eigenvalues[0]:.6g}, frequency "
        f"{rep.worst_frequency:.4g} rad/s, damping ratio {rep.worst_damping:.4g}"]
    if rep.n_unreached:
        w = rep.unreached_frequencies
        shown = ", ".join(f"{x:.4g}" for x in w[:6]) + (", ..." if len(w) > 6 else "")
        lines.append(
            f"  {rep.n_unreached} mode(s) the loop does not reach (the feedback leaves their "
            f"eigenvalues where the plant has them, to resolution): {shown} rad/s, "
            f"||z| - 1| <= {rep.unreached_deviation:.2g}; the modes it reaches: max|z| = 1 "
            f"{_signed(rep.reached_radius - 1)}")
    r = rep.run
    if r is not None:
        lines.append(
            f"  along the run (its first {r.n_samples * r.h:g} s, {r.n_samples} samples, "
            f"linearised on its own trajectory): the worst small error grows x{r.growth:.4g}, "
            f"{r.rate:.6f} per sample ({r.verdict}; resolution {r.resolution:.1g})")
    lines.append(f"  verdict: {_verdict_line(rep)}")
    return "\n".join(lines)


def _verdict_line(rep: LoopReport) -> str:
    if rep.verdict == "unstable" and rep.start_verdict != "unstable":
        return (f"unstable along the run ({rep.start_verdict} about the start: the divergence "
                f"grows with amplitude)")
    if rep.verdict == "stable" and rep.n_unreached:
        return (f"stable: every mode the loop reaches is damped; {rep.n_unreached} undamped "
                f"mode(s) of the plant the loop does not reach stay at |z| = 1 to "
                f"{rep.unreached_deviation:.1g}")
    return rep.verdict


def _signed(x: float) -> str:
    return f"{'+' if x >= 0 else '-'} {abs(x):.3g}"
