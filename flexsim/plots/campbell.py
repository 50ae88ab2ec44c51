"""The Campbell diagram (``flexsim modes``)."""

from __future__ import annotations

import numpy as np

from flexsim.plots.base import plt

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


