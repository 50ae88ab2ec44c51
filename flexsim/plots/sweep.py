"""Sweep figures: metric maps and lines over the varied keys."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsim.plots.base import axis_label, key_unit, plt

# --- sweeps (flexsim.sweep.plot_sweep) -----------------------------------------------------

# KEY_UNITS, key_unit and axis_label live in flexsim.results.metrics (no matplotlib: the sweep's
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
    from flexsim.results.metrics import metric_unit

    ids = np.flatnonzero(store.done)
    if not len(ids):
        return []
    keys = sweep.keys
    labels = [sweep.labels(i) for i in ids]
    cols = [[lab[j] for lab in labels] for j in range(len(keys))]
    numeric = [all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in c)
               for c in cols]
    div = np.asarray(store.metrics["diverged"])[ids].astype(bool)
    small = np.asarray(store.metrics["small_motion_violated"])[ids].astype(bool)
    ctx = _Axes(keys, [v.kind for v in sweep.vary], cols,
                [axis_label(k, key_unit(k)) for k in keys], div, small, T1)
    out = []
    for metric in sweep.metrics:
        if metric not in store.metrics:
            continue                    # a chain column of a study without that coordinate
        y = np.asarray(store.metrics[metric])[ids].astype(float)
        ylab = axis_label(metric, metric_unit(metric))
        if len(keys) == 2 and sweep.mode == "grid" and all(numeric):
            fig, ax = _heatmap(ctx, y, ylab)
            name = f"heatmap_{metric}.png"
        elif numeric[0]:
            fig, ax = _against_key(ctx, y, ylab, sweep.mode != "random" and len(keys) == 1)
            name = f"{metric}_vs_{keys[0]}.png"
        else:
            fig, ax = _categories(ctx, y, ylab)
            name = f"{metric}_vs_{keys[0]}.png"
        ax.set_title(f"{sweep.name}: {metric}", fontsize=10)
        fig.tight_layout()
        out.append((name.replace("/", "_"), fig))
    return out


@dataclass(frozen=True)
class _Axes:
    """What every figure of ``sweep_figures`` is drawn from: the varied keys, their spec kinds
    (``log`` axes), the finished cases' values per key, the axis labels, the diverged and
    small-motion flags and the first natural period T1 (or None)."""

    keys: list
    kinds: list
    cols: list
    xlab: list
    div: np.ndarray
    small: np.ndarray
    T1: float | None


def _heatmap(c: _Axes, y: np.ndarray, ylab: str):
    """A two-key numeric grid: the metric as a heatmap (cell edges halfway between values)."""
    from flexsim.results.metrics import SMALL_MOTION_LIMIT

    fig, ax = plt.subplots(figsize=(8.4, 5.4))
    xs = np.array(sorted(set(c.cols[0])), float)
    ys = np.array(sorted(set(c.cols[1])), float)
    Z = np.full((len(ys), len(xs)), np.nan)
    xv, yv = np.array(c.cols[0], float), np.array(c.cols[1], float)
    xi, yi = np.searchsorted(xs, xv), np.searchsorted(ys, yv)
    Z[yi, xi] = y
    logx, logy = c.kinds[0] == "log", c.kinds[1] == "log"
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.8")
    im = ax.pcolormesh(cell_edges(xs, logx), cell_edges(ys, logy),
                       np.ma.masked_invalid(Z), shading="flat", cmap=cmap)
    if logx and np.all(xs > 0):
        ax.set_xscale("log")
    if logy and np.all(ys > 0):
        ax.set_yscale("log")
    fig.colorbar(im, ax=ax, label=ylab)
    _flag_markers(ax, xv, yv, c.div, c.small & ~c.div, SMALL_MOTION_LIMIT)
    ax.set_xlabel(c.xlab[0])
    ax.set_ylabel(c.xlab[1])
    if c.T1 is not None and c.keys[0] == "input.maneuver_time":
        _t1_line(ax, c.T1, f"first natural period T₁ = 2π/ω₁ = {c.T1:.3f} s")
    handles, labs = ax.get_legend_handles_labels()
    if np.isnan(Z).any():
        from matplotlib.patches import Patch

        handles.append(Patch(color="0.8"))
        labs.append("no value (diverged or not run)")
    if handles:
        ax.legend(handles, labs, fontsize=7, loc="upper center",
                  bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    return fig, ax


def _against_key(c: _Axes, y: np.ndarray, ylab: str, joined: bool):
    """A numeric first key: the metric against it (cases joined for one key)."""
    from flexsim.results.metrics import SMALL_MOTION_LIMIT

    div, small = c.div, c.small
    fig, ax = plt.subplots(figsize=(7.6, 4.6))
    xv = np.array(c.cols[0], float)
    order = np.argsort(xv, kind="stable")
    fin = np.isfinite(y)
    good = order[fin[order] & ~div[order]]
    ax.plot(xv[good], y[good], "o-" if joined else "o", color="C0", ms=4, lw=1,
            label="cases" if (div.any() or small.any()) else None)
    _flag_markers(ax, xv, y, div, small, SMALL_MOTION_LIMIT)
    if c.kinds[0] == "log" and np.all(xv > 0):
        ax.set_xscale("log")
    if c.T1 is not None and c.keys[0] == "input.maneuver_time":
        _t1_line(ax, c.T1, f"first natural period T₁ = 2π/ω₁ = {c.T1:.3f} s")
    ax.set_xlabel(c.xlab[0])
    ax.set_ylabel(ylab)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    return fig, ax


def _categories(c: _Axes, y: np.ndarray, ylab: str):
    """A categorical first key: bars (one case per category) or points, y axis through 0."""
    from flexsim.results.metrics import SMALL_MOTION_LIMIT

    div, small = c.div, c.small
    fig, ax = plt.subplots(figsize=(7.6, 4.6))
    cats = list(dict.fromkeys(str(v) for v in c.cols[0]))
    pos = np.array([cats.index(str(v)) for v in c.cols[0]], float)
    fin = np.isfinite(y)
    if len(cats) == len(pos):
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
    ax.set_xlabel(c.xlab[0])
    ax.set_ylabel(ylab)
    ax.grid(alpha=0.3, axis="y")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    return fig, ax
