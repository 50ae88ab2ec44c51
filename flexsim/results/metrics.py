"""The sweep's metric columns and their units: one table for ``flexsim sweep``, its plots and
its readers (the run summaries use the same names where they overlap)."""

from __future__ import annotations

import re
from typing import Any

METRICS: dict[str, str] = {
    "theta_final_rad": "rad", "maneuver_time_s": "s", "theta_at_T_rad": "rad",
    "theta_error_at_T_rad": "rad", "theta_end_rad": "rad", "theta_error_end_rad": "rad",
    "max_abs_tip_deflection_m": "m", "tip_deflection_ratio": "1", "max_abs_torque_Nm": "N m",
    "max_abs_tracking_error_rad": "rad", "rms_tracking_error_rad": "rad", "work_at_T_J": "J",
    "work_end_J": "J", "residual_vibration_energy_J": "J", "diverged": "bool",
    "diverged_at_s": "s", "small_motion_violated": "bool",
}
FLAGS = ("diverged", "small_motion_violated")
#: metric names that were renamed (old -> current), so that summaries and sweep files written
#: before keep working: ``--resume`` reads their columns, ``sweep.metrics`` accepts them
RENAMED_METRICS: dict[str, str] = {"max_tracking_error_rad": "max_abs_tracking_error_rad"}
#: metrics that were replaced by one with another definition: refused with the replacement's
#: name (an old summary's column keeps its old numbers and name, it is not relabelled)
REPLACED_METRICS: dict[str, str] = {
    "residual_elastic_energy_J": "residual_vibration_energy_J (strain + kinetic energy "
                                 "relative to the best-fit rigid arm, >= 0)"}
#: the paper model's fitted geometric error, GEOMETRIC_DEVIATION_COEFF · (max |tip| / L)²
#: (flexsim.results.monitors), and the level at which a run warns and a sweep flags
GEOMETRIC_DEVIATION_COEFF = 40.0
GEOMETRIC_DEVIATION_LIMIT = 0.05
#: max |tip deflection| / L beyond which a paper-model run warns "small motion" and a sweep
#: flags ``small_motion_violated``: where the fit reaches its limit (0.0354), one rule and one
#: threshold for flexsim.results.monitors, the sweep and its plots
SMALL_MOTION_LIMIT = (GEOMETRIC_DEVIATION_LIMIT / GEOMETRIC_DEVIATION_COEFF) ** 0.5
#: ``flexsim sweep --verify`` (flexsim.analysis.verify.VERIFY_COLUMNS; here to keep this module
#: a leaf)
VERIFY_METRICS: dict[str, str] = {
    "verify_max_scaled_deviation": "1", "verify_theta_max_dev_rad": "rad",
    "verify_tip_deflection_scaled": "1", "verify_work_scaled": "1",
    "verify_within_tolerance": "1", "verify_judge_max_scaled_error": "1",
    "verify_undecided": "1"}
#: a run's own errors (issue 23): the exact engine's, in every exact-engine row; the modal
#: truncation, time-step and paper-model estimates with ``flexsim sweep --estimates``
ESTIMATE_METRICS: dict[str, str] = {
    "exact_error_estimate_angle_rad": "rad", "exact_error_estimate_tip_m": "m",
    "exact_error_estimate_tip_relative": "1", "exact_tolerance_met": "1",
    **{f"error_estimate_{n}_{q}": u for n in ("modes", "dt", "model")
       for q, u in (("angle_rad", "rad"), ("tip_m", "m"), ("scaled", "1"))}}
#: closed-loop columns (``flexsim.results.loop_metrics``; copied here to keep this module a leaf,
#: tests/test_issue21_metrics.py checks the two agree)
LOOP_METRICS: dict[str, str] = {
    "max_abs_encoder_error_rad": "rad", "max_abs_tip_angle_error_rad": "rad",
    "max_abs_tip_position_error_m": "m", "residual_tip_vibration_m": "m",
    "residual_tip_vibration_rms_m": "m", "residual_tip_position_error_m": "m",
    "residual_window_s": "s", "control_effort_N2m2s": "N² m² s", "control_energy_J": "J",
}
#: chain columns, per actuated coordinate C (psi, theta1, theta2, ...) and per link J (1, 2, ...)
CHAIN_METRICS: dict[str, str] = {
    r"(psi|theta\d+)_final_rad": "rad", r"(psi|theta\d+)_at_T_rad": "rad",
    r"(psi|theta\d+)_error_at_T_rad": "rad", r"(psi|theta\d+)_end_rad": "rad",
    r"(psi|theta\d+)_error_end_rad": "rad", r"max_abs_torque_(psi|theta\d+)_Nm": "N m",
    r"max_abs_tip_deflection_link\d+_m": "m", r"max_abs_tip_deflection_out_link\d+_m": "m",
}


def canonical_metric(name: Any) -> Any:
    """The current name of a metric (``RENAMED_METRICS``); anything else unchanged."""
    return RENAMED_METRICS.get(name, name) if isinstance(name, str) else name


def metric_unit(name: str) -> str | None:
    """Unit of a metric column (``None``: not a metric); old names are understood."""
    name = canonical_metric(name)
    if name in METRICS:
        return METRICS[name]
    if name in VERIFY_METRICS:
        return VERIFY_METRICS[name]
    if name in ESTIMATE_METRICS:
        return ESTIMATE_METRICS[name]
    if name in LOOP_METRICS:
        return LOOP_METRICS[name]
    for pat, unit in CHAIN_METRICS.items():
        if re.fullmatch(pat, name):
            return unit
    return None


def is_metric(name: Any) -> bool:
    return isinstance(name, str) and metric_unit(name) is not None


# --- varied keys (the sweep's tables and plots; flexsim.plots re-exports these) ------------

#: units of scenario keys by their last name (``links.0.EI`` -> ``EI``); "1": dimensionless,
#: "count": a number of things
KEY_UNITS: dict[str, str] = {
    "length": "m", "mass_per_length": "kg/m", "EI": "N m²", "EI_out": "N m²", "GJ": "N m²",
    "damping": "1", "mass": "kg", "inertia": "kg m²", "duration": "s", "dt": "s",
    "maneuver_time": "s", "t_s": "s", "sample_time": "s", "theta": "rad", "theta_final": "rad",
    "start": "rad", "psi": "rad", "resolution": "rad", "theta_dot": "rad/s", "psi_dot": "rad/s",
    "omega_s": "rad/s", "peak_rate": "rad/s", "amplitude": "N m", "gravity": "m/s²", "at": "m",
    "position": "1/rad²", "velocity": "s²/rad²", "effort": "s⁴/rad²", "C1": "1/s",
    "C2": "1/s²", "modes": "count", "modes_out": "count", "segments": "count",
    "delay_steps": "count", "log_every": "count", "noise_seed": "count",
}


def key_unit(key: str) -> str | None:
    """Unit of a varied scenario key from its name (``input.maneuver_time`` -> ``s``)."""
    parts = [p for p in str(key).split(".") if p and not p.isdigit()]
    return KEY_UNITS.get(parts[-1]) if parts else None


def axis_label(name: str, unit: str | None) -> str:
    """``name [unit]``; ``[-]`` for dimensionless, ``(count)`` for counts, bare without a unit."""
    if unit is None or unit == "":
        return name
    if unit == "count":
        return f"{name} (count)"
    if unit in ("1", "bool"):
        return f"{name} [-]" if unit == "1" else f"{name} (0/1)"
    return f"{name} [{unit}]"
