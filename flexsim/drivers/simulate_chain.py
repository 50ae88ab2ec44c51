"""The open-loop driver of every plant (``flexsim.model.plant``: the modal chain of
``flexsim.build_chain.ChainSystem``, the exact engine): RK4, the rigid arm beside it, the log.

Log layout for chains (DESIGN.md "Log", extended): ``theta``/``theta_dot`` (N, p) frame angles,
ψ first with a base rotation; ``q``/``q_dot`` (N, p) encoder readings (Eq. 27); ``modal``,
``modal_dot`` (N, k) in coordinate order (link 1 in-plane, link 1 out-of-plane, link 2, ...);
``torque`` (N, p); ``tip_deflection`` and ``tip_deflection_out`` (N, l) per link, in its frame;
``tip_position`` (N, 3) inertial end point; ``energy/work`` (Eq. 57 generalised:
∫ Tᵀ Bᵀ ẏ dt), ``energy/kinetic``, ``energy/strain``, ``energy/gravity``,
``energy/vibration`` (``flexsim.model.energy``); ``rigid/theta``,
``rigid/theta_dot``: the same torques on the rigid arm (all modes removed).
"""

from __future__ import annotations

import numpy as np

from flexsim.drivers.trajectory import DivergenceError, Trajectory
from flexsim.model.plant import ChainPlant, Plant
from flexsim.results.log import Log
from flexsim.rk4 import integrate


def run_plant_batch(plant: Plant, torque, x0: np.ndarray, dt: float, n_steps: int,
                    record_every: int = 1) -> Trajectory:
    """Integrate a batch of cases of one plant (x0 : (B, n_state)); result time, batch, state.

    The open-loop driver of every ``flexsim.model.plant.Plant`` (modal chain, exact engine).
    A plant with a compiled whole integration (``ChainPlant.integrate``) runs it where it
    applies (``compiled_plant_batch``); otherwise ``plant.dynamics`` is stepped by
    ``flexsim.rk4.integrate`` — the same records to round-off."""
    traj = compiled_plant_batch(plant, torque, x0, dt, n_steps, record_every)
    if traj is not None:
        return traj
    t, X, n_done = integrate(plant.dynamics(torque), np.ascontiguousarray(x0.T), dt, n_steps,
                             record_every)
    tau = np.stack([torque(ti, ti + 0.5 * dt) for ti in t])
    return Trajectory(t, X.transpose(0, 2, 1), tau.reshape(len(t), x0.shape[0], -1), n_done)


def compiled_plant_batch(plant: Plant, torque, x0: np.ndarray, dt: float, n_steps: int,
                         record_every: int = 1) -> Trajectory | None:
    """``run_plant_batch`` through the plant's compiled whole integration
    (``ChainPlant.integrate``: ``flexsim.model.chain_numba.integrate``;
    ``NLChainPlant.integrate``: ``flexsim.model.chain_nl.integrate``; the exact engine's
    ``ExactPlant.integrate``: its inputs sampled beforehand), or None where the plant has none
    or it does not apply (a torque it does not evaluate).  Every plant's ``integrate`` has this
    contract (the Plant protocol's, where it does not apply it returns None): (t, X (R, B,
    n_state), torque records (R, B, p), n_done), or None; a fifth
    element, where present, is the log's values the integration made itself
    (``Trajectory.records``)."""
    res = plant.integrate(torque, x0, dt, n_steps, record_every)
    if res is None:
        return None
    t, X, tau, n_done, *rec = res
    return Trajectory(t, X, tau, n_done, rec[0] if rec else None)


def run_chain_batch(model, torque, x0: np.ndarray, dt: float, n_steps: int,
                    record_every: int = 1) -> Trajectory:
    """Integrate a batch of modal chains (x0 : (B, 2n+1)); result time, batch, state."""
    return run_plant_batch(ChainPlant(model), torque, x0, dt, n_steps, record_every)


