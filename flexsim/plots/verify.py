"""Overlay of the modal and the exact engine (``flexsim verify``)."""

from __future__ import annotations

from pathlib import Path

from flexsim.results.log import Log
from flexsim.results.summary import vibration_energy


def plot_verify(modal: Log, exact: Log, title: str, stem: Path) -> list[Path]:
    """Overlay plots of the two engines (``flexsim.analysis.verify.write_verify``): frame
    angles, tip deflections, energy; ``title`` carries the name and the verdict."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flexsim.plots.base import finite_part, mark_divergence, save_figure

    m, e = finite_part(modal), exact      # a diverged modal run: up to where it diverged
    files = []
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    names = str(e.attrs.get("coordinates", "theta")).split(",")
    for c in range(e["theta"].shape[1]):
        lab = names[c] if c < len(names) else f"{c}"
        axes[0].plot(e["time"], e["theta"][:, c], "-", label=f"{lab} exact")
        axes[0].plot(m["time"], m["theta"][:, c], "--", label=f"{lab} modal")
    axes[0].set_ylabel("frame angle θ [rad]")
    for j in range(e["tip_deflection"].shape[1]):
        axes[1].plot(e["time"], e["tip_deflection"][:, j], "-", label=f"link {j + 1} exact")
        axes[1].plot(m["time"], m["tip_deflection"][:, j], "--", label=f"link {j + 1} modal")
    axes[1].set_ylabel("tip deflection [m]")
    axes[2].plot(e["time"], e["energy/work"], "-", label="work, exact")
    axes[2].plot(m["time"], m["energy/work"], "--", label="work, modal")
    axes[2].plot(e["time"], vibration_energy(e), "-", label="vibration energy, exact")
    axes[2].plot(m["time"], vibration_energy(m), "--", label="vibration energy, modal")
    axes[2].set_ylabel("energy [J]")
    axes[2].set_xlabel("time t [s]")
    for ax in axes:
        mark_divergence(ax, m)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(title)
    files.append(save_figure(fig, Path(f"{stem}_verify.png")))
    return files
