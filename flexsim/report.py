"""Text reports of results: the tables and lines the CLI prints (``flexsim.cli``).

Each function takes a result object of the library (a run's summary, ``flexsim.table1``'s
table, a Campbell diagram, a convergence study, a verification, a linear model, a sweep's
report) and returns ``rich`` renderables or plain lines; nothing here computes physics, and
nothing here writes files.  ``SUMMARY_LABELS`` names the summary keys of ``flexsim run`` with
their units (the per-joint keys carry the unit in their name: ``_rad``, ``_Nm``, ...).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rich.table import Table

SUMMARY_LABELS = {
    "theta_final_rad": ("target θ_f", "rad"),
    "maneuver_time_s": ("maneuver time T", "s"),
    "theta_at_T_rad": ("θ(T), flexible", "rad"),
    "rigid_theta_at_T_rad": ("θ(T), rigid link", "rad"),
    "theta_end_rad": ("θ at end of run", "rad"),
    "max_abs_tip_deflection_m": ("max |tip deflection|", "m"),
    "max_abs_torque_Nm": ("peak |torque|", "N m"),
    "work_at_T_J": ("work W(T) (Eq. 57)", "J"),
    "work_end_J": ("work at end of run", "J"),
    "residual_vibration_energy_J": ("vibration energy at end of run", "J"),
    "max_abs_tracking_error_rad": ("max |θ_a − θ| (tracking error)", "rad"),
    "rms_tracking_error_rad": ("RMS tracking error", "rad"),
    "tracking_error_at_T_rad": ("tracking error at end of reference", "rad"),
    "max_abs_rate_error_rad_s": ("max |θ̇_a − θ̇|", "rad/s"),
    "rms_rate_error_rad_s": ("RMS rate error", "rad/s"),
    "max_abs_rigid_torque_Nm": ("peak |I₁ θ̈_a| (rigid arm)", "N m"),
    "reference_end_rad": ("reference at end of run", "rad"),
    "max_abs_encoder_error_rad": ("max |θ_a − Σq| (encoder error)", "rad"),
    "max_abs_tip_angle_error_rad": ("max tip-angle error (actual tip vs reference)", "rad"),
    "max_abs_tip_position_error_m": ("max |tip − rigid tip at reference|", "m"),
    "residual_tip_vibration_m": ("residual tip vibration (peak)", "m"),
    "residual_tip_vibration_rms_m": ("residual tip vibration (RMS)", "m"),
    "residual_window_s": ("residual window from", "s"),
    "residual_tip_position_error_m": ("residual tip position error (peak)", "m"),
    "control_effort_N2m2s": ("control effort ∫ΣT² dt", "N² m² s"),
    "control_energy_J": ("control energy ∫Σ|T q̇| dt", "J"),
}

def full_width(item: Any, console: Any) -> int | None:
    """Make a table drop nothing: every column folds its cells instead of cutting them with
    "…"; returns the width to print it at off a terminal (its natural width, so that the
    numbers stay on one line in a pipe or a file), None on a terminal or for other items."""
    if not isinstance(item, Table):
        return None
    for col in item.columns:
        col.overflow = "fold"
        col.no_wrap = False
    if console.is_terminal:
        return None
    from rich.measure import Measurement

    return max(console.width, Measurement.get(console, console.options.update(width=10_000),
                                              item).maximum)


_UNIT_SUFFIXES = (("_rad_s", "rad/s"), ("_rad", "rad"), ("_Nm", "N m"), ("_m", "m"),
                  ("_J", "J"), ("_s", "s"))


def run_summary(name: str, s: dict[str, float], path: Path, plots: list[Path],
                frame: str | None = None) -> list[Any]:
    """``flexsim run``'s table of the summary ``s`` and the line naming the log and plots;
    ``frame``: the log's ``tip_deflection_frame`` (``flexsim.results.labels``), a row of its
    own."""
    from flexsim.results.labels import frame_words

    table = Table(title=f"flexsim run: {name}")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for key, (label, unit) in SUMMARY_LABELS.items():
        if key in s:
            table.add_row(label, f"{s[key]:.6g}", unit)
    for key, value in s.items():  # per-joint / per-link entries: the unit is in the name
        if key not in SUMMARY_LABELS and isinstance(value, (int, float)):
            stem, unit = key, ""
            for suffix, u in _UNIT_SUFFIXES:
                if key.endswith(suffix):
                    stem, unit = key[: -len(suffix)], u
                    break
            table.add_row(stem.replace("_", " "), f"{value:.6g}", unit)
    if frame:
        table.add_row("tip deflection measured from", frame_words(frame), "")
    return [table, f"log: {path}" + (f"  plots: {path.with_suffix('')}_*.png" if plots else "")]


def table1_report(tab: Any, modes: int, shape: str, mass: float, EI: float,
                  length: float) -> list[Any]:
    """``flexsim table1``: h_ij, m_ii, k_ii (``flexsim.table1.table1``), and for the paper's
    link the line comparing k_ii with the values the paper prints."""
    from flexsim.table1 import PAPER

    t = Table(title=f"Table 1: h_ij, m_ii, k_ii ({shape}, m = {mass:g} kg/m, "
                    f"EI = {EI:g} N m², L = {length:g} m)")
    t.add_column("")
    for j in range(modes):
        t.add_column(f"h, j = {j + 1}", justify="right")
    t.add_column("m_ii", justify="right")
    t.add_column("k_ii [1/s²]", justify="right")
    for i in range(modes):
        t.add_row(f"i = {i + 1}", *[f"{v:.3f}" for v in tab.h[i]], f"{tab.m[i]:.3f}",
                  f"{tab.k[i]:.2f}")
    lines: list[Any] = [t]
    if (shape, mass, EI, length) == ("pinned-free", 4.015, 756.65, 3.657):
        printed = ", ".join(f"{v:.2f}" for v in PAPER["k"][:modes])
        lines.append(f"paper prints k_ii = {printed}: ours are ~0.05 % higher, as the given "
                     "EI, m, L imply (see README).")
    return lines


def sweep_report(name: str, rep: Any) -> tuple[dict[str, Any], list[str]]:
    """``flexsim sweep``: the JSON report of a ``SweepReport`` and its two printed lines."""
    info = {"out": str(rep.out_dir), "cases": rep.n_cases, "run": rep.n_run,
            "batches": rep.n_batches, "diverged": rep.diverged,
            "small_motion_violated": rep.small_motion_violated,
            "plan_s": round(rep.seconds_plan, 3), "run_s": round(rep.seconds_run, 3),
            "case_steps": rep.case_steps,
            "case_steps_per_s": rep.case_steps / rep.seconds_run if rep.seconds_run else 0,
            "plots": [str(p) for p in rep.plots]}
    lines = [f"sweep {name}: {rep.n_run} of {rep.n_cases} cases run in {rep.n_batches} batches "
             f"({rep.seconds_run:.2f} s, {info['case_steps_per_s']:.3g} case-steps/s); "
             f"diverged: {rep.diverged}; small-motion violated: {rep.small_motion_violated}",
             f"table: {rep.out_dir}/summary.h5, summary.csv"
             + (f"  plots: {len(rep.plots)} PNG" if rep.plots else "")]
    return info, lines


def modes_report(c: Any, name: str, n_links: int, plots: list[Path]) -> list[Any]:
    """``flexsim modes``: the frequencies of a ``flexsim.analysis.modes.Campbell`` against
    speed, the non-dimensional scale and the Campbell's notes."""
    t = Table(title=f"flexsim modes: {name} ({c.model}, joint {c.joint}) [rad/s]")
    t.add_column("Ω [rad/s]", justify="right")
    t.add_column("μ", justify="right")
    n_in, n_out = c.in_plane.shape[1], c.out_of_plane.shape[1]
    for j in range(n_in):
        t.add_column(f"in {j + 1}", justify="right")
    for j in range(n_out):
        t.add_column(f"out {j + 1}", justify="right")
    for i, W in enumerate(c.speed):
        cells = [f"{v:.5g}" if v == v else "unstable"
                 for v in (*c.in_plane[i], *c.out_of_plane[i])]
        t.add_row(f"{W:.4g}", f"{W * c.scale:.4g}", *cells)
    link1 = " of link 1" if n_links > 1 else ""
    return [t, f"λ = ω·{c.scale:.5g} s, μ = Ω·{c.scale:.5g} s (√(mL⁴/EI){link1})"
               + (f"; plots: {', '.join(str(p) for p in plots)}" if plots else ""),
            *(f"note: {note}" for note in c.notes)]


