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
``residual_vibration_``    |E_modal − E_exact| at the end [J], E the           |E_exact| at
``energy``                 vibration energy (``energy/vibration``)              the end
=========================  ==================================================  =============

Each deviation is reported as its maximum over the run and its final value, and divided by
its scale (floors keep the scales away from zero: 1e-3 of the arm length for deflections, 1 mJ
and 1e-3 of the peak work for energies).

The judge's own error (issue 23).  The exact engine reports the estimated error of its answer
per dataset (``flexsim.drivers.exact_run.converged_log``: ``error_estimates``); a run without
one (a closed loop on the exact plant, ``model.extrapolate: false`` with a single level) gets
the estimate of its raw answer from the same run at half the segments, |f_N − f_{N/2}| / 3.
Each deviation carries that bound as ``judge`` (same unit), and its verdict is

* **within** when (max + judge) / scale ≤ ``tolerance``: whatever the judge's error, the modal
  answer is within;
* **not within** when (max − judge) / scale > ``tolerance``;
* **undecided** otherwise: the judge's own error is too large to tell.

The run's verdict is *not within* if any quantity is, else *undecided* if any is, else *within*
(default ``tolerance`` ``DEFAULT_TOLERANCE`` = 0.05, i.e. 5 %; ``flexsim verify`` exits 0, 4
and ``EXIT_UNDECIDED`` = 5).  A modal run that diverges is not within; an exact run that
diverges is reported as a divergence (exit 3).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexsim.results.log import Log
from flexsim.results.metrics import VERIFY_METRICS
from flexsim.results.summary import vibration_energy
from flexsim.scenario import Scenario, load_scenario
from flexsim.scenario.bounds import check_tolerance

DEFAULT_TOLERANCE = 0.05
EXIT_OUT_OF_TOLERANCE = 4
EXIT_UNDECIDED = 5
WITHIN, NOT_WITHIN, UNDECIDED = "within", "not within", "undecided"


@dataclass(frozen=True)
class Deviation:
    """One compared quantity: max and final |modal − exact| (in ``unit``), its scale."""

    quantity: str
    unit: str
    max: float
    final: float
    scale: float
    judge: float = float("nan")   # the exact answer's own error bound, in ``unit``

    @property
    def relative(self) -> float:
        """max / scale (NaN when the modal run diverged)."""
        return self.max / self.scale

    @property
    def judge_relative(self) -> float:
        """judge / scale (NaN: the judge's error is not known)."""
        return self.judge / self.scale

    def verdict(self, tolerance: float) -> str:
        """``WITHIN``, ``NOT_WITHIN`` or ``UNDECIDED`` (module docstring); an unknown judge
        error decides nothing."""
        e = self.judge_relative
        if not np.isfinite(e):
            return UNDECIDED
        if self.relative + e <= tolerance:
            return WITHIN
        return NOT_WITHIN if self.relative - e > tolerance else UNDECIDED

    def as_json(self, tolerance: float | None = None) -> dict:
        out = {"quantity": self.quantity, "unit": self.unit, "max": self.max,
               "final": self.final, "scale": self.scale, "relative": self.relative,
               "judge": self.judge, "judge_relative": self.judge_relative}
        if tolerance is not None:
            out["verdict"] = self.verdict(tolerance)
        return out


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
    def verdict(self) -> str:
        """``NOT_WITHIN`` if any quantity is (or the modal run diverged), else ``UNDECIDED``
        if any is (or the exact run diverged), else ``WITHIN``."""
        if self.modal_diverged is not None:
            return NOT_WITHIN
        if self.exact_diverged is not None or not self.deviations:
            return UNDECIDED
        each = {d.verdict(self.tolerance) for d in self.deviations}
        if NOT_WITHIN in each:
            return NOT_WITHIN
        return UNDECIDED if UNDECIDED in each else WITHIN

    @property
    def within_tolerance(self) -> bool:
        return self.verdict == WITHIN

    def as_json(self) -> dict:
        def num(v):
            return float(v) if np.isfinite(v) else None
        return {"name": self.name, "tolerance": self.tolerance,
                "within_tolerance": self.within_tolerance, "verdict": self.verdict,
                "modal_diverged": self.modal_diverged, "exact_diverged": self.exact_diverged,
                "deviations": [{k: (num(v) if isinstance(v, float) else v)
                                for k, v in d.as_json(self.tolerance).items()}
                               for d in self.deviations],
                "notes": list(self.notes)}


