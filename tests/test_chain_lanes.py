"""Lanes for the general nonlinear chain (``flexsim.model.chain_lanes``, issue 26): every case of
a batch integrated ``LANES`` at a time has the bits of its run alone on the one-case kernel
(``chain_nl._run``) — its records and its ``done`` — for every input kind (sine, bang-bang and
versine profiles with per-case amplitudes and times, one profile for all joints, tables, no
input, a designed input: the rigid inverse dynamics' table beside profiles), exact and
second-order fields, with and without the orientation constraints, the
Fig. 2 arm (base rotation, out-of-plane modes, payload mass and rotary inertia, gravity) and a
planar two-link arm with hubs, joint friction and modal damping; links bent beyond 45° in plane
and out of it beside links that are not (libm and the polynomials in one block), cases that
diverge inside a block (each ends alone, where it would alone), a part-filled last block and
threaded chunks.  The reference is the one-case kernel itself (``tests/test_chain_nl_compiled.py``
ties that to the straightforward oracle ``tests/nl_reference.py``).
"""

from __future__ import annotations

import numpy as np
import pytest

from flexsim.build import build
from flexsim.controllers.profiles import JointInputs, NoInput, Profile, TableProfile
from flexsim.model import chain_lanes as lanes
from flexsim.model import chain_nl as nl
from flexsim.model.chain_numba import run_compiled
from flexsim.scenario import load_scenario

FIG2 = "scenarios/fig2_arm.yaml"
TWO = "scenarios/planar_two_link.yaml"
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]
W = lanes.LANES
B = W + 5                      # a whole block and a part-filled one
DT, STEPS, EVERY = 2e-4, 60, 3


def _torque(kind: str, p: int, n: int, j: int | None = None) -> JointInputs:
    """Per-case amplitudes and times per joint (sine, bang-bang), one versine for all joints,
    a table per joint, no input; with j, case j's."""
    pick = slice(None) if j is None else slice(j, j + 1)
    if kind in ("sine", "bang-bang"):
        return JointInputs(tuple(
            Profile(kind, np.linspace(2.0, 9.0, n)[pick] * (1.0 + k),
                    np.linspace(0.006, 0.02, n)[pick]) for k in range(p)))
    if kind == "versine":
        return JointInputs((Profile("versine", np.array([6.0]), np.array([0.01])),))
    if kind == "table":
        return JointInputs(tuple(
            TableProfile(np.array([0.0, 0.002, 0.005, 0.005, 0.008]),
                         (1.0 + k) * np.array([0.0, 8.0, -3.0, 5.0, 0.0])) for k in range(p)))
    return JointInputs((NoInput(),))


def _direct(kernel, m, torque, x0, parallel=False):
    """``kernel``'s records X and ``done`` per case, uncut (``chain_nl.integrate``'s call of
    ``run_compiled``, the outputs kept before the batch is cut at its earliest stop)."""
    got = {}

    def k(lo, hi, *args):
        kernel(lo, hi, *args)
        got.update(X=args[-2], done=args[-1])

    assert run_compiled(k, torque, x0, m.n, m.n_joints, DT, STEPS, EVERY, parallel, None,
                        lambda _: (nl._scal(m), nl._constants(m)), packed=True) is not None
    return got


def _states(s, m):
    """B initial states: joint and modal rates of their own; every 11th case's first link
    bent to 1.1 rad in plane (and out of it where it has out-of-plane modes: the libm
    branch), one case that starts non-finite and one that overflows within the first check's
    50 steps."""
    x0 = np.repeat(s.x0, B, axis=0)
    n = m.n
    for k in range(n):
        x0[:, n + k] = np.linspace(-1.0, 1.0, B) * (0.5 if k < m.n_joints else 2.0)
    o, ny, nz = int(m.qoff[0]), int(m.Ny[0]), int(m.Nz[0])
    x0[5::11, o] = 1.1 / np.abs(m.dPy[0][:, 0]).max()
    if nz:
        x0[6::11, o + ny] = 1.1 / np.abs(m.dPz[0][:, 0]).max()
    x0[W + 3, n + o] = 1e150                                          # overflows
    x0[7, 0] = np.inf                                                 # non-finite at once
    return x0


CASES = [(FIG2, "sine", ()), (FIG2, "bang-bang", ()), (FIG2, "versine", ()),
         (FIG2, "table", ()), (FIG2, "none", ()),
         (FIG2, "scenario", ("input.1.amplitude=null", "input.1.theta_final=0.01",
                             "input.1.maneuver_time=0.01", "simulation.duration=0.02")),
         (FIG2, "sine", ("model.kinematics=second-order",)),
         (FIG2, "sine", ("model.orientation_constraints=false",)),
         (TWO, "sine", ("links.0.hub_inertia=0.4", "links.1.joint_damping=0.7",
                        "links.0.damping=0.02", "plane=vertical", "gravity=9.81",
                        "payload.mass=1.5", "payload.inertia=0.3"))]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("path, kind, sets", CASES)
