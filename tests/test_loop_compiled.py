"""The compiled closed loop of sweeps (issue 26, item 6: ``flexsim.drivers.loop_compiled``)
against the numpy driver it replaces there (``run_chain_closed_loop``), the independent
reference: the same batches (gains stacked along the batch axis, as a gain sweep batches
them), every record of every case, over the laws, control models, feedbacks, delays, sensor
sets, noise and plant sizes the kernel covers, with cases that diverge alone and batches that
stop when every case has ended.

On this machine's numpy (``sums_match_numpy``: its BLAS sums in the orders the kernel
reproduces) the records are bit for bit the numpy driver's; elsewhere they must agree to
1e-11 of each record's scale — the numpy driver's own round-off between a case in a batch and
the case alone on the Fig. 11 loop, measured: 4.7e-12 of the state, 9.8e-12 of the torque
(this loop feeds the round-off back at the velocity gain C1 ≈ 1/h).  Then a sweep routes its
batches there and each row equals ``flexsim run``'s summary and estimates of the case at the
entry points' batched tolerance."""

from __future__ import annotations

import numpy as np
import pytest

import flexsim
import flexsim.drivers.loop_compiled as LC
from flexsim.drivers.closed_loop_chain import run_chain_closed_loop
from flexsim.scenario import load_scenario
from flexsim.sweep.kernel import _stacked_gains
from flexsim.system import build_system
from tests.conftest import ROOT

FIG11 = ROOT / "scenarios" / "closed_loop_fig11_modal3.yaml"
SHORT = "simulation.duration=0.2"
THETAS = ["initial.theta=[0.0]", "initial.theta=[0.001]", "initial.theta=[-0.002]",
          "initial.theta=[0.0005]", "initial.theta=[0.003]"]
WEIGHTS = [f"controller.weights.position={w:g}" for w in (1e4, 5e4, 2.5e5, 1e6, 3e6, 2e4)]

#: (scenario, overrides, the cases' values): every law, model, feedback, delay and sensor
#: kind the kernel covers; batches of 2 to 6 (OpenBLAS's edge rows: the last B mod 4 cases,
#: batches under 4)
COMBOS = [
    ("closed_loop_fig11_modal3", [], WEIGHTS[:5]),                    # the gain sweep
    ("closed_loop_fig11_modal3", ["links.0.modes=4"], THETAS[:3]),    # the modes variant
    ("closed_loop_fig11_modal3", ["links.0.modes=5"], WEIGHTS[:6]),
    ("closed_loop_fig11_modal3", ["simulation.dt=0.002"], WEIGHTS[:2]),   # the step variant
    ("closed_loop_fig11_modal3", ["simulation.dt=0.0005", "simulation.log_every=4"],
     THETAS[:4]),
    ("closed_loop_fig11_modal3", ["controller.model=top-row"], WEIGHTS[:4]),
    ("closed_loop_fig11_modal3", ["controller.model=rigid"], THETAS[:3]),
    ("closed_loop_fig11_modal3", ["controller.law=computed-torque", "controller.weights=null",
                                  "controller.omega=30"], THETAS),
    ("closed_loop_fig11_modal3", ["controller.law=computed-torque", "controller.weights=null",
                                  "controller.gains={C1: 40, C2: 400}",
                                  "controller.model=top-row"], THETAS[:2]),
    ("closed_loop_fig11_modal3", ["controller.delay_steps=0"], WEIGHTS[:3]),
    ("closed_loop_fig11_modal3", ["controller.delay_steps=2", "controller.sample_time=0.003"],
     WEIGHTS[:3]),
    ("closed_loop_fig11_modal3", ["controller.predict=false"], THETAS[:3]),  # all end: stop
    ("closed_loop_fig11_modal3", ["controller.feedback=joint"], THETAS[:3]),
    ("closed_loop_fig11_modal3", ["controller.modes=2"], WEIGHTS[:2]),
    ("closed_loop_fig11_modal3", ["links.0.modes=1", "controller.modes=1"], WEIGHTS[:3]),
    ("closed_loop_fig11_modal3", ["model.stiffening=false", "model.softening=true"],
     THETAS[:2]),
    ("closed_loop_fig11_modal3", ["sensors.0.noise=1e-4", "sensors.0.rate_noise=1e-3",
                                  "sensors.1.noise=1e-5", "sensors.3.rate_noise=2e-4",
                                  "sensors.0.resolution=1e-4"], WEIGHTS[:5]),
    ("closed_loop_fig9_rigid_frame", [], WEIGHTS[:3]),              # one sensor, rigid model
    ("closed_loop_fig10_modal1", [], THETAS[:4]),
    ("closed_loop_rigid_joint", [], THETAS[:3]),                   # no distributed sensors
    ("closed_loop_gentle_three_sensors", [], THETAS[:2]),
]

