"""Figures of a closed-loop log (PNG): Figs. 9-12 of the paper, the tracking error, the tip,
the energy and the estimated against the true modal coordinates.

``theta``/``theta_dot``: the reference (black dashed), the plant's frame angle (solid blue) and
the value fed back (the estimate, orange dash-dotted with markers), each in the legend.
``error``: θ_a − θ; its axis is scaled from the records after the first two samples
(t > 2 h, h the sample time) so the start-up transient of the first hold does not set the
scale; the text on the plot says so and gives the clipped peak.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexsim.plots.base import FIGSIZE, column, finish, legend, plt, save_figures, time_axis, title
from flexsim.plots.single_link import _energy_figure, _tip_figure
from flexsim.results.log import Log


def _angle_figure(log: Log, key: str, what: str, sym: str, unit: str) -> object:
    t = log["time"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(t, column(log, f"reference/{key}"), color="k", ls="--", lw=1.3,
            label=f"reference {sym}_a", zorder=3)
    ax.plot(t, column(log, key), color="C0", ls="-", lw=2.2, alpha=0.8,
            label=f"plant: frame {what} {sym}", zorder=2)
    est = column(log, f"estimate/{key}")
    every = max(1, t.size // 25)
    ax.plot(t, est, color="C1", ls="-.", lw=1.1, marker="o", ms=3, markevery=every,
            label=f"fed back: estimated {sym}", zorder=4)
    return finish(fig, ax, log, f"{sym} [{unit}]", f"{what} against the reference", "Figs. 9-11")


def error_limits(t: np.ndarray, e: np.ndarray, h: float | None) -> tuple[tuple[float, float],
                                                                          float | None]:
    """y-limits of the error plot from the records with t > t_0 + 2h (the whole record when
    that leaves fewer than 3), padded 8 %; and the start-up peak |e| when it lies outside."""
    t, e = np.asarray(t), np.asarray(e)
    keep = t > t[0] + 2.0 * (h or 0.0)
    if keep.sum() < 3:
        keep = np.ones_like(t, bool)
    finite = np.isfinite(e)
    sel = e[keep & finite]
    if not sel.size:
        return (-1.0, 1.0), None
    lo, hi = float(sel.min()), float(sel.max())
    lo, hi = min(lo, 0.0), max(hi, 0.0)
    pad = 0.08 * (hi - lo) or 1e-12
    lims = (lo - pad, hi + pad)
    outside = e[finite & ~keep]
    outside = outside[(outside < lims[0]) | (outside > lims[1])]
    return lims, (float(np.abs(outside).max()) if outside.size else None)


def _error_figure(log: Log) -> object:
    t = log["time"]
    h = log.attrs.get("sample_time")
    h = float(h) if h is not None else None
    e = column(log, "tracking_error")
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(t, e, color="C3", lw=1.2, label="tracking error θ_a − θ")
    ax.axhline(0.0, color="0.3", lw=0.6)
    lims, clipped = error_limits(t, e, h)
    ax.set_ylim(*lims)
    note = ("axis scaled to t > 2 samples" + (f" (2h = {2 * h:.3g} s)" if h else ""))
    if clipped is not None:
        note += f"; start-up peak |e| = {clipped:.3g} rad off scale"
    ax.text(0.99, 0.02, note, transform=ax.transAxes, ha="right", va="bottom", fontsize=7,
            color="0.25")
    return finish(fig, ax, log, "θ_a − θ [rad]", "tracking error")


def _torque_figure(log: Log) -> object:
    t = log["time"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(t, column(log, "torque"), color="C0", lw=1.5, label="applied (closed loop)")
    ax.plot(t, column(log, "reference/torque_rigid"), color="k", ls="--", lw=1.0,
            label="rigid arm: I₁ θ̈_a")
    return finish(fig, ax, log, "torque [N m]", "torque", "Fig. 12")


def _modal_figure(log: Log) -> object:
    """Estimated against true modal coordinates, one panel per estimated mode."""
    t = log["time"]
    true = np.asarray(log["modal"])
    est = np.asarray(log["estimate/modal"]) if "estimate/modal" in log.data else np.zeros((
        t.size, 0))
    k = est.shape[1] if est.ndim == 2 else 0
    n = max(min(k, 6), 1)
    fig, axes = plt.subplots(n, 1, figsize=(7.2, 1.9 * n + 1.2), sharex=True, squeeze=False)
    for a in range(n):
        ax = axes[a, 0]
        if a < true.shape[1]:
            ax.plot(t, true[:, a], color="C0", lw=1.8, alpha=0.8, label=f"true u_{a + 1}")
        if a < k:
            ax.plot(t, est[:, a], color="C1", ls="--", lw=1.1, label=f"estimated û_{a + 1}")
        else:
            ax.text(0.5, 0.5, "no modal coordinate estimated", transform=ax.transAxes,
                    ha="center", fontsize=8)
        ax.set_ylabel(f"u_{a + 1} [√kg m]")
        time_axis(ax, log, label=False)
        if a < n - 1:
            ax.set_xlabel("")
        legend(ax, outside=True)
    title(axes[0, 0], log, "estimated against true modal coordinates")
    fig.tight_layout()
    return fig


def closed_loop_figures(log: Log) -> dict:
    """The closed-loop figures of ``log`` (name -> matplotlib Figure), not yet written."""
    figs = {"theta": _angle_figure(log, "theta", "angle", "θ", "rad"),
            "theta_dot": _angle_figure(log, "theta_dot", "rate", "θ̇", "rad/s"),
            "torque": _torque_figure(log), "error": _error_figure(log)}
    if "tip_deflection" in log.data:
        figs["tip"] = _tip_figure(log)
    if "energy/work" in log.data:
        figs["energy"] = _energy_figure(log, None)
    if "modal" in log.data and np.asarray(log["modal"]).shape[1]:
        figs["modal"] = _modal_figure(log)
    return figs


def plot_closed_loop(log: Log, stem: Path) -> list[Path]:
    """Write ``<stem>_{theta,theta_dot,torque,error,tip,energy,modal}.png``; return their paths.

    Angle and rate against the reference (Figs. 9-11), the applied torque against I_1 θ̈_a, the
    torque a rigid arm would need (Fig. 12), the tracking error θ_a − θ, the tip deflection and
    path, work and energy, and the estimated against the true modal coordinates.
    """
    return save_figures(closed_loop_figures(log), Path(stem))
