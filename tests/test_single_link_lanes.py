"""Lanes for the planar single link on the modal defaults (``flexsim.model.single_link_lanes``,
issue 26): every case of a batch integrated ``LANES`` at a time has the bits of its run alone
on the one-case kernel (``single_link_nl.run``) — its records, its ``done`` and its log values
— for every input kind, exact and second-order fields, gravity, payload, hub and friction, a
rigid arm, links bent beyond 45° beside links that are not (the libm and the polynomial
branch in one block), cases that diverge inside a block (each ends alone, where it would
alone), a part-filled last block and threaded chunks.  The reference is the one-case kernel
itself (``tests/test_single_link_nl.py`` ties that to the general chain kernel, the oracle).
"""

from __future__ import annotations

import numpy as np
import pytest

from flexsim.build import build
from flexsim.controllers.profiles import JointInputs, NoInput, Profile, TableProfile
from flexsim.model import chain_nl as nl
from flexsim.model import single_link_lanes as lanes
from flexsim.model.chain_numba import run_compiled
from flexsim.model.single_link_nl import N_RECORD, run
from flexsim.scenario import load_scenario

SEED = "scenarios/seed_open_loop.yaml"
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]
W = lanes.LANES
B = 2 * W + 5                  # two whole blocks and a part-filled one
DT, STEPS, EVERY = 5e-4, 120, 3


def _torque(kind: str, n: int, j: int | None = None) -> JointInputs:
    """Per-case amplitudes and times (sine, bang-bang), or one profile for all; case j's."""
    pick = slice(None) if j is None else slice(j, j + 1)
    if kind in ("sine", "bang-bang"):
        A, T = np.linspace(150.0, 450.0, n), np.linspace(0.015, 0.04, n)
        return JointInputs((Profile(kind, A[pick], T[pick]),))
    if kind == "versine":
        return JointInputs((Profile("versine", np.array([300.0]), np.array([0.02])),))
    if kind == "table":
        return JointInputs((TableProfile(np.array([0.0, 0.004, 0.009, 0.009, 0.015]),
                                         np.array([0.0, 300.0, -100.0, 200.0, 0.0])),))
    return JointInputs((NoInput(),))


def _direct(kernel, m, torque, x0, parallel=False):
    """``kernel``'s records X, ``done`` per case and log values O, uncut (``chain_nl.
    integrate``'s call of ``run_compiled``, the outputs kept before the batch is cut at its
    earliest stop)."""
    got = {}
    n_rec = STEPS // EVERY + 1

    def k(lo, hi, *args):
        kernel(lo, hi, *args)
        got.update(X=args[-2], done=args[-1], O=args[-3])

    one = nl._planar(m)
    O = np.full((n_rec, x0.shape[0], N_RECORD), -7.0)
    args = (*one, lanes.per_case([one]), O) if kernel is lanes.run_lanes else (*one, O)
    assert run_compiled(k, torque, x0, m.n, m.n_joints, DT, STEPS, EVERY, parallel, None,
                        lambda _: args, packed=True) is not None
    return got


def _states(s, m, kind):
    """B initial states: rates of their own; a few cases bent beyond 45° (the libm branch),
    one that starts non-finite and one that overflows within the first check's 50 steps."""
    x0 = np.repeat(s.x0, B, axis=0)
    n = m.n
    x0[:, n] = np.linspace(-2.0, 2.0, B)
    if n > 1:
        x0[:, n + 1] = np.linspace(-3.0, 3.0, B)
        x0[5::11, 1] = 1.1 / np.abs(m.dPy[0][:, 0]).max()            # slopes to 1.1 rad
        x0[W + 3, n + 1] = 1e150                                     # overflows
    x0[7, 0] = np.inf                                                # non-finite at once
    return x0


CASES = [("sine", ()), ("bang-bang", ()), ("versine", ()), ("table", ()), ("none", ()),
         ("sine", ("model.kinematics=second-order",)),
         ("sine", ("plane=vertical", "gravity=9.81", "payload.mass=1.5", "payload.inertia=0.3",
                   "links.0.hub_inertia=2.0", "links.0.joint_damping=0.7",
                   "links.0.damping=0.02")),
         ("sine", ("links.0.modes=0",)),
         ("versine", ("links.0.shape=clamped-free", "links.0.modes=5"))]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("kind, sets", CASES)
def test_lanes_give_each_case_the_bits_of_its_run_alone(kind, sets):
    """Every record, log value and ``done`` of every case of a batch in lanes equals the case
    integrated alone on the one-case kernel (the diverging cases: up to their stop, which is
    theirs; the other cases of their block go on)."""
    s = build(load_scenario(SEED, DEFAULTS + list(sets)))
    m = s.nl
    x0 = _states(s, m, kind)
    many = _direct(lanes.run_lanes, m, _torque(kind, B), x0)
    done = many["done"]
    assert done[7] == 50 and (done == STEPS).sum() >= B - 2
    if m.n > 1:
        assert done[W + 3] < STEPS                        # overflowed inside its block
    for j in range(B):
        alone = _direct(run, m, _torque(kind, B, j), x0[j:j + 1])
        assert alone["done"][0] == done[j], j
        r = done[j] // EVERY + 1
        np.testing.assert_array_equal(alone["X"][:r, 0], many["X"][:r, j], err_msg=f"X {j}")
        np.testing.assert_array_equal(alone["O"][:r, 0], many["O"][:r, j], err_msg=f"O {j}")
    assert np.isfinite(many["O"][:, 0]).all() and (many["O"][:, 0, 0] > 0.0).any()


