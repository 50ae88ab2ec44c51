"""The exact engine stepped by the generic RK4 loop (``flexsim.rk4.integrate``): its
right-hand side on batch-last states, the second path the production fast path
(``flexsim.model.exact.integrate_stages``) is checked against; and ``integrate``, the
production stage loop driven by a torque callable for one state (what the engine's tests and
``benchmarks/bench_exact.py`` step).  Production uses neither (moved here from
``flexsim.model.exact``, issue 22)."""

from __future__ import annotations

import numpy as np

from flexsim.model import exact


def make_rhs(model: exact.ExactModel, torque):
    """f(t, x, t_mid) for ``flexsim.rk4.integrate`` on batch-last states (2 nv, B).

    ``torque(t, t_mid)`` returns (p,) or (B, p) [N m] (the modal engine's ``JointInputs``
    convention, batch first); a fresh workspace is used.
    """
    work = exact.workspace(model)
    p = exact.n_joints(model)

    def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
        T = np.asarray(torque(t, t_mid), float)
        if T.ndim == 2:
            T = T.T
        if x.ndim == 2 and x.shape[1] == 1:
            out = np.empty_like(x)
            out[:, 0] = exact.rhs(model, t, x[:, 0], T.reshape(p), work)
            return out
        return exact.rhs(model, t, x, T, work)

    return f


def integrate(model: exact.ExactModel, torque, x0: np.ndarray, dt: float, n_steps: int,
              substeps: int = 1, record_every: int = 1, t0: float = 0.0,
              ) -> tuple[np.ndarray, np.ndarray]:
    """Classical RK4 for one state with a torque callable: the production stage loop
    ``flexsim.model.exact.integrate_stages`` with the torque sampled at every stage beforehand
    (cut after a non-finite state, as it is).

    Parameters
    ----------
    torque : ``torque(t, t_mid) -> (p,)`` [N m], called at every stage with ``t_mid`` the
        midpoint of the *outer* step of length dt (piecewise inputs switch on the dt grid)
    x0 : (2 nv,); dt : outer step [s]; n_steps : outer steps; substeps : RK4 steps per dt
        (choose dt/substeps · ω_max ≤ 2.5, ``max_frequency``); record_every : outer steps
        between records

    Returns
    -------
    t : (R,) [s], X : (R, 2 nv) recorded states (time first), R = n_steps // record_every + 1
    """
    x0 = np.asarray(x0, float)
    nv = model.nv
    h = dt / substeps
    p = int(model.actuated.size)
    k = np.arange(n_steps * substeps)
    tk = t0 + (k // substeps) * dt + (k % substeps) * h     # substep starts
    tm = t0 + (k // substeps + 0.5) * dt                    # the outer step's midpoint
    tau = np.empty((k.size, 3, p))
    for i in range(k.size):
        for j, c in enumerate((0.0, 0.5, 1.0)):
            tau[i, j] = np.asarray(torque(tk[i] + c * h, tm[i]), float).reshape(p)
    x = np.concatenate([x0, [0.0]])                         # the work row of integrate_stages
    Xw, _ = exact.integrate_stages(model, tau, x, h, k.size, record_every * substeps)
    t = t0 + dt * record_every * np.arange(Xw.shape[0])
    return t, Xw[:, :2 * nv]
