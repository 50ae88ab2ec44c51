"""Run a built system with fixed-step RK4 and turn the states into the log (DESIGN.md, "Log").

Recorded quantities (time first):

* ``q = θ + φ'_a(0) u_a``  the joint angle an encoder reads (Eq. 27, 58)
* ``tip_deflection = φ_a(L) u_a``  in-plane deflection of the free end, in the link frame
* ``tip_position``  end point in the inertial frame: (L + u_x(L)) b_1 + u_y(L) b_2 with the
  foreshortening u_x(L) = -½ G_ab(L) u_a u_b (Eq. 35) when stiffening is modelled
* ``energy/work`` (Eq. 57), ``energy/kinetic`` (= ``kinetic_rigid`` ½ I_1 θ̇² +
  ``kinetic_elastic`` ½ m u̇u̇, the elastic rates relative to the frame, never negative, +
  ``kinetic_coupling`` f u̇ θ̇ + ½ S uu θ̇², either sign), ``energy/potential`` (½ k u u)
* ``rigid/theta``, ``rigid/theta_dot``: the same torque applied to a rigid link (Figs. 6-7).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from flexsim.build import System
from flexsim.model.integrals import ModalIntegrals
from flexsim.model.single_link import energy, rhs, single_link_model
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
    if compiled:
        from flexsim.model import single_link_numba as kernel

        if not kernel.supports(torque):
            raise TypeError(f"the compiled kernel does not evaluate {type(torque).__name__}")
    elif compiled is None:
        from flexsim.model.single_link import compiled_kernel

        kernel = compiled_kernel()
        if kernel is not None and not kernel.supports(torque):
            kernel = None
    else:
        kernel = None
    if kernel is not None and x0.shape[0]:
        n_rec = n_steps // record_every + 1
        t = 0.0 + dt * record_every * np.arange(n_rec)     # rk4.integrate's record times
        res = kernel.integrate(model, torque, x0, dt, n_steps, record_every, isolate=False,
                               keep=True, t_rec=t)
        n_done = int(res.done.min())
        r = n_done // record_every + 1 if n_done < n_steps else n_rec
        return Trajectory(t[:r], res.X[:r], res.tau[:r], n_done)
    t, X, n_done = integrate(rhs(model, torque), np.ascontiguousarray(x0.T), dt, n_steps,
                             record_every)
    tau = np.stack([torque(ti, ti + 0.5 * dt) for ti in t])
    return Trajectory(t, X.transpose(0, 2, 1), tau, n_done)


def _rigid_model(integrals: ModalIntegrals, length: float):
    empty = replace(integrals, m=np.zeros((0, 0)), k=np.zeros((0, 0)), h=np.zeros((0, 0)),
                    e=np.zeros((0, 0)), f=np.zeros(0), t=np.zeros(0), phi_root=np.zeros(0),
                    dphi_root=np.zeros(0), phi_tip=np.zeros(0), dphi_tip=np.zeros(0),
                    G_root=np.zeros((0, 0)), G_tip=np.zeros((0, 0)))
    return single_link_model([empty], [length])


def to_log(system: System, traj: Trajectory, rigid: Trajectory) -> Log:
    """Case 0 of a trajectory as the run log."""
    model = system.model
    N = model.n_modes
    n = N + 1
    X = traj.X[:, 0, :]
    theta, u, th_d, u_d = X[:, 0], X[:, 1:n], X[:, n], X[:, n + 1:2 * n]
    dphi0, phiL = model.dphi0[0], model.phi_tip[0]
    w = u @ phiL
    ux = -0.5 * np.einsum("ti,ij,tj->t", u, model.G_tip[0], u) if model.stiffening else 0.0
    L = float(model.length[0])
    c, s = np.cos(theta), np.sin(theta)
    tip = np.stack([(L + ux) * c - w * s, (L + ux) * s + w * c, np.zeros_like(theta)], axis=-1)
    E = energy(model, u[:, None, :], th_d[:, None], u_d[:, None, :])
    R = rigid.X.shape[0]
    data = {
        "time": traj.t,
        "theta": theta[:, None], "theta_dot": th_d[:, None],
        "q": (theta + u @ dphi0)[:, None], "q_dot": (th_d + u_d @ dphi0)[:, None],
        "modal": u, "modal_dot": u_d,
        "torque": traj.torque[:, :1],
        "tip_deflection": w[:, None],
        "tip_position": tip,
        "energy/work": X[:, 2 * n],
        "energy/kinetic": E.kinetic[:, 0],
        "energy/kinetic_rigid": E.kinetic_rigid[:, 0],
        "energy/kinetic_elastic": E.kinetic_elastic[:, 0],
        "energy/kinetic_coupling": E.kinetic_coupling[:, 0],
        "energy/potential": E.potential[:, 0],
        "rigid/theta": rigid.X[:R, 0, 0:1],
        "rigid/theta_dot": rigid.X[:R, 0, 1:2],
    }
    units = {k: "rad" for k in ("theta", "q", "rigid/theta")}
    units.update({k: "rad/s" for k in ("theta_dot", "q_dot", "rigid/theta_dot")})
    units.update({"time": "s", "modal": "sqrt(kg) m", "modal_dot": "sqrt(kg) m/s",
                  "torque": "N m", "tip_deflection": "m", "tip_position": "m"})
    units.update({k: "J" for k in data if k.startswith("energy/")})
    attrs = {"scenario": system.scenario.text, "name": system.scenario.name,
             "complete": traj.n_done == system.n_steps, "dt": system.dt,
             "warnings": "\n".join(system.warnings)}
    if system.theta_final is not None:
        attrs["theta_final"] = system.theta_final
    if system.maneuver_time is not None:
        attrs["maneuver_time"] = system.maneuver_time
    return Log(data, units, attrs)


def simulate(system: System) -> Log:
    """Run one scenario; raises ``DivergenceError`` (carrying the partial log) if it diverges."""
    traj = run_batch(system.model, system.torque, system.x0, system.dt, system.n_steps,
                     system.record_every)
    rigid_model = _rigid_model(system.integrals, float(system.model.length[0]))
    x0r = np.array([[system.x0[0, 0], system.x0[0, system.model.n_dof], 0.0]])
    rigid = run_batch(rigid_model, system.torque, x0r, system.dt, traj.n_done,
                      system.record_every)
    log = to_log(system, traj, rigid)
    if traj.n_done < system.n_steps:
        t_bad = traj.n_done * system.dt
        raise DivergenceError(f"the state became non-finite by t = {t_bad:.4g} s", log)
    return log


def residual_elastic_energy(log: Log) -> float:
    """K − K_rigid + strain energy at the end of the run [J]: the energy not in the rigid
    motion of the frames, defined alike for every engine (after a rest-to-rest maneuver the
    frames are at rest and it is the residual vibration energy, never negative then)."""
    pot = log.data.get("energy/potential_elastic", log["energy/potential"])
    return float(log["energy/kinetic"][-1] - log["energy/kinetic_rigid"][-1] + pot[-1])


def summary(log: Log) -> dict[str, float]:
    """Headline numbers of a run (units in the names)."""
    t = log["time"]
    out: dict[str, float] = {}
    T = log.attrs.get("maneuver_time")
    if T is not None:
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
    out["residual_elastic_energy_J"] = residual_elastic_energy(log)
    out["max_abs_torque_Nm"] = float(np.max(np.abs(log["torque"])))
    return out
