"""The compiled whole integration of the modal chain (``flexsim.model.chain_numba.integrate``,
``ChainPlant.integrate``, routed by ``simulate_chain.run_plant_batch``) against the numpy path:
``chain.rhs`` stepped by ``flexsim.rk4.integrate`` and the torques stacked at the record times.

Equality is to round-off (≤ 1e-12 of each block's largest value: y, ẏ, W), the step count and
the cut after a divergence exactly; anything the kernel does not evaluate falls back to the
numpy path (tested that it does)."""

from __future__ import annotations

import numpy as np
import pytest

from flexsim.build import build
from flexsim.build_chain import JointInputs
from flexsim.controllers.profiles import NoInput, Profile, TableProfile
from flexsim.drivers import simulate_chain
from flexsim.drivers.simulate_chain import compiled_plant_batch, run_plant_batch
from flexsim.model import chain_numba
from flexsim.model.chain import chain_model
from flexsim.model.plant import ChainPlant
from flexsim.rk4 import integrate
from flexsim.scenario import load_scenario
from tests.conftest import ROOT


def _system(name: str, *sets: str):
    return build(load_scenario(ROOT / "scenarios" / f"{name}.yaml", list(sets)))


def _numpy_path(plant, torque, x0, dt, n_steps, re):
    """What ``run_plant_batch`` did before the kernel: rhs stepped by rk4.integrate."""
    with np.errstate(all="ignore"):
        t, X, n_done = integrate(plant.dynamics(torque), np.ascontiguousarray(x0.T), dt,
                                 n_steps, re)
    tau = np.stack([torque(ti, ti + 0.5 * dt) for ti in t])
    return t, X.transpose(0, 2, 1), tau, n_done


def _assert_same(res, ref, n: int, tol: float = 1e-12) -> None:
    t, X, tau, n_done = res
    t0, X0, tau0, n0 = ref
    assert n_done == n0
    np.testing.assert_array_equal(t, t0)
    assert X.shape == X0.shape and tau.shape == tau0.shape
    fin = np.isfinite(X0)
    np.testing.assert_array_equal(np.isfinite(X), fin)
    for sl in (slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + 1)):
        a, b, f = X[..., sl], X0[..., sl], fin[..., sl]
        scale = np.max(np.abs(b[f]), initial=0.0)
        assert np.max(np.abs(a[f] - b[f]), initial=0.0) <= tol * scale
    np.testing.assert_allclose(tau, tau0, rtol=1e-14, atol=0.0)


CASES = {
    "fig2": ("fig2_arm", ()),
    "fig2-no-payload-damped": ("fig2_arm", ("payload=null", "links.0.damping=0.05",
                                            "links.1.damping=0.02")),
    "fig2-no-gravity": ("fig2_arm", ("gravity=0",)),
    "fig2-bang-none-versine": ("fig2_arm", ("input.0.profile=bang-bang",
                                            "input.0.maneuver_time=0.01", "input.1=null",
                                            "input.2.profile=versine",
                                            "input.2.maneuver_time=0.02")),
    "fig2-designed-table": ("fig2_arm", ("input.0.amplitude=null", "input.0.theta_final=0.2",
                                         "input.0.maneuver_time=0.02")),
    "planar": ("planar_two_link", ()),
    "planar-vertical-out-of-plane": ("planar_two_link", (
        "plane=vertical", "gravity=9.81", "links.0.modes_out=2", "links.0.EI_out=900")),
    "planar-free-motion": ("planar_two_link", ("input=null", "initial.theta_dot=[1.0, -0.5]",
                                               "model.stiffening=false")),
}


@pytest.mark.parametrize("key", list(CASES))
def test_kernel_equals_numpy_path(key):
    name, sets = CASES[key]
    s = _system(name, "simulation.duration=0.03", *sets)
    re = 7 if "damped" in key else 1
    plant = s.plant
    res = plant.integrate(s.torque, s.x0, s.dt, s.n_steps, re)
    assert res is not None
    _assert_same(res, _numpy_path(plant, s.torque, s.x0, s.dt, s.n_steps, re), s.model.n)


