"""Every answer carries its own error (issue 23): the exact engine's discretisation estimate,
the modal engine's truncation estimate and the time-step estimate, each against a measured
error (a finer or better run as the reference), and the exact engine's fast integration
against the generic RK4 stepping of its dynamics.
"""

from __future__ import annotations

import numpy as np
import pytest

import flexsim
from flexsim.drivers.exact_run import build_exact_plant
from flexsim.drivers.simulate_chain import run_plant_batch
from flexsim.errors import ScenarioError
from flexsim.results import estimates as E
from flexsim.rk4 import integrate
from tests.conftest import ROOT

SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true", "links.0.shape=clamped-loaded"]


@pytest.mark.parametrize("name, overrides", [
    ("seed_open_loop", ["input.profile=bang-bang", "simulation.duration=0.2"]),
    ("spinup_6_stiffening", ["input.t_s=0.3", "simulation.duration=0.3"]),
    ("planar_two_link", ["simulation.duration=0.05"]),
    # a hub and joint friction (issue 21): the armature in ABA, the friction in the forces
    ("planar_two_link", ["simulation.duration=0.05", "links.0.hub_inertia=0.5",
                         "links.1.joint_damping=2.0"]),
])
def test_exact_fast_path_equals_stepping_its_dynamics(name, overrides):
    """``ExactPlant.integrate`` (inputs sampled beforehand; prescribed motion by two ABA passes
    per stage) against ``flexsim.rk4.integrate`` of the plant's ``dynamics`` (Pinocchio's ABA;
    prescribed: the CRBA solve of ``ExactPrescribedPlant.accelerations``)."""
    sc = flexsim.load_scenario(ROOT / "scenarios" / f"{name}.yaml",
                               ["model.engine=exact", *overrides])
    s = build_exact_plant(sc, [6] * len(sc.spec.links))
    fast = s.plant.integrate(s.torque, s.x0, s.dt, s.n_steps, 2)
    assert fast is not None
    t, X, n_done = integrate(s.plant.dynamics(s.torque), np.ascontiguousarray(s.x0.T), s.dt,
                             s.n_steps, 2)
    assert n_done == fast[3] == s.n_steps
    np.testing.assert_allclose(fast[0], t, rtol=0, atol=1e-12)
    scale = np.max(np.abs(X), axis=(0, 2))
    np.testing.assert_allclose(fast[1][:, 0, :], X[:, :, 0], rtol=0, atol=1e-10 * scale.max())
    traj = run_plant_batch(s.plant, s.torque, s.x0, s.dt, s.n_steps, 2)
    assert np.array_equal(traj.X, fast[1])     # the driver takes the fast path


def _exact_at(overrides: list[str], segments: int, extrapolate: bool = True):
    sc = flexsim.load_scenario(SEED, ["model.engine=exact", *overrides,
                                      f"model.segments={segments}",
                                      f"model.extrapolate={str(extrapolate).lower()}"])
    return flexsim.run(sc)


@pytest.mark.slow
@pytest.mark.parametrize("overrides", [
    # the seed maneuver's start (0.37 rad of joint bending under 785 N m)
    ["simulation.duration=0.5"],
    # the gentle maneuver
    ["input.theta_final=1.0", "input.maneuver_time=2.0", "simulation.duration=0.6"],
    # the versine torque, smoother
    ["input.profile=versine", "simulation.duration=0.5"],
])
def test_exact_estimate_bounds_its_measured_error(overrides):
    """The exact engine at 16 segments (Richardson of 8 and 16, estimated from 4, 8, 16)
    against a reference of 64 segments (Richardson of 32 and 64, 31-317× more accurate than
    the 16-segment answer, measured against 128): the estimate bounds the true error and is not
    20× too pessimistic.  Measured against 128: estimates 2.0-9.6× the true errors (angle),
    2.9-4.5× (tip)."""
    run = _exact_at(overrides, 16)
    ref = _exact_at(overrides, 64).log
    s = run.summary
    err_q = float(np.max(np.abs(run.log["q"] - ref["q"])))
    err_tip = float(np.max(np.linalg.norm(run.log["tip_position"] - ref["tip_position"],
                                          axis=-1)))
    assert err_q <= s["exact_error_estimate_angle_rad"] <= 20 * err_q
    assert err_tip <= s["exact_error_estimate_tip_m"] <= 20 * err_tip
    # the extrapolated answer is better than the raw finest run it comes from
    raw = _exact_at(overrides, 16, extrapolate=False).log
    assert np.max(np.abs(raw["q"] - ref["q"])) > 3 * err_q


