r"""Law ``lqg`` (issue 21): a discrete LQR with a Kalman estimator, designed on the linearised
modal model at the start and the sample time h.

Model: the scenario's modal model (``links[j].modes`` per link, hubs included) linearised at
rest at the start, M ÿ + K y = B T, y = [rigid r (frame angles), elastic v (modal coordinates)]
(``flexsim.drivers.closed_loop_chain.linear_start``), x = [y, ẏ], ẋ = A x + B_c T, discretised
exactly for the zero-order hold: x_{k+1} = Φ x_k + Γ T_k.  Measurements z = [q (encoders,
Eq. 27), s (the distributed sensors)] = C x.

LQR: J = Σ (x − x_a)ᵀ Q (x − x_a) + Tᵀ R T with Q diagonal (``position`` on r, ``modal`` on v,
``rate`` and ``modal_rate`` on their rates) and R = ``effort`` I; K = (R + ΓᵀPΓ)⁻¹ ΓᵀPΦ from the
discrete Riccati equation.  Kalman: a torque disturbance of std ``process_noise`` per joint held
over the sample (W = σ_w² Γ Γᵀ) and sensor noise (V = diag(``encoder_noise``², ``sensor_noise``²));
the a-priori covariance P from the dual Riccati equation, L = P Cᵀ (C P Cᵀ + V)⁻¹ (the current
estimator: the reading of t_k corrects the estimate before the torque of t_k is computed).
Every state gets at least 1e-9 of the largest weight (and W 1e-9 of its largest entry on its
diagonal), so that undamped modes left unweighted keep the Riccati equations solvable.  Both
from ``scipy.linalg.solve_discrete_are`` (scipy is a dependency already; python-control is not
needed at run time); tests/test_issue21_laws.py checks K and L
against python-control's ``dlqr`` and ``dlqe``.

At each sample, with x_a = [θ_a, 0, θ̇_a, 0] (``feedforward: flexible``: x_a = [θ_a, S θ̈_a,
θ̇_a, 0], the modal coordinates on the quasi-static shape the move bends the link into,
``flexsim.controllers.designs.quasi_static_shape``, so that the LQR does not fight that
bending; their rates S θ⃛_a are left at 0: a shaped reference's θ̈ steps at every impulse, and
its jerk would kick the torque — measured on exact_single, peak torque 85 against 59 N m,
residual 0.9 against 0.24 mm) and T_ff the rigid arm's inverse dynamics along the reference
(as ``pd`` uses it):

    x̂ ← x̂⁻ + L (z − C x̂⁻),    T = T_ff − K (x̂ − x_a),    x̂⁻ ← Φ x̂ + Γ T.

Choosing the weights: start from ``position`` = 1/θ_tol² (θ_tol the angle error you accept) and
``effort`` = 1/T_max² (the torque you can spend on it); ``rate`` ≈ ``position``/ω² puts the
rigid closed-loop bandwidth near ω; ``modal`` and ``modal_rate`` > 0 damp the modes actively
(weights on u in sqrt(kg) m: ``modal`` ≈ ``position``/φ'(0)² weighs a root slope like an angle).
The estimator's noise levels are its tuning knobs: a small ``process_noise`` against the
sensor noise trusts the model (slow, smooth estimates), a large one trusts the sensors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LQGLaw:
    K: np.ndarray        # (p, 2n)
    L: np.ndarray        # (2n, m)
    Phi: np.ndarray      # (2n, 2n)
    Gam: np.ndarray      # (2n, p)
    C: np.ndarray        # (m, 2n)
    rigid: np.ndarray    # positions of the frame angles in y
    n: int
    feedforward: object  # (ref, ref_d, ref_dd) (B, p) -> T_ff (B, p)
    shape: np.ndarray | None = None    # (n_v, p) S of ``feedforward: flexible``
    elastic: np.ndarray | None = None  # positions of the modal coordinates in y

    @property
    def n_state(self) -> int:
        return 2 * self.n

    def init(self, B: int, x0: np.ndarray | None = None) -> np.ndarray:
        out = np.zeros((B, 2 * self.n))
        if x0 is not None:
            out[:] = x0
        return out

    def __call__(self, xp: np.ndarray, q: np.ndarray, s: np.ndarray, r: np.ndarray,
                 r_d: np.ndarray, r_dd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T (B, p), next a-priori estimate) from the a-priori estimate xp (B, 2n), the
        readings and the reference."""
        z = np.concatenate([q, s], axis=1)
        xh = xp + (z - xp @ self.C.T) @ self.L.T
        xa = np.zeros_like(xh)
        xa[:, self.rigid] = r
        xa[:, self.n + self.rigid] = r_d
        if self.shape is not None:
            xa[:, self.elastic] = r_dd @ self.shape.T
        T = self.feedforward(r, r_d, r_dd) - (xh - xa) @ self.K.T
        return T, xh @ self.Phi.T + T @ self.Gam.T


def design(M: np.ndarray, Kst: np.ndarray, Bm: np.ndarray, C: np.ndarray, rigid: np.ndarray,
           elastic: np.ndarray, h: float, spec, feedforward, flexible: bool = False,
           ) -> LQGLaw:
    """The law on the linear model M ÿ + K y = B T with readings z = C x (module docstring)."""
    import scipy.linalg as sla

    n = M.shape[0]
    p = Bm.shape[1]
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ Kst
    Bc = np.zeros((2 * n, p))
    Bc[n:] = Minv @ Bm
    E = sla.expm(np.block([[A, Bc], [np.zeros((p, 2 * n + p))]]) * h)
    Phi, Gam = E[:2 * n, :2 * n], E[:2 * n, 2 * n:]
    qd = np.zeros(2 * n)
    qd[rigid], qd[elastic] = spec.position, spec.modal
    qd[n + rigid], qd[n + elastic] = spec.rate, spec.modal_rate
    # a weight of 1e-9 of the largest on every state: an undamped mode left unweighted is not
    # detectable and the Riccati equation has no stabilising solution otherwise
    qd = np.maximum(qd, 1e-9 * qd.max())
    Q, R = np.diag(qd), spec.effort * np.eye(p)
    W = spec.process_noise**2 * Gam @ Gam.T
    W = W + 1e-9 * np.max(np.abs(W)) * np.eye(2 * n)
    V = np.diag([spec.encoder_noise**2] * p + [spec.sensor_noise**2] * (C.shape[0] - p))
    try:
        P = sla.solve_discrete_are(Phi, Gam, Q, R)
        S = sla.solve_discrete_are(Phi.T, C.T, W, V)
    except (np.linalg.LinAlgError, ValueError) as exc:
        from flexsim.errors import ScenarioError

        raise ScenarioError("controller.lqg", f"no LQG design for these weights ({exc})") \
            from None
    K = np.linalg.solve(R + Gam.T @ P @ Gam, Gam.T @ P @ Phi)
    L = S @ C.T @ np.linalg.inv(C @ S @ C.T + V)
    shape = None
    if flexible:
        from flexsim.controllers.designs import quasi_static_shape

        shape = quasi_static_shape(M, Kst, Bm, np.asarray(rigid), np.asarray(elastic))
    return LQGLaw(K, L, Phi, Gam, C, np.asarray(rigid), n, feedforward, shape,
                  np.asarray(elastic))
