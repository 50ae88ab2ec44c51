"""Progress with % and ETA on a terminal, nothing on a pipe (issue 24, item 7)."""

from __future__ import annotations

import io

import numpy as np
from rich.console import Console
from typer.testing import CliRunner

import flexsim.cli as cli
from flexsim.cli import app
from flexsim.progress import phase, report, reporting
from flexsim.rk4 import integrate
from tests.conftest import ROOT, SEED


def test_reports_reach_the_sink_and_phases_map_them():
    got: list[float] = []
    report(0.5)                                   # no sink: nothing happens
    with reporting(got.append):
        report(0.25)
        with phase(0.5, 1.0):
            report(0.5)
        report(2.0)                               # clipped
    report(0.1)
    assert got == [0.25, 0.75, 1.0, 1.0]


def test_the_rk4_loop_reports_as_it_goes():
    """Every 50 steps (where it checks divergence anyway): fractions rising to 1."""
    got: list[float] = []
    with reporting(got.append):
        t, X, n = integrate(lambda t, x, tm: -x, np.ones((1, 1)), 1e-3, 1000, 10)
    assert n == 1000 and np.isclose(X[-1, 0, 0], np.exp(-1.0), rtol=1e-12)
    assert got == [k * 50 / 1000 for k in range(1, 21)]


def _closed_loop(tmp_path):
    return ["run", str(ROOT / "scenarios" / "closed_loop_fig10_modal1.yaml"), "--set",
            "simulation.duration=0.3", "--no-plots", "--out", str(tmp_path / "cl.h5")]


def test_nothing_on_a_pipe(tmp_path):
    r = CliRunner().invoke(app, _closed_loop(tmp_path))
    assert r.exit_code == 0, r.output
    assert "ETA" not in r.output and "simulating" not in r.output


def test_bar_with_percent_and_eta_on_a_terminal(tmp_path, monkeypatch):
    buf = io.StringIO()
    monkeypatch.setattr(cli, "err", Console(file=buf, force_terminal=True, width=120,
                                            color_system=None))
    monkeypatch.setattr(cli._Progress, "DELAY_S", 0.0)
    r = CliRunner().invoke(app, _closed_loop(tmp_path))
    assert r.exit_code == 0, r.output
    text = buf.getvalue()
    assert "simulating" in text and "%" in text and "ETA" in text


def test_verify_and_animate_report_progress(tmp_path):
    from flexsim.analysis.verify import verify
    from flexsim.api import simulate
    from flexsim.plots.animate import animate

    got: list[float] = []
    with reporting(got.append):
        verify(SEED, ["simulation.duration=0.3"], 0.05)
    assert got and got[-1] == 1.0 and all(0 <= f <= 1 for f in got)
    assert got[0] == 0.25                         # the modal run's phase (compiled: its end)
    assert any(0.25 < f < 1.0 for f in got)       # the exact engine's part reports as it goes
    log = simulate(SEED, ["simulation.duration=0.05"])
    got.clear()
    with reporting(got.append):
        animate(log, tmp_path / "a.gif", frames=5)
    assert got == [k / 5 for k in range(5)]
