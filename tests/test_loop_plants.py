"""The closed-loop driver on the Plant protocol (issue 22, step 3): each plant's ``readings``,
``dynamics`` under a held torque with point torquers, and the rigid comparison arm
``rigid_plant`` stepped by the same RK4.

Independent references: finite differences of the mode shapes (slope sensors), the plants' own
``outputs`` (encoders) and ``terms`` (M ÿ + G = [B, B_act] T solved directly), the exact
solution of I_1 θ̈ = T under a piecewise-constant torque (RK4 is exact for a constant
acceleration), and stepping the plant and its rigid arm one at a time.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import yaml

from flexsim.drivers.closed_loop_chain import (
    _with_rigid,
    build_chain_closed_loop,
    held,
    simulate_chain_closed_loop,
)
from flexsim.model import single_link as sl
from flexsim.rk4 import RK4, rk_step
from flexsim.scenario import validate

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
NONLINEAR = {"kinematics": "exact", "kinetic_energy": "full", "orientation_constraints": True}


def _loop(name: str, tmp_path: Path, duration: float = 0.05, model: dict | None = None):
    d = yaml.safe_load((SCEN / name).read_text())
    d["simulation"]["duration"] = duration
    if model is not None:
        d["model"] = model
    return build_chain_closed_loop(validate(d, tmp_path, name.split(".")[0]))


def _states(cl, B: int = 3, seed: int = 0) -> np.ndarray:
    """Batch-last states (n_state, B) near the start, every coordinate and rate perturbed."""
    rng = np.random.default_rng(seed)
    x0 = np.asarray(cl.plant_system.x0[0], float)
    X = x0[:, None] + 1e-2 * rng.standard_normal((x0.size, B))
    X[-1] = 0.0
    return X


def test_single_link_readings_are_the_encoder_and_the_slopes_of_the_field(tmp_path):
    cl = _loop("closed_loop_fig11_modal3.yaml", tmp_path)
    x = _states(cl)
    q, q_d, y, y_d = cl.plant.readings(x, cl.sensors)
    out = cl.plant.outputs(x.T)
    np.testing.assert_array_equal(q, out["q"])
    np.testing.assert_array_equal(q_d, out["q_dot"])
    modes = cl.system.modes
    N = modes.n
    u, u_d = x[1:N + 1], x[N + 2:2 * N + 2]
    h = 1e-5
    for i, (link, kind, at) in enumerate(cl.sensors.where):
        assert (link, kind) == (0, "slope")
        xa = np.clip(at + modes.x_range[0], modes.x_range[0] + h, modes.x_range[1] - h)
        dphi = (modes.phi(np.array([xa + h]), 0) - modes.phi(np.array([xa - h]), 0))[:, 0] / (2 * h)
        if abs(xa - at - modes.x_range[0]) < 1e-12:  # inside: the field's own slope
            np.testing.assert_allclose(y[:, i], dphi @ u, rtol=1e-7, atol=1e-10)
            np.testing.assert_allclose(y_d[:, i], dphi @ u_d, rtol=1e-7, atol=1e-10)
        else:   # at an end: the one-sided limit, 1e-5 m inside
            np.testing.assert_allclose(y[:, i], dphi @ u, rtol=1e-3, atol=1e-8)


@pytest.mark.parametrize("model", [None, NONLINEAR], ids=["paper", "nonlinear"])
def test_chain_readings_are_the_log_encoders_and_the_output_matrices(model, tmp_path):
    cl = _loop("closed_loop_two_link.yaml", tmp_path, model=model)
    assert cl.plant.engine == ("modal-chain" if model is None else "nonlinear-chain")
    x = _states(cl)
    q, q_d, y, y_d = cl.plant.readings(x, cl.sensors)
    out = cl.plant.outputs(x.T)
    np.testing.assert_allclose(q, out["q"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(q_d, out["q_dot"], rtol=0, atol=1e-15)
    cols = [x[idx].T @ C.T for C, idx in zip(cl.sensors.C, cl.sensors.index)]
    np.testing.assert_array_equal(y, np.concatenate(cols, axis=1))
    assert y.shape[1] == len(cl.sensors.where) == sum(len(ls.kinds) for ls in cl.links)


@pytest.mark.parametrize("model", [None, NONLINEAR], ids=["paper", "nonlinear"])
def test_point_torquers_are_constant_input_columns_of_the_plant(model, tmp_path):
    cl = _loop("closed_loop_full_actuation.yaml", tmp_path, model=model)
    a = len(cl.scenario.spec.actuators)
    assert cl.act.shape == ((cl.plant.n_state - 1) // 2, a) and a == 3
    x = _states(cl, B=2)
    T = np.random.default_rng(1).standard_normal((2, cl.n_inputs)) * 50.0
    dx = cl.plant.dynamics(held(T), cl.act)(0.0, x, 0.0)
    n = (cl.plant.n_state - 1) // 2
    y, yd = x[:n].T, x[n:2 * n].T
    M, G, Bm = cl.plant.terms(y, yd)
    F = np.einsum("bnp,bp->bn", np.concatenate([Bm, np.broadcast_to(cl.act, (2,) + cl.act.shape)],
                                               axis=2), T)
    ydd = np.linalg.solve(M, (F - G)[..., None])[..., 0]
    np.testing.assert_allclose(dx[n:2 * n].T, ydd, rtol=1e-9, atol=1e-9 * np.abs(ydd).max())
    np.testing.assert_allclose(dx[2 * n], np.einsum("bn,bn->b", F, yd), rtol=1e-12)
    np.testing.assert_array_equal(dx[:n], x[n:2 * n])


def test_the_rigid_link_right_hand_side_is_I1_theta_ddot_equal_T():
    d = yaml.safe_load((SCEN / "closed_loop_fig11_modal3.yaml").read_text())
    from flexsim.build import build
    from flexsim.scenario import validate as v

    system = build(v({k: d[k] for k in d if k not in ("controller", "reference", "sensors")},
                     SCEN, "link"))
    rp = system.rigid_plant
    assert rp.model.n_modes == 0 and rp.n_state == 3
    x = np.array([[0.3, -1.0], [2.0, 0.5], [0.0, 0.0]])
    T = np.array([[40.0], [-7.0]])
    dx = rp.dynamics(held(T))(0.0, x, 0.0)
    I1 = float(system.integrals.I_origin)
    np.testing.assert_allclose(dx[1], T[:, 0] / I1, rtol=1e-15)
    np.testing.assert_array_equal(dx[0], x[1])
    np.testing.assert_allclose(dx[2], T[:, 0] * x[1], rtol=1e-15)
    # a (B,) torque (the open loop's) and the (B, 1) held one give the same numbers
    np.testing.assert_array_equal(sl.rhs(rp.model, lambda t, tm: T[:, 0])(0.0, x, 0.0), dx)


def test_the_single_link_rigid_arm_is_the_exact_held_torque_solution(tmp_path):
    cl = _loop("closed_loop_fig11_modal3.yaml", tmp_path, duration=0.3)
    log = simulate_chain_closed_loop(cl)
    I1 = float(cl.system.integrals.I_origin)
    dt = float(log.attrs["dt"])
    T = log["torque"][:, 0]          # the torque held over the step from each record
    th, thd = np.empty_like(T), np.empty_like(T)
    th[0], thd[0] = log["rigid/theta"][0, 0], log["rigid/theta_dot"][0, 0]
    for k in range(T.size - 1):      # constant acceleration over each step: exact
        acc = T[k] / I1
        th[k + 1] = th[k] + dt * thd[k] + 0.5 * dt * dt * acc
        thd[k + 1] = thd[k] + dt * acc
    np.testing.assert_allclose(log["rigid/theta"][:, 0], th, rtol=0, atol=1e-12)
    np.testing.assert_allclose(log["rigid/theta_dot"][:, 0], thd, rtol=0, atol=1e-11)
    # Fig. 12's rigid torque I_1 θ̈_a and the rigid link's end point L (cos θ_a, sin θ_a, 0)
    np.testing.assert_allclose(log["reference/torque_rigid"][:, 0],
                               I1 * log["reference/theta_ddot"][:, 0], rtol=1e-14, atol=1e-12)
    L = float(cl.scenario.spec.links[0].length)
    ra = log["reference/theta"][:, 0]
    np.testing.assert_allclose(log["reference/tip_position"],
                               np.stack([L * np.cos(ra), L * np.sin(ra), 0 * ra], axis=1),
                               rtol=0, atol=1e-14)


@pytest.mark.parametrize("name", ["closed_loop_fig11_modal3.yaml",
                                  "closed_loop_full_actuation.yaml"])
def test_one_step_of_plant_and_rigid_arm_is_each_stepped_alone(name, tmp_path):
    cl = _loop(name, tmp_path)
    x = _states(cl, B=2)
    nr = cl.rigid_plant.n_state
    xr = np.random.default_rng(2).standard_normal((nr, 2))
    T = np.random.default_rng(3).standard_normal((2, cl.n_inputs))
    dt = cl.dt
    z = rk_step(RK4, _with_rigid(cl, T, x.shape[0]), 0.1, np.concatenate([x, xr]), dt)
    alone = rk_step(RK4, cl.plant.dynamics(held(T), cl.act), 0.1, x, dt)
    rigid = rk_step(RK4, cl.rigid_plant.dynamics(held(T), cl.rigid_act), 0.1, xr, dt)
    np.testing.assert_array_equal(z[:x.shape[0]], alone)
    np.testing.assert_array_equal(z[x.shape[0]:], rigid)


def test_the_exact_plant_keeps_its_scratch_out_of_pickles(tmp_path):
    cl = _loop("control/exact_single.yaml", tmp_path, duration=0.01)
    plant = cl.plant
    x = _states(cl, B=2)
    T = np.array([[3.0], [-2.0]])
    dx = plant.dynamics(held(T))(0.0, x, 0.0)
    assert "_scratch" in plant.__dict__                  # made once, reused by every sample
    again = pickle.loads(pickle.dumps(plant))
    assert "_scratch" not in again.__dict__
    np.testing.assert_array_equal(again.dynamics(held(T))(0.0, x, 0.0), dx)
    with pytest.raises(ValueError, match="point torquers"):
        plant.dynamics(held(T), np.ones((plant.model.nv, 1)))
    q, q_d, y, y_d = plant.readings(x, cl.sensors)      # encoders: the joint coordinates
    act = plant.model.actuated
    np.testing.assert_array_equal(q, x[act].T)
    assert y.shape == (2, len(cl.sensors.where))


@pytest.mark.parametrize("joint", ["free", "locked"])
def test_plant_frequencies_agree_across_engines_and_with_the_analysis(joint, tmp_path):
    # the closed-form link against Campbell's in_plane_frequencies at Ω = 0 and against the
    # modal chain of the same link (it reproduces the closed form), one engine each
    from flexsim.analysis.modes import in_plane_frequencies, stiffening_matrix

    d = yaml.safe_load((SCEN / "closed_loop_fig11_modal3.yaml").read_text())
    d["simulation"]["duration"] = 0.01
    sc = validate(d, tmp_path, "f")
    one = build_chain_closed_loop(sc)
    chain = build_chain_closed_loop(sc, modal_chain=True)
    assert (one.plant.engine, chain.plant.engine) == ("single-link", "modal-chain")
    w1 = one.plant_frequencies(joint)
    ig, m = one.system.integrals, one.system.model
    ref = in_plane_frequencies(ig, [0.0], stiffening_matrix(ig, m.stiffening, m.softening),
                               joint)[0]
    np.testing.assert_allclose(w1, ref, rtol=1e-14)
    # locked: the chain holds its encoder (q = θ + φ'(0)·u), not its frame angle θ (which
    # on pinned-free functions gave the free frequencies, 15.8 for 4.07 rad/s)
    np.testing.assert_allclose(chain.plant_frequencies(joint), w1, rtol=1e-9)
    assert w1.size == 3 and np.all(np.diff(w1) > 0)


def test_the_drivers_ask_the_plant_nothing_but_its_protocol():
    # no isinstance/getattr/hasattr probing of a plant in the open- and closed-loop drivers,
    # and none of the deleted loop-plant adapters left in flexsim (planted probes are found)
    import ast

    root = Path(__file__).resolve().parents[1] / "flexsim"

    def probes(src: str) -> list[str]:
        found = []
        for node in ast.walk(ast.parse(src)):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                    and node.func.id in ("isinstance", "getattr", "hasattr") and node.args):
                text = ast.unparse(node)
                first = ast.unparse(node.args[0])
                if "plant" in first.lower() or (node.func.id == "isinstance"
                                                and "Plant" in ast.unparse(node.args[1])):
                    found.append(text)
        return found

    assert probes("isinstance(cl.plant, SingleLinkPlant)\ngetattr(plant, 'exact', None)\n"
                  "isinstance(x, ChainPlant)\ngetattr(cl, 'lqg', None)") == [
        "isinstance(cl.plant, SingleLinkPlant)", "getattr(plant, 'exact', None)",
        "isinstance(x, ChainPlant)"]
    for name in ("closed_loop_chain.py", "closed_loop.py", "loop_map.py", "simulate_chain.py"):
        assert probes((root / "drivers" / name).read_text()) == [], name
    gone = ("SingleLinkLoopPlant", "ModalChainLoopPlant", "NLChainLoopPlant", "ExactLoopPlant",
            "_RigidArm")
    for path in root.rglob("*.py"):
        text = path.read_text()
        assert not any(g in text for g in gone), path


def test_the_rigid_link_of_a_system_is_rigid_single_link_of_its_integrals():
    import dataclasses

    from flexsim.build import build
    from flexsim.scenario import load_scenario

    for name in ("seed_open_loop.yaml", "closed_loop_fig11_modal3.yaml"):
        s = build(load_scenario(SCEN / name))
        ref = sl.rigid_single_link(s.integrals, float(s.model.length[0]))
        got = s.rigid_plant.model
        assert got.n_modes == 0 and got is s.rigid_plant.model   # made once per system
        for f in dataclasses.fields(ref):
            a, b = getattr(ref, f.name), getattr(got, f.name)
            if isinstance(a, np.ndarray):
                assert a.shape == b.shape and a.tobytes() == b.tobytes(), f.name
            else:
                assert a == b, f.name


def test_locked_frequencies_of_a_chain_hold_its_joints_against_the_exact_engine():
    # a two-link arm with its joints locked: the nonlinear chain (clamped-loaded functions,
    # 6 modes per link) against the exact engine's finite elements of the same arm, an
    # independent model: holding the encoders q = E y, not the frame angles, is what locks
    # a joint (the second link's joint angle includes link 1's tip slope)
    from flexsim.build_chain import build_chain
    from flexsim.drivers.exact_run import build_exact_plant
    from flexsim.scenario import load_scenario

    base = SCEN / "planar_two_link.yaml"
    shapes = ["links.0.shape=clamped-loaded", "links.1.shape=clamped-loaded"]
    sy = build_chain(load_scenario(base, ["model.kinematics=exact", "model.kinetic_energy=full",
                                          "model.orientation_constraints=true",
                                          "links.0.modes=6", "links.1.modes=6", *shapes]))
    ex = build_exact_plant(load_scenario(base, ["model.engine=exact", *shapes]))
    for joint, tol in (("locked", 2e-3), ("free", 1e-3)):
        w = sy.plant.frequencies(sy.x0[0], joint)[:4]
        w_fe = ex.plant.frequencies(None, joint)[:4]
        np.testing.assert_allclose(w, w_fe, rtol=tol)
