"""Figures of a run log (PNG): Figs. 5-8 of the paper, the encoder angle, the tip.

Every plot module builds its figures first (``*_figures(log) -> dict[name, Figure]``, easy to
test: each axis has its labels) and then writes them as ``<stem>_<name>.png``
(``save_figures``).  Titles cite the paper's figures ("cf. Fig. 6") only for the paper's
scenarios (the scenario's ``source`` names Baruh & Tadikonda), not for a user's own.

Single link (``plot_log``): ``theta`` (frame angle θ, encoder q, rigid link, the target θ_f and
the maneuver time T labelled), ``theta_dot``, ``torque``, ``energy`` (work dashed on top of the
total energy; the elastic energy in its own panel) and ``tip`` (tip deflection against time and
the inertial tip path x–y).  Prescribed spin-up runs (``prescribed: spin-up``): ``speed``,
``torque`` (the drive torque), ``tip`` and ``energy`` (the elastic energy only; the drive's work
is almost all rigid-body kinetic energy) instead of θ growing to tens of radians.
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import yaml  # noqa: E402

from flexsim.log import Log, atomic_target  # noqa: E402
from flexsim.metrics import KEY_UNITS, axis_label, key_unit  # noqa: E402, F401

FIGSIZE = (7.2, 4.5)


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` as PNG atomically (temporary file, then rename); close it."""
    tmp = atomic_target(path, ".png")
    try:
        fig.savefig(tmp, dpi=110, format="png")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    return path


def save_figures(figs: dict, stem: Path) -> list[Path]:
    """Write each figure of ``figs`` (name -> Figure) as ``<stem>_<name>.png``; their paths.

    Every figure is closed, also when one of them fails to write."""
    stem = Path(stem)
    out = []
    try:
        for key, fig in list(figs.items()):
            out.append(save_figure(fig, stem.with_name(f"{stem.name}_{key}.png")))
    finally:
        for fig in figs.values():
            plt.close(fig)
    return out


# --- shared helpers -------------------------------------------------------------------------

def scenario_data(log: Log) -> dict:
    """The log's scenario (its ``scenario`` attribute, the YAML text) as a mapping ({} if none)."""
    text = log.attrs.get("scenario")
    if not isinstance(text, str):
        return {}
    from flexsim.errors import ScenarioError
    from flexsim.scenario import load_yaml_text

    try:
        data = load_yaml_text(text)
    except (yaml.YAMLError, ScenarioError, RecursionError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def is_paper_scenario(log: Log) -> bool:
    """True when the scenario's ``source`` names Baruh & Tadikonda (the paper's scenarios)."""
    src = str(scenario_data(log).get("source") or "").lower()
    return "baruh" in src and "tadikonda" in src


def cite(log: Log, figure: str) -> str:
    """`` (cf. Fig. 6)`` for the paper's scenarios, else ``""``."""
    return f" (cf. {figure})" if is_paper_scenario(log) else ""


def title(ax, log: Log, what: str, figure: str | None = None, **kw) -> None:
    name = log.attrs.get("name", "")
    ax.set_title(f"{name}: {what}" + (cite(log, figure) if figure else ""),
                 fontsize=kw.pop("fontsize", 10), **kw)


def maneuver_time(log: Log) -> float | None:
    """The log's maneuver time T [s] (the longest, if several), None without one."""
    T = log.attrs.get("maneuver_time")
    if T is None:
        return None
    T = np.asarray(T, float).reshape(-1)
    T = T[np.isfinite(T)]
    return float(T.max()) if T.size else None


def mark_T(ax, log: Log, label: bool = True) -> None:
    """Dotted vertical line at the maneuver time T (labelled for the legend)."""
    T = maneuver_time(log)
    if T is not None:
        ax.axvline(T, color="0.45", lw=0.9, ls=":",
                   label=f"end of maneuver T = {T:.3g} s" if label else None)


def time_axis(ax, log: Log, label: bool = True) -> None:
    mark_T(ax, log, label)
    ax.grid(alpha=0.3)
    ax.set_xlabel("time [s]")


def legend(ax, outside: bool = False, **kw) -> None:
    """Legend of ``ax`` (if it has labelled artists): best place, or outside to the right."""
    if not ax.get_legend_handles_labels()[0]:
        return
    kw.setdefault("fontsize", 8)
    if outside:
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kw)
    else:
        ax.legend(**kw)


