"""Explicit Runge-Kutta steps from a Butcher tableau (``flexsim.model.tableau``: the classical
RK4 tableau, paper: dt = 1 ms, its stability limit and the compiled kernels' factors).

    k_i = f(t + c_i dt, x + dt Σ_j a_ij k_j, t_mid),   x_{n+1} = x_n + dt Σ_i b_i k_i

``t_mid = t + dt/2`` is passed to every stage so that piecewise inputs (bang-bang torque, the end
of a maneuver) are evaluated as their continuation from inside the step; with their switching
times on the step grid the method keeps its fourth order (tested).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flexsim.model.tableau import RK4, ButcherTableau
from flexsim.progress import report

RHS = Callable[[float, np.ndarray, float], np.ndarray]


_PLANS: dict[int, tuple] = {}


def _plan(tableau: ButcherTableau) -> tuple:
    """(c_i, ((j, a_ij) for the nonzero a_ij)) per stage, made once per tableau."""
    plan = _PLANS.get(id(tableau))
    if plan is None or plan[0] is not tableau:
        stages = tuple((ci, tuple((j, aij) for j, aij in enumerate(tableau.a[i]) if aij))
                       for i, ci in enumerate(tableau.c))
        plan = _PLANS[id(tableau)] = (tableau, stages, tableau.b)
    return plan


def rk_step(tableau: ButcherTableau, f: RHS, t: float, x: np.ndarray, dt: float) -> np.ndarray:
    """One explicit Runge-Kutta step; ``x`` may have any shape.  Returns a new array.

    k_i = f(t + c_i dt, x + Σ_j (dt a_ij) k_j, t_mid) over the nonzero a_ij in order, then
    x + Σ_i (dt b_i) k_i accumulated in order (the compiled kernels' order)."""
    t_mid = t + 0.5 * dt
    _, stages, b = _plan(tableau)
    ks: list[np.ndarray] = []
    for ci, row in stages:
        xi = x
        for j, aij in row:
            xi = xi + (dt * aij) * ks[j]
        ks.append(f(t + ci * dt, xi, t_mid))
    out = x.copy()
    for bi, ki in zip(b, ks):
        out += (dt * bi) * ki
    return out


@dataclass(frozen=True)
class Steps:
    """What ``run_steps`` did: the final state, the steps completed, the records made and why
    it stopped early (None: it ran ``n_steps``, or the state stopped being finite)."""

    x: np.ndarray
    n_done: int
    n_records: int
    reason: str | None = None


def run_steps(f: RHS | None, x0: np.ndarray, dt: float, n_steps: int, record_every: int,
              record: Callable[[int, np.ndarray], None], *, tableau: ButcherTableau = RK4,
              t0: float = 0.0,
              sample: Callable[[int, float, np.ndarray], RHS | None] | None = None,
              sample_every: int = 1,
              after_step: Callable[[float, np.ndarray], None] | None = None,
              divergence: str = "stop",
              isolated: tuple[np.ndarray, np.ndarray] | None = None,
              stop: Callable[[int, np.ndarray], str | None] | None = None) -> Steps:
    """The one fixed-step loop of flexsim: every driver's numpy path steps through here.

    For k = 0 .. n_steps, in this order:

    1. ``sample(k, t_k, x)`` at every ``sample_every``-th step (the closed loop's sampler:
       measure, estimate, control): it returns the right-hand side to integrate until the next
       sample (the plant under the torque it holds: the input passed explicitly, as a new
       ``f``; ``f`` may then be None), or None to stop the run at step k;
    2. ``record(r, x)`` at every ``record_every``-th step (r = k / record_every);
    3. one step x ← ``rk_step(tableau, f, t_k, x, dt)``, then ``after_step(t_k, x)`` (the
       closed loop's rigid arm);
    4. the checks of step s = k + 1: ``stop(s, x)`` (a reason stops the run; the stopping state
       is recorded as one more record), then the divergence check every
       ``max(record_every, 50)`` steps and at the last step — ``divergence="stop"``: a
       non-finite state ends the run (recorded when s is a record step, as the records of
       ``integrate`` are cut); ``"isolate"``: the non-finite cases (columns of the batch-last
       state) are flagged in ``isolated = (bad, done)`` with their step and zeroed, and the
       batch goes on (the sweep); ``"none"``: no check (the closed loop checks at its samples).

    ``x0`` is not modified when ``f`` returns new arrays (``rk_step`` copies).
    """
    x = x0
    check_every = max(record_every, 50)
    r_next = 0
    for k in range(n_steps + 1):
        tk = t0 + k * dt
        if sample is not None and k % sample_every == 0:
            f = sample(k, tk, x)
            if f is None:
                return Steps(x, k, r_next)
        if k % record_every == 0:
            record(k // record_every, x)
            r_next = k // record_every + 1
        if k == n_steps:
            break
        x = rk_step(tableau, f, tk, x, dt)
        if after_step is not None:
            after_step(tk, x)
        s = k + 1
        if s % check_every == 0:
            report(s / n_steps)
        if stop is not None:
            reason = stop(s, x)
            if reason is not None:
                record(r_next, x)
                return Steps(x, s, r_next + 1, reason)
        if divergence == "none" or not (s % check_every == 0 or s == n_steps):
            continue
        if divergence == "isolate":
            fin = np.isfinite(x).all(axis=0)
            if not fin.all():
                bad, done = isolated
                done[~fin & ~bad] = s
                bad |= ~fin
                x[:, ~fin] = 0.0
        elif not np.isfinite(x).all():
            if s % record_every == 0:
                record(s // record_every, x)
                r_next += 1
            return Steps(x, s, r_next)
    return Steps(x, n_steps, r_next)


def integrate(f: RHS, x0: np.ndarray, dt: float, n_steps: int, record_every: int = 1,
              tableau: ButcherTableau = RK4, t0: float = 0.0,
              ) -> tuple[np.ndarray, np.ndarray, int]:
    """Fixed-step integration into preallocated arrays (``run_steps`` recording every state).

    Parameters
    ----------
    f : right-hand side ``f(t, x, t_mid) -> dx/dt`` on states shaped like ``x0``
    x0 : initial state, any shape (flexsim passes (n_state, B))
    dt : step [s]; n_steps : number of steps; record_every : keep every n-th state

    Returns
    -------
    t : (R,) recorded times; X : (R, *x0.shape) recorded states (time first);
    n_done : steps completed (< n_steps if the state stopped being finite: the records after it
    are cut off).
    """
    n_rec = n_steps // record_every + 1
    X = np.empty((n_rec,) + x0.shape)
    t = t0 + dt * record_every * np.arange(n_rec)

    def record(r: int, x: np.ndarray) -> None:
        X[r] = x

    res = run_steps(f, x0, dt, n_steps, record_every, record, tableau=tableau, t0=t0)
    return t[:res.n_records], X[:res.n_records], res.n_done