FIELDS = ("traj.X", "rigid.X", "traj.torque", "torque_computed", "est.y", "est.y_d", "q",
          "q_d", "y", "y_d", "traj.t")


def _batch(name: str, overrides: list[str], values: list[str]):
    path = ROOT / "scenarios" / f"{name}.yaml"
    loops = tuple(build_system(load_scenario(path, [SHORT, *overrides, v])).system
                  for v in values)
    return _stacked_gains(loops), np.concatenate([c.plant_system.x0 for c in loops])


def _field(res, name: str) -> np.ndarray:
    for part in name.split("."):
        res = getattr(res, part)
    return np.asarray(res)


def _assert_same(a, b, bits: bool) -> None:
    assert a.traj.n_done == b.traj.n_done
    np.testing.assert_array_equal(a.ended, b.ended)
    for name in FIELDS:
        u, v = _field(a, name), _field(b, name)
        assert u.shape == v.shape, name
        if bits:
            np.testing.assert_array_equal(u, v, err_msg=name)
            continue
        scale = np.where(np.isfinite(u), np.abs(u), 0.0).max(axis=0, keepdims=True)
        ok = (u == v) | (np.isnan(u) & np.isnan(v))
        err = np.where(ok, 0.0, np.abs(u - v))
        assert np.all(err <= 1e-11 * np.maximum(scale, 1e-300)), name


@pytest.mark.parametrize("name, overrides, values", COMBOS)
def test_compiled_loop_equals_the_numpy_driver(name, overrides, values):
    cl, x0 = _batch(name, overrides, values)
    assert LC.applies(cl)
    with np.errstate(all="ignore"):
        ref = run_chain_closed_loop(cl, x0, cl.n_steps, cl.record_every)
    got = LC.run_compiled_loop(cl, x0, cl.n_steps, cl.record_every)
    _assert_same(ref, got, LC.sums_match_numpy())


def test_the_combinations_reach_divergence_and_stop():
    """The table above holds batches in which some cases end alone while the others run to
    the end, and batches that stop early when every case has ended (the driver's rules)."""
    cl, x0 = _batch("closed_loop_fig11_modal3", ["links.0.modes=4"], THETAS[:3])
    alone = LC.run_compiled_loop(cl, x0, cl.n_steps, cl.record_every)
    assert alone.traj.n_done == cl.n_steps and (alone.ended >= 0).sum() in (1, 2)
    cl, x0 = _batch("closed_loop_fig11_modal3", ["controller.predict=false"], THETAS[:3])
    stop = LC.run_compiled_loop(cl, x0, cl.n_steps, cl.record_every)
    assert (stop.ended >= 0).all() and stop.traj.n_done == stop.ended.max() < cl.n_steps
    assert stop.traj.t.size == (stop.traj.n_done - 1) // cl.record_every + 1


