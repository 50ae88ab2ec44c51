"""The summary of a run log: its headline numbers, units in the names (one function,
``summary``, for every kind of run; ``flexsim.system.RunKind.summary`` is it).

``summary(log)`` reads what the log says it is, so no caller decides again:

=========================  ==================================================================
log                        summary
=========================  ==================================================================
``closed_loop`` attribute  ``loop_summary``: tracking errors, torques, ``loop_metrics``
                           (``closed_loop_summary`` for the single link's closed form,
                           ``chain_closed_loop_summary`` for a chain plant's log)
``engine`` attribute       ``exact_summary``: the modal engine's summary of the same scenario
                           plus the engine's own error, named after it (the exact engine's:
                           ``exact_*``; only the non-modal engines write ``engine``)
``prescribed`` attribute   ``prescribed_summary`` (the joint driven kinematically)
``coordinates`` attribute  ``chain_summary`` (per coordinate and per link)
otherwise                  ``single_link_summary`` (the paper's single link, Eqs. 54-55)
=========================  ==================================================================

``vibration_energy`` (the history) and ``residual_vibration_energy`` (its value at the end of
the run) read ``energy/vibration``: strain energy plus the kinetic energy relative to the
best-fit rigid arm (``flexsim.model.energy``), >= 0 and defined alike for every engine and shape
set, so the summaries, ``flexsim verify`` and its overlay plot compare the same quantity.
"""

from __future__ import annotations

import numpy as np

from flexsim.results.log import Log
from flexsim.results.logcheck import log_layout
from flexsim.results.loop_metrics import loop_metrics


def summary(log: Log) -> dict[str, float]:
    """The summary of any finished run log (module docstring)."""
    attrs = log.attrs
    if attrs.get("closed_loop"):
        return loop_summary(log)
    if "engine" in attrs:    # an engine other than the modal ones names itself (the exact one)
        return exact_summary(log)
    if "prescribed" in attrs:
        return prescribed_summary(log)
    if log_layout(attrs) == "chain":
        return chain_summary(log)
    return single_link_summary(log)


def vibration_energy(log: Log) -> np.ndarray:
    """The vibration energy along the run [J] (``energy/vibration``), (N,)."""
    return np.asarray(log["energy/vibration"])


def residual_vibration_energy(log: Log) -> float:
    """``energy/vibration`` at the end of the run [J]."""
    return float(log["energy/vibration"][-1])


def single_link_summary(log: Log) -> dict[str, float]:
    """Headline numbers of a single-link run (Eqs. 54-55; units in the names)."""
    t = log["time"]
    out: dict[str, float] = {}
    T = log.attrs.get("maneuver_time")
    if T is not None and T <= t[-1] + 1e-12:   # a run that ends before T: end-of-run values
        i = int(np.argmin(np.abs(t - T)))
        out["maneuver_time_s"] = float(t[i])
        out["theta_at_T_rad"] = float(log["theta"][i, 0])
        out["rigid_theta_at_T_rad"] = float(log["rigid/theta"][i, 0])
        out["work_at_T_J"] = float(log["energy/work"][i])
    if "theta_final" in log.attrs:
        out["theta_final_rad"] = float(log.attrs["theta_final"])
    out["theta_end_rad"] = float(log["theta"][-1, 0])
    out["max_abs_tip_deflection_m"] = float(np.max(np.abs(log["tip_deflection"])))
    out["work_end_J"] = float(log["energy/work"][-1])
    out["residual_vibration_energy_J"] = residual_vibration_energy(log)
    out["max_abs_torque_Nm"] = float(np.max(np.abs(log["torque"])))
    return out