def test_exact_engine_does_not_extrapolate_a_jumping_torque():
    """Bang-bang: the torque jumps at t = 0, T/2 and T and excites the highest segment modes;
    the levels 4, 8, 16 converge at order < 1.8 (measured 0.88), so Richardson is not applied,
    the answer is the finest run, and its estimate uses the observed order (it bounds the
    difference with a run of twice the segments: measured 3.2× that difference)."""
    ov = ["input.profile=bang-bang", "simulation.duration=0.5"]
    run = _exact_at(ov, 16)
    assert run.log.attrs["extrapolated"] is False or run.log.attrs["extrapolated"] == 0
    assert run.log.attrs["observed_order"] < 1.8
    assert any("order" in w for w in run.log.attrs["warnings"].splitlines())
    finer = _exact_at(ov, 32, extrapolate=False).log
    err = float(np.max(np.abs(run.log["q"] - finer["q"])))
    assert err <= run.summary["exact_error_estimate_angle_rad"]


def test_exact_default_refines_until_the_tolerance_is_met():
    """No ``model.segments``: levels 8, 16, 32, refined while the estimate misses
    ``model.tolerance``; a tolerance tighter than 64 segments can give warns."""
    ov = ["model.engine=exact", "simulation.duration=0.3"]
    loose = flexsim.run(SEED, [*ov, "model.tolerance.angle=0.5", "model.tolerance.tip=0.5"])
    assert loose.log.attrs["segment_levels"] == "8;16;32"
    assert loose.summary["exact_tolerance_met"] == 1.0
    tight = flexsim.run(SEED, [*ov, "model.tolerance.angle=1e-9", "model.max_segments=32"])
    assert tight.log.attrs["segment_levels"] == "8;16;32"       # 64 is beyond max_segments
    assert tight.summary["exact_tolerance_met"] == 0.0
    assert any("model.tolerance" in w for w in tight.log.attrs["warnings"].splitlines())


def _modal(overrides: list[str]):
    return flexsim.run(SEED, [*DEFAULTS, *overrides])


@pytest.mark.parametrize("modes, overrides, warns", [
    # the seed maneuver on the defaults: 3 modes are 57 mrad and 71 mm off the converged exact
    # engine (measured), 8 modes 1.35 mrad and 0.55 mm; the gentle maneuver with 3 modes
    # 1.3 mrad, 0.8 mm (issue 23's table)
    (3, [], True),
    (8, [], False),
    (3, ["input.theta_final=1.0", "input.maneuver_time=2.0"], False),
])
def test_truncation_estimate_warns_where_the_modes_are_too_few(modes, overrides, warns):
    run = _modal([f"links.0.modes={modes}", *overrides])
    s = run.summary
    assert (s["error_estimate_modes_scaled"] > 0.05) == warns
    assert any(w.startswith("modes:") for w in run.monitor_warnings) == warns
    assert "error_estimate_modes_scaled" in run.log.attrs


def test_truncation_estimate_bounds_the_error_against_more_modes():
    """3 and 5 modes against 10 (a reference whose own truncation is ~10× smaller than that of
    5 modes, measured against the exact engine): the estimate is above the error, within 5×."""
    ov = ["simulation.duration=1.5"]
    ref = _modal(["links.0.modes=10", "simulation.estimates=false", *ov]).log
    for n in (3, 5):
        run = _modal([f"links.0.modes={n}", *ov])
        err = float(np.max(np.abs(run.log["q"] - ref["q"])))
        est = run.summary["error_estimate_modes_angle_rad"]
        assert err <= est <= 5 * err, (n, err, est)


