"""The sweep's metric columns and their units: one table for ``flexsim sweep``, its plots and
its readers (the run summaries use the same names where they overlap)."""

from __future__ import annotations

import re
from typing import Any

METRICS: dict[str, str] = {
    "theta_final_rad": "rad", "maneuver_time_s": "s", "theta_at_T_rad": "rad",
    "theta_error_at_T_rad": "rad", "theta_end_rad": "rad", "theta_error_end_rad": "rad",
    "max_abs_tip_deflection_m": "m", "tip_deflection_ratio": "1", "max_abs_torque_Nm": "N m",
    "max_tracking_error_rad": "rad", "rms_tracking_error_rad": "rad", "work_at_T_J": "J",
    "work_end_J": "J", "residual_elastic_energy_J": "J", "diverged": "bool",
    "diverged_at_s": "s", "small_motion_violated": "bool",
}
FLAGS = ("diverged", "small_motion_violated")
#: max |tip deflection| / L beyond which a run is flagged ``small_motion_violated`` (and the
#: monitors warn): one constant for flexsim.monitors, the sweep and its plots
SMALL_MOTION_LIMIT = 0.5
#: ``flexsim sweep --verify`` (flexsim.verify.VERIFY_COLUMNS; here to keep this module a leaf)
VERIFY_METRICS: dict[str, str] = {
    "verify_max_scaled_deviation": "1", "verify_theta_max_dev_rad": "rad",
    "verify_tip_deflection_scaled": "1", "verify_work_scaled": "1",
    "verify_within_tolerance": "1"}
#: chain columns, per actuated coordinate C (psi, theta1, theta2, ...) and per link J (1, 2, ...)
CHAIN_METRICS: dict[str, str] = {
    r"(psi|theta\d+)_final_rad": "rad", r"(psi|theta\d+)_at_T_rad": "rad",
    r"(psi|theta\d+)_error_at_T_rad": "rad", r"(psi|theta\d+)_end_rad": "rad",
    r"(psi|theta\d+)_error_end_rad": "rad", r"max_abs_torque_(psi|theta\d+)_Nm": "N m",
    r"max_abs_tip_deflection_link\d+_m": "m", r"max_abs_tip_deflection_out_link\d+_m": "m",
}


def metric_unit(name: str) -> str | None:
    """Unit of a metric column (``None``: not a metric)."""
    if name in METRICS:
        return METRICS[name]
    if name in VERIFY_METRICS:
        return VERIFY_METRICS[name]
    for pat, unit in CHAIN_METRICS.items():
        if re.fullmatch(pat, name):
            return unit
    return None


def is_metric(name: Any) -> bool:
    return isinstance(name, str) and metric_unit(name) is not None