def _dev(quantity: str, unit: str, a: np.ndarray, b: np.ndarray, scale: float,
         judge: float = float("nan")) -> Deviation:
    d = np.abs(np.asarray(a, float) - np.asarray(b, float))
    if d.ndim > 1:
        d = np.sqrt(np.sum(d**2, axis=-1)) if unit == "m" and d.shape[-1] == 3 else d[..., 0]
    return Deviation(quantity, unit, float(np.max(d)), float(d[-1]), float(scale),
                     float(judge))


def _judge(errors: dict[str, np.ndarray], key: str, column: int = 0) -> float:
    """The judge's error bound of one dataset column (NaN where it has none)."""
    v = errors.get(key)
    return float(v[column]) if v is not None and column < len(v) else float("nan")


def compare(modal: Log, exact: Log, lengths: np.ndarray,
            errors: dict[str, np.ndarray] | None = None) -> tuple[Deviation, ...]:
    """The deviations of the module docstring between two logs of one scenario (modal first);
    both on the same record times (the modal log may be shorter if it diverged).  ``errors``:
    the exact answer's error bound per dataset and column (``judge_errors``)."""
    errors = errors or {}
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
            out.append(_dev(f"{label}[{name}]", "rad", m[key][:, c], ex, scale,
                            _judge(errors, key, c)))
    out.append(_dev("tip_position", "m", m["tip_position"], e["tip_position"], total,
                    _judge(errors, "tip_position")))
    for key in ("tip_deflection", "tip_deflection_out"):
        if key not in m or key not in e:
            continue
        for j in range(e[key].shape[1]):
            a, b = m[key][:, j], e[key][:, j]
            if not (np.any(a) or np.any(b)):
                continue
            scale = max(float(np.max(np.abs(b))), 1e-3 * float(lengths[j]))
            out.append(_dev(f"{key}[link{j + 1}]", "m", a, b, scale, _judge(errors, key, j)))
    wscale = max(float(np.max(np.abs(e["energy/work"]))), 1e-3)
    out.append(_dev("work", "J", m["energy/work"], e["energy/work"], wscale,
                    _judge(errors, "energy/work")))
    Em, Ee = vibration_energy(modal)[:R], vibration_energy(exact)[:R]
    judge_e = _judge(errors, "energy/vibration@end")
    escale = max(abs(float(Ee[-1])), 1e-3 * wscale, 1e-3)
    out.append(Deviation("residual_vibration_energy", "J", float(abs(Em[-1] - Ee[-1])),
                         float(abs(Em[-1] - Ee[-1])), escale, judge_e))
    return tuple(out)


