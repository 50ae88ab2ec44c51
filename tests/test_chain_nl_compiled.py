"""The fast kernel and the compiled whole integration of the nonlinear modal chain
(``flexsim.model.chain_nl``: ``_case``, ``integrate``; ``NLChainPlant.integrate``).

References: the straightforward kernel of ``tests/nl_reference.py`` (plain Python, the form of the
module docstring) for M, G, B and the outputs; ``NLChainPlant.dynamics`` stepped by
``flexsim.rk4.integrate`` for the integration; ``flexsim.system.run_system`` with the
compiled path switched off for a whole run.
"""

from __future__ import annotations

import numpy as np
import pytest
from nl_reference import evaluate_reference

from flexsim.build import build
from flexsim.controllers.profiles import JointInputs, NoInput, Profile, TableProfile
from flexsim.drivers.simulate_chain import compiled_plant_batch
from flexsim.model import chain_nl as nl
from flexsim.model.plant import NLChainPlant
from flexsim.rk4 import integrate as rk4_integrate
from flexsim.scenario import load_scenario

FIG2 = "scenarios/fig2_arm.yaml"
PLANAR = "scenarios/planar_two_link.yaml"
#: the engine's defaults (the scenario file may spell out the paper's model)
NEW = ["links.0.shape=clamped-loaded", "links.1.shape=clamped-loaded",
       "model.kinematics=exact", "model.kinetic_energy=full",
       "model.orientation_constraints=true"]
DAMPED = ["links.0.damping=0.02", "links.1.damping=0.01"]


def _system(path=FIG2, *sets):
    return build(load_scenario(path, NEW + list(sets)))


def _chain(path, sets):
    s = _system(path, *sets)
    assert s.nl is not None
    return s.nl, s


def _states(m, B, seed, amp=0.05):
    """Random states: angles and rates of order one, modal coordinates scaled by ``amp``."""
    rng = np.random.default_rng(seed)
    y, yd = rng.normal(size=(B, m.n)), rng.normal(size=(B, m.n))
    qi = nl.modal_index(m)
    y[:, qi] *= amp
    yd[:, qi] *= 10 * amp
    return y, yd


def _rel(a, r):
    return np.abs(a - r).max() / max(np.abs(r).max(), 1e-300)


OPTIONS = {
    f"{kin}-{'constrained' if cons == 'true' else 'free'}-{shape}": (FIG2, [
        f"model.kinematics={kin}", f"model.orientation_constraints={cons}", *DAMPED,
        *([] if shape == "clamped" else ["links.0.shape=pinned-free", "links.1.shape=free-free"])])
    for kin in ("exact", "second-order") for cons in ("true", "false")
    for shape in ("clamped", "pinned")
}
OPTIONS["planar-vertical-out-of-plane-no-payload"] = (PLANAR, [
    "plane=vertical", "gravity=9.81", "links.0.modes_out=2", "links.0.EI_out=900",
    "links.1.modes=4"])
OPTIONS["fig2-payload-mass-only"] = (FIG2, ["payload.inertia=0.0", "links.1.modes_out=0"])


@pytest.mark.parametrize("key", list(OPTIONS))
def test_fast_kernel_equals_reference(key):
    """evaluate(): M, G, B, the gravity potential, the end point and the tip deflections of
    the fast kernel equal the straightforward one to 1e-12 relative at random states
    (exact / second-order field, with / without orientation constraints, clamped-loaded and
    pinned-free / free-free functions, base rotation, out-of-plane modes, payload, damping)."""
    path, sets = OPTIONS[key]
    m, _ = _chain(path, sets)
    y, yd = _states(m, 3, 11)
    got = nl.evaluate(m, y, yd)
    ref = evaluate_reference(m, y, yd)
    for k in ("M", "G", "B", "gravity", "end", "tip_deflection", "tip_deflection_out"):
        assert _rel(got[k], ref[k]) < 1e-12, (k, _rel(got[k], ref[k]))
    assert np.array_equal(got["M"], np.swapaxes(got["M"], 1, 2)) or _rel(
        got["M"], np.swapaxes(got["M"], 1, 2)) < 1e-14


def test_workspace_carries_nothing_between_calls():
    """A thread's scratch (``chain_nl._scratch``) serves every chain of its sizes: ``_case``
    writes every entry it reads.  Terms and accelerations in a workspace filled with NaN
    equal those in a fresh one bit for bit, for two chains of the same sizes."""
    for key in ("exact-constrained-clamped", "second-order-free-pinned"):
        m, _ = _chain(*OPTIONS[key])
        y, yd = _states(m, 5, 3)
        T = np.random.default_rng(4).normal(size=(5, m.n_joints))
        fresh = nl.evaluate(m, y, yd)
        acc, pw = nl.accelerations(m, y, yd, T)
        ws = nl._scratch(nl._scal(m), nl._constants(m), m.n_joints)   # the set they used
        for a in ws:
            a.fill(0 if a.dtype.kind == "i" else np.nan)
        again = nl.evaluate(m, y, yd)
        for k in ("M", "G", "B", "gravity", "end", "tip_deflection", "tip_deflection_out"):
            assert np.array_equal(again[k], fresh[k]), k
        for a in ws:
            a.fill(0 if a.dtype.kind == "i" else np.nan)
        acc2, pw2 = nl.accelerations(m, y, yd, T)
        assert np.array_equal(acc2, acc) and np.array_equal(pw2, pw)