def converge_report(rep: Any) -> list[Any]:
    """``flexsim converge``: one row per mode count, one column per metric."""
    from flexsim.analysis.converge import metric_label

    if rep.dts:
        t = Table(title=f"flexsim converge: {rep.name} (time step; {rep.modes[0]} modes)")
        t.add_column("dt [s]", justify="right")
    else:
        t = Table(title=f"flexsim converge: {rep.name} (dt = {rep.dt:.4g} s for every row)")
        t.add_column("modes", justify="right")
    for k in rep.shown:
        t.add_column(metric_label(k), justify="right")
    if any(rep.diverged):
        t.add_column("note")
    for i, n in enumerate(rep.modes):
        cells = [f"{rep.metrics[k][i]:.6g}" if k in rep.metrics else "-" for k in rep.shown]
        note = [f"diverged: {rep.diverged[i]}" if rep.diverged[i] else ""]
        t.add_row(f"{rep.dts[i]:g}" if rep.dts else str(n), *cells,
                  *(note if any(rep.diverged) else []))
    return [t, f"columns: {rep.legend()}"]


def verify_report(v: Any, tolerance: float, paths: list[Path], plots: list[Path]) -> list[Any]:
    """``flexsim verify``: the deviations of the modal engine from the exact engine; when the
    exact run (the judge) diverged, no table and no verdict, but why (the command exits 3)."""
    logs = f"logs: {', '.join(str(p) for p in paths)}"
    if getattr(v, "exact_diverged", None) is not None:
        return [f"flexsim verify: {v.name}: no comparison: the exact engine (the judge) "
                f"diverged: {v.exact_diverged}; the modal engine "
                + ("diverged too" if v.modal_diverged is not None else "ran to the end")
                + ". Try a smaller simulation.dt or more model.segments for the exact "
                  f"engine; {logs}", *(f"note: {n}" for n in v.notes)]
    t = Table(title=f"flexsim verify: {v.name} (modal engine against the exact engine)")
    for col in ("quantity", "max |Δ|", "final |Δ|", "unit", "scale", "max/scale",
                "judge/scale", "verdict"):
        t.add_column(col, justify="left" if col in ("quantity", "verdict") else "right")
    for d in v.deviations:
        t.add_row(d.quantity, f"{d.max:.4g}", f"{d.final:.4g}", d.unit, f"{d.scale:.4g}",
                  f"{d.relative:.3g}", f"{d.judge_relative:.2g}", d.verdict(tolerance))
    verdict = {"within": "within", "not within": "NOT within",
               "undecided": "undecided (the exact run's own error is too large to tell) at"
               }[v.verdict]
    return [t, *(f"note: {n}" for n in v.notes),
            f"modal engine {verdict} tolerance {tolerance:g}; logs: "
            f"{', '.join(str(p) for p in paths)}"
            + (f"; plot: {', '.join(str(p) for p in plots)}" if plots else "")]


def linearize_report(lm: Any, name: str, speed: float, files: list[Path]
                     ) -> tuple[dict[str, Any], list[str]]:
    """``flexsim linearize``: the JSON report of a linear model and its printed lines."""
    import numpy as np

    poles = lm.poles()
    info = {"files": [str(f) for f in files], "states": list(lm.states),
            "inputs": list(lm.inputs), "outputs": list(lm.outputs),
            "equilibrium": lm.is_equilibrium, "poles_real": poles.real.tolist(),
            "poles_imag": poles.imag.tolist()}
    w = np.sort(poles.imag[poles.imag > 1e-9])
    n_in = len(lm.inputs)
    lines = [f"flexsim linearize: {name} about Ω = {speed:g} rad/s: {len(lm.states)} states, "
             f"{n_in} input{'s' if n_in != 1 else ''} ({', '.join(lm.inputs)}), "
             f"{len(lm.outputs)} outputs ({', '.join(lm.outputs)})",
             "elastic frequencies [rad/s]: " + ", ".join(f"{v:.6g}" for v in w),
             f"written: {', '.join(str(f) for f in files)}"]
    return info, lines