def test_threaded_chunks_and_the_route_of_integrate():
    """``chain_nl.integrate`` takes the lanes for a batch of ``MIN_CASES`` cases or more and
    the one-case kernel below; threaded chunks (not multiples of ``LANES``) give the serial
    bits, and a batch's records equal those of its cases run one by one."""
    s = build(load_scenario(SEED, DEFAULTS + ["links.0.damping=0.01"]))
    m = s.nl
    x0 = np.repeat(s.x0, B, axis=0)
    x0[:, m.n] = np.linspace(-1.0, 1.0, B)
    torque = _torque("sine", B)
    ser = _direct(lanes.run_lanes, m, torque, x0)
    thr = _direct(lanes.run_lanes, m, torque, x0, parallel=True)
    for k in ("X", "done", "O"):
        np.testing.assert_array_equal(ser[k], thr[k], err_msg=k)
    assert nl._lanes_for(B, STEPS, m.n)      # compiled (above): lanes from MIN_CASES
    t, X, tau, n_done, rec = nl.integrate(m, torque, x0, DT, STEPS, EVERY, parallel=False,
                                          records=True)
    assert lanes._run_blocks.signatures and n_done == STEPS
    np.testing.assert_array_equal(X, ser["X"])
    np.testing.assert_array_equal(rec, ser["O"])
    few = nl.integrate(m, _torque("sine", B, 4), x0[4:5], DT, STEPS, EVERY, records=True)
    np.testing.assert_array_equal(few[1][:, 0], X[:, 4])
    np.testing.assert_array_equal(few[4][:, 0], rec[:, 4])


def test_lanes_are_chosen_where_compiled_or_where_their_compile_pays(monkeypatch):
    """From ``MIN_CASES`` cases where their kernel is compiled; where it is not, only once
    the process's batches of a flexible link (this one included) reach ``COMPILE_PAYS``
    case-steps (a small cold sweep keeps the one-case kernel's compile; a rigid arm does
    not count); never below ``MIN_CASES``."""
    pays, k = lanes.COMPILE_PAYS, lanes.MIN_CASES
    monkeypatch.setattr(lanes, "_run_blocks", type("K", (), {"signatures": []})())
    monkeypatch.setattr(lanes, "not_cached", lambda *a: False)
    assert lanes.use_lanes(k, 1, 4) and lanes.use_lanes(k, 1, 1)
    assert not lanes.use_lanes(k - 1, 10 * pays, 4)
    monkeypatch.setattr(lanes, "not_cached", lambda *a: True)
    monkeypatch.setattr(lanes, "_cold_work", [0])
    assert not lanes.use_lanes(k, pays // (2 * k), 4)               # half paid
    assert not lanes.use_lanes(k - 1, 10 * pays, 4)                 # (too few: not counted)
    assert not lanes.use_lanes(k, 10 * pays, 1)                     # (rigid: not counted)
    assert not lanes.use_lanes(k, pays // (4 * k), 4)               # 3/4
    assert lanes.use_lanes(k, pays // (4 * k), 4)                   # paid
    monkeypatch.setattr(lanes, "_cold_work", [0])
    assert lanes.use_lanes(2 * k, pays, 4)                          # one big batch


#: link data a sweep varies that the lanes take per case (``single_link_lanes.PER_CASE``)
ARMS = [(), ("links.0.EI=500.0",), ("links.0.mass_per_length=5.5",),
        ("links.0.damping=0.03", "links.0.hub_inertia=1.5"),
        ("links.0.joint_damping=0.4", "payload.inertia=0.6"), ("gravity=3.0",),
        ("links.0.EI=1500.0", "links.0.mass_per_length=2.0", "gravity=0.0")]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("n_modes", [3, 0])
def test_cases_with_their_own_link_data_share_a_batch(n_modes):
    """A batch over link data (EI, mass per length, damping, hub, joint friction, payload
    inertia, gravity: each case's own constants in its lanes) gives every case the bits of
    its own arm's run alone, records and log values; arms that differ beyond those (another
    length: other panel rules) are refused, not run wrongly."""
    base = DEFAULTS + ["plane=vertical", "payload.mass=0.8", "payload.inertia=0.2",
                       "links.0.hub_inertia=0.5", "links.0.joint_damping=0.1",
                       "gravity=9.81", f"links.0.modes={n_modes}"]
    systems = [build(load_scenario(SEED, base + list(a))) for a in ARMS]
    arms = [s.nl for s in systems]
    keys = {lanes.shared_key(*nl._planar(a)) for a in arms}
    assert len(keys) == 1
    Bc = W + 9
    cases = tuple(arms[j % len(arms)] for j in range(Bc))
    x0 = np.repeat(systems[0].x0, Bc, axis=0)
    x0[:, arms[0].n] = np.linspace(-1.5, 1.5, Bc)
    torque = _torque("sine", Bc)
    t, X, tau, n_done, rec = nl.integrate(cases[0], torque, x0, DT, STEPS, EVERY,
                                          records=True, cases=cases)
    assert n_done == STEPS
    for j in range(Bc):
        alone = nl.integrate(cases[j], _torque("sine", Bc, j), x0[j:j + 1], DT, STEPS, EVERY,
                             records=True)
        np.testing.assert_array_equal(alone[1][:, 0], X[:, j], err_msg=f"X {j}")
        np.testing.assert_array_equal(alone[4][:, 0], rec[:, j], err_msg=f"O {j}")
    # the arms differ: not one case's run repeated
    assert np.ptp(X[-1, :len(arms), :arms[0].n], axis=0).max() > 1e-3
    longer = build(load_scenario(SEED, base + ["links.0.length=3.0"])).nl
    with pytest.raises(ValueError, match="PER_CASE"):
        nl.integrate(cases[0], _torque("sine", 2), x0[:2], DT, STEPS, EVERY,
                     cases=(cases[0], longer))