def column(log: Log, key: str, j: int = 0) -> np.ndarray:
    a = np.asarray(log[key])
    return a if a.ndim == 1 else a[:, j]


def elastic_energy(log: Log) -> tuple[np.ndarray, np.ndarray, str]:
    """(kinetic part, strain part, label of the kinetic part) of the elastic energy [J].

    With ``energy/kinetic_coupling`` in the log, ``energy/kinetic_elastic`` is the kinetic
    energy of the elastic velocities relative to the frames (≥ 0, ``flexsim.model.chain.energy``).
    Without it, a single-link log's ``kinetic_elastic`` is K − ½I₁θ̇², which holds the
    frame-elastic coupling too (either sign): it is labelled so."""
    strain = np.asarray(log["energy/potential_elastic"] if "energy/potential_elastic" in log.data
                        else log["energy/potential"])
    ke = np.asarray(log["energy/kinetic_elastic"])
    if "energy/kinetic_coupling" in log.data:
        return ke, strain, "kinetic of the elastic rates ½v̇ᵀM_vv v̇"
    if "n_links" in log.attrs:
        return ke, strain, "kinetic, elastic part (log's kinetic_elastic)"
    return ke, strain, "K − ½I₁θ̇² (elastic + coupling kinetic)"


def tip_path_axes(ax, log: Log) -> None:
    """Inertial tip path x–y (tip_position), start and end marked, equal aspect."""
    p = np.asarray(log["tip_position"])
    ax.plot(p[:, 0], p[:, 1], "-", color="C0", lw=1.2, label="tip path")
    ax.plot(p[0, 0], p[0, 1], "o", color="C2", ms=6, label=f"start (t = {log['time'][0]:.3g} s)")
    ax.plot(p[-1, 0], p[-1, 1], "s", color="C3", ms=6,
            label=f"end (t = {log['time'][-1]:.3g} s)")
    ax.plot([0], [0], "k+", ms=8, label="joint (pivot)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m] (inertial)")
    ax.set_ylabel("y [m] (inertial)")
    ax.grid(alpha=0.3)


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
    ax.set_ylabel(f"{sym} [{'rad/s' if rate else 'rad'}]")
    title(ax, log, "angular velocity" if rate else "angle", "Fig. 7" if rate else "Fig. 6")
    time_axis(ax, log)
    legend(ax, fontsize=8)
    fig.tight_layout()
    return fig


def _torque_figure(log: Log, drive: bool = False) -> object:
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(log["time"], column(log, "torque"), color="C0",
            label="drive torque (prescribed motion)" if drive else "joint torque T")
    ax.set_ylabel("torque [N m]")
    title(ax, log, "drive torque" if drive else "torque", None if drive else "Fig. 5")
    time_axis(ax, log)
    legend(ax)
    fig.tight_layout()
    return fig


def _energy_figure(log: Log, figure: str | None = "Fig. 8") -> object:
    """Top: total energy (solid, wide) and the work (dashed, on top), rigid-body kinetic energy;
    bottom: the elastic energy and its parts."""
    t = log["time"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.2, 6.4), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 2]})
    E = np.asarray(log["energy/kinetic"]) + np.asarray(log["energy/potential"])
    a1.plot(t, E, color="C0", lw=3.2, alpha=0.55, label="total energy K + V", zorder=2)
    a1.plot(t, log["energy/work"], color="k", lw=1.2, ls="--", label="work W of the torque "
            "(Eq. 57)", zorder=3)
    a1.plot(t, log["energy/kinetic_rigid"], color="C1", lw=1.0,
            label="rigid-body kinetic ½I₁θ̇²", zorder=1)
    a1.set_ylabel("energy [J]")
    title(a1, log, "work and energy", figure)
    time_axis(a1, log)
    a1.set_xlabel("")
    legend(a1)
    ke, strain, ke_label = elastic_energy(log)
    a2.plot(t, ke + strain, color="C3", lw=1.5, label="elastic energy (sum)")
    a2.plot(t, strain, color="C2", lw=1.0, ls="--", label="strain ½uᵀku")
    a2.plot(t, ke, color="C4", lw=1.0, ls=":", label=ke_label)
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
    ax.set_ylabel("speed [rad/s]")
    title(ax, log, "spin-up speed")
    time_axis(ax, log)
    legend(ax)
    fig.tight_layout()
    return fig


