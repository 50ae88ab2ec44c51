"""Figures of a run log (PNG): Figs. 5-8 of the paper, the encoder angle, the tip.

Every plot module builds its figures first (``*_figures(log) -> dict[name, Figure]``, easy to
test: each axis has its labels) and then writes them as ``<stem>_<name>.png``
(``save_figures``).  Titles cite the paper's figures ("cf. Fig. 6") only for the paper's
scenarios (the scenario's ``source`` names Baruh & Tadikonda), not for a user's own.

Single link (``plot_log``): ``theta`` (frame angle θ, encoder q, rigid link, the target θ_f and
the maneuver time T labelled), ``theta_dot``, ``torque``, ``energy`` (work dashed on top of the
total energy; the vibration energy in its own panel) and ``tip`` (tip deflection against time and
the inertial tip path x–y).  Prescribed spin-up runs (``prescribed: spin-up``): ``speed``,
``torque`` (the drive torque), ``tip`` and ``energy`` (the vibration energy only; the drive's work
is almost all rigid-body kinetic energy) instead of θ growing to tens of radians.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import yaml  # noqa: E402

from flexsim.results.log import Log  # noqa: E402
from flexsim.results.metrics import KEY_UNITS, axis_label, key_unit  # noqa: E402, F401
from flexsim.results.outputs import atomic_write, output_set  # noqa: E402

FIGSIZE = (7.2, 4.5)


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` as PNG atomically (``flexsim.results.outputs.atomic_write``:
    temporary file, then rename; Ctrl-C leaves no partial file); close it."""
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), ".png")
    finally:
        plt.close(fig)


def save_figures(figs: dict, stem: Path) -> list[Path]:
    """Write each figure of ``figs`` (name -> Figure) as ``<stem>_<name>.png``; their paths.

    The figures are one set (``flexsim.results.outputs.output_set``): an error or Ctrl-C while
    any is drawn leaves every target as it was.  Every figure is closed, also when one of them
    fails to write."""
    stem = Path(stem)
    out = []
    try:
        with output_set():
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
    """Dotted vertical line at the maneuver time T (labelled for the legend); none when a
    diverged run stopped before T (``finite_part``: the x axis then spans the data only)."""
    T = maneuver_time(log)
    td = log.attrs.get("plot_diverged_at")
    if T is not None and (td is None or T <= float(td) + 1e-12):
        ax.axvline(T, color="0.45", lw=0.9, ls=":",
                   label=f"end of maneuver T = {T:.3g} s" if label else None)


def mark_divergence(ax, log: Log, label: bool = True) -> None:
    """A diverged run (``finite_part``): a red vertical line where it stopped, the x axis
    ending there."""
    td = log.attrs.get("plot_diverged_at")
    if td is None:
        return
    why = log.attrs.get("diverged_check") or "non-finite state"
    ax.axvline(float(td), color="C3", lw=1.2, ls="-",
               label=f"run diverged at t = {float(td):.4g} s ({why})" if label else None)
    t = np.asarray(log["time"])
    if t.size:
        ax.set_xlim(float(t[0]), max(float(td), float(t[-1])) * 1.02 or 1.0)


def time_axis(ax, log: Log, label: bool = True) -> None:
    mark_T(ax, log, label)
    mark_divergence(ax, log, label)
    ax.grid(alpha=0.3)
    ax.set_xlabel("time [s]")


def finite_part(log: Log) -> Log:
    """The part of a diverged log (``complete`` false) worth plotting: the records up to the
    first one where any dataset is non-finite or the tip has left twice the arm's reach (the
    numbers beyond are the blow-up, 1e75 and more), and no later than ``diverged_at``; the
    attribute ``plot_diverged_at`` says where it was cut (``mark_divergence`` draws it).  A
    complete log is returned as it is."""
    if bool(log.attrs.get("complete", True)):
        return log
    t = np.asarray(log["time"])
    n = t.size
    ok = np.ones(n, bool)
    for v in log.data.values():
        a = np.asarray(v)
        if a.ndim and a.shape[0] == n and a.dtype.kind == "f":
            ok &= np.isfinite(a.reshape(n, -1)).all(axis=1)
    tip = log.data.get("tip_position")
    if tip is not None and n:
        reach = max(float(np.linalg.norm(np.nan_to_num(tip[0]))), 1e-9)
        with np.errstate(invalid="ignore"):
            ok &= ~(np.linalg.norm(np.asarray(tip), axis=1) > 2.0 * reach)
        defl = log.data.get("tip_deflection")
        if defl is not None:
            with np.errstate(invalid="ignore"):
                ok &= ~(np.abs(np.asarray(defl)).reshape(n, -1).max(axis=1) > 2.0 * reach)
    da = log.attrs.get("diverged_at")
    if da is not None and np.isfinite(float(da)):
        ok &= t <= float(da) + 1e-12
    bad = np.flatnonzero(~ok)
    keep = int(bad[0]) if bad.size else n
    keep = max(keep, 1)
    data = {k: (np.asarray(v)[:keep] if np.ndim(v) and np.shape(v)[0] == n else v)
            for k, v in log.data.items()}
    at = float(da) if da is not None else float(t[min(keep, n - 1)])
    return Log(data, log.units, {**log.attrs, "plot_diverged_at": at})


def finish(fig, ax, log: Log, ylabel: str, what: str, figure: str | None = None, *,
           outside: bool = False, **legend_kw) -> object:
    """The common end of a one-axis figure against time: the y label, the title (citing the
    paper's ``figure`` for its scenarios), the time axis and the legend; returns the laid-out
    figure."""
    ax.set_ylabel(ylabel)
    title(ax, log, what, figure)
    time_axis(ax, log)
    legend(ax, outside=outside, **legend_kw)
    fig.tight_layout()
    return fig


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


def total_energy(log: Log) -> np.ndarray:
    """K + strain + gravity [J] along the run (``flexsim.model.energy``)."""
    return (np.asarray(log["energy/kinetic"]) + np.asarray(log["energy/strain"])
            + np.asarray(log["energy/gravity"]))


def vibration_energy(log: Log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vibration, strain, relative kinetic) energy [J] along the run: ``energy/vibration``,
    ``energy/strain`` and their difference, the kinetic energy relative to the best-fit rigid
    arm (``flexsim.model.energy``; all ≥ 0, the same definition for every engine)."""
    vib = np.asarray(log["energy/vibration"])
    strain = np.asarray(log["energy/strain"])
    return vib, strain, vib - strain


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