@pytest.mark.parametrize("dt", [0.004, 0.002])
def test_time_step_estimate_against_a_finer_step(dt):
    """The paper's seed link, RK4 at dt against dt/8 (4096× smaller error): the step-doubling
    estimate |f_dt − f_2dt| / 15 is within a factor 3 of the measured error."""
    ov = ["input.theta_final=1.0", "simulation.duration=1.0"]
    run = flexsim.run(SEED, [*ov, f"simulation.dt={dt}"])
    fine = flexsim.run(SEED, [*ov, f"simulation.dt={dt / 8}", "simulation.log_every=8",
                              "simulation.estimates=false"]).log
    err = float(np.max(np.abs(run.log["q"] - fine["q"])))
    est = run.summary["error_estimate_dt_angle_rad"]
    assert err / 3 <= est <= 3 * err, (err, est)


def test_exact_answer_is_the_one_every_entry_point_gives(tmp_path):
    """The converged judge through ``flexsim run`` and the API: the same numbers."""
    from typer.testing import CliRunner

    from flexsim.cli import app

    ov = ["model.engine=exact", "simulation.duration=0.2", "model.segments=8"]
    api = flexsim.run(SEED, ov).log
    args = ["run", str(SEED), "--out", str(tmp_path / "e.h5"), "--no-plots"]
    for o in ov:
        args += ["--set", o]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    cli = flexsim.read_log(tmp_path / "e.h5")
    assert np.array_equal(cli["q"], api["q"]) and np.array_equal(cli["tip_position"],
                                                                  api["tip_position"])
    assert cli.attrs["error_estimate_angle_rad"] == api.attrs["error_estimate_angle_rad"]


def test_converge_over_the_time_step_reports_the_step_estimate():
    """``flexsim converge --dt``: one row per step; the step estimate of each row falls as
    dt⁴ (RK4) and bounds the row's distance from the finest row's θ(T)."""
    from flexsim.analysis.converge import convergence

    rep = convergence(SEED, None, ["simulation.duration=1.2", "input.theta_final=1.0"],
                      dts=[0.004, 0.002, 0.001])
    est = rep.metrics["error_estimate_dt_angle_rad"]
    assert rep.dts == [0.004, 0.002, 0.001] and "error_estimate_dt_scaled" in rep.shown
    assert 10 < est[0] / est[1] < 25 and 10 < est[1] / est[2] < 25     # 2⁴ = 16
    th = rep.metrics["theta_at_T_rad"]
    assert abs(th[0] - th[2]) <= est[0]


