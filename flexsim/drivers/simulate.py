"""Run a built system with fixed-step RK4 and turn the states into the log (DESIGN.md, "Log").

Recorded quantities (time first):

* ``q = θ + φ'_a(0) u_a``  the joint angle an encoder reads (Eq. 27, 58)
* ``tip_deflection = φ_a(L) u_a``  in-plane deflection of the free end, in the link frame
* ``tip_position``  end point in the inertial frame: (L + u_x(L)) b_1 + u_y(L) b_2 with the
  foreshortening u_x(L) = -½ G_ab(L) u_a u_b (Eq. 35) when stiffening is modelled
* ``energy/kinetic``, ``energy/strain`` (½ k u u), ``energy/gravity``, ``energy/work``
  (Eq. 57), ``energy/vibration``: one vocabulary for every engine (``flexsim.model.energy``)
* ``rigid/theta``, ``rigid/theta_dot``: the same torque applied to a rigid link (Figs. 6-7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsim.build import System
from flexsim.model.single_link import compiled_records, rhs
from flexsim.results.log import Log
from flexsim.rk4 import integrate


class DivergenceError(RuntimeError):
    """The state stopped being finite; ``log`` holds the run up to that point."""

    def __init__(self, message: str, log: Log) -> None:
        super().__init__(message)
        self.log = log


@dataclass(frozen=True)
class Trajectory:
    """Raw result of ``run_batch``: t (R,), X (R, B, 2N+3), torque (R, B); n_done steps."""

    t: np.ndarray
    X: np.ndarray
    torque: np.ndarray
    n_done: int


def run_batch(model, torque, x0: np.ndarray, dt: float, n_steps: int,
              record_every: int = 1, compiled: bool | None = None) -> Trajectory:
    """Integrate a batch of cases of one structure (x0 : (B, 2N+3)).

    ``compiled``: None (default) runs the compiled kernel (``flexsim.model.single_link_numba``)
    when numba is installed, ``FLEXSIM_NO_NUMBA`` is not set and the torque is one of the
    profiles it evaluates, else the numpy path; True runs the kernel (whatever the environment
    says); False the numpy path.  Both give the records of ``flexsim.rk4.integrate`` (equal to
    ~1e-15 relative): on divergence the records stop at the first check that finds a case not
    finite.

    The numpy loop runs in the batch-last layout (state (2N+3, B)); the result is time, batch,
    state.
    """
    rec = compiled_records(model, torque, x0, dt, n_steps, record_every, compiled)
    if rec is not None:
        return Trajectory(*rec)
    t, X, n_done = integrate(rhs(model, torque), np.ascontiguousarray(x0.T), dt, n_steps,
                             record_every)
    tau = np.stack([torque(ti, ti + 0.5 * dt) for ti in t])
    return Trajectory(t, X.transpose(0, 2, 1), tau, n_done)


def to_log(system: System, traj: Trajectory, rigid: Trajectory) -> Log:
    """Case 0 of a single-link trajectory (torque records (R, B)) as the run log: the plant log
    of ``flexsim.drivers.simulate_chain.plant_log`` on ``System.plant``."""
    from flexsim.drivers.simulate_chain import plant_log

    tau = traj.torque.reshape(traj.torque.shape[0], traj.X.shape[1], -1)
    return plant_log(system, Trajectory(traj.t, traj.X, tau, traj.n_done), rigid)


def simulate(system: System) -> Log:
    """Run one scenario (the open-loop driver of every plant,
    ``flexsim.drivers.simulate_chain.simulate_plant``, on ``System.plant``); raises
    ``DivergenceError`` (carrying the partial log) if it diverges."""
    from flexsim.drivers.simulate_chain import simulate_plant

    return simulate_plant(system)


def residual_vibration_energy(log: Log) -> float:
    """``energy/vibration`` at the end of the run [J]: strain energy plus the kinetic energy
    relative to the best-fit rigid arm (``flexsim.model.energy``), ≥ 0 and defined alike for
    every engine and shape set."""
    return float(log["energy/vibration"][-1])


def summary(log: Log) -> dict[str, float]:
    """Headline numbers of a run (units in the names)."""
    t = log["time"]
    out: dict[str, float] = {}
    T = log.attrs.get("maneuver_time")
    if T is not None and T <= t[-1] + 1e-12:   # a run that ends before T: end-of-run values
        i = int(np.argmin(np.abs(t - T)))
        out["maneuver_time_s"] = float(t[i])
        out["theta_at_T_rad"] = float(log["theta"][i, 0])
        out["rigid_theta_at_T_rad"] = float(log["rigid/theta"][i, 0])
        out["work_at_T_J"] = float(log["energy/work"][i])
    if "theta_final" in log.attrs:
        out["theta_final_rad"] = float(log.attrs["theta_final"])
    out["theta_end_rad"] = float(log["theta"][-1, 0])
    out["max_abs_tip_deflection_m"] = float(np.max(np.abs(log["tip_deflection"])))
    out["work_end_J"] = float(log["energy/work"][-1])
    out["residual_vibration_energy_J"] = residual_vibration_energy(log)
    out["max_abs_torque_Nm"] = float(np.max(np.abs(log["torque"])))
    return out