def chain_summary(log: Log) -> dict[str, float]:
    """Headline numbers of a chain run (units in the names; per coordinate / link suffixes)."""
    t = log["time"]
    names = str(log.attrs.get("coordinates", "")).split(",")
    out: dict[str, float] = {}
    T = log.attrs.get("maneuver_time")
    if T is not None and T > t[-1] + 1e-12:
        T = None  # the run ends before the maneuver does
    i = int(np.argmin(np.abs(t - T))) if T is not None else len(t) - 1
    if T is not None:
        out["maneuver_time_s"] = float(t[i])
    rigid = "rigid/theta" in log.data     # (not in an estimate variant's log)
    for c, name in enumerate(names):
        if T is not None:
            out[f"{name}_at_T_rad"] = float(log["theta"][i, c])
            if rigid:
                out[f"rigid_{name}_at_T_rad"] = float(log["rigid/theta"][i, c])
        out[f"{name}_end_rad"] = float(log["theta"][-1, c])
        if rigid:
            out[f"rigid_{name}_end_rad"] = float(log["rigid/theta"][-1, c])
    for j in range(log["tip_deflection"].shape[1]):
        out[f"max_abs_tip_deflection_link{j + 1}_m"] = float(
            np.max(np.abs(log["tip_deflection"][:, j])))
        if np.any(log["tip_deflection_out"][:, j]):
            out[f"max_abs_tip_deflection_out_link{j + 1}_m"] = float(
                np.max(np.abs(log["tip_deflection_out"][:, j])))
    out["max_abs_tip_deflection_m"] = float(np.max(np.abs(log["tip_deflection"])))
    out["max_abs_torque_Nm"] = float(np.max(np.abs(log["torque"])))
    out["work_end_J"] = float(log["energy/work"][-1])
    out["residual_vibration_energy_J"] = residual_vibration_energy(log)
    return out


def prescribed_summary(log: Log) -> dict[str, float]:
    """Headline numbers of a prescribed run (units in the names)."""
    t = log["time"]
    w = log["tip_deflection"][:, 0]
    out: dict[str, float] = {}
    T = log.attrs.get("maneuver_time")
    if T is not None and t[-1] >= T:
        i = int(np.argmin(np.abs(t - T)))
        out["maneuver_time_s"] = float(t[i])
        out["tip_deflection_at_T_m"] = float(w[i])
        after = w[i:]
        out["max_abs_tip_deflection_after_T_m"] = float(np.max(np.abs(after)))
    out["theta_end_rad"] = float(log["theta"][-1, 0])
    out["theta_dot_end_rad_s"] = float(log["theta_dot"][-1, 0])
    out["max_abs_tip_deflection_m"] = float(np.max(np.abs(w)))
    out["tip_deflection_end_m"] = float(w[-1])
    out["max_abs_torque_Nm"] = float(np.max(np.abs(log["torque"])))
    out["work_end_J"] = float(log["energy/work"][-1])
    out["strain_energy_end_J"] = float(log["energy/strain"][-1])
    out["residual_vibration_energy_J"] = float(log["energy/vibration"][-1])
    return out


def exact_summary(log: Log) -> dict[str, float]:
    """The summary the modal engine reports for the same scenario (single link: the Eqs.
    54-55 summary; chains: the chain summary), so the two compare key by key, and the
    engine's own error (the exact engine's ``converged_log``), named after the log's
    ``engine``: ``exact_error_estimate_angle_rad``, ``exact_error_estimate_tip_m``,
    ``exact_error_estimate_tip_relative``, ``exact_tolerance_met``, ``exact_segments`` (the
    finest level)."""
    engine = str(log.attrs["engine"])
    est = {f"{engine}_{k}": float(log.attrs[k]) for k in (
        "error_estimate_angle_rad", "error_estimate_tip_m", "error_estimate_tip_relative",
        "tolerance_met") if k in log.attrs}
    est[f"{engine}_segments"] = float(np.max(np.atleast_1d(log.attrs.get("segments", 0))))
    if "prescribed" in log.attrs:
        return prescribed_summary(log) | est
    if log["theta"].shape[1] == 1 and log["tip_deflection"].shape[1] == 1:
        return single_link_summary(log) | est
    return chain_summary(log) | est