def test_sweep_rows_carry_the_estimates_flexsim_run_gives(tmp_path):
    """A sweep's rows carry, by default, each open-loop case's ``error_estimate_*`` columns,
    those of ``flexsim run`` on that case (``--no-estimates``: none; a resume with the other
    option is refused, naming both); an exact-engine sweep carries the judge's own estimate
    in every row and reruns no case for the modal estimates."""
    ov = ["simulation.duration=0.4"]
    vary = ["input.theta_final=0.5,2.0"]
    flexsim.run_sweep(SEED, tmp_path / "n", vary, ov, workers=1, estimates=False)
    assert not any(k.startswith("error_estimate_")
                   for k in flexsim.read_summary(tmp_path / "n" / "summary.h5"))
    with pytest.raises(ScenarioError, match="written without estimates"):
        flexsim.run_sweep(SEED, tmp_path / "n", vary, ov, workers=1, resume=True)
    rep = flexsim.run_sweep(SEED, tmp_path / "m", vary, ov, workers=1)
    rows = flexsim.read_summary(tmp_path / "m" / "summary.h5")
    for name in ("modes", "dt", "model"):      # the sweep warns as each case's run warns
        sc = np.asarray(rows[f"error_estimate_{name}_scaled"])
        n_over = int((sc > (E.DT_WARN_SCALED if name == "dt" else E.WARN_SCALED)).sum())
        said = [w for w in rep.warnings if f"column error_estimate_{name}_scaled" in w]
        assert len(said) == (n_over > 0)
        assert not said or f"in {n_over} of {int(np.isfinite(sc).sum())} estimated" in said[0]
    assert any("column error_estimate_model_scaled" in w for w in rep.warnings)   # θ_f = 2
    for i, tf in enumerate((0.5, 2.0)):
        j = int(np.flatnonzero(np.asarray(rows["case"]) == i)[0])
        s = flexsim.run(SEED, [*ov, f"input.theta_final={tf}"]).summary
        for k in ("error_estimate_modes_angle_rad", "error_estimate_dt_scaled",
                  "error_estimate_model_angle_rad"):
            assert rows[k][j] == s[k], k
    ex = ["simulation.duration=0.1", "model.engine=exact", "model.segments=8"]
    import flexsim.system as S

    def no_rerun(scenario):
        raise AssertionError("an exact case is rerun for modal estimates")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(S, "build_system", no_rerun)
        flexsim.run_sweep(SEED, tmp_path / "e", vary, ex, workers=1)
    rows = flexsim.read_summary(tmp_path / "e" / "summary.h5")
    assert not any(k.startswith("error_estimate_") and np.isfinite(rows[k]).any()
                   for k in rows)
    s = flexsim.run(SEED, [*ex, "input.theta_final=2.0"]).summary
    j = int(np.flatnonzero(np.asarray(rows["case"]) == 1)[0])
    assert rows["exact_error_estimate_angle_rad"][j] == s["exact_error_estimate_angle_rad"]


def test_a_refused_variant_never_fails_the_run(monkeypatch):
    """The spin-up's 2·dt is beyond RK4's limit (refused as input), so its estimate runs at
    dt/2; were that refused too (a step cap), the run still succeeds, with no step estimate
    and a warning that says why."""

    path = ROOT / "scenarios" / "spinup_6_stiffening.yaml"
    ov = ["input.t_s=2.0", "simulation.duration=2.0"]
    ok = flexsim.run(path, ov)
    # measured at dt/2
    assert ok.diverged is None and ok.summary["error_estimate_dt_scaled"] >= 0.0
    monkeypatch.setattr(E, "half_dt_variant",
                        lambda spec: (["simulation.dt=-1.0"], 15 / 16, 1))
    res = flexsim.run(path, ov)
    assert res.diverged is None and np.isnan(res.summary["error_estimate_dt_scaled"])
    assert any(w.startswith("time step:") for w in res.monitor_warnings)


#: issue 23's time-step case: a three-link arm in a vertical plane on the defaults (three
#: clamped-loaded modes per link, exact kinematics), thin links whose stiffest coupled mode is
#: ω_max = 4173 rad/s (the issue's 4175), rest-to-rest torques designed for the rigid arm that
#: leave it raised at T = 1 s, where the run ends
THREE_LINK = """\
name: three-link-vertical
links:
""" + "".join("  - {length: 0.5, mass_per_length: 1.0, EI: 23.5}\n" for _ in range(3)) + """\
plane: vertical
gravity: 9.81
simulation: {duration: 0.5, dt: 0.0002}
input:
  - {profile: sine, theta_final: 1.0, maneuver_time: 0.5}
  - {profile: sine, theta_final: 0.5, maneuver_time: 0.5}
  - {profile: sine, theta_final: 0.5, maneuver_time: 0.5}
"""


