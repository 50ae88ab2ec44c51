"""``flexsim verify``: one scenario on the modal engine and on the exact engine, compared.

The modal engine runs with the scenario's model options (flexsim's defaults: exact
kinematics, the full kinetic energy, orientation constraints, ``flexsim.model.chain_nl``; or
the paper's reduced model: quadratic kinetic energy, no orientation constraints at the joints);
the exact engine (``flexsim.model.exact``) treats every link as a geometrically exact
Euler-Bernoulli beam, with the frames of the modal run's functions.  Both write the same log
with the same definitions, so the comparison is dataset by dataset on the common record times:

=========================  ==================================================  =============
quantity                   deviation                                           scale
=========================  ==================================================  =============
``theta`` (per coordinate) |θ_modal − θ_exact| [rad]                           max(peak
                                                                               |θ − θ(0)|,
                                                                               0.1 rad)
``q`` (encoders)           |q_modal − q_exact| [rad]                           as theta
``tip_position``           |r_modal − r_exact| [m]                             arm length
``tip_deflection`` (link)  |w_modal − w_exact| [m]                             max |w_exact|
``tip_deflection_out``     the same, out of plane (when either is nonzero)     max |w_exact|
``work``                   |W_modal − W_exact| [J]                             max |W_exact|
``residual_vibration_``    |E_modal − E_exact| at the end [J], E the           max |W_exact|
``energy``                 vibration energy (``energy/vibration``)
=========================  ==================================================  =============

Each deviation is reported as its maximum over the run and its final value, and divided by
its scale (floors keep the scales away from zero: 1e-3 of the arm length for deflections, 1 mJ
for energies).  The modal result is *within tolerance* when every scaled maximum is at most
``tolerance`` (default ``DEFAULT_TOLERANCE`` = 0.05, i.e. 5 %); ``flexsim verify`` then exits
0, else 4.  A modal run that diverges is not within tolerance; an exact run that diverges is
reported as a divergence (exit 3).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.results.log import Log
from flexsim.results.metrics import VERIFY_METRICS
from flexsim.scenario import Scenario, load_scenario

DEFAULT_TOLERANCE = 0.05
EXIT_OUT_OF_TOLERANCE = 4


@dataclass(frozen=True)
class Deviation:
    """One compared quantity: max and final |modal − exact| (in ``unit``), its scale."""

    quantity: str
    unit: str
    max: float
    final: float
    scale: float

    @property
    def relative(self) -> float:
        """max / scale (NaN when the modal run diverged)."""
        return self.max / self.scale

    def as_json(self) -> dict:
        return {"quantity": self.quantity, "unit": self.unit, "max": self.max,
                "final": self.final, "scale": self.scale, "relative": self.relative}


@dataclass(frozen=True)
class Verification:
    """The result of ``verify``: the deviations, the verdict and both logs."""

    name: str
    tolerance: float
    deviations: tuple[Deviation, ...]
    modal: Log
    exact: Log
    modal_diverged: str | None
    exact_diverged: str | None
    notes: tuple[str, ...] = field(default=())

    @property
    def within_tolerance(self) -> bool:
        if self.modal_diverged is not None or self.exact_diverged is not None:
            return False
        return all(d.relative <= self.tolerance for d in self.deviations)

    def as_json(self) -> dict:
        def num(v):
            return float(v) if np.isfinite(v) else None
        return {"name": self.name, "tolerance": self.tolerance,
                "within_tolerance": self.within_tolerance,
                "modal_diverged": self.modal_diverged, "exact_diverged": self.exact_diverged,
                "deviations": [{k: (num(v) if isinstance(v, float) else v)
                                for k, v in d.as_json().items()} for d in self.deviations],
                "notes": list(self.notes)}


def _dev(quantity: str, unit: str, a: np.ndarray, b: np.ndarray, scale: float) -> Deviation:
    d = np.abs(np.asarray(a, float) - np.asarray(b, float))
    if d.ndim > 1:
        d = np.sqrt(np.sum(d**2, axis=-1)) if unit == "m" and d.shape[-1] == 3 else d[..., 0]
    return Deviation(quantity, unit, float(np.max(d)), float(d[-1]), float(scale))


def _elastic(log: Log) -> np.ndarray:
    """The vibration energy along the run (``flexsim.model.energy``; at its end
    ``flexsim.drivers.simulate.residual_vibration_energy``): defined alike in both engines."""
    return np.asarray(log["energy/vibration"])


def compare(modal: Log, exact: Log, lengths: np.ndarray) -> tuple[Deviation, ...]:
    """The deviations of the module docstring between two logs of one scenario (modal first);
    both on the same record times (the modal log may be shorter if it diverged)."""
    R = min(len(modal["time"]), len(exact["time"]))
    if not np.allclose(modal["time"][:R], exact["time"][:R], rtol=0, atol=1e-9):
        raise ValueError("the two logs are not on the same record times")
    m = {k: v[:R] for k, v in modal.data.items() if np.ndim(v) and len(v) >= R}
    e = {k: v[:R] for k, v in exact.data.items() if np.ndim(v) and len(v) >= R}
    names = str(exact.attrs.get("coordinates", "")).split(",")
    if len(names) != e["theta"].shape[1]:
        names = ["theta"] if e["theta"].shape[1] == 1 else [f"c{i}" for i in
                                                            range(e["theta"].shape[1])]
    out = []
    total = float(np.sum(lengths))
    for key, label in (("theta", "theta"), ("q", "q")):
        for c, name in enumerate(names):
            ex = e[key][:, c]
            scale = max(float(np.max(np.abs(ex - ex[0]))), 0.1)
            out.append(_dev(f"{label}[{name}]", "rad", m[key][:, c], ex, scale))
    out.append(_dev("tip_position", "m", m["tip_position"], e["tip_position"], total))
    for key in ("tip_deflection", "tip_deflection_out"):
        if key not in m or key not in e:
            continue
        for j in range(e[key].shape[1]):
            a, b = m[key][:, j], e[key][:, j]
            if not (np.any(a) or np.any(b)):
                continue
            scale = max(float(np.max(np.abs(b))), 1e-3 * float(lengths[j]))
            out.append(_dev(f"{key}[link{j + 1}]", "m", a, b, scale))
    wscale = max(float(np.max(np.abs(e["energy/work"]))), 1e-3)
    out.append(_dev("work", "J", m["energy/work"], e["energy/work"], wscale))
    Em, Ee = _elastic(modal)[:R], _elastic(exact)[:R]
    out.append(Deviation("residual_vibration_energy", "J", float(abs(Em[-1] - Ee[-1])),
                         float(abs(Em[-1] - Ee[-1])), wscale))
    return tuple(out)


def verify(path: str | Path, overrides: list[str] | tuple[str, ...] = (),
           tolerance: float = DEFAULT_TOLERANCE, allow_outside: bool = False) -> Verification:
    """Run the scenario file ``path`` (with ``--set`` style ``overrides``) on both engines and
    compare (module docstring)."""
    if not np.isfinite(tolerance) or tolerance <= 0:
        raise ScenarioError("--tolerance", f"must be a positive number, got {tolerance!r}")
    modal_sc = load_scenario(path, [*overrides, "model.engine=modal"], allow_outside)
    exact_sc = load_scenario(path, [*overrides, "model.engine=exact"], allow_outside)
    return verify_scenarios(modal_sc, exact_sc, tolerance)


def verify_scenarios(modal_sc: Scenario, exact_sc: Scenario,
                     tolerance: float = DEFAULT_TOLERANCE) -> Verification:
    """``verify`` on two validated scenarios that differ in ``model.engine`` only."""
    from flexsim.progress import phase
    from flexsim.system import build_system, run_system

    base = modal_sc
    exact_built = build_system(exact_sc)          # refuses what the exact engine cannot run
    with phase(0.0, 0.25):                         # the modal run is the faster one
        modal = run_system(build_system(modal_sc))
    with phase(0.25, 1.0):
        ex = run_system(exact_built)
    lengths = np.array([L.length for L in base.spec.links])
    devs = compare(modal.log, ex.log, lengths) if ex.diverged is None else ()
    notes = []
    if modal.diverged is not None:
        notes.append(f"modal engine diverged: {modal.diverged}")
    return Verification(base.name, float(tolerance), devs, modal.log, ex.log, modal.diverged,
                        ex.diverged, tuple(notes))


#: the sweep's verification columns (``flexsim sweep --verify``), unit "1" = scaled deviation
VERIFY_COLUMNS = VERIFY_METRICS


def verify_columns(v: Verification) -> dict[str, float]:
    """One sweep row of a verification: the largest scaled deviation, the frame-angle and tip
    deviations, the work's, and 1/0 for within tolerance (NaN where the exact run diverged)."""
    nan = float("nan")
    if v.exact_diverged is not None:
        return dict.fromkeys(VERIFY_COLUMNS, nan)
    if v.modal_diverged is not None:
        return {**dict.fromkeys(VERIFY_COLUMNS, nan), "verify_within_tolerance": 0.0}
    d = v.deviations
    pick = [x.relative for x in d if x.quantity.startswith("tip_deflection")]
    return {"verify_max_scaled_deviation": max(x.relative for x in d),
            "verify_theta_max_dev_rad": max(x.max for x in d if x.quantity.startswith("theta")),
            "verify_tip_deflection_scaled": max(pick) if pick else nan,
            "verify_work_scaled": next(x.relative for x in d if x.quantity == "work"),
            "verify_within_tolerance": float(v.within_tolerance)}


def write_verify(v: Verification, folder: Path, plots: bool = True
                 ) -> tuple[list[Path], list[Path]]:
    """Write a verification's two logs, ``folder/modal.h5`` and ``folder/exact.h5``, and (with
    ``plots``, unless the exact run diverged) the overlay plot ``folder/<name>_verify.png``;
    return (log paths, plot paths).  Both targets are checked before anything is written
    (``flexsim.results.outputs.check_output``)."""
    from flexsim.results.log import write_log
    from flexsim.results.outputs import OUTPUT_SUFFIXES, check_output, safe_name

    paths = [Path(folder) / "modal.h5", Path(folder) / "exact.h5"]
    for p in paths:
        check_output(p, (), OUTPUT_SUFFIXES)
    write_log(v.modal, paths[0])
    write_log(v.exact, paths[1])
    if not plots or v.exact_diverged:
        return paths, []
    from flexsim.plots.verify import plot_verify

    return paths, plot_verify(v, Path(folder) / safe_name(v.name))