def test_batch_per_case_profiles_states_and_links():
    # three cases: their own amplitudes, times and initial states; then per-case link data
    s = _system("planar_two_link", "simulation.duration=0.02")
    x0 = np.repeat(s.x0, 3, axis=0)
    x0[:, s.model.theta_index[0]] = [0.0, 0.4, -0.3]
    x0[1, s.model.n + s.model.theta_index[1]] = 2.0
    torque = JointInputs((Profile("sine", np.array([60.0, -20.0, 5.0]), np.array([1.0, 0.5, 0.02])),
                          Profile("bang-bang", np.array([15.0, 3.0, -8.0]),
                                  np.array([0.01, 0.004, 1.0]))))
    plant = s.plant
    res = plant.integrate(torque, x0, s.dt, s.n_steps, 2)
    _assert_same(res, _numpy_path(plant, torque, x0, s.dt, s.n_steps, 2), s.model.n)
    stiff = _system("planar_two_link", "links.0.EI=1500", "links.1.mass_per_length=3.0")
    model = chain_model([list(s.integrals), list(stiff.integrals), list(s.integrals)], False,
                        0.0)
    plant = ChainPlant(model)
    res = plant.integrate(torque, x0, s.dt, s.n_steps, 2)
    _assert_same(res, _numpy_path(plant, torque, x0, s.dt, s.n_steps, 2), model.n)


def test_three_links_with_base_rotation():
    s = _system("fig2_arm")
    I1, I2 = s.integrals
    model = chain_model([[I1, I2, I2]], True, 9.81)
    x0 = np.zeros((1, 2 * model.n + 1))
    x0[0, model.theta_index] = [0.5, 0.2, -0.1]
    torque = JointInputs(tuple(Profile("sine", np.array([a]), np.array([0.5]))
                               for a in (3.0, 6.0, 2.0, 1.0)))
    plant = ChainPlant(model)
    res = plant.integrate(torque, x0, 1e-4, 200, 3)
    _assert_same(res, _numpy_path(plant, torque, x0, 1e-4, 200, 3), model.n)


def test_user_table_and_bare_profiles():
    s = _system("planar_two_link", "simulation.duration=0.01")
    table = TableProfile(np.array([0.0, 0.002, 0.0045, 0.0045, 0.008]),
                         np.array([0.0, 30.0, -10.0, 5.0, 0.0]))
    for torque in (JointInputs((table, NoInput())), table,
                   Profile("versine", np.array([40.0]), np.array([0.006]))):
        res = s.plant.integrate(torque, s.x0, s.dt, s.n_steps, 3)
        ref = _numpy_path(s.plant, torque, s.x0, s.dt, s.n_steps, 3)
        _assert_same(res, ref, s.model.n)


def test_divergence_stops_and_cuts_as_rk4_integrate():
    s = _system("planar_two_link", "input.0.amplitude=10000", "simulation.duration=0.06")
    res = s.plant.integrate(s.torque, s.x0, s.dt, s.n_steps, 3)
    ref = _numpy_path(s.plant, s.torque, s.x0, s.dt, s.n_steps, 3)
    assert ref[3] < s.n_steps and not np.isfinite(ref[1]).all()
    _assert_same(res, ref, s.model.n)
    # in a batch the first failing case stops every case at that check (rk4.integrate)
    x0 = np.repeat(s.x0, 2, axis=0)
    torque = JointInputs((Profile("sine", np.array([60.0, 1e4]), np.array([1.0, 1.0])),
                          Profile("sine", np.array([15.0]), np.array([1.0]))))
    with pytest.raises(ValueError):     # np.stack of (2,) and (1,): the numpy path refuses too
        torque(0.0, 0.0)
    torque = JointInputs((torque.profiles[0], Profile("sine", np.array([15.0, 15.0]),
                                                      np.array([1.0, 1.0]))))
    res = s.plant.integrate(torque, x0, s.dt, s.n_steps, 3)
    _assert_same(res, _numpy_path(s.plant, torque, x0, s.dt, s.n_steps, 3), s.model.n)
    assert np.isfinite(res[1][:, 0]).all()


def test_parallel_kernel_equals_serial_bit_for_bit():
    s = _system("fig2_arm")
    B = chain_numba.PARALLEL_MIN_CASES + 1
    rng = np.random.default_rng(5)
    x0 = np.repeat(s.x0, B, axis=0)
    x0[:, s.model.theta_index] += 0.1 * rng.normal(size=(B, 2))
    A = 4.0 * (1.0 + rng.random(B))
    torque = JointInputs((Profile("sine", A, np.ones(B)),) + s.torque.profiles[1:])
    torque = JointInputs(tuple(p if isinstance(p, Profile) and p.A.size == B else
                               Profile(p.kind, np.repeat(p.A, B), np.repeat(p.T, B))
                               for p in torque.profiles))
    one = chain_numba.integrate(s.model, torque, x0, s.dt, 20, 4, parallel=False)
    par = chain_numba.integrate(s.model, torque, x0, s.dt, 20, 4, parallel=True)
    for a, b in zip(one[:3], par[:3]):
        np.testing.assert_array_equal(a, b)
    # each case alone gives its own numbers, whatever the batch it runs in
    solo = chain_numba.integrate(s.model, JointInputs(tuple(
        Profile(p.kind, p.A[3:4], p.T[3:4]) for p in torque.profiles)), x0[3:4], s.dt, 20, 4)
    np.testing.assert_array_equal(solo[1][:, 0], one[1][:, 3])