def test_lanes_give_each_case_the_bits_of_its_run_alone(path, kind, sets):
    """Every record and ``done`` of every case of a batch in lanes equals the case integrated
    alone on the one-case kernel (the diverging cases: up to their stop, which is theirs; the
    other cases of their block go on)."""
    s = build(load_scenario(path, DEFAULTS + list(sets)))
    m = s.nl
    assert nl._planar(m) is None                      # the general kernel's chain
    x0 = _states(s, m)
    if kind == "scenario":                # θ_1 designed: the rigid inverse dynamics' table
        assert type(s.torque.profiles[1]) is TableProfile

    def torque(j=None):
        return s.torque if kind == "scenario" else _torque(kind, m.n_joints, B, j)

    many = _direct(lanes.run_lanes, m, torque(), x0)
    done = many["done"]
    assert done[7] == 50 and done[W + 3] < STEPS and (done == STEPS).sum() == B - 2
    bent = np.abs(many["X"][:, 5, m.qoff[0]]).max() * np.abs(m.dPy[0][:, 0]).max()
    assert bent > np.pi / 4                           # the libm branch in a block
    for j in range(B):
        alone = _direct(nl._run, m, torque(j), x0[j:j + 1])
        assert alone["done"][0] == done[j], j
        r = done[j] // EVERY + 1
        np.testing.assert_array_equal(alone["X"][:r, 0], many["X"][:r, j], err_msg=f"X {j}")
    live = np.delete(np.arange(B), [7, W + 3])
    assert np.isfinite(many["X"][:, live]).all()
    assert np.ptp(many["X"][-1, live, 1]) > 0.0       # the cases move apart


def test_threaded_chunks_and_the_route_of_integrate():
    """``chain_nl.integrate`` takes the lanes for a batch of ``MIN_CASES`` cases or more
    (compiled) and the one-case kernel for a single run; threaded chunks, aligned to whole
    blocks or not, give the serial bits, and the batch's records equal those of its cases run
    one by one."""
    s = build(load_scenario(FIG2, DEFAULTS))
    m = s.nl
    x0 = np.repeat(s.x0, B, axis=0)
    x0[:, m.n + 1] = np.linspace(-1.0, 1.0, B)
    torque = _torque("sine", m.n_joints, B)
    ser = _direct(lanes.run_lanes, m, torque, x0)
    thr = _direct(lanes.run_lanes, m, torque, x0, parallel=True)
    for k in ("X", "done"):
        np.testing.assert_array_equal(ser[k], thr[k], err_msg=k)
    assert nl._chain_lanes_for(B, STEPS) and not nl._chain_lanes_for(lanes.MIN_CASES - 1, 10)
    t, X, tau, n_done = nl.integrate(m, torque, x0, DT, STEPS, EVERY, parallel=True)
    assert n_done == STEPS
    np.testing.assert_array_equal(X, ser["X"])
    for j in (0, W - 1, W, B - 1):
        one = nl.integrate(m, _torque("sine", m.n_joints, B, j), x0[j:j + 1], DT, STEPS, EVERY)
        np.testing.assert_array_equal(one[1][:, 0], X[:, j])


def test_lanes_are_chosen_where_compiled_or_where_their_compile_pays(monkeypatch):
    """From ``MIN_CASES`` cases where their kernel is compiled; where it is not, only once
    the process's batches (this one included) reach ``COMPILE_PAYS`` case-steps (a small cold
    sweep keeps the one-case kernel's compile); never below ``MIN_CASES``."""
    pays, k = lanes.COMPILE_PAYS, lanes.MIN_CASES
    monkeypatch.setattr(lanes, "_run_blocks", type("K", (), {"signatures": []})())
    monkeypatch.setattr(lanes, "not_cached", lambda *a: False)
    assert lanes.use_lanes(k, 1) and not lanes.use_lanes(k - 1, 10 * pays)
    monkeypatch.setattr(lanes, "not_cached", lambda *a: True)
    monkeypatch.setattr(lanes, "_cold_work", [0])
    half, quarter = -(-pays // (2 * k)), -(-pays // (4 * k))    # steps (rounded up)
    assert not lanes.use_lanes(k, half)                           # half paid
    assert not lanes.use_lanes(k - 1, 10 * pays)                  # (too few: not counted)
    assert not lanes.use_lanes(k, quarter)                        # 3/4
    assert lanes.use_lanes(k, quarter)                            # paid
    monkeypatch.setattr(lanes, "_cold_work", [0])
    assert lanes.use_lanes(2 * k, pays)                           # one big batch