def _spinup_energy_figure(log: Log) -> object:
    t = log["time"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ke, strain, ke_label = elastic_energy(log)
    ax.plot(t, strain, color="C2", lw=1.5, label="strain energy ½uᵀku")
    if "energy/kinetic_coupling" in log.data:
        ax.plot(t, ke, color="C4", lw=1.0, ls=":", label=ke_label)
        ax.plot(t, ke + strain, color="C3", lw=1.2, label="elastic energy (sum)")
    W = float(np.asarray(log["energy/work"])[-1])
    ax.text(0.02, 0.97, f"drive work at the end W = {W:.4g} J, almost all rigid-body "
            "kinetic energy ½I₁Ω² (not drawn)", transform=ax.transAxes, va="top", fontsize=8)
    ax.set_ylabel("energy [J]")
    title(ax, log, "elastic energy")
    time_axis(ax, log)
    legend(ax, loc="center right")
    fig.tight_layout()
    return fig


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


# --- Campbell diagram (flexsim.analysis.modes.plot_campbell) --------------------------------

def campbell_figures(c, hz: bool = False) -> dict:
    """The Campbell figures (name -> matplotlib Figure): ``campbell`` (ω against Ω, [rad/s] or
    with ``hz`` [Hz], i.e. ω/2π against the rotation rate Ω/2π in rev/s) and ``campbell_nondim``
    (λ against μ), of a ``flexsim.analysis.modes.Campbell``.  Modes are numbered at their curves
    (in 1, in 2, ..., out 1, ...); the engine-order lines ω = Ω, 2Ω, 3Ω are drawn and labelled."""
    figs = {}
    to_hz = 1.0 / (2.0 * np.pi) if hz else 1.0
    unit = "Hz" if hz else "rad/s"
    for key, sc, xl, yl in (
            ("campbell", to_hz,
             "rotation speed Ω/2π [rev/s = Hz]" if hz else "rotation speed Ω [rad/s]",
             f"natural frequency {'ω/2π' if hz else 'ω'} [{unit}]"),
            ("campbell_nondim", c.scale, "μ = Ω √(mL⁴/EI)", "λ = ω √(mL⁴/EI)")):
        fig, ax = plt.subplots(figsize=(7.6, 5.0))
        x = c.speed * sc
        top = np.nanmax(np.concatenate([c.in_plane[:, :3].ravel(), c.out_of_plane[:, :3].ravel(),
                                        [1.0]])) * sc
        ytop = 1.15 * top
        for fam, data, style, col in (("in", c.in_plane, "-", "C0"),
                                      ("out", c.out_of_plane, "--", "C1")):
            for j in range(data.shape[1]):
                y = data[:, j] * sc
                ax.plot(x, y, style, color=col, lw=1.3,
                        label=(f"{'in-plane' if fam == 'in' else 'out-of-plane'} modes"
                               if j == 0 else None))
                ok = np.flatnonzero(np.isfinite(y) & (y <= ytop))
                if ok.size:
                    k = ok[-1]
                    ax.annotate(f"{fam} {j + 1}", (x[k], y[k]), xytext=(3, 2),
                                textcoords="offset points", fontsize=7, color=col,
                                ha="left", va="bottom", annotation_clip=False)
        xr = float(np.nanmax(x)) if x.size else 1.0
        for order, ls in ((1, ":"), (2, "--"), (3, "-.")):
            ax.plot(x, order * x, color="0.45", lw=0.9, ls=ls,
                    label=f"ω = {order}Ω" if order > 1 else "ω = Ω")
            # label where the line leaves the plotted box
            xe = min(xr, ytop / order) if order * xr > 0 else xr
            if xe > 0:
                ax.annotate(f"{order}×", (xe, order * xe), xytext=(-12, -10),
                            textcoords="offset points", fontsize=7, color="0.35")
        ax.set_ylim(0.0, ytop)
        if x.size:
            ax.set_xlim(float(np.nanmin(x)), xr * 1.08 if xr > 0 else 1.0)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(f"{c.name}: frequencies against speed ({c.model}, joint {c.joint}; "
                     f"{c.speed.size} speeds)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
        fig.tight_layout()
        figs[key] = fig
    return figs


# --- sweeps (flexsim.sweep.plot_sweep) -----------------------------------------------------

# KEY_UNITS, key_unit and axis_label live in flexsim.metrics (no matplotlib: the sweep's
# tables use them with --no-plots); re-exported here


def cell_edges(values, log: bool = False) -> np.ndarray:
    """Cell edges around sorted distinct ``values``: midpoints between neighbours (geometric
    midpoints with ``log``), the outer edges mirrored; one value gets ±10 % (or ±0.5)."""
    v = np.array(sorted(set(float(x) for x in values)), float)
    log = log and bool(np.all(v > 0))
    if v.size == 1:
        if log:
            return v[0] * np.array([0.9, 1.1])
        d = 0.1 * abs(v[0]) or 0.5
        return np.array([v[0] - d, v[0] + d])
    w = np.log(v) if log else v
    mid = 0.5 * (w[1:] + w[:-1])
    e = np.concatenate([[w[0] - (mid[0] - w[0])], mid, [w[-1] + (w[-1] - mid[-1])]])
    return np.exp(e) if log else e


def _t1_line(ax, T1: float, label: str) -> None:
    """The first natural period: red dashed with a white outline, visible on any colour."""
    import matplotlib.patheffects as pe

    ax.axvline(T1, color="C3", ls="--", lw=1.6, label=label, zorder=5,
               path_effects=[pe.Stroke(linewidth=3.2, foreground="w"), pe.Normal()])


def _flag_markers(ax, x, y, div, small, limit) -> None:
    """Small-motion cases (orange triangles, on their values) and diverged ones (red crosses,
    on their value or, without one, along the bottom of the axes)."""
    from matplotlib.transforms import blended_transform_factory

    x, y = np.asarray(x, float), np.asarray(y, float)
    fin = np.isfinite(y)
    s = small & fin & ~div
    if s.any():
        ax.plot(x[s], y[s], "^", color="C1", mec="k", mew=0.6, ms=8, ls="none", zorder=6,
                label=f"small-motion limit exceeded (tip/L > {limit:g})")
    d = div & fin
    if d.any():
        ax.plot(x[d], y[d], "X", color="C3", mec="k", mew=0.6, ms=8, ls="none", zorder=6,
                label="diverged")
    d = div & ~fin
    if d.any():
        tr = blended_transform_factory(ax.transData, ax.transAxes)
        ax.plot(x[d], np.full(d.sum(), 0.03), "X", color="C3", mec="k", mew=0.6, ms=8,
                ls="none", transform=tr, clip_on=False, zorder=6,
                label="diverged (no value; drawn at the bottom)")


def sweep_figures(sweep, store, T1: float | None = None) -> list[tuple[str, object]]:
    """The sweep figures, ``(file name, Figure)`` per metric of ``sweep.metrics``.

    One numeric key (or several, zip/random): the metric against the first key, cases joined
    for one key, points otherwise; a two-key numeric grid: a heatmap with cell edges halfway
    between the actual values (geometric for ``log:`` specs).  A categorical first key: bars
    (one case per category) or points, on a y axis that includes zero.  Diverged cases (red
    crosses) and small-motion ones (orange triangles) are marked and in the legend; ``T1``
    marks the first natural period on a maneuver-time axis.
    """
    from flexsim.metrics import SMALL_MOTION_LIMIT, metric_unit

    ids = np.flatnonzero(store.done)
    if not len(ids):
        return []
    keys = sweep.keys
    kinds = [v.kind for v in sweep.vary]
    labels = [sweep.labels(i) for i in ids]
    cols = [[lab[j] for lab in labels] for j in range(len(keys))]
    numeric = [all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in c)
               for c in cols]
    div = np.asarray(store.metrics["diverged"])[ids].astype(bool)
    small = np.asarray(store.metrics["small_motion_violated"])[ids].astype(bool)
    xlab = [axis_label(k, key_unit(k)) for k in keys]
    out = []
    for metric in sweep.metrics:
        if metric not in store.metrics:
            continue                    # a chain column of a study without that coordinate
        y = np.asarray(store.metrics[metric])[ids].astype(float)
        ylab = axis_label(metric, metric_unit(metric))
        if len(keys) == 2 and sweep.mode == "grid" and all(numeric):
            fig, ax = plt.subplots(figsize=(8.4, 5.4))
            xs = np.array(sorted(set(cols[0])), float)
            ys = np.array(sorted(set(cols[1])), float)
            Z = np.full((len(ys), len(xs)), np.nan)
            xv, yv = np.array(cols[0], float), np.array(cols[1], float)
            xi, yi = np.searchsorted(xs, xv), np.searchsorted(ys, yv)
            Z[yi, xi] = y
            logx, logy = kinds[0] == "log", kinds[1] == "log"
            cmap = plt.get_cmap("viridis").with_extremes(bad="0.8")
            im = ax.pcolormesh(cell_edges(xs, logx), cell_edges(ys, logy),
                               np.ma.masked_invalid(Z), shading="flat", cmap=cmap)
            if logx and np.all(xs > 0):
                ax.set_xscale("log")
            if logy and np.all(ys > 0):
                ax.set_yscale("log")
            fig.colorbar(im, ax=ax, label=ylab)
            _flag_markers(ax, xv, yv, div, small & ~div, SMALL_MOTION_LIMIT)
            ax.set_xlabel(xlab[0])
            ax.set_ylabel(xlab[1])
            if T1 is not None and keys[0] == "input.maneuver_time":
                _t1_line(ax, T1, f"first natural period T₁ = 2π/ω₁ = {T1:.3f} s")
            handles, labs = ax.get_legend_handles_labels()
            if np.isnan(Z).any():
                from matplotlib.patches import Patch

                handles.append(Patch(color="0.8"))
                labs.append("no value (diverged or not run)")
            if handles:
                ax.legend(handles, labs, fontsize=7, loc="upper center",
                          bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
            name = f"heatmap_{metric}.png"
        elif numeric[0]:
            fig, ax = plt.subplots(figsize=(7.6, 4.6))
            xv = np.array(cols[0], float)
            order = np.argsort(xv, kind="stable")
            fin = np.isfinite(y)
            joined = sweep.mode != "random" and len(keys) == 1
            good = order[fin[order] & ~div[order]]
            ax.plot(xv[good], y[good], "o-" if joined else "o", color="C0", ms=4, lw=1,
                    label="cases" if (div.any() or small.any()) else None)
            _flag_markers(ax, xv, y, div, small, SMALL_MOTION_LIMIT)
            if kinds[0] == "log" and np.all(xv > 0):
                ax.set_xscale("log")
            if T1 is not None and keys[0] == "input.maneuver_time":
                _t1_line(ax, T1, f"first natural period T₁ = 2π/ω₁ = {T1:.3f} s")
            ax.set_xlabel(xlab[0])
            ax.set_ylabel(ylab)
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
            name = f"{metric}_vs_{keys[0]}.png"
        else:
            fig, ax = plt.subplots(figsize=(7.6, 4.6))
            cats = list(dict.fromkeys(str(v) for v in cols[0]))
            pos = np.array([cats.index(str(v)) for v in cols[0]], float)
            fin = np.isfinite(y)
            single = len(cats) == len(pos)
            if single:
                ax.bar(pos[fin & ~div], y[fin & ~div], width=0.6, color="C0", zorder=2,
                       label="cases" if (div.any() or small.any()) else None)
            else:
                ok = fin & ~div
                ax.plot(pos[ok], y[ok], "o", color="C0", ms=6, ls="none", zorder=3,
                        label="cases" if (div.any() or small.any()) else None)
            _flag_markers(ax, pos, y, div, small, SMALL_MOTION_LIMIT)
            vals = y[fin]
            lo = min(0.0, float(vals.min())) if vals.size else 0.0
            hi = max(0.0, float(vals.max())) if vals.size else 1.0
            pad = 0.08 * (hi - lo) or 1.0
            ax.set_ylim(lo - (pad if lo < 0 else 0.0), hi + pad)
            ax.axhline(0.0, color="0.3", lw=0.8, zorder=1)
            ax.set_xticks(range(len(cats)), cats)
            ax.set_xlim(-0.6, len(cats) - 0.4)
            ax.set_xlabel(xlab[0])
            ax.set_ylabel(ylab)
            ax.grid(alpha=0.3, axis="y")
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
            name = f"{metric}_vs_{keys[0]}.png"
        ax.set_title(f"{sweep.name}: {metric}", fontsize=10)
        fig.tight_layout()
        out.append((name.replace("/", "_"), fig))
    return out