def test_routing_is_one_predicate(monkeypatch):
    """The compiled loop takes the single link's loops of two or more cases once it is loaded,
    or once this process's closed-loop work pays for loading it (or for compiling it, a
    cold cache); a batch of one (what ``flexsim run`` runs) and the loops it does not cover
    (the chains, the nonlinear chain of the defaults, full actuation) stay on the numpy
    driver, and it refuses them when called directly."""
    cl, x0 = _batch("closed_loop_fig11_modal3", [], WEIGHTS[:2])
    assert not LC.compiled(cl, 1, 10**9)
    LC.run_compiled_loop(cl, x0, 1, 1)                    # loaded: every batch of two
    assert LC.compiled(cl, 2, 1)
    monkeypatch.setattr(LC, "_loaded", lambda: False)    # as in a process that has not
    monkeypatch.setattr(LC, "_rented", [0])              # loaded it yet
    monkeypatch.setattr(LC, "not_cached", lambda k: False)
    assert not LC.compiled(cl, 100, LC.LOAD_PAYS // 200)  # half of what pays for the load
    assert LC.compiled(cl, 100, LC.LOAD_PAYS // 200)      # the rest: it loads
    monkeypatch.setattr(LC, "_rented", [0])
    monkeypatch.setattr(LC, "not_cached", lambda k: True)   # a cold cache: the compile
    assert not LC.compiled(cl, 100, LC.LOAD_PAYS // 100)
    assert LC.compiled(cl, 1000, LC.COMPILE_PAYS // 1000)
    for name, ov in (("closed_loop_fig11_modal3", ["model.kinematics=exact",
                                                   "model.kinetic_energy=full",
                                                   "model.orientation_constraints=true"]),
                     ("closed_loop_two_link", []),
                     ("closed_loop_full_actuation", [])):
        other, x = _batch(name, ov, THETAS[:1] if name == "closed_loop_fig11_modal3" else
                          ["simulation.duration=0.2"])
        assert not LC.applies(other), name
        with pytest.raises(ValueError):
            LC.run_compiled_loop(other, x, other.n_steps, other.record_every)


def test_gain_sweep_rows_equal_flexsim_run(tmp_path, monkeypatch):
    """The Fig. 11 gain sweep with its estimates: the base cases and their variants (more
    modes, another step) run compiled, and every column equals the same sweep on the numpy
    driver (bit for bit where ``sums_match_numpy``).  Each row equals ``flexsim run`` of the
    case at the entry points' batched tolerance; an estimate is a difference of two runs (the
    step's ~1e-6 rad: to 1e-9 of itself; the model's variant on the defaults at the edge of
    stability amplifies the batch's round-off to 1e-4 of the estimate, the numpy driver's
    batches as well, measured)."""
    calls: list[int] = []
    orig = LC.run_compiled_loop

    def counted(cl, x0, *a, **k):
        calls.append(x0.shape[0])
        return orig(cl, x0, *a, **k)

    monkeypatch.setattr(LC, "run_compiled_loop", counted)
    monkeypatch.setattr(LC, "LOAD_PAYS", 0)          # small batches: compiled all the same
    monkeypatch.setattr(LC, "COMPILE_PAYS", 0)
    weights = (5e4, 2.5e5, 1e6)
    vary = ["controller.weights.position=" + ",".join(f"{w:g}" for w in weights)]
    flexsim.run_sweep(FIG11, tmp_path / "c", vary, [SHORT], workers=1, plots=False)
    assert calls.count(3) >= 3          # the cases, the modes and the step variants
    n_calls = len(calls)
    monkeypatch.setattr(LC, "MIN_CASES", 10**9)          # every batch on the numpy driver
    flexsim.run_sweep(FIG11, tmp_path / "n", vary, [SHORT], workers=1, plots=False)
    assert len(calls) == n_calls
    rows = flexsim.read_summary(tmp_path / "c" / "summary.h5")
    ref = flexsim.read_summary(tmp_path / "n" / "summary.h5")
    bits = LC.sums_match_numpy()
    for k, v in ref.items():
        if np.asarray(v).dtype.kind == "f":
            if bits:
                assert np.array_equal(rows[k], v, equal_nan=True), k
            else:
                np.testing.assert_allclose(rows[k], v, rtol=1e-9, atol=1e-12, err_msg=k)
    for i, w in enumerate(weights):
        j = int(np.flatnonzero(np.asarray(rows["case"]) == i)[0])
        s = flexsim.run(FIG11, [SHORT, f"controller.weights.position={w}"]).summary
        assert not rows["diverged"][j]
        for k in ("max_abs_tracking_error_rad", "rms_tracking_error_rad", "max_abs_torque_Nm",
                  "max_abs_tip_deflection_m", "work_end_J", "theta_end_rad"):
            np.testing.assert_allclose(rows[k][j], s[k], rtol=1e-9, atol=1e-12, err_msg=k)
        # the step's estimate, |θ_dt − θ_2dt|/15 ~ 6e-7 rad, is a difference of two runs that
        # agree with flexsim run's to a few ulps of a ~1-rad angle (the batch's BLAS sums in
        # another order): 1e-14 rad besides 1e-9 of itself (measured 8.7e-16 rad, 1.4e-9 of it,
        # on one install; 0.0273-rad scale: 1e-12 of the scaled value)
        for k, rel, ab in (("error_estimate_modes_angle_rad", 1e-9, 0.0),
                           ("error_estimate_modes_tip_m", 1e-9, 0.0),
                           ("error_estimate_dt_angle_rad", 1e-9, 1e-14),
                           ("error_estimate_dt_scaled", 1e-9, 1e-12),
                           ("error_estimate_model_angle_rad", 1e-3, 0.0)):
            assert s[k] > 0.0, k
            assert rows[k][j] == pytest.approx(s[k], rel=rel, abs=ab), k
