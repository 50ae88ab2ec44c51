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

import numpy as np

from flexsim.build import System
from flexsim.drivers.simulate_chain import simulate_plant, to_log  # noqa: F401  (re-exported)
from flexsim.drivers.trajectory import Trajectory
from flexsim.model.single_link import rhs
from flexsim.results.log import Log
from flexsim.rk4 import integrate


def run_batch(model, torque, x0: np.ndarray, dt: float, n_steps: int,
              record_every: int = 1, compiled: bool | None = None) -> Trajectory:
    """Integrate a batch of cases of one structure (x0 : (B, 2N+3)).

    ``compiled``: None (default) runs the compiled kernel (``flexsim.model.single_link_numba``)
    when the torque is one of the profiles it evaluates, else the numpy path; True runs the
    kernel; False the numpy path (the tests' reference).  Both give the records of
    ``flexsim.rk4.integrate`` (equal to ~1e-15 relative): on divergence the records stop at the
    first check that finds a case not finite.

    The numpy loop runs in the batch-last layout (state (2N+3, B)); the result is time, batch,
    state.
    """
    from flexsim.model.single_link_numba import compiled_records  # numba on first use

    rec = compiled_records(model, torque, x0, dt, n_steps, record_every, compiled)
    if rec is not None:
        return Trajectory(*rec)
    t, X, n_done = integrate(rhs(model, torque), np.ascontiguousarray(x0.T), dt, n_steps,
                             record_every)
    tau = np.stack([torque(ti, ti + 0.5 * dt) for ti in t])
    return Trajectory(t, X.transpose(0, 2, 1), tau, n_done)


def simulate(system: System) -> Log:
    """Run one scenario (the open-loop driver of every plant,
    ``flexsim.drivers.simulate_chain.simulate_plant``, on ``System.plant``); raises
    ``DivergenceError`` (carrying the partial log) if it diverges."""
    return simulate_plant(system)


