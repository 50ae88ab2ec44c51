"""flexsim.rk4.run_steps, the one fixed-step loop (issue 10): its records against closed forms,
and each option (the closed loop's sampler, the sweep's isolating check, the prescribed
motion's stop) against what it promises."""

from __future__ import annotations

import numpy as np

from flexsim.rk4 import integrate, run_steps


def _oscillator(w: np.ndarray):
    """ẍ = −w² x on a batch-last state [x; ẋ] (2, B)."""
    def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
        return np.stack([x[1], -(w**2) * x[0]])
    return f


def test_records_against_the_closed_form_and_fourth_order():
    w = np.array([1.0, 3.0])
    x0 = np.array([[1.0, 1.0], [0.0, 0.0]])
    errs = []
    for dt in (0.02, 0.01):
        n = int(round(2.0 / dt))
        t, X, n_done = integrate(_oscillator(w), x0, dt, n, record_every=5)
        assert n_done == n and t.size == n // 5 + 1 and X.shape == (t.size, 2, 2)
        np.testing.assert_allclose(t, 5 * dt * np.arange(t.size), rtol=0, atol=1e-12)
        errs.append(np.max(np.abs(X[:, 0] - np.cos(np.outer(t, w)))))
    assert errs[1] < 1e-5
    assert 14 < errs[0] / errs[1] < 18                 # 2⁴ = 16: fourth order


def _blow_up(after: float, col: int | None = None):
    """ẋ = 0 until t = after, then ẋ = inf (in column ``col`` only, or all)."""
    def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
        out = np.zeros_like(x)
        if t >= after:
            if col is None:
                out[:] = np.inf
            else:
                out[:, col] = np.inf
        return out
    return f


def test_divergence_stops_at_the_check_and_cuts_the_records():
    # non-finite from step 71 on; checks every max(record_every, 50) steps: found at 100
    t, X, n_done = integrate(_blow_up(0.0705), np.ones((1, 1)), 1e-3, 500, record_every=10)
    assert n_done == 100
    assert t.size == X.shape[0] == 11                  # records 0..100 (step 100 included)
    assert np.isfinite(X[:8]).all() and not np.isfinite(X[-1]).all()


def test_isolate_flags_the_failing_case_and_the_batch_goes_on():
    bad, done = np.zeros(3, bool), np.zeros(3, np.int64)
    rec: dict[int, np.ndarray] = {}
    res = run_steps(_blow_up(0.0705, col=1), np.ones((1, 3)), 1e-3, 200, 10,
                    lambda r, x: rec.__setitem__(r, x.copy()), divergence="isolate",
                    isolated=(bad, done))
    assert res.n_done == 200 and res.n_records == 21
    assert bad.tolist() == [False, True, False] and done[1] == 100
    assert np.all(rec[20][:, [0, 2]] == 1.0) and rec[20][0, 1] == 0.0   # zeroed, kept out


def test_sample_hook_runs_before_each_sampled_step_and_can_stop():
    """The sampler returns the right-hand side until the next sample (the input passed
    explicitly: here ẋ = u held over the sample, u = the sample's index) or None to stop."""
    seen = []

    def sample(k: int, t: float, x: np.ndarray):
        seen.append((k, round(t, 12)))
        if k >= 6:
            return None
        u = float(k)
        return lambda t, x, tm: np.full_like(x, u)

    rec: dict[int, np.ndarray] = {}
    res = run_steps(None, np.zeros((1, 1)), 0.1, 20, 1,
                    lambda r, x: rec.__setitem__(r, x.copy()), sample=sample, sample_every=3,
                    divergence="none")
    assert seen == [(0, 0.0), (3, 0.3), (6, 0.6)]
    assert res.n_done == 6 and res.n_records == 6 and sorted(rec) == list(range(6))
    # x grows by 0.1 u per step: 0 over steps 1-3 (u = 0), then 0.3 per step (u = 3)
    np.testing.assert_allclose([rec[r][0, 0] for r in range(6)], [0, 0, 0, 0, 0.3, 0.6],
                               atol=1e-12)


def test_stop_hook_records_the_stopping_state_as_one_more_record():
    rec: dict[int, np.ndarray] = {}

    def stop(s: int, x: np.ndarray):
        return "too far" if x[0, 0] > 1.55 else None

    def grow(t, x, tm):
        return np.ones_like(x)

    res = run_steps(grow, np.ones((1, 1)), 0.1, 100, 4,
                    lambda r, x: rec.__setitem__(r, x.copy()), stop=stop, divergence="none")
    # x = 1 + 0.1 s exceeds 1.55 at s = 6: records 0 (s=0), 1 (s=4), then the stopping state
    assert res.reason == "too far" and res.n_done == 6 and res.n_records == 3
    np.testing.assert_allclose(rec[2], [[1.6]], rtol=1e-12)
