"""Validity monitors (flexsim.results.monitors): each trips on a case built for it, quiet on the
seeds."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from flexsim.analysis.modes import in_plane_frequencies
from flexsim.build import build
from flexsim.drivers.simulate import simulate
from flexsim.results.log import Log, read_log
from flexsim.results.metrics import SMALL_MOTION_LIMIT
from flexsim.results.monitors import (
    INERTIA_RATIO_LIMIT,
    RK4_MARGIN_LIMIT,
    check_system,
    inertia_ratio,
    predicted_deviation,
)
from flexsim.scenario import load_scenario
from flexsim.sweep import SMALL_MOTION_LIMIT as SWEEP_LIMIT
from tests.conftest import ROOT

SC = ROOT / "scenarios"
SEEDS = sorted(SC.glob("seed_*.yaml"))


def test_one_small_motion_constant():
    assert SWEEP_LIMIT is SMALL_MOTION_LIMIT


@pytest.mark.parametrize("path", SEEDS, ids=[p.stem for p in SEEDS])
def test_quiet_on_the_seed_scenarios(path):
    """The model's own checks (Eq. 54 inertia, tip beyond 0.5 L, RK4 margin) stay quiet on the
    paper's maneuvers; the exact-engine calibrated "small motion:" warning (issue 11,
    tests/test_verify.py) speaks on all of them, since all reach 0.28-0.37 L."""
    system = build(load_scenario(path))
    rep = check_system(simulate(system), system)
    assert [w for w in rep.warnings if not w.startswith("small motion:")] == []
    assert [w for w in rep.warnings if w.startswith("small motion:")]
    assert not rep.diverged
    assert 0.4 < rep.min_inertia_ratio < 1.0 + 1e-12 and 0.2 < rep.max_tip_ratio < 0.4


def _synthetic(system, u: np.ndarray, th_d: float = 1.0) -> Log:
    """A log with prescribed modal histories u (R, N) of the seed link (for the formulas)."""
    t = np.arange(u.shape[0]) * 0.01
    w = u @ system.model.phi_tip[0]
    return Log({"time": t, "modal": u, "tip_deflection": w[:, None],
                "theta_dot": np.full((t.size, 1), th_d)}, {}, {"complete": True})


def test_inertia_ratio_trips_at_its_closed_form():
    """One mode: r = 1 + (m₁₁ − h₁₁) u² / I_1; choose u for r = 0.2 and check value and warning."""
    system = build(load_scenario(SC / "seed_open_loop.yaml", ["links.0.modes=1"]))
    ints = system.integrals
    u_star = np.sqrt((1 - 0.2) * ints.I_origin / (ints.h[0, 0] - ints.m[0, 0]))
    u = np.linspace(0.0, u_star, 11)[:, None]
    r = inertia_ratio(ints, u)
    np.testing.assert_allclose(r, 1 - 0.8 * (u[:, 0] / u_star) ** 2, rtol=1e-12)
    rep = check_system(_synthetic(system, u), system)
    assert rep.min_inertia_ratio == pytest.approx(0.2, rel=1e-12)
    assert any("(I_1 + (m − h)uu)/I_1" in w and f"< {INERTIA_RATIO_LIMIT:g}" in w
               for w in rep.warnings)


def test_inertia_ratio_trips_on_a_harder_maneuver():
    """The seed maneuver to θ_f = 4 rad in 1 s (twice the torque): r falls to 0.235."""
    system = build(load_scenario(SC / "seed_open_loop.yaml", ["input.theta_final=4.0"]))
    rep = check_system(simulate(system), system)
    assert rep.min_inertia_ratio < INERTIA_RATIO_LIMIT
    assert [w for w in rep.warnings if w.startswith("small motions: (I_1")]


def test_tip_ratio_trips():
    system = build(load_scenario(SC / "seed_open_loop.yaml", ["links.0.modes=1"]))
    L = float(system.model.length[0])
    u_tip = 0.6 * L / system.model.phi_tip[0, 0]  # |tip| = 0.6 L
    rep = check_system(_synthetic(system, np.array([[0.0], [0.5 * u_tip], [u_tip]])), system)
    assert rep.max_tip_ratio == pytest.approx(0.6, rel=1e-12)
    assert any(w.startswith("small motion: |tip deflection|/L reaches 0.6 ") for w in
               rep.warnings)
    # the one threshold of the run's warning and the sweep's flag: where the fit reaches 5 %
    assert predicted_deviation(SMALL_MOTION_LIMIT) == pytest.approx(0.05, rel=1e-12)
    assert not rep.diverged


def test_rk4_margin_uses_the_stiffened_frequency_at_peak_speed():
    """The seed link coasting at 20 rad/s with dt = 12 ms: dt·ω_max = 1.28 at rest (inside the
    margin), 1.93 with the stiffening at 20 rad/s (outside): only the stiffened check trips."""
    sc = load_scenario(SC / "seed_open_loop.yaml", [
        "input=null", "initial.theta_dot=[20.0]", "simulation.dt=0.012",
        "simulation.duration=0.6"])
    system = build(sc)
    rep = check_system(simulate(system), system)
    w = in_plane_frequencies(system.integrals, [0.0, 20.0], joint="free")[:, -1]
    assert 0.012 * w[0] < RK4_MARGIN_LIMIT < 0.012 * w[1]
    assert rep.peak_speed == pytest.approx(20.0, rel=1e-3)
    w_run = in_plane_frequencies(system.integrals, [rep.peak_speed], joint="free")[0, -1]
    assert rep.rk4_margin == pytest.approx(0.012 * w_run, rel=1e-12)
    assert [x for x in rep.warnings if x.startswith("RK4 stability")]
    slow = load_scenario(SC / "seed_open_loop.yaml", [
        "input=null", "initial.theta_dot=[1.0]", "simulation.dt=0.012",
        "simulation.duration=0.6"])
    system = build(slow)
    assert not check_system(simulate(system), system).warnings


def test_divergence_non_finite():
    system = build(load_scenario(SC / "seed_open_loop.yaml", ["links.0.modes=1"]))
    u = np.array([[0.0], [0.01], [np.nan], [np.nan]])
    rep = check_system(_synthetic(system, u), system)
    assert rep.diverged and rep.diverged_check == "non-finite state"
    assert rep.diverged_at == pytest.approx(0.02)


def test_cli_runaway_of_a_torque_driven_run_exits_3(tmp_path):
    """Conventional model coasting at 40 rad/s, above the pinned link's first frequency (15.8
    rad/s, test_modes): the deflection grows until it exceeds the link; the run stops there."""
    system = build(load_scenario(SC / "seed_open_loop.yaml"))
    w1 = in_plane_frequencies(system.integrals, [0.0], joint="free")[0, 0]
    assert 15 < w1 < 40
    out = tmp_path / "r.h5"
    r = subprocess.run([sys.executable, "-m", "flexsim.cli", "run", str(SC / "seed_open_loop.yaml"),
                        "--set", "input=null", "--set", "model.stiffening=false",
                        "--set", "model.softening=true",
                        "--set", "initial.theta_dot=[40.0]",
                        "--set", "initial.modal=[0.001,0.0,0.0]",
                        "--out", str(out), "--no-plots"], capture_output=True, text=True)
    assert r.returncode == 3
    errs = [x for x in r.stderr.splitlines() if x.startswith("error:")]
    assert len(errs) == 1 and "runaway" in errs[0]
    log = read_log(out)
    assert not log.attrs["complete"]
    t_end = log["time"][-1]
    assert log.attrs["diverged_at"] == pytest.approx(t_end)
    w = np.abs(log["tip_deflection"][:, 0])
    assert w[-1] > 3.657 and np.all(w[:-1] <= 3.657)
    # growth rate of the unstable mode: √(Ω² − ω_1²) (k − mΩ², free joint, f = 0)
    late = (w > 1e-2) & (w < 0.3)
    rate = np.polyfit(log["time"][late], np.log(w[late]), 1)[0]
    assert rate == pytest.approx(np.sqrt(40.0**2 - w1**2), rel=0.05)


def test_chain_monitors_quiet_on_shipped_and_trip_on_large_deflection(tmp_path):
    import json

    from typer.testing import CliRunner

    from flexsim.cli import app
    r = CliRunner().invoke(app, ["run", "scenarios/planar_two_link.yaml", "--no-plots", "--json",
                                 "--out", str(tmp_path / "a.h5")])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["monitor_max_tip_ratio"] < 0.05 and d["monitor_min_inertia_ratio"] > 0.99
    # the monitors are quiet; the truncation estimate is not (one mode fewer per link moves the
    # answer by 6 % of verify's scale, and verify measures 25 % against the exact engine)
    warned = [ln for ln in r.stderr.splitlines() if ln.startswith("warning")]
    assert [ln.split(":")[1].strip() for ln in warned] == ["modes"]
    # an initial deflection of link 1 of 0.21 L: the mass matrix loses most of its smallest
    # eigenvalue (reference: λ_min(M) evaluated directly below), and the inertia check fires
    from flexsim.build import build
    from flexsim.model.chain import mass_matrix
    from flexsim.scenario import load_scenario
    s = build(load_scenario("scenarios/planar_two_link.yaml"))
    u1 = float(0.21 * 1.8 / s.integrals[0].phi_E[0])
    y = np.zeros((1, s.model.n))
    y[0, 2] = u1
    ratio = np.linalg.eigvalsh(mass_matrix(s.model, y)[0])[0] / np.linalg.eigvalsh(
        mass_matrix(s.model, 0 * y)[0])[0]
    assert 0 < ratio < 0.25
    modal = [u1, 0, 0, 0, 0, 0]
    r = CliRunner().invoke(app, ["run", "scenarios/planar_two_link.yaml", "--no-plots", "--json",
                                 "--out", str(tmp_path / "b.h5"), "--set", f"initial.modal={modal}",
                                 "--set", "input=null", "--set", "simulation.duration=0.002"])
    assert r.exit_code in (0, 3), r.output
    assert f"λ_min(M)/λ_min(M at q = 0) falls to {ratio:.3g}" in r.stderr
    # and 0.3 L is outside the model altogether (M indefinite): a clean error naming the key
    r = CliRunner().invoke(app, ["run", "scenarios/planar_two_link.yaml", "--no-plots",
                                 "--out", str(tmp_path / "c.h5"),
                                 "--set", f"initial.modal={[u1 * 0.3 / 0.21, 0, 0, 0, 0, 0]}"])
    assert r.exit_code == 2 and r.stderr.startswith("error: initial.modal:"), r.output


def test_row_reductions_equal_numpys():
    """The monitors' column-by-column row reductions (``_rows_all``, ``_rows_max``) against
    numpy's ``all`` / ``max`` over axis 1: NaN, infinities and huge values in some rows, one
    to five columns, and no column (``all``: every row true)."""
    from flexsim.results.monitors import _rows_all, _rows_max

    rng = np.random.default_rng(3)
    for k in range(1, 6):
        a = rng.normal(size=(200, k)) * 1e3
        a[5, 0], a[17, k - 1], a[40, k // 2], a[41, 0] = np.nan, np.inf, -np.inf, 1e200
        np.testing.assert_array_equal(_rows_max(np.abs(a)), np.max(np.abs(a), axis=1))
        b = np.abs(a) < 1e100
        np.testing.assert_array_equal(_rows_all(b), b.all(axis=1))
        assert not _rows_all(b)[[5, 17, 40, 41]].any() and _rows_all(b).sum() == 196
    np.testing.assert_array_equal(_rows_all(np.zeros((7, 0), bool)), np.ones(7, bool))
