"""Issue 21, item 4: closed-loop metrics that tell the truth.

References: hand-made logs with known tip angles, vibrations and torques (closed forms), the
rigid two-link arm's end point L1 e(θ1) + L2 e(θ2), and Fig. 9's numbers quoted in the issue
(8e-5 rad frame error hiding 0.26 rad of tip-angle error and 0.83 m of vibration).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexsim.results.log import Log
from flexsim.results.loop_metrics import LOOP_METRICS, loop_metrics
from flexsim.results.metrics import LOOP_METRICS as LEAF_LOOP_METRICS
from flexsim.results.metrics import metric_unit

ROOT = Path(__file__).resolve().parents[1]


def test_tables_agree():
    assert LOOP_METRICS == LEAF_LOOP_METRICS
    assert all(metric_unit(k) == u for k, u in LOOP_METRICS.items())


def test_metrics_of_a_hand_made_log():
    t = np.linspace(0.0, 2.0, 2001)
    L, A, w = 2.0, 0.01, 4 * np.pi   # two periods in the residual window
    th_a = 0.5 * t                                   # reference
    miss = 0.02 * np.sin(3 * t)                      # the tip lags the reference by this angle
    tip = np.stack([L * np.cos(th_a + miss), L * np.sin(th_a + miss), 0 * t], axis=1)
    tipa = np.stack([L * np.cos(th_a), L * np.sin(th_a), 0 * t], axis=1)
    defl = A * np.sin(w * t)[:, None]
    tau = np.full((t.size, 1), 3.0)
    qd = np.full((t.size, 1), -2.0)
    q = (th_a + 0.001)[:, None]
    log = Log({"time": t, "reference/theta": th_a[:, None], "q": q, "q_dot": qd,
               "tip_position": tip, "reference/tip_position": tipa, "tip_deflection": defl,
               "torque": tau}, {}, {"maneuver_time": 0.6})
    m = loop_metrics(log)
    assert m["max_abs_encoder_error_rad"] == pytest.approx(0.001, rel=1e-9)
    assert m["max_abs_tip_angle_error_rad"] == pytest.approx(np.max(np.abs(miss)), rel=1e-9)
    assert m["residual_window_s"] == pytest.approx(1.5)
    win = t >= 1.5 - 1e-12
    assert m["residual_tip_vibration_m"] == pytest.approx(np.max(np.abs(defl[win])))
    assert m["residual_tip_vibration_rms_m"] == pytest.approx(A / np.sqrt(2), rel=2e-3)
    assert m["control_effort_N2m2s"] == pytest.approx(9.0 * 2.0, rel=1e-12)
    assert m["control_energy_J"] == pytest.approx(6.0 * 2.0, rel=1e-12)
    # the reference still running at the end: the window starts at its end
    log.attrs["maneuver_time"] = 1.8
    assert loop_metrics(log)["residual_window_s"] == pytest.approx(1.8)


def test_fig9_frame_error_hides_tip_error():
    import flexsim
    from flexsim.results.summary import loop_summary

    log = flexsim.simulate(ROOT / "scenarios" / "closed_loop_fig9_rigid_frame.yaml")
    s = loop_summary(log)
    th_a = log["reference/theta"][:, 0]
    L = 3.657
    np.testing.assert_allclose(log["reference/tip_position"][:, :2],
                               np.stack([L * np.cos(th_a), L * np.sin(th_a)], axis=1))
    assert s["max_abs_tracking_error_rad"] < 1e-4
    assert s["max_abs_tip_angle_error_rad"] == pytest.approx(0.26, abs=0.01)
    assert s["residual_tip_vibration_m"] == pytest.approx(0.83, abs=0.01)


def test_two_link_reference_tip_is_the_rigid_arm():
    import flexsim

    log = flexsim.simulate(ROOT / "scenarios" / "closed_loop_two_link.yaml",
                           ["simulation.duration=0.2"])
    r = log["reference/theta"]
    pa = 1.8 * np.stack([np.cos(r[:, 0]) + np.cos(r[:, 1]), np.sin(r[:, 0]) + np.sin(r[:, 1])],
                        axis=1)
    np.testing.assert_allclose(log["reference/tip_position"][:, :2], pa, atol=1e-12)