def plant_log(system, traj: Trajectory, rigid: Trajectory | None) -> Log:
    """Case 0 of an open-loop run of ``system.plant`` as the log (module docstring).

    ``system`` provides ``plant``, ``rigid_plant`` (the rigid arm, driven by the same torques),
    ``scenario``, ``n_steps``, ``dt``, ``warnings``, ``joint_names``, ``theta_final`` and
    ``maneuver_time``; ``rigid`` is the rigid arm's trajectory (None: a run without it, an
    estimate's variant: no ``rigid/`` datasets)."""
    plant = system.plant
    outs = (plant.outputs(traj.X[:, 0, :]) if traj.records is None else
            plant.outputs(traj.X[:, 0, :], traj.records[:, 0, :]))
    data = {"time": traj.t, **outs}
    data["torque"] = traj.torque[:, 0, :]
    if rigid is not None:
        R, nr = rigid.X.shape[0], (rigid.X.shape[2] - 1) // 2   # the rigid plant's [y, ẏ, W]
        data["rigid/theta"] = rigid.X[:R, 0, :nr]
        data["rigid/theta_dot"] = rigid.X[:R, 0, nr:2 * nr]
    units = {k: v for k, v in {"time": "s", "torque": "N m", "rigid/theta": "rad",
                               "rigid/theta_dot": "rad/s", **plant.units()}.items()
             if k in data}
    units.update({k: "J" for k in data if k.startswith("energy/")})
    attrs = {"scenario": system.scenario.text, "name": system.scenario.name,
             "complete": traj.n_done == system.n_steps, "dt": system.dt,
             "warnings": "\n".join(system.warnings)}
    attrs.update(plant.log_attrs(system))
    if system.maneuver_time is not None:
        attrs["maneuver_time"] = system.maneuver_time
    if isinstance(system.theta_final, (tuple, list)):   # one per coordinate (None: not given)
        tf = [np.nan if v is None else v for v in system.theta_final]
        if not all(np.isnan(tf)):
            attrs["theta_final"] = np.array(tf)
    elif system.theta_final is not None:
        attrs["theta_final"] = system.theta_final
    return Log(data, units, attrs)


chain_log = plant_log  # the modal chain's log is the plant log of its ChainPlant


def rigid_initial_state(system) -> np.ndarray:
    """The rigid arm's initial state (1, 2n_r+1): the plant's frame angles and rates at t = 0."""
    nr = (system.rigid_plant.n_state - 1) // 2
    out = system.plant.outputs(np.asarray(system.x0[:1], float))
    x0r = np.zeros((1, 2 * nr + 1))
    x0r[0, :nr] = out["theta"][0]
    x0r[0, nr:2 * nr] = out["theta_dot"][0]
    return x0r


def simulate_plant(system) -> Log:
    """Run one open-loop scenario on ``system.plant``, and the rigid arm beside it; raises
    ``DivergenceError`` (with the partial log) on divergence."""
    traj = run_plant_batch(system.plant, system.torque, system.x0, system.dt, system.n_steps,
                           system.record_every)
    rigid = (run_plant_batch(system.rigid_plant, system.torque, rigid_initial_state(system),
                             system.dt, traj.n_done, system.record_every)
             if getattr(system, "rigid_arm", True) else None)
    log = plant_log(system, traj, rigid)
    if traj.n_done < system.n_steps:
        raise DivergenceError(f"the state became non-finite by t = "
                              f"{traj.n_done * system.dt:.4g} s", log)
    return log


simulate_chain = simulate_plant


def to_log(system, traj: Trajectory, rigid: Trajectory) -> Log:
    """Case 0 of a single-link trajectory (torque records (R, B)) as the run log: ``plant_log``
    on ``System.plant``."""
    tau = traj.torque.reshape(traj.torque.shape[0], traj.X.shape[1], -1)
    return plant_log(system, Trajectory(traj.t, traj.X, tau, traj.n_done), rigid)