def test_run_plant_batch_routes_the_chain_through_the_kernel(monkeypatch):
    s = _system("fig2_arm", "simulation.duration=0.005")
    calls = []
    real = simulate_chain.integrate

    def spy(*args, **kw):
        calls.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(simulate_chain, "integrate", spy)
    traj = run_plant_batch(s.plant, s.torque, s.x0, s.dt, s.n_steps, 2)
    assert not calls                                   # compiled
    ref = _numpy_path(s.plant, s.torque, s.x0, s.dt, s.n_steps, 2)
    _assert_same((traj.t, traj.X, traj.torque, traj.n_done), ref, s.model.n)
    rigid = run_plant_batch(s.rigid_plant, s.torque, simulate_chain.rigid_initial_state(s),
                            s.dt, s.n_steps, 2)
    assert not calls
    _assert_same((rigid.t, rigid.X, rigid.torque, rigid.n_done),
                 _numpy_path(s.rigid_plant, s.torque, simulate_chain.rigid_initial_state(s),
                             s.dt, s.n_steps, 2), s.rigid_model.n)

    # fallbacks: a torque the kernel does not evaluate, numba switched off, another plant
    def lam(t, tm):
        return np.array([[1.0, 2.0, 0.5]]) * np.sin(t)

    for torque in (lam, JointInputs((Profile("triangle", np.ones(1), np.ones(1)),) * 3),
                   JointInputs(tuple(type("P", (Profile,), {})(p.kind, p.A, p.T)
                                     for p in s.torque.profiles))):
        assert s.plant.integrate(torque, s.x0, s.dt, 4, 1) is None
    calls.clear()
    traj = run_plant_batch(s.plant, lam, s.x0, s.dt, 4, 1)
    assert calls and traj.n_done == 4
    _assert_same((traj.t, traj.X, traj.torque, traj.n_done),
                 _numpy_path(s.plant, lam, s.x0, s.dt, 4, 1), s.model.n, tol=0.0)

    class Other:             # a plant whose whole integration does not apply: generic path
        def integrate(self, *args):
            return None

    assert compiled_plant_batch(Other(), s.torque, s.x0, s.dt, 4, 1) is None


def test_mass_positions_equal_chain_fast():
    from flexsim.model.chain_fast import dynamics_T

    s = _system("fig2_arm")
    m = s.model
    rng = np.random.default_rng(2)
    y = np.repeat(s.x0[:, :m.n], 5, axis=0) + 0.02 * rng.normal(size=(5, m.n))
    M, C = chain_numba.mass_positions_numba(m.packed, y)
    M0, _, C0 = dynamics_T(m, np.ascontiguousarray(y.T), np.zeros((m.n, 5)), with_G=False)
    np.testing.assert_allclose(M, M0.transpose(2, 0, 1), rtol=0, atol=1e-13 * np.abs(M0).max())
    np.testing.assert_allclose(C, C0.transpose(2, 1, 0), rtol=0, atol=1e-14 * np.abs(C0).max())


@pytest.mark.parametrize("name, sets", [("fig2_arm", ()), ("planar_two_link", ()),
                                        ("planar_two_link", ("links.1.modes=0",))])
def test_the_workspace_carries_nothing_between_calls(name, sets):
    """A thread's scratch (``chain_numba._scratch``) serves every call and case of its sizes:
    ``_case_ws`` writes every entry it reads.  M, G, ÿ, the slot values and a whole
    integration in a workspace filled with NaN equal those in a fresh one bit for bit."""
    s = _system(name, *sets)
    m = s.model
    rng = np.random.default_rng(5)
    y = np.repeat(s.x0[:, :m.n], 6, axis=0) + 1e-3 * rng.normal(size=(6, m.n))
    yd = 1e-2 * rng.normal(size=(6, m.n))
    F = rng.normal(size=(6, m.n))
    K = chain_numba._args(m.packed)

    def outputs():
        M, G = np.empty((6, m.n, m.n)), np.empty((6, m.n))
        chain_numba._batch(0, 6, y, yd, K, M, G)
        acc = chain_numba.accelerations_numba(m.packed, y, yd, F)
        Mp, C = chain_numba.mass_positions_numba(m.packed, y)
        run = chain_numba.integrate(m, s.torque, s.x0, 1e-3, 30, 3)
        return M, G, acc, Mp, C, run[1]

    fresh = outputs()
    for a in chain_numba._scratch(K, m.n):
        a.fill(0 if a.dtype.kind == "i" else np.nan)
    again = outputs()
    for a, b in zip(fresh, again):
        assert np.isfinite(a).all() and np.array_equal(a, b)
