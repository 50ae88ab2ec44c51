"""Mode-count convergence: one scenario run with N = 1, 2, ... elastic modes (issue #6, item 4).

The paper (Sec. II) expands the elastic motion in admissible functions; its results should
converge as their number grows.  ``convergence`` runs the scenario (torque-driven, prescribed or
closed-loop, single link) for each mode count with one common step

    dt_c = dt / ceil(dt · ω_max(N_max) / (RK4_IMAG_LIMIT / 2)),

an integer division of the scenario's dt (the input's switching times stay on the grid) that
keeps every run at least a factor 2 inside the RK4 stability limit of its highest mode, so that
only the mode count changes between rows.  The metrics are the run summary's numbers and the
validity monitors' (``flexsim.results.monitors``); a run that diverges gets NaN and its reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.scenario import MAX_MODES, Scenario, load_scenario

DEFAULT_METRICS = {
    "prescribed": ("max_abs_tip_deflection_m", "tip_deflection_at_T_m",
                   "max_abs_tip_deflection_after_T_m", "max_abs_torque_Nm",
                   "monitor_omega_max_rad_s"),
    "torque": ("theta_at_T_rad", "theta_end_rad", "max_abs_tip_deflection_m",
               "max_abs_torque_Nm", "error_estimate_modes_scaled"),
}
#: the time-step study's own column (``--dt``): the step's estimated error, as every run has it
DT_METRIC = "error_estimate_dt_scaled"


#: column headers of the convergence table (two short lines each, so that the default table
#: fits 80 columns); other metrics get ``metric_label``'s generic form
LABELS = {
    "theta_at_T_rad": "θ(T)\n[rad]", "theta_end_rad": "θ(end)\n[rad]",
    "max_abs_tip_deflection_m": "max |w_tip|\n[m]", "max_abs_torque_Nm": "max |τ|\n[N m]",
    "monitor_min_inertia_ratio": "min inertia\nratio [-]",
    "tip_deflection_at_T_m": "w_tip(T)\n[m]",
    "max_abs_tip_deflection_after_T_m": "max |w_tip|\nafter T [m]",
    "monitor_omega_max_rad_s": "ω_max\n[rad/s]",
    "error_estimate_modes_scaled": "modes err\n[scaled]",
    "error_estimate_dt_scaled": "dt err\n[scaled]",
}
_UNIT_SUFFIXES = (("_rad_s", "rad/s"), ("_rad", "rad"), ("_Nm", "N m"), ("_m", "m"),
                  ("_J", "J"), ("_s", "s"))


def metric_label(key: str) -> str:
    """The header of a metric's column: ``LABELS``, else its words (underscores as spaces, so
    the table can wrap them) and its unit in brackets (``theta1_at_T_rad`` -> ``theta1 at T
    [rad]``)."""
    if key in LABELS:
        return LABELS[key]
    for suffix, unit in _UNIT_SUFFIXES:
        if key.endswith(suffix) and len(key) > len(suffix):
            return f"{key[:-len(suffix)].replace('_', ' ')} [{unit}]"
    return key.replace("_", " ")


def parse_modes(spec: str, key: str = "--modes") -> list[int]:
    """'1:10' (inclusive), '2,4,8' or '6' -> mode counts (0 .. MAX_MODES, increasing)."""
    try:
        if ":" in spec:
            a, b = spec.split(":")
            lo, hi = int(a), int(b)
            if min(lo, hi) < 0 or max(lo, hi) > MAX_MODES:   # before the range is made
                raise ScenarioError(key, f"mode counts must lie in 0..{MAX_MODES}, got {spec!r}")
            vals = list(range(lo, hi + 1))
        else:
            items = spec.split(",")
            if len(items) > MAX_MODES + 1:
                raise ScenarioError(key, f"at most {MAX_MODES + 1} mode counts, got {len(items)}")
            vals = [int(v) for v in items]
    except ValueError:
        raise ScenarioError(key, f"expected START:STOP or a,b,c (integers), got {spec!r}") from None
    if not vals:
        raise ScenarioError(key, f"empty range {spec!r}")
    if min(vals) < 0 or max(vals) > MAX_MODES:
        raise ScenarioError(key, f"mode counts must lie in 0..{MAX_MODES}, got {spec!r}")
    if any(b <= a for a, b in zip(vals, vals[1:])):
        raise ScenarioError(key, f"mode counts must increase, got {spec!r}")
    return vals


@dataclass(frozen=True)
class Convergence:
    """Metrics (name -> values, one per mode count) of one scenario against the mode count."""

    name: str
    modes: list[int]
    dt: float
    metrics: dict[str, list[float]]
    diverged: list[str | None]
    shown: tuple[str, ...]
    dts: list[float] | None = None   # a time-step study (``--dt``): one row per step [s]

    def legend(self) -> str:
        """What each column of the table is: header = metric key (for ``--metric`` and JSON)."""
        return "; ".join(f"{metric_label(k).replace(chr(10), ' ')} = {k}" for k in self.shown)

    def as_json(self) -> dict:
        def num(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None
        return {"name": self.name, "modes": self.modes, "dt": self.dt, "dts": self.dts,
                "diverged": self.diverged,
                "metrics": {k: [num(v) for v in vals] for k, vals in self.metrics.items()}}


def _run(sc: Scenario) -> tuple[dict[str, float], str | None]:
    """Summary + monitor values of one run, exactly as ``flexsim run`` computes them."""
    from flexsim.system import build_system, run_system

    res = run_system(build_system(sc))
    return res.summary, res.diverged


def common_dt(sc: Scenario, n_max: int) -> float:
    """dt_c of the module doc for the largest mode count."""
    from flexsim.analysis.modes import in_plane_frequencies, stiffening_matrix
    from flexsim.model.beam import beam_modes
    from flexsim.model.integrals import modal_integrals
    from flexsim.model.tableau import RK4_IMAG_LIMIT

    spec = sc.spec
    link = spec.links[0]
    dt = spec.simulation.dt
    if n_max == 0:
        return dt
    if len(spec.links) > 1 or spec.model.engine != "modal":
        return _chain_common_dt(sc, n_max)
    ints = modal_integrals(beam_modes(link.shape or "pinned-free", n_max, link.length,
                                      link.mass_per_length, link.EI))
    S = stiffening_matrix(ints, spec.model.stiffening, spec.model.softening)
    inp = spec.input
    top = float(getattr(inp, "omega_s", None) or 0.0) if not isinstance(inp, list) else 0.0
    w = float(np.nanmax(np.concatenate([in_plane_frequencies(ints, [0.0, top], S, j).ravel()
                                        for j in ("locked", "free")])))
    return dt / max(1, math.ceil(dt * w / (0.5 * RK4_IMAG_LIMIT) - 1e-9))


def _chain_common_dt(sc: Scenario, n_max: int) -> float:
    """dt_c for a chain: its highest elastic frequency in the initial configuration at n_max
    modes per link and direction (``flexsim.model.chain.chain_frequencies``)."""
    from flexsim.build_chain import chain_frequencies, gravity_of, initial_state, link_data
    from flexsim.model.chain import chain_model
    from flexsim.model.tableau import RK4_IMAG_LIMIT

    spec = sc.spec
    data = sc.spec.model_dump()
    for link in data["links"]:
        link["modes"] = n_max
        if link.get("modes_out"):
            link["modes_out"] = n_max
    spec = type(spec).model_validate(data)
    ints = link_data(spec)[1]
    model = chain_model([ints], spec.base_rotation, gravity_of(spec))
    if model.n_modes == 0:
        return spec.simulation.dt
    w = float(chain_frequencies(model, initial_state(spec, model)[:, :model.n])[-1])
    dt = spec.simulation.dt
    return dt / max(1, math.ceil(dt * w / (0.5 * RK4_IMAG_LIMIT) - 1e-9))


def mode_overrides(sc: Scenario, n: int) -> list[str]:
    """``--set`` items giving every link ``n`` in-plane modes (and ``n`` out-of-plane modes
    where it has any): the row ``n`` of a convergence study."""
    items = []
    for j, link in enumerate(sc.spec.links):
        items.append(f"links.{j}.modes={n}")
        if link.modes_out:
            items.append(f"links.{j}.modes_out={n}")
    return items


def parse_dts(spec: str, key: str = "--dt") -> list[float]:
    """'0.001,0.0005' -> time steps [s] (positive, decreasing)."""
    try:
        vals = [float(v) for v in spec.split(",")]
    except ValueError:
        raise ScenarioError(key, f"expected a,b,c (steps in s), got {spec!r}") from None
    if not vals or not all(np.isfinite(v) and v > 0 for v in vals):
        raise ScenarioError(key, f"steps must be positive numbers, got {spec!r}")
    if any(b >= a for a, b in zip(vals, vals[1:])):
        raise ScenarioError(key, f"steps must decrease, got {spec!r}")
    return vals


def convergence(path: str | Path, modes: list[int] | None, overrides: list[str] | tuple = (),
                metrics: list[str] | None = None, allow_outside: bool = False,
                dts: list[float] | None = None) -> Convergence:
    """Run the scenario at ``path`` for each mode count in ``modes`` (module doc), or, with
    ``dts``, at the scenario's modes for each time step (every row also reports the run's own
    estimates, ``flexsim.results.estimates``: the time-step study's column is
    ``DT_METRIC``)."""
    base = load_scenario(path, list(overrides), allow_outside)
    results, diverged = [], []
    if dts:
        rows = [[f"simulation.dt={d!r}"] for d in dts]
        modes_list = [max(L.modes for L in base.spec.links)] * len(dts)
        dt = dts[-1]
    else:
        dt = common_dt(base, max(modes))
        every = base.spec.simulation.log_every * int(round(base.spec.simulation.dt / dt))
        rows = [[*mode_overrides(base, n), f"simulation.dt={dt!r}",
                 f"simulation.log_every={every}"] for n in modes]
        modes_list = list(modes)
    for ov in rows:
        vals, why = _run(load_scenario(path, [*overrides, *ov], allow_outside))
        results.append(vals)
        diverged.append(why)
    keys = sorted({k for r in results for k in r})
    table = {k: [r.get(k, float("nan")) for r in results] for k in keys}
    kind = "prescribed" if "tip_deflection_at_T_m" in keys else "torque"
    if metrics:
        for m in metrics:
            if m not in table and any(why is None for why in diverged):
                raise ScenarioError("--metric", f"unknown metric {m!r}; available: "
                                                f"{', '.join(keys)}")
        shown = tuple(metrics)
    else:
        shown = tuple(m for m in DEFAULT_METRICS[kind] if m in table)
        if dts:
            shown = tuple(m for m in shown if m != "error_estimate_modes_scaled") + tuple(
                m for m in (DT_METRIC,) if m in table)
    return Convergence(base.name, modes_list, dt, table, diverged, shown, list(dts) if dts
                       else None)
