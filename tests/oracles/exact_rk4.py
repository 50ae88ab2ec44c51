"""The exact engine stepped by the generic RK4 loop (``flexsim.rk4.integrate``): its
right-hand side on batch-last states, the second path the production fast path
(``flexsim.model.exact.integrate_stages``) is checked against.  Production does not use it
(moved here from ``flexsim.model.exact``, issue 22)."""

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
