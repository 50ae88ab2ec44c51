"""Static equilibrium under gravity: ``initial.equilibrium: static`` (issue 24).

A raised arm that starts undeformed falls into its own weight: the first instants of the run
are a vibration of the size of the static deflection (the energy plot opens with a spike).
The static start solves, at the initial joint (frame) angles θ_0 and at rest, for the elastic
coordinates e and the joint torques T that hold the arm:

    G(θ_0, e; ẏ = 0) = B(θ_0, e) T          (Eqs. 18-22 at rest: K e + gravity load = B T)

n equations (every coordinate's), n unknowns (the elastic coordinates and one torque per
actuated coordinate), solved by Newton's method on the plant's own ``terms`` (so the same
nonlinear statics as the dynamics it starts: the paper's model, the nonlinear modal chain, the
exact engine).  In the linear limit the elastic rows are K e = −(gravity load) + B_e T, the
torque entering the elastic rows only where the functions turn at the joint (φ'(0) ≠ 0,
pinned-free); the rigid rows give the holding torques.  The run then starts from that shape at
rest; the scenario's own input torques are applied as given (the holding torques are reported,
not added: an input that does not hold the arm lets it move).

The frame angles held are the plant's coordinates: for clamped functions (root-tangent frames,
the defaults) and the exact engine, the angle of the root tangent, i.e. a clamped root; for
pinned-free / free-free functions the frame (mean-axis) angle.
"""

from __future__ import annotations

import numpy as np


def static_equilibrium(plant, y0: np.ndarray, tol: float = 1e-11, max_iter: int = 40
                       ) -> tuple[np.ndarray, np.ndarray, float]:
    """(y, T, residual): the configuration y (n,) with the joint coordinates of y0 and the
    elastic ones of static equilibrium, the holding torques T (p,) [N m] and the final
    residual |G − B T|∞ [N m] (module docstring).  Newton's method with a forward-difference
    Jacobian evaluated in one batch call of ``plant.terms``."""
    y0 = np.asarray(y0, float).reshape(-1)
    n = y0.size
    rig = np.asarray(plant.actuated_index, int)
    el = np.setdiff1d(np.arange(n), rig)
    p = rig.size
    z = np.concatenate([y0[el], np.zeros(p)])

    def residual(Z: np.ndarray) -> np.ndarray:
        Y = np.tile(y0, (Z.shape[0], 1))
        Y[:, el] = Z[:, :el.size]
        _, G, Bm = plant.terms(Y, np.zeros_like(Y))
        return G - np.einsum("bnp,bp->bn", Bm[:, :, :p], Z[:, el.size:])

    r = residual(z[None])[0]
    scale = max(float(np.max(np.abs(r))), 1e-12)
    for _ in range(max_iter):
        h = 1e-7 * (1.0 + np.abs(z))
        Z = np.tile(z, (z.size + 1, 1))
        Z[1:] += np.diag(h)
        R = residual(Z)
        J = ((R[1:] - R[0]) / h[:, None]).T
        step = np.linalg.solve(J, -R[0])
        z = z + step
        r = residual(z[None])[0]
        if np.max(np.abs(r)) <= tol * scale and np.max(np.abs(step)) <= 1e-12 * (
                1.0 + np.max(np.abs(z))):
            break
    y = y0.copy()
    y[el] = z[:el.size]
    return y, z[el.size:], float(np.max(np.abs(r)))


NOTE = "static equilibrium start:"


def static_start(system):
    """The built open-loop ``system`` (``flexsim.run_setup.RunSetup``) started from static
    equilibrium: its x0 with the elastic coordinates of ``static_equilibrium`` (rates as
    given), and the holding torques (p,) [N m]."""
    from dataclasses import replace

    plant = system.plant
    n = (plant.n_state - 1) // 2
    y, T, res = static_equilibrium(plant, np.asarray(system.x0[0, :n]))
    x0 = np.array(system.x0, float, copy=True)
    x0[0, :n] = y
    names = ", ".join(f"{c} {t:.6g}" for c, t in zip(plant.coordinates, T))
    note = (f"{NOTE} the arm starts in its static shape under gravity; "
            f"holding torques {names} N m (the scenario's input torques are applied as given)")
    warnings = tuple(w for w in system.warnings if not w.startswith(NOTE))
    return replace(system, x0=x0, warnings=(*warnings, note)), T
