"""Figures of a chain run: joint angles, tip deflections, torques, energy, deformed-arm strip.

``joints``: two panels, the absolute frame angles θ_j (with the rigid arm under the same
torques) and the encoder readings (relative joint angles, Eq. 27); legends outside the data.
``energy``: the work of the joint torques (dashed, on top) against the energy change; with modal
damping, the energy dissipated W − ΔE; below, the vibration energy (strain + kinetic energy
relative to the best-fit rigid arm, ``flexsim.model.energy``).  ``snapshots``: the deformed
arm at six times, deflections multiplied by the factor stated in the title (a power-of-ten
multiple of 1, 2 or 5 chosen so that the largest tip deflection shows as about 10 % of the
arm's length; 1 when the deflections are already that large).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexsim.plots.base import (
    finish,
    legend,
    plt,
    save_figures,
    scenario_data,
    time_axis,
    title,
    total_energy,
    vibration_energy,
)
from flexsim.results.log import Log

SHOW_FRACTION = 0.10   # the exaggerated max deflection as a fraction of the arm length


def _links(log: Log):
    """(modes per link [(in-plane, out-of-plane|None)], link integrals) from the scenario."""
    from flexsim.build_chain import link_data
    from flexsim.errors import ScenarioError
    from flexsim.scenario import ScenarioSpec

    data = scenario_data(log)
    try:
        spec = ScenarioSpec.model_validate(data)
    except Exception as exc:  # pydantic's ValidationError and friends
        raise ScenarioError("LOG", f"the log's scenario text does not load: {exc}") from None
    return link_data(spec)


def _arm_shapes(log: Log, times: np.ndarray, n_points: int = 41, scale: float = 1.0,
                inertial: bool = False) -> list[np.ndarray]:
    """Deformed centre lines (n_l·n_points, 3) at the given times (nearest record), from the modes.

    Default: in the plane of the links (frame F_ψ), in-plane deflections only, to scale.
    ``scale`` multiplies the deflections (exaggeration).  ``inertial=True`` adds the
    out-of-plane deflections and turns the arm by the base angle ψ about the vertical y axis
    (x towards −z): the inertial 3-D shape.
    """
    from flexsim.model.chain import _rot_z

    modes, ints = _links(log)
    t = np.asarray(log["time"])
    theta = np.asarray(log["theta"])
    modal = np.asarray(log["modal"])
    n_l = len(ints)
    base = theta.shape[1] > n_l
    shapes = []
    for tk in np.atleast_1d(times):
        i = int(np.argmin(np.abs(t - tk)))
        th = theta[i, -n_l:]
        mod = modal[i]
        origin = np.zeros(3)
        pts = []
        qi = 0
        for j, ((my, mz), L) in enumerate(zip(modes, ints)):
            q = mod[qi:qi + L.N_y + L.N_z]
            qi += L.N_y + L.N_z
            x = np.linspace(L.x_B, L.x_E, n_points)
            wy = q[:L.N_y] @ my.phi(x) if L.N_y else 0 * x
            wz = (q[L.N_y:] @ mz.phi(x) if (inertial and L.N_z and mz is not None) else 0 * x)
            body = np.stack([x - L.x_B, scale * (wy - wy[0]), scale * (wz - wz[0])], axis=-1)
            R = _rot_z(np.array([th[j]]))[0]
            p = origin + body @ R.T
            pts.append(p)
            origin = p[-1]
        sh = np.concatenate(pts)
        if inertial and base:
            c, s = np.cos(theta[i, 0]), np.sin(theta[i, 0])
            sh = np.stack([c * sh[:, 0] + s * sh[:, 2], sh[:, 1], -s * sh[:, 0] + c * sh[:, 2]],
                          axis=-1)
        shapes.append(sh)
    return shapes


def nice_factor(x: float) -> float:
    """The largest of 1, 2, 5 × 10^k not above x; 1 for x ≤ 1 (never shrink)."""
    if not np.isfinite(x) or x <= 1.0:
        return 1.0
    e = np.floor(np.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10**e <= x:
            return float(m * 10**e)
    return float(10**e)


def exaggeration(log: Log, lengths: list[float] | None = None, out_of_plane: bool = False
                 ) -> float:
    """Deflection factor so that the largest tip deflection shows as ~10 % of the arm length."""
    if lengths is None:
        lengths = [float(L.get("length", 0.0)) for L in scenario_data(log).get("links") or []]
    total = float(sum(lengths)) if lengths else 0.0
    w = np.abs(np.asarray(log["tip_deflection"]))
    if out_of_plane and "tip_deflection_out" in log.data:
        w = np.maximum(w, np.abs(np.asarray(log["tip_deflection_out"])))
    peak = float(np.nanmax(w)) if w.size else 0.0
    if total <= 0 or peak <= 0 or not np.isfinite(peak):
        return 1.0
    return nice_factor(SHOW_FRACTION * total / peak)


def _names(log: Log) -> list[str]:
    return [s for s in str(log.attrs.get("coordinates", "")).split(",") if s]


def _sym(name: str) -> str:
    return {"psi": "ψ"}.get(name, name.replace("theta", "θ"))


def _finish_two(fig, a1, a2, log: Log) -> object:
    """Two stacked panels against time: time axes, legends outside, one time label."""
    for ax in (a1, a2):
        time_axis(ax, log, label=ax is a1)
        legend(ax, outside=True)
    a1.set_xlabel("")
    fig.tight_layout()
    return fig


def _joints_figure(log: Log) -> object:
    t = log["time"]
    names = _names(log)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9.0, 6.6), sharex=True)
    for c, nm in enumerate(names):
        col = f"C{c}"
        a1.plot(t, log["theta"][:, c], color=col, lw=1.6, label=f"{_sym(nm)} (flexible)")
        a1.plot(t, log["rigid/theta"][:, c], "--", color=col, lw=0.9,
                label=f"{_sym(nm)}, rigid arm")
        enc = "ψ" if nm == "psi" else f"q{c + (0 if 'psi' in names else 1)}"
        a2.plot(t, log["q"][:, c], color=col, lw=1.3, label=f"encoder {enc}")
    a1.set_ylabel("absolute frame angle [rad]")
    title(a1, log, "frame angles (absolute, from the horizontal)")
    a2.set_ylabel("encoder angle [rad]")
    a2.set_title("encoders: relative joint angles θ_j − θ_{j−1} + slopes (Eq. 27)",
                 fontsize=9)
    return _finish_two(fig, a1, a2, log)


def _tip_figure(log: Log) -> object:
    t = log["time"]
    fig, ax = plt.subplots(figsize=(9.0, 4.5))
    for j in range(log["tip_deflection"].shape[1]):
        ax.plot(t, log["tip_deflection"][:, j], color=f"C{j}", label=f"link {j + 1}, in-plane")
        if "tip_deflection_out" in log.data and np.any(log["tip_deflection_out"][:, j]):
            ax.plot(t, log["tip_deflection_out"][:, j], "--", color=f"C{j}",
                    label=f"link {j + 1}, out-of-plane")
    return finish(fig, ax, log, "tip deflection [m]", "tip deflections (each in its link frame)",
                  outside=True)


def _torque_figure(log: Log) -> object:
    t = log["time"]
    fig, ax = plt.subplots(figsize=(9.0, 4.5))
    for c, nm in enumerate(_names(log)):
        ax.plot(t, log["torque"][:, c], color=f"C{c}", label=f"T_{_sym(nm)}")
    return finish(fig, ax, log, "torque [N m]", "joint torques", outside=True)


def _damped(log: Log) -> bool:
    return any(float((L or {}).get("damping") or 0.0) > 0
               for L in scenario_data(log).get("links") or [])


def _energy_figure(log: Log) -> object:
    t = log["time"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9.0, 6.6), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 2]})
    E = total_energy(log)
    W = np.asarray(log["energy/work"])
    a1.plot(t, E - E[0], color="C0", lw=3.2, alpha=0.55, label="energy change ΔE = Δ(K + V)",
            zorder=2)
    a1.plot(t, W, color="k", lw=1.2, ls="--", label="work W of the joint torques", zorder=3)
    if _damped(log):
        a1.plot(t, W - (E - E[0]), color="C3", lw=1.3, label="dissipated by damping W − ΔE",
                zorder=4)
    a1.set_ylabel("energy [J]")
    title(a1, log, "work and energy")
    vib, strain, k_rel = vibration_energy(log)
    a2.plot(t, vib, color="C3", lw=1.5, label="vibration energy (sum)")
    a2.plot(t, strain, color="C2", ls="--", lw=1.0, label="strain ½qᵀkq")
    a2.plot(t, k_rel, color="C4", ls=":", lw=1.0, label="kinetic relative to the best-fit "
            "rigid arm")
    a2.set_ylabel("energy [J]")
    return _finish_two(fig, a1, a2, log)


def _snapshot_figure(log: Log, n: int = 6) -> object:
    t = np.asarray(log["time"])
    times = np.linspace(t[0], t[-1], n)
    _, ints = _links(log)
    lengths = [float(L.x_E - L.x_B) for L in ints]
    k = exaggeration(log, lengths)
    shapes = _arm_shapes(log, times, scale=k)
    plain = _arm_shapes(log, times, scale=0.0) if k != 1.0 else None
    cols = 3
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.3 * rows + 0.6), sharex=True,
                             sharey=True, squeeze=False)
    allpts = np.concatenate([s[:, :2] for s in shapes] + [np.zeros((1, 2))])
    lo, hi = allpts.min(0), allpts.max(0)
    span = float(max(hi - lo)) * 0.55 or 1.0
    mid = 0.5 * (lo + hi)
    for a, ax in enumerate(axes.ravel()):
        if a >= n:
            ax.set_visible(False)
            continue
        if plain is not None:
            ax.plot(plain[a][:, 0], plain[a][:, 1], "-", color="0.7", lw=1.0,
                    label="undeformed (frames)")
        ax.plot(shapes[a][:, 0], shapes[a][:, 1], "-", color="C0", lw=2.2,
                label=f"deformed, deflections ×{k:g}")
        ax.plot([0], [0], "ko", ms=4)
        ax.set_title(f"t = {times[a]:.3g} s", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(mid[0] - span, mid[0] + span)
        ax.set_ylim(mid[1] - span, mid[1] + span)
        ax.grid(alpha=0.3)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7, loc="best")
    scale_txt = f"deflections ×{k:g}" if k != 1.0 else "deflections to scale"
    fig.suptitle(f"{log.attrs.get('name', '')}: deformed arm in its plane ({scale_txt}, "
                 "in-plane bending)", fontsize=10)
    fig.tight_layout()
    return fig


def chain_figures(log: Log) -> dict:
    """The chain figures of ``log`` (name -> matplotlib Figure), not yet written."""
    figs = {"joints": _joints_figure(log), "tip": _tip_figure(log),
            "torque": _torque_figure(log), "energy": _energy_figure(log)}
    if "modal" in log.data:        # the snapshots need the modal coordinates
        figs["snapshots"] = _snapshot_figure(log)
    return figs


def plot_chain(log: Log, stem: Path) -> list[Path]:
    """Write ``<stem>_{joints,tip,torque,energy,snapshots}.png`` (no snapshots for a log without
    modal coordinates); return their paths."""
    return save_figures(chain_figures(log), Path(stem))
