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
        every = np.concatenate([c.in_plane.ravel(), c.out_of_plane.ravel(), [1.0]])
        top = np.nanmax(every[np.isfinite(every)]) * sc     # every requested mode is shown
        ytop = 1.08 * top
        ends = []                                           # (y at the curve's end, ...)
        for fam, data, style, col in (("in", c.in_plane, "-", "C0"),
                                      ("out", c.out_of_plane, "--", "C1")):
            for j in range(data.shape[1]):
                y = data[:, j] * sc
                ax.plot(x, y, style, color=col, lw=1.3,
                        label=(f"{'in-plane' if fam == 'in' else 'out-of-plane'} modes"
                               if j == 0 else None))
                ok = np.flatnonzero(np.isfinite(y))
                if ok.size:
                    ends.append((float(y[ok[-1]]), float(x[ok[-1]]), f"{fam} {j + 1}", col))
        _label_ends(ax, fig, ends, ytop)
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




def _label_ends(ax, fig, ends: list, ytop: float, fontsize: float = 7.0) -> None:
    """Name each curve at its right end, the labels pushed apart vertically so that no two
    overlap (at least 1.5 font heights between baselines, in the axes' scale), a thin leader
    from the curve's end to a label that had to move."""
    if not ends:
        return
    height_pt = ax.get_position().height * fig.get_figheight() * 72.0
    gap = 1.5 * fontsize / height_pt * ytop
    ends = sorted(ends)
    ys = [e[0] for e in ends]
    for i in range(1, len(ys)):
        ys[i] = max(ys[i], ys[i - 1] + gap)
    over = ys[-1] - (ytop - 0.5 * gap)
    if over > 0:                      # shift the stack down, keeping the gaps, not below 0
        ys = [max(y - over, gap * i) for i, y in enumerate(ys)]
        for i in range(1, len(ys)):
            ys[i] = max(ys[i], ys[i - 1] + gap)
    for (y0, x0, text, col), y in zip(ends, ys):
        ax.annotate(text, (x0, y0), xytext=(x0, y), textcoords="data", fontsize=fontsize,
                    color=col, ha="left", va="center", annotation_clip=False,
                    xycoords="data",
                    arrowprops=(dict(arrowstyle="-", color=col, lw=0.5)
                                if abs(y - y0) > 0.25 * gap else None))