@pytest.mark.slow
def test_three_link_arm_warns_at_0p2_ms_and_is_quiet_at_0p05_ms(tmp_path):
    """At dt = 0.2 ms (stability ratio 0.30) the coordinates are 0.18 rad and θ₁(T) 0.021 rad
    off the run at 0.05 ms, whose own error is 170× smaller (1.1 mrad against 0.025 ms,
    measured): the step estimate, taken against dt/2 this near RK4's limit, is within 1.5× of
    that error (measured 0.88×) and warns; at 0.05 ms it is quiet.  (A 0.5-s maneuver: the
    step error builds up as fast as in the 1-s one, at half the steps.)"""
    path = tmp_path / "three.yaml"
    path.write_text(THREE_LINK)
    coarse = flexsim.run(path)
    fine = flexsim.run(path, ["simulation.dt=0.00005"])
    s, f = coarse.summary, fine.summary
    assert abs(s["monitor_omega_max_rad_s"] - 4175.0) < 0.01 * 4175.0
    assert abs(s["theta1_at_T_rad"] - f["theta1_at_T_rad"]) > 0.01
    err = float(np.max(np.abs(coarse.log["q"] - fine.log["q"][::4])))
    est = s["error_estimate_dt_angle_rad"]
    assert err / 1.5 <= est <= 1.5 * err, (err, est)
    step = [w for w in coarse.monitor_warnings if w.startswith("time step:")]
    assert len(step) == 1 and "half the step" in step[0]
    assert f["error_estimate_dt_scaled"] < 0.01 < s["error_estimate_dt_scaled"]
    assert not any(w.startswith("time step:") for w in fine.monitor_warnings)


CLOSED = ROOT / "scenarios"


@pytest.mark.parametrize("name, dt", [("closed_loop_fig9_rigid_frame", 0.001),
                                      ("closed_loop_fig9_rigid_frame", 0.002),
                                      ("closed_loop_fig11_modal3", 0.001)])
def test_closed_loop_time_step_estimate_against_a_finer_step(name, dt):
    """A modal closed loop estimates its step error as an open loop does: at dt = 1 ms
    against 2·dt (the sample time h = 2 ms is a multiple of it), at dt = h against dt/2
    (2·dt is no divisor of h); within 1.5× of the error measured against dt/8 (measured:
    within 1 %)."""
    ov = ["simulation.duration=0.6", f"simulation.dt={dt}"]
    run = flexsim.run(CLOSED / f"{name}.yaml", ov)
    fine = flexsim.run(CLOSED / f"{name}.yaml", [*ov[:1], f"simulation.dt={dt / 8}",
                                                  "simulation.log_every=8",
                                                  "simulation.estimates=false"]).log
    err = float(np.max(np.abs(run.log["q"] - fine["q"])))
    est = run.summary["error_estimate_dt_angle_rad"]
    assert err / 1.5 <= est <= 1.5 * err, (err, est)


def test_closed_loop_truncation_probe_has_one_mode_more():
    """Closed loops are probed with one mode more per link (spillover): the Fig. 10 loop
    (one controlled mode of three) diverges with a fourth plant mode, and says so; the Fig. 9
    loop warns (6.4 %), rightly: against eight plant modes it is 0.18 rad off (16 %, measured).
    A closed loop on the exact plant reruns nothing (flexsim verify judges it)."""
    from flexsim.system import estimated_kind

    fig10 = flexsim.run(CLOSED / "closed_loop_fig10_modal1.yaml", ["simulation.duration=0.6"])
    assert np.isnan(fig10.summary["error_estimate_modes_scaled"])
    assert any(w.startswith("modes: the same run with one mode more") and "destabilises" in w
               for w in fig10.monitor_warnings)
    fig9 = flexsim.run(CLOSED / "closed_loop_fig9_rigid_frame.yaml")
    s = fig9.summary
    assert s["error_estimate_modes_scaled"] > 0.05
    assert any(w.startswith("modes: the estimated truncation error (the same run with one "
                            "mode more") for w in fig9.monitor_warnings)
    four = flexsim.run(CLOSED / "closed_loop_fig9_rigid_frame.yaml",
                       ["links.0.modes=4", "simulation.estimates=false"]).log
    full = float(np.max(np.abs(fig9.log["q"] - four["q"])))    # the variant keeps 400 records
    assert 0.95 * full <= s["error_estimate_modes_angle_rad"] <= full
    exact = flexsim.load_scenario(ROOT / "scenarios" / "control" / "exact_two_link.yaml")
    assert not estimated_kind(exact)