@pytest.mark.parametrize("key", ["exact-constrained-clamped", "second-order-free-pinned",
                                 "planar-vertical-out-of-plane-no-payload"])
def test_accelerations_equal_reference(key):
    """accelerations(): ÿ = M⁻¹ (B T + F − G) and the power (B T + F)ᵀ ẏ against the
    reference M, G, B solved by numpy; serial and threaded batches agree bit for bit."""
    path, sets = OPTIONS[key]
    m, _ = _chain(path, sets)
    B = 40
    y, yd = _states(m, B, 5)
    rng = np.random.default_rng(6)
    T = rng.normal(size=(B, m.n_joints))
    F = rng.normal(size=(B, m.n))
    acc, pw = nl.accelerations(m, y, yd, T, F)
    ref = evaluate_reference(m, y[:4], yd[:4])
    for b in range(4):
        f = ref["B"][b] @ T[b] + F[b]
        a_ref = np.linalg.solve(ref["M"][b], f - ref["G"][b])
        assert _rel(acc[b], a_ref) < 1e-10
        assert pw[b] == pytest.approx(f @ yd[b], rel=1e-12, abs=1e-12 * np.abs(f * yd[b]).sum())
    # one case alone gives the same bits as inside a batch (workspaces are per chunk; a
    # batch of 40 calls _case by address from _terms, one case links it in _accel_rows)
    one, _ = nl.accelerations(m, y[7:8], yd[7:8], T[7:8], F[7:8])
    assert np.array_equal(one[0], acc[7])
    # a state that is not finite gives NaN accelerations, the other cases are untouched
    y2 = y[:2].copy()
    y2[1, 0] = np.nan
    a2, _ = nl.accelerations(m, y2, yd[:2], T[:2], F[:2])
    assert np.all(np.isnan(a2[1])) and np.array_equal(a2[0], acc[0])


def test_hubs_and_joint_friction_are_rank_one_terms_on_the_encoder_rates():
    """On the general kernel (two links, out-of-plane modes, orientation constraints) the hub
    inertias J_h,j and joint friction c_j add exactly Σ J_h,j e_jᵀ e_j to M and Σ c_j e_jᵀ
    (e_j·ẏ) to G (e_j the encoder row of joint j, ``encoder_matrix``): against the same arm
    without them, 1e-12 relative; M symmetric to 1e-14."""
    J, c = (0.4, 0.25), (0.7, 0.3)
    sets = ["plane=vertical", "gravity=9.81", "links.0.modes_out=2", "links.0.EI_out=900"]
    hub = [f"links.{j}.hub_inertia={J[j]}" for j in range(2)] + [
        f"links.{j}.joint_damping={c[j]}" for j in range(2)]
    m0, _ = _chain(PLANAR, sets)
    m1, _ = _chain(PLANAR, sets + hub)
    assert m1.n_links == 2 and int(m1.Nz.sum()) == 2 and nl._planar(m1) is None
    y, yd = _states(m1, 4, 21)
    e0, e1 = nl.evaluate(m0, y, yd), nl.evaluate(m1, y, yd)
    E = nl.encoder_matrix(m1)
    p0 = 1 if m1.base_rotation else 0
    dM = sum(J[j] * np.outer(E[p0 + j], E[p0 + j]) for j in range(2))
    for b in range(4):
        dG = sum(c[j] * E[p0 + j] * (E[p0 + j] @ yd[b]) for j in range(2))
        assert _rel(e1["M"][b] - e0["M"][b], dM) < 1e-12
        assert _rel(e1["G"][b] - e0["G"][b], dG) < 1e-12
    assert _rel(e1["M"], np.swapaxes(e1["M"], 1, 2)) < 1e-14


def _python_path(plant, torque, x0, dt, n_steps, re):
    """What run_plant_batch does without the compiled integration."""
    t, X, n_done = rk4_integrate(plant.dynamics(torque), np.ascontiguousarray(x0.T), dt,
                                 n_steps, re)
    tau = np.stack([torque(ti, ti + 0.5 * dt) for ti in t])
    return t, X.transpose(0, 2, 1), tau, n_done