def loop_summary(log: Log) -> dict[str, float]:
    """A closed-loop log's summary: ``closed_loop_summary`` for the
    closed-form single link, ``chain_closed_loop_summary`` for a chain plant's log (which names
    its ``coordinates``); both with ``flexsim.results.loop_metrics.loop_metrics`` (tip-angle
    error, residual vibration, control energy)."""
    out = (chain_closed_loop_summary(log) if log_layout(log.attrs) == "chain"
           else closed_loop_summary(log))
    if "reference/theta" in log.data:
        out.update(loop_metrics(log))
    for k, v in log.attrs.items():
        if k.startswith("shaper_") and k.endswith("frequencies_rad_s"):
            for m, w in enumerate(np.atleast_1d(v)):
                out[f"{k[:-len('frequencies_rad_s')]}omega{m + 1}_rad_s"] = float(w)
    return out


def closed_loop_summary(log: Log) -> dict[str, float]:
    """Max and RMS tracking error (θ_a − θ, over the whole run), peak torque and more."""
    e, e_d = log["tracking_error"][:, 0], log["tracking_error_rate"][:, 0]
    t = log["time"]
    out = {
        "max_abs_tracking_error_rad": float(np.max(np.abs(e))),
        "rms_tracking_error_rad": float(np.sqrt(np.mean(e**2))),
        "max_abs_rate_error_rad_s": float(np.max(np.abs(e_d))),
        "rms_rate_error_rad_s": float(np.sqrt(np.mean(e_d**2))),
        "max_abs_torque_Nm": float(np.max(np.abs(log["torque"]))),
        "max_abs_rigid_torque_Nm": float(np.max(np.abs(log["reference/torque_rigid"]))),
        "theta_end_rad": float(log["theta"][-1, 0]),
        "reference_end_rad": float(log["reference/theta"][-1, 0]),
        "max_abs_tip_deflection_m": float(np.max(np.abs(log["tip_deflection"]))),
    }
    if "energy/vibration" in log.data:
        out["work_end_J"] = float(log["energy/work"][-1])
        out["residual_vibration_energy_J"] = float(log["energy/vibration"][-1])
    T = log.attrs.get("maneuver_time")
    if T is not None and t[-1] >= T:
        i = int(np.argmin(np.abs(t - T)))
        out["maneuver_time_s"] = float(t[i])
        out["tracking_error_at_T_rad"] = float(e[i])
    return out


def chain_closed_loop_summary(log: Log) -> dict[str, float]:
    """``chain_summary`` plus max/RMS tracking error (all and per coordinate), peak torques and
    the residual vibration after the maneuver (max |tip deflection| for t ≥ T)."""
    out = chain_summary(log)
    e, e_d = log["tracking_error"], log["tracking_error_rate"]
    t = log["time"]
    names = str(log.attrs.get("coordinates", "")).split(",")
    out.update({
        "max_abs_tracking_error_rad": float(np.max(np.abs(e))),
        "rms_tracking_error_rad": float(np.sqrt(np.mean(e**2))),
        "max_abs_rate_error_rad_s": float(np.max(np.abs(e_d))),
        "max_abs_rigid_torque_Nm": float(np.max(np.abs(log["reference/torque_rigid"]))),
    })
    for i, name in enumerate(names):
        if i < e.shape[1]:
            out[f"max_abs_tracking_error_{name}_rad"] = float(np.max(np.abs(e[:, i])))
            out[f"rms_tracking_error_{name}_rad"] = float(np.sqrt(np.mean(e[:, i] ** 2)))
    tau = log["torque"]
    for i in range(tau.shape[1]):   # by joint; point torquers (Eq. 30) after the joints
        who = names[i] if i < len(names) and names[i] else f"torquer{i - len(names) + 1}"
        out[f"max_abs_torque_{who}_Nm"] = float(np.max(np.abs(tau[:, i])))
    T = log.attrs.get("maneuver_time")
    if T is not None and t[-1] >= T:
        after = t >= T - 1e-12
        out["residual_max_abs_tip_deflection_m"] = float(
            np.max(np.abs(log["tip_deflection"][after])))
        out["residual_max_abs_tracking_error_rad"] = float(np.max(np.abs(e[after])))
    return out