def test_closed_loop_sweep_rows_carry_estimates(tmp_path):
    """A closed-loop sweep with ``--no-estimates`` (``estimates=False``) or open loops only
    (``None``) estimates nothing; by default each row carries what ``flexsim run`` gives
    that case: the variants run
    batched with the weights along the batch axis, which matches the case alone to round-off
    (the closed-loop batch contract, 1e-12 of the angles, not bit for bit), so the estimate,
    a difference of two such runs of ~1e-6 rad, to 1e-9 of itself."""
    path = CLOSED / "closed_loop_fig9_rigid_frame.yaml"
    ov, vary = ["simulation.duration=0.3"], ["controller.weights.position=2.5e5,1e5"]
    flexsim.run_sweep(path, tmp_path / "d", vary, ov, workers=1, estimates=None)
    rows = flexsim.read_summary(tmp_path / "d" / "summary.h5")
    assert not any(k.startswith("error_estimate_") and np.isfinite(rows[k]).any()
                   for k in rows)
    flexsim.run_sweep(path, tmp_path / "e", vary, ov, workers=1)
    rows = flexsim.read_summary(tmp_path / "e" / "summary.h5")
    for i, w in enumerate((2.5e5, 1e5)):
        j = int(np.flatnonzero(np.asarray(rows["case"]) == i)[0])
        s = flexsim.run(path, [*ov, f"controller.weights.position={w}"]).summary
        for k in ("error_estimate_modes_angle_rad", "error_estimate_dt_scaled"):
            assert rows[k][j] == pytest.approx(s[k], rel=1e-9, abs=0.0), k
            assert s[k] > 0.0, k


def test_step_estimate_near_the_limit_takes_half_the_step_else_twice(monkeypatch):
    """The seed link at dt = 4 ms (stability ratio 0.15 > 0.125) is estimated against dt/2
    (the same |Δ|·16/15 as a run of its own at dt/2 gives; 70.6 µrad against 70.4 µrad
    measured at dt/8, where 2·dt gives 56.7); were dt/2 refused (a step cap), against 2·dt,
    quietly."""

    ov = ["input.theta_final=1.0", "simulation.duration=1.0", "simulation.dt=0.004"]
    run = flexsim.run(SEED, ov)
    assert run.summary["monitor_rk4_stability_ratio"] > E.DOUBLED_STEP_RATIO
    half = flexsim.run(SEED, [*ov[:2], "simulation.dt=0.002", "simulation.log_every=2",
                              "simulation.estimates=false"]).log
    d = float(np.max(np.abs(run.log["q"] - half["q"])))
    assert run.summary["error_estimate_dt_angle_rad"] == pytest.approx(d * 16 / 15, rel=0.02)
    monkeypatch.setattr(E, "half_dt_variant",
                        lambda spec: (["simulation.dt=-1.0"], 15 / 16, 1))
    res = flexsim.run(SEED, ov)
    assert 0.5 * d < res.summary["error_estimate_dt_angle_rad"] < 1.5 * d   # 0.86 d measured
    assert not any(w.startswith("time step:") for w in res.monitor_warnings)


def test_batched_sweep_estimates_on_the_defaults_equal_flexsim_run(tmp_path, monkeypatch):
    """On the defaults (the nonlinear chain's batches) the ``--estimates`` variants run as
    batches (``flexsim.sweep.estimates``), never case by case, and every row's columns equal
    ``flexsim run``'s bit for bit (a batched case gives the bits of its run alone)."""
    import flexsim.sweep.execute as X

    def no_serial(sweep, ids):
        raise AssertionError(f"cases {list(ids)} rerun one by one")

    monkeypatch.setattr(X, "_estimate_rows", no_serial)
    ov = ["simulation.duration=0.4", "model.kinematics=exact", "model.kinetic_energy=full",
          "model.orientation_constraints=true"]
    vary = ["input.theta_final=0.5,2.0,3.0"]
    rep = flexsim.run_sweep(SEED, tmp_path / "b", vary, ov, workers=1, estimates=True,
                            plots=False)
    rows = flexsim.read_summary(tmp_path / "b" / "summary.h5")
    for i, tf in enumerate((0.5, 2.0, 3.0)):
        j = int(np.flatnonzero(np.asarray(rows["case"]) == i)[0])
        s = flexsim.run(SEED, [*ov, f"input.theta_final={tf}"]).summary
        for k in ("error_estimate_modes_angle_rad", "error_estimate_modes_tip_m",
                  "error_estimate_dt_angle_rad", "error_estimate_dt_scaled"):
            assert rows[k][j] == s[k] and s[k] > 0.0, k
        # a run on the defaults has no paper-model estimate (``flexsim run`` leaves it out):
        # NaN in the sweep's column, and no warning that its variant was lost
        assert "error_estimate_model_scaled" not in s
        assert np.isnan(rows["error_estimate_model_scaled"][j])
    assert not any("does not run to its end" in w for w in rep.warnings), rep.warnings