def _assert_same(res, ref, tol=1e-10):
    t, X, tau, n = res[:4]      # (a plant may add its own records: Trajectory.records)
    t0, X0, tau0, n0 = ref
    assert n == n0 and X.shape == X0.shape and tau.shape == tau0.shape
    assert np.array_equal(t, t0)
    fin = np.isfinite(X0)
    assert np.array_equal(fin, np.isfinite(X))
    scale = np.abs(np.where(fin, X0, 0.0)).max(axis=(0, 1))
    scale = np.maximum(scale, 1e-300)
    with np.errstate(invalid="ignore"):
        err = np.abs(np.where(fin, X - X0, 0.0)).max(axis=(0, 1)) / scale
    assert err.max() < tol, err.max()
    assert np.allclose(tau, tau0, rtol=1e-12, atol=1e-12 * np.abs(tau0).max())


@pytest.mark.parametrize("kind", ["sine", "table-bang-bang"])
def test_integrate_equals_python_stepping(kind):
    """The compiled RK4 integration equals NLChainPlant.dynamics stepped by rk4.integrate
    (1e-10 relative per state row): the scenario's sine torques, and a user table with a
    jump on ψ, bang-bang on θ_1 and no input on θ_2; records every step and every 3rd."""
    s = _system(FIG2, "simulation.duration=0.02", *DAMPED)
    plant = s.plant
    assert isinstance(plant, NLChainPlant)
    if kind == "sine":
        torque = s.torque
    else:
        table = TableProfile(np.array([0.0, 0.004, 0.009, 0.009, 0.015]),
                             np.array([0.0, 3.0, -1.0, 2.0, 0.0]))
        torque = JointInputs((table, Profile("bang-bang", np.array([6.0]), np.array([0.012])),
                              NoInput()))
    for re in (1, 3):
        res = plant.integrate(torque, s.x0, s.dt, s.n_steps, re)
        assert res is not None
        _assert_same(res, _python_path(plant, torque, s.x0, s.dt, s.n_steps, re))


def test_integrate_batch_threads_and_divergence():
    """A batch with per-case amplitudes and initial states: serial and threaded runs equal
    bit for bit and the Python stepping; a case whose state is not finite cuts the records
    as rk4.integrate does; unsupported torques give None."""
    s = _system(FIG2, "simulation.duration=0.008")
    plant = s.plant
    B = 3
    x0 = np.repeat(s.x0, B, axis=0)
    x0[:, 1] += [0.0, 0.2, -0.1]
    torque = JointInputs(tuple(Profile(p.kind, np.asarray(p.A) * np.array([1.0, 0.5, -2.0]),
                                       np.repeat(p.T, B)) for p in s.torque.profiles))
    ser = nl.integrate(s.nl, torque, x0, s.dt, s.n_steps, 2, parallel=False)
    par = nl.integrate(s.nl, torque, x0, s.dt, s.n_steps, 2, parallel=True)
    for a, b in zip(ser[:3], par[:3]):
        assert np.array_equal(a, b)
    _assert_same(ser, _python_path(plant, torque, x0, s.dt, s.n_steps, 2))
    x0[1, s.nl.n + 2] = np.inf
    res = plant.integrate(torque, x0, s.dt, s.n_steps, 2)
    ref = _python_path(plant, torque, x0, s.dt, s.n_steps, 2)
    assert res[3] == ref[3] == 50 < s.n_steps
    _assert_same(res, ref)
    assert plant.integrate(lambda t, tm: np.zeros((1, 3)), s.x0, s.dt, 4) is None
    assert plant.integrate(JointInputs((Profile("triangle", np.ones(1), np.ones(1)),) * 3),
                           s.x0, s.dt, 4) is None
    assert compiled_plant_batch(plant, s.torque, s.x0, s.dt, 4, 1) is not None


def test_run_system_equals_python_stepped(monkeypatch):
    """A whole run (flexsim.system.build_system / run_system) of the clamped-loaded Fig. 2
    arm for 0.05 s through the compiled integration equals the Python-stepped run."""
    from flexsim.system import build_system, run_system

    sc = load_scenario(FIG2, NEW + ["simulation.duration=0.05"])
    fast = run_system(build_system(sc))
    monkeypatch.setattr(NLChainPlant, "integrate", lambda self, *a, **k: None)
    slow = run_system(build_system(sc))
    assert fast.diverged is None and slow.diverged is None
    assert fast.log.data.keys() == slow.log.data.keys()
    for key in slow.log.data:
        a, b = np.asarray(fast.log[key]), np.asarray(slow.log[key])
        assert a.shape == b.shape, key
        if a.dtype.kind == "f" and a.size:
            assert np.abs(a - b).max() <= 1e-10 * max(np.abs(b).max(), 1e-12), key
    assert fast.summary.keys() == slow.summary.keys()
    for k, v in slow.summary.items():
        assert fast.summary[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
