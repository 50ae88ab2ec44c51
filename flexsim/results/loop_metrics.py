"""Closed-loop metrics that tell the truth (issue 21): what the frame-angle error hides.

Every closed-loop summary (``flexsim.results.summary.loop_summary``) and every
closed-loop sweep row adds these to its tracking errors; ``LOOP_METRICS`` holds their units.

``max_abs_encoder_error_rad``   max over t and joints of |θ_a,j − Σ_{i≤j} q_i|: the reference
    against the absolute angle the encoders read (the joint's material angle), the error an
    encoder loop sees; the frame error ``max_abs_tracking_error_rad`` is θ_a − θ.
``max_abs_tip_angle_error_rad`` max |∠p(t) − ∠p_a(t)|: the angle of the actual end point p of
    the arm (``tip_position``, in the plane of motion, seen from the base joint) against the
    angle of the rigid arm's end point p_a at the reference angles (``reference/
    tip_position``); for one link ∠p_a = θ_a, so this is the angle by which the link's tip
    misses the reference — the number the frame angle of the shadow frame hides.
``max_abs_tip_position_error_m`` max |p − p_a| [m].
``residual_tip_vibration_m``, ``residual_tip_vibration_rms_m``  peak and RMS of the elastic tip
    deflection (``tip_deflection``, every link) over the residual window: the last 0.5 s of
    the run, or from the reference's end if that is later (absent when the run ends before
    the reference does).  ``residual_window_s`` is the window's start.
``residual_tip_position_error_m``  peak |p − p_a| over the same window (the vibration plus any
    offset of the end point from where the reference puts it).
``control_effort_N2m2s``  ∫ Σ_j T_j² dt (trapezoidal on the records);
``control_energy_J``  ∫ Σ_j |T_j q̇_j| dt: the energy the joint motors put in and take out
    (both counted).
``max_abs_torque_Nm`` the peak torque (already in every summary).
"""

from __future__ import annotations

import numpy as np

#: the residual window: the last RESIDUAL_WINDOW seconds of a run (or from the reference's end)
RESIDUAL_WINDOW = 0.5

LOOP_METRICS: dict[str, str] = {  # (= flexsim.results.metrics.LOOP_METRICS)
    "max_abs_encoder_error_rad": "rad", "max_abs_tip_angle_error_rad": "rad",
    "max_abs_tip_position_error_m": "m", "residual_tip_vibration_m": "m",
    "residual_tip_vibration_rms_m": "m", "residual_tip_position_error_m": "m",
    "residual_window_s": "s", "control_effort_N2m2s": "N² m² s", "control_energy_J": "J",
}


def _trapz(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * np.diff(t) * (y[1:] + y[:-1]))) if t.size > 1 else 0.0


def _planar_angle(p: np.ndarray) -> np.ndarray:
    """Unwrapped angle of points p (N, 3) in the plane of motion (x-y; with a base rotation
    the end point's angle about z in the frame that turns with ψ is not separated here)."""
    return np.unwrap(np.arctan2(p[:, 1], p[:, 0]))


def loop_metrics(log) -> dict[str, float]:
    """The metrics of the module docstring from a closed-loop log."""
    t = log["time"]
    ref = log["reference/theta"]
    out: dict[str, float] = {}
    q = log.data.get("q")
    if q is not None:
        n_links = log["tip_deflection"].shape[1]
        p0 = q.shape[1] - n_links          # ψ first, with a base rotation
        enc_abs = np.cumsum(q[:, p0:], axis=1)
        out["max_abs_encoder_error_rad"] = float(np.max(np.abs(ref[:, p0:p0 + n_links]
                                                               - enc_abs)))
    p, pa = log.data.get("tip_position"), log.data.get("reference/tip_position")
    if p is not None and pa is not None:
        a, aa = _planar_angle(p), _planar_angle(pa)
        aa = aa + 2 * np.pi * np.round((a[0] - aa[0]) / (2 * np.pi))
        out["max_abs_tip_angle_error_rad"] = float(np.max(np.abs(a - aa)))
        out["max_abs_tip_position_error_m"] = float(np.max(np.linalg.norm(p - pa, axis=1)))
    T_ref = float(log.attrs.get("maneuver_time", 0.0) or 0.0)
    start = max(float(t[-1]) - RESIDUAL_WINDOW, T_ref)
    win = t >= start - 1e-12
    if t[-1] > start and np.count_nonzero(win) > 1:
        tip = np.abs(log["tip_deflection"][win])
        out["residual_window_s"] = float(start)
        out["residual_tip_vibration_m"] = float(np.max(tip))
        out["residual_tip_vibration_rms_m"] = float(np.sqrt(np.max(np.mean(tip**2, axis=0))))
        if p is not None and pa is not None:
            out["residual_tip_position_error_m"] = float(
                np.max(np.linalg.norm(p[win] - pa[win], axis=1)))
    tau = log["torque"]
    out["control_effort_N2m2s"] = _trapz(np.sum(tau**2, axis=1), t)
    qd = log.data.get("q_dot")
    if qd is not None:
        k = min(tau.shape[1], qd.shape[1])
        out["control_energy_J"] = _trapz(np.sum(np.abs(tau[:, :k] * qd[:, :k]), axis=1), t)
    return out