def test_sweep_warns_of_an_estimate_variant_lost_where_it_ran(tmp_path):
    """Where the variant of an estimate ran and did not reach its end, the sweep says so, in
    how many cases, as ``flexsim run`` says so of each (the Fig. 11 loop: on the defaults,
    its model variant diverges)."""
    path = ROOT / "scenarios" / "closed_loop_fig11_modal3.yaml"
    ov = ["simulation.duration=0.6"]
    one = flexsim.run(path, ov)
    assert np.isnan(one.summary["error_estimate_model_scaled"])
    assert any(w.startswith("paper's model:") and "does not run to its end" in w
               for w in one.monitor_warnings)
    rep = flexsim.run_sweep(path, tmp_path / "f", ["controller.weights.position=2e5,3e5"],
                            ov, workers=1, estimates=True, plots=False)
    lost = [w for w in rep.warnings if "does not run to its end" in w]
    assert len(lost) == 1 and lost[0].startswith("paper's model") and " in 2 of 2 " in lost[0]


@pytest.mark.parametrize("scenario", ["seed_open_loop.yaml", "planar_two_link.yaml"])
def test_batched_sweep_estimates_on_the_papers_model_equal_flexsim_run(tmp_path, monkeypatch,
                                                                       scenario):
    """The paper model's fast paths (the single link's and the chain's batches) keep logs
    with the monitors' attributes, so their ``--estimates`` variants (the model variant on
    the defaults included) run batched too, and every row equals ``flexsim run``'s: bit for
    bit on the single link, to round-off on the chain."""
    import flexsim.sweep.execute as X

    def no_serial(sweep, ids):
        raise AssertionError(f"cases {list(ids)} rerun one by one")

    monkeypatch.setattr(X, "_estimate_rows", no_serial)
    path = ROOT / "scenarios" / scenario
    ov = ["simulation.duration=0.3"]
    key = "input.maneuver_time" if scenario.startswith("seed") else "input.0.amplitude"
    values = (0.8, 1.0) if scenario.startswith("seed") else (60.0, 90.0)
    vary = [f"{key}={values[0]},{values[1]}"]
    flexsim.run_sweep(path, tmp_path / "p", vary, ov, workers=1, estimates=True, plots=False)
    rows = flexsim.read_summary(tmp_path / "p" / "summary.h5")
    for i, v in enumerate(values):
        j = int(np.flatnonzero(np.asarray(rows["case"]) == i)[0])
        s = flexsim.run(path, [*ov, f"{key}={v}"]).summary
        keys = [k for k in s if k.startswith("error_estimate_")]
        assert {"error_estimate_modes_scaled", "error_estimate_dt_scaled"} <= set(keys)
        for k in keys:     # (a paper chain's batch runs chain.rhs on the batch axis, a run
            # the compiled kernel: the same trajectories to ~1e-15 rad, test_sweep_kinds; an
            # estimate is a difference of two such runs)
            assert rows[k][j] == (s[k] if scenario.startswith("seed")
                                  else pytest.approx(s[k], rel=1e-9, abs=1e-13)), k


