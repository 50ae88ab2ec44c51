"""Output that drops nothing (issue 24, item 3): full numbers at 80 columns, Campbell axes and
labels for every mode, diverged runs plotted up to where they diverged, a diverged judge in
``verify`` explained (exit 3), warnings in ``--json``."""

from __future__ import annotations

import dataclasses
import io
import json
from collections import Counter

import numpy as np
from matplotlib.text import Text
from rich.console import Console
from rich.table import Table
from typer.testing import CliRunner

import flexsim
from flexsim.cli import app
from flexsim.plots.base import finite_part, plt
from flexsim.plots.single_link import log_figures
from flexsim.report import full_width
from tests.conftest import ROOT, SEED

FIG2 = ROOT / "scenarios" / "fig2_arm.yaml"


def test_modes_table_prints_full_numbers_at_80_columns():
    """14 columns (fig2: 6 in-plane, 6 out-of-plane): every frequency in full, as --json has
    it to 5 digits; before, rich cut them to "18…" at 80 columns."""
    args = ["modes", str(FIG2), "--speed", "0,10", "--no-plots"]
    r = CliRunner().invoke(app, args, env={"COLUMNS": "80"})
    assert r.exit_code == 0, r.output
    assert "…" not in r.stdout
    d = json.loads(CliRunner().invoke(app, args + ["--json"]).stdout)
    for row in d["in_plane"] + d["out_of_plane"]:
        for v in row:
            assert f"{v:.5g}" in r.stdout, v


def test_tables_fold_on_a_narrow_terminal():
    t = Table(title="wide")
    for j in range(14):
        t.add_column(f"column {j}", justify="right")
    t.add_row(*[f"{1234.5678 + j:.8g}" for j in range(14)])
    buf = io.StringIO()
    con = Console(file=buf, width=80, force_terminal=True, color_system=None)
    assert full_width(t, con) is None          # on a terminal: folded to its width
    con.print(t)
    text = buf.getvalue()
    assert "…" not in text and max(len(ln) for ln in text.splitlines()) <= 80
    # every digit of the headers and cells is printed (folded over lines, none cut)
    cells = [f"column {j}" for j in range(14)] + [f"{1234.5678 + j:.8g}" for j in range(14)]
    assert Counter(ch for ch in text if ch.isdigit()) == Counter(
        ch for c in cells for ch in c if ch.isdigit())


def test_campbell_covers_every_mode_with_labels_apart():
    from flexsim.analysis.modes import campbell
    from flexsim.plots.campbell import campbell_figures

    c = campbell(flexsim.load_scenario(FIG2), np.array([0.0, 10.0, 20.0]))
    fig = campbell_figures(c)["campbell"]
    ax = fig.axes[0]
    top = np.nanmax(np.concatenate([c.in_plane.ravel(), c.out_of_plane.ravel()]))
    assert ax.get_ylim()[1] >= top                  # mode "in 6" at ~1900 rad/s is drawn
    fig.canvas.draw()
    labels = [a for a in ax.texts if a.get_text().startswith(("in ", "out "))]
    assert len(labels) == c.in_plane.shape[1] + c.out_of_plane.shape[1] == 12
    boxes = [Text.get_window_extent(a) for a in labels]     # the text, not its leader
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not boxes[i].overlaps(boxes[j]), (labels[i].get_text(),
                                                     labels[j].get_text())
    plt.close(fig)


def test_diverged_run_plots_the_finite_part_and_marks_it():
    """A log that blows up (1e75, then NaN) at t = 0.03 s of a T = 1 s maneuver: the plots
    end there, with finite axes and the divergence marked."""
    log = flexsim.simulate(SEED, ["simulation.duration=0.05"])
    t = log["time"]
    k = int(np.searchsorted(t, 0.03))
    data = {key: np.array(v, copy=True) for key, v in log.data.items()}
    for key in ("theta", "tip_deflection", "modal", "tip_position", "energy/kinetic"):
        data[key][k:] = 1e75
        data[key][k + 3:] = np.nan
    bad = flexsim.results.log.Log(data, log.units, {**log.attrs, "complete": False})
    part = finite_part(bad)
    assert part.attrs["plot_diverged_at"] == t[k] and len(part["time"]) == k
    figs = log_figures(part)
    for name in ("theta", "tip", "energy"):
        ax = figs[name].axes[0]
        assert ax.get_xlim()[1] < 0.035 and max(abs(v) for v in ax.get_ylim()) < 1e3, name
        assert any("diverged" in h for h in ax.get_legend_handles_labels()[1]), name
    for f in figs.values():
        plt.close(f)
    assert finite_part(log) is log                   # a complete log is left alone


def test_verify_on_a_diverged_judge_says_why_and_exits_3(tmp_path, monkeypatch):
    import flexsim.analysis.verify as fv

    real = fv.verify(SEED, ["simulation.duration=0.02"], 0.05)
    judged = dataclasses.replace(real, deviations=(),
                                 exact_diverged="non-finite state at t = 0.014 s")
    monkeypatch.setattr(fv, "verify", lambda *a, **k: judged)
    args = ["verify", str(SEED), "--out", str(tmp_path / "v"), "--no-plots"]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 3
    assert "the exact engine (the judge) diverged: non-finite state at t = 0.014 s" in r.output
    assert "NOT within" not in r.output and "max/scale" not in r.output
    r = CliRunner().invoke(app, args + ["--json"])
    d = json.loads(r.stdout.strip().splitlines()[0])
    assert r.exit_code == 3 and d["exact_diverged"].startswith("non-finite")
    assert isinstance(d["warnings"], list)
    assert any("before the maneuver time" in w for w in d["warnings"])   # 0.02 s < T = 1 s


def test_json_of_linearize_and_modes_carries_the_warnings(tmp_path):
    """A raised arm under gravity is not an equilibrium: linearize warns, also in --json."""
    two = str(ROOT / "scenarios" / "planar_two_link.yaml")
    args = ["linearize", two, "--set", "plane=vertical", "--set", "gravity=9.81", "--set",
            "initial.theta=[0.5, 0.5]", "--out", str(tmp_path / "lin.h5"), "--json"]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert d["equilibrium"] is False
    assert any("equilibrium" in w for w in d["warnings"])
    r = CliRunner().invoke(app, ["modes", str(SEED), "--speed", "0,1", "--no-plots", "--json"])
    assert isinstance(json.loads(r.stdout)["warnings"], list)
