"""Single-link figures (Figs. 5-8 of the paper)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexsim.plots.base import (
    FIGSIZE,
    column,
    finish,
    legend,
    plt,
    save_figures,
    scenario_data,
    time_axis,
    tip_path_axes,
    title,
    total_energy,
    vibration_energy,
)
from flexsim.results.log import Log

# --- single link ----------------------------------------------------------------------------

def _angle_figure(log: Log, key: str) -> object:
    """θ (or θ̇): frame angle, encoder q, rigid link, θ_f and T labelled."""
    t = log["time"]
    rate = key == "theta_dot"
    sym = "θ̇" if rate else "θ"
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(t, column(log, key), color="C0", lw=1.6, label=f"frame angle {sym} (flexible)")
    qkey = "q_dot" if rate else "q"
    if qkey in log.data:
        ax.plot(t, column(log, qkey), color="C1", ls="-.", lw=1.2,
                label="encoder q̇ = θ̇ + φ'(0)·u̇" if rate else "encoder q = θ + φ'(0)·u")
    ax.plot(t, column(log, f"rigid/{key}"), color="k", ls="--", lw=1.0,
            label="rigid link, same torque")
    if not rate and "theta_final" in log.attrs:
        tf = float(np.atleast_1d(log.attrs["theta_final"])[0])
        if np.isfinite(tf):
            ax.axhline(tf, color="C2", lw=0.9, ls=(0, (6, 3)),
                       label=f"target θ_f = {tf:.4g} rad")
    return finish(fig, ax, log, f"{sym} [{'rad/s' if rate else 'rad'}]",
                  "angular velocity" if rate else "angle", "Fig. 7" if rate else "Fig. 6",
                  fontsize=8)


def _torque_figure(log: Log, drive: bool = False) -> object:
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(log["time"], column(log, "torque"), color="C0",
            label="drive torque (prescribed motion)" if drive else "joint torque T")
    return finish(fig, ax, log, "torque [N m]", "drive torque" if drive else "torque",
                  None if drive else "Fig. 5")


def _energy_figure(log: Log, figure: str | None = "Fig. 8") -> object:
    """Top: total energy (solid, wide), the work (dashed, on top) and the kinetic energy of the
    best-fit rigid arm; bottom: the vibration energy and its parts (strain, kinetic energy
    relative to the best-fit rigid arm; ``flexsim.model.energy``)."""
    t = log["time"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.2, 6.4), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 2]})
    E = total_energy(log)
    vib, strain, k_rel = vibration_energy(log)
    a1.plot(t, E, color="C0", lw=3.2, alpha=0.55, label="total energy K + V", zorder=2)
    a1.plot(t, log["energy/work"], color="k", lw=1.2, ls="--", label="work W of the torque "
            "(Eq. 57)", zorder=3)
    a1.plot(t, np.asarray(log["energy/kinetic"]) - k_rel, color="C1", lw=1.0,
            label="kinetic of the best-fit rigid arm", zorder=1)
    a1.set_ylabel("energy [J]")
    title(a1, log, "work and energy", figure)
    time_axis(a1, log)
    a1.set_xlabel("")
    legend(a1)
    a2.plot(t, vib, color="C3", lw=1.5, label="vibration energy (sum)")
    a2.plot(t, strain, color="C2", lw=1.0, ls="--", label="strain ½uᵀku")
    a2.plot(t, k_rel, color="C4", lw=1.0, ls=":", label="kinetic relative to the best-fit "
            "rigid arm")
    a2.set_ylabel("energy [J]")
    time_axis(a2, log, label=False)
    legend(a2, fontsize=7)
    fig.tight_layout()
    return fig


def _tip_figure(log: Log, path: bool = True) -> object:
    """Tip deflection in the link frame against time and (path) the inertial tip path."""
    t = log["time"]
    if path and "tip_position" in log.data:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11.0, 4.5),
                                     gridspec_kw={"width_ratios": [3, 2]})
    else:
        fig, a1 = plt.subplots(figsize=FIGSIZE)
        a2 = None
    w = column(log, "tip_deflection")
    a1.plot(t, w, color="C0", label="u_y(L) in the link frame")
    a1.set_ylabel("tip deflection u_y(L) [m]")
    title(a1, log, "tip deflection")
    time_axis(a1, log)
    legend(a1)
    if a2 is not None:
        tip_path_axes(a2, log)
        a2.set_title("inertial tip path", fontsize=10)
        legend(a2, fontsize=7)
    fig.tight_layout()
    return fig


def _speed_figure(log: Log) -> object:
    """Spin-up: the hub speed, prescribed and of the frame."""
    t = log["time"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(t, column(log, "theta_dot"), color="C0", lw=1.6, label="frame rate θ̇")
    ax.plot(t, column(log, "rigid/theta_dot"), color="k", ls="--", lw=1.0,
            label="prescribed hub speed q̇(t)")
    sc = scenario_data(log).get("input") or {}
    if isinstance(sc, dict) and sc.get("omega_s") is not None:
        ax.axhline(float(sc["omega_s"]), color="C2", lw=0.9, ls=(0, (6, 3)),
                   label=f"final speed Ω_s = {float(sc['omega_s']):.4g} rad/s")
    return finish(fig, ax, log, "speed [rad/s]", "spin-up speed")


def _spinup_energy_figure(log: Log) -> object:
    t = log["time"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    vib, strain, k_rel = vibration_energy(log)
    ax.plot(t, strain, color="C2", lw=1.5, label="strain energy ½uᵀku")
    ax.plot(t, k_rel, color="C4", lw=1.0, ls=":", label="kinetic relative to the best-fit "
            "rigid arm")
    ax.plot(t, vib, color="C3", lw=1.2, label="vibration energy (sum)")
    W = float(np.asarray(log["energy/work"])[-1])
    ax.text(0.02, 0.97, f"drive work at the end W = {W:.4g} J, almost all rigid-body "
            "kinetic energy (not drawn)", transform=ax.transAxes, va="top", fontsize=8)
    return finish(fig, ax, log, "energy [J]", "vibration energy", loc="center right")


def log_figures(log: Log) -> dict:
    """The single-link figures of ``log`` (name -> matplotlib Figure), not yet written."""
    if log.attrs.get("prescribed") == "spin-up":
        return {"speed": _speed_figure(log), "torque": _torque_figure(log, drive=True),
                "energy": _spinup_energy_figure(log), "tip": _tip_figure(log, path=False)}
    drive = bool(log.attrs.get("prescribed"))
    return {"theta": _angle_figure(log, "theta"), "theta_dot": _angle_figure(log, "theta_dot"),
            "torque": _torque_figure(log, drive), "energy": _energy_figure(log),
            "tip": _tip_figure(log)}


def plot_log(log: Log, stem: Path) -> list[Path]:
    """Write ``<stem>_{theta,theta_dot,torque,energy,tip}.png`` (spin-up:
    ``<stem>_{speed,torque,energy,tip}.png``); return their paths."""
    return save_figures(log_figures(log), Path(stem))