def test_sweep_estimates_run_on_the_workers_and_equal_flexsim_run(tmp_path, monkeypatch):
    """With a pool the estimates' variants run in the workers beside their batches
    (``execute._batch_task``), not in the parent afterwards: the parent never calls
    ``estimate_rows``, and every row's columns equal ``flexsim run``'s bit for bit (the
    seed link on the paper's model, three batches on two workers)."""
    import flexsim.sweep.execute as X

    def not_here(sweep, res):
        raise AssertionError("estimates computed in the parent")

    monkeypatch.setattr(X, "_estimates_of", not_here)   # (the spawned workers keep theirs)
    path = ROOT / "scenarios" / "seed_open_loop.yaml"
    ov = ["simulation.duration=0.3"]
    values = (0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
    vary = ["input.maneuver_time=" + ",".join(map(str, values))]
    rep = flexsim.run_sweep(path, tmp_path / "w", vary, ov, workers=2, batch_size=2,
                            estimates=True, plots=False)
    assert rep.n_batches == 3
    rows = flexsim.read_summary(tmp_path / "w" / "summary.h5")
    for i, v in enumerate(values):
        j = int(np.flatnonzero(np.asarray(rows["case"]) == i)[0])
        s = flexsim.run(path, [*ov, f"input.maneuver_time={v}"]).summary
        keys = [k for k in s if k.startswith("error_estimate_")]
        assert {"error_estimate_modes_scaled", "error_estimate_dt_scaled"} <= set(keys)
        for k in keys:
            assert rows[k][j] == s[k], k


def test_sweep_modes_warning_gives_flexsim_runs_advice_open_loop_or_loop(tmp_path):
    """An open-loop sweep's truncation warning gives ``flexsim run``'s advice (add modes),
    not the closed loops' (spillover; their modes variant has one mode more): a sweep of
    the seed link on the defaults with 3 modes warns as each of its runs does."""
    from flexsim.results import estimates as E
    from flexsim.sweep.estimates import estimate_warnings

    path = ROOT / "scenarios" / "seed_open_loop.yaml"
    ov = [*E.PHYSICS_MODEL, "simulation.duration=0.2"]
    one = flexsim.run(path, [*ov, "input.theta_final=1"])
    w1 = [w for w in one.monitor_warnings if w.startswith("modes:")]
    assert len(w1) == 1 and w1[0].endswith(E.ADVICE["modes"])
    rep = flexsim.run_sweep(path, tmp_path / "s", ["input.theta_final=1,2"], ov, workers=1,
                            estimates=True, plots=False)
    ws = [w for w in rep.warnings if w.startswith("modes:")]
    assert len(ws) == 1 and ws[0].endswith(": " + E.ADVICE["modes"]), ws
    assert E.LOOP_MODES_ADVICE not in ws[0]
    m = {k: np.array([0.0, 0.0]) for k in E.estimate_names("modes")}
    m["error_estimate_modes_scaled"] = np.array([0.01, 0.2])
    loop = estimate_warnings(m, np.array([True, True]), loop=True)
    assert len(loop) == 1 and loop[0].endswith(": " + E.LOOP_MODES_ADVICE)


def test_a_variant_runs_no_rigid_arm_and_reads_the_same_log():
    """An estimate's variant (``system._variant``) is built without the rigid arm beside it
    (``ChainSystem.rigid_arm``: only its q, tip position and tip deflection are read): its log
    has no ``rigid/`` datasets, and every dataset the estimates read equals the same run's
    with the rigid arm, bit for bit."""
    from dataclasses import replace

    from flexsim.scenario import load_scenario
    from flexsim.system import _built_parts, run_kind

    sc = load_scenario(SEED, DEFAULTS + ["simulation.duration=0.2"])
    kind, system, *_ = _built_parts(sc)
    assert system.rigid_arm is False
    bare = kind.simulate(system)
    full = kind.simulate(replace(system, rigid_arm=True))
    assert "rigid/theta" not in bare.data and "rigid/theta" in full.data
    assert run_kind(sc).name == kind.name
    for k in ("q", "tip_position", "tip_deflection", "time"):
        assert np.array_equal(bare[k], full[k]), k
    assert kind.summary(bare)["max_abs_tip_deflection_m"] == \
        kind.summary(full)["max_abs_tip_deflection_m"]