def judge_errors(exact_sc: Scenario, exact: Log) -> tuple[dict[str, np.ndarray], str | None]:
    """The exact answer's error bound per dataset and column: its own estimate
    (``error_estimates``, ``flexsim.drivers.exact_run.converged_log``), else that of its raw
    answer from the same scenario at half the segments, |f_N − f_{N/2}| / 3; and a note
    saying which (None: its own)."""
    import json

    from flexsim.drivers.exact_run import estimated_errors
    from flexsim.scenario import with_overrides
    from flexsim.system import build_system, run_system

    own = exact.attrs.get("error_estimates")
    if own:
        return {k: np.asarray(v, float) for k, v in json.loads(own).items()}, None
    segs = np.atleast_1d(exact.attrs.get("segments", [0]))
    half = max(1, int(np.max(segs)) // 2)
    if half < 2:
        return {}, "the exact run has too few segments for an estimate of its error"
    coarse = run_system(build_system(with_overrides(exact_sc, [
        f"model.segments={half}", *(f"links.{j}.segments={max(1, int(n) // 2)}"
                                    for j, n in enumerate(segs))])))
    if coarse.diverged is not None:
        return {}, f"the exact run at {half} segments diverged: no estimate of its error"
    R = min(len(coarse.log["time"]), len(exact["time"]))
    cut = [Log({k: v[:R] if np.ndim(v) and len(v) >= R else v for k, v in lg.data.items()},
               lg.units, lg.attrs) for lg in (coarse.log, exact)]
    return estimated_errors(cut), (f"the judge's error: its raw answer at {int(np.max(segs))} "
                                   f"segments against {half} (|f_N − f_N/2| / 3)")


def verify(path: str | Path, overrides: list[str] | tuple[str, ...] = (),
           tolerance: float = DEFAULT_TOLERANCE, allow_outside: bool = False) -> Verification:
    """Run the scenario file ``path`` (with ``--set`` style ``overrides``) on both engines and
    compare (module docstring)."""
    tolerance = check_tolerance(tolerance, "--tolerance")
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
    notes = []
    devs: tuple[Deviation, ...] = ()
    if ex.diverged is None:
        errors, how = judge_errors(exact_sc, ex.log)
        devs = compare(modal.log, ex.log, lengths, errors)
        if how:
            notes.append(how)
    else:
        notes.append(f"exact engine diverged: {ex.diverged}: no verdict")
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
            "verify_judge_max_scaled_error": max(x.judge_relative for x in d),
            "verify_undecided": float(v.verdict == UNDECIDED),
            "verify_theta_max_dev_rad": max(x.max for x in d if x.quantity.startswith("theta")),
            "verify_tip_deflection_scaled": max(pick) if pick else nan,
            "verify_work_scaled": next(x.relative for x in d if x.quantity == "work"),
            "verify_within_tolerance": float(v.within_tolerance)}


def verify_outputs(folder: str | Path, name: str, plots: bool = True) -> list[Path]:
    """Every file ``write_verify`` may write into ``folder``: both logs and (``plots``) the
    overlay ``<safe name>_verify.png``."""
    from flexsim.results.outputs import safe_name

    folder = Path(folder)
    return [folder / "modal.h5", folder / "exact.h5"] + (
        [folder / f"{safe_name(name)}_verify.png"] if plots else [])


def write_verify(v: Verification, folder: Path, plots: bool = True,
                 inputs: Sequence[str | Path] = ()) -> tuple[list[Path], list[Path]]:
    """Write a verification's two logs, ``folder/modal.h5`` and ``folder/exact.h5``, and (with
    ``plots``, unless the exact run diverged) the overlay plot ``folder/<name>_verify.png``;
    return (log paths, plot paths).  Every target is checked before anything is written
    (``flexsim.results.outputs.check_outputs``: none of ``inputs``, regular writable files)
    and the files are written as one set (``output_set``)."""
    from flexsim.results.log import write_log
    from flexsim.results.outputs import check_outputs, output_set

    targets = check_outputs(verify_outputs(folder, v.name, plots), inputs)
    paths = targets[:2]
    with output_set():
        write_log(v.modal, paths[0])
        write_log(v.exact, paths[1])
        if not plots or v.exact_diverged:
            return paths, []
        from flexsim.plots.verify import plot_verify

        verdict = {WITHIN: "within", NOT_WITHIN: "NOT within", UNDECIDED: "undecided at"}
        title = (f"{v.name}: modal (dashed) vs exact (solid), {verdict[v.verdict]} "
                 f"{100 * v.tolerance:g} %")
        return paths, plot_verify(v.modal, v.exact, title,
                                  targets[2].with_name(targets[2].name[:-len("_verify.png")]))
