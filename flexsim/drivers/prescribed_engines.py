"""Prescribed motion on each engine (the equations: ``flexsim.drivers.prescribed``): the
constrained solve on ``Plant.terms`` and, per engine, the start of a run on its law and its
integration.  An engine's record (``flexsim.build.ENGINES``) names its ``prescribe`` (the
scenario and the engine's own builder -> a ``PrescribedSystem`` started on the law) and its
``run_prescribed`` (that system -> the log); ``flexsim.drivers.prescribed`` is the one driver
that asks the record.  This module imports nothing of the builders, so the records may name
its functions.

``start_link`` / ``run_link``  the closed form of Eqs. 54-55 (``prescribed_rhs``, or one
    compiled call for a spin-up or rest-to-rest law, ``flexsim.model.prescribed_numba``);
``start_nonlinear`` / ``run_nonlinear``  one link on the nonlinear chain
    (``flexsim.model.chain_nl``: exact kinematics, full energy), RK4 on ``NLChainPlant.terms``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from flexsim.controllers.references import RestToRest
from flexsim.drivers.simulate_chain import to_log
from flexsim.drivers.trajectory import DivergenceError, Trajectory
from flexsim.errors import ScenarioError
from flexsim.inputs import AngleTable, Motion, SpinUp, build_motion, eval_time, motion_breaks
from flexsim.model.single_link import SingleLinkModel
from flexsim.results.log import Log
from flexsim.results.monitors import RUNAWAY_LIMIT, attach_monitors
from flexsim.rk4 import run_steps
from flexsim.scenario import Scenario, one_input

#: an engine's own builder (``Engine.build``: Scenario -> its built open-loop run)
Builder = Callable[[Scenario], Any]


@dataclass(frozen=True)
class PrescribedSystem:
    """A built kinematically driven run: the plant ``system`` and the law of its joint."""

    system: Any
    motion: Motion
    warnings: tuple[str, ...]


def _check_start_rate(scenario: Scenario, rate0: float) -> None:
    """``initial.theta_dot`` must be left out (0: the law's) or equal the law's rate at 0."""
    given = scenario.spec.initial.theta_dot[0]
    if given != 0.0 and abs(given - rate0) > 1e-9:
        raise ScenarioError("initial.theta_dot", f"the prescribed law starts at {rate0:g} rad/s; "
                                                 f"leave it out or give that, got {given:g}")


def bare(scenario: Scenario) -> Scenario:
    """The scenario without its input (the plant a prescribed law drives carries no torque)."""
    return replace(scenario, spec=scenario.spec.model_copy(update={"input": None}))


def start_link(scenario: Scenario, build: Builder) -> PrescribedSystem:
    """The single link (``build``: ``flexsim.build.build_single_link``) without a torque, plus
    the prescribed law of its joint, started on the constraint q = θ + φ'(0)·u."""
    system = build(bare(scenario))
    system = replace(system, scenario=scenario)
    motion = build_motion(scenario)
    rate0 = float(np.ravel(motion(0.0)[1])[0])
    _check_start_rate(scenario, rate0)
    warnings = list(system.warnings)
    dt = system.dt
    for tb in motion_breaks(motion):
        if abs(tb / dt - round(tb / dt)) > 1e-6 and not isinstance(motion, AngleTable):
            warnings.append(f"input: switching time {tb:g} s is not a multiple of dt; RK4 "
                            "loses accuracy in that step")
    # start on the constraint: q(0) = θ + φ'(0)·u  ->  θ(0) = q(0) − φ'(0)·u(0)
    N = system.model.n_modes
    x0 = system.x0.copy()
    d0 = system.model.dphi0[0]
    x0[0, 0] = float(np.ravel(motion(0.0)[0])[0]) - x0[0, 1:N + 1] @ d0
    x0[0, N + 1] = rate0 - x0[0, N + 2:2 * N + 2] @ d0
    system = replace(system, x0=x0, theta_final=None, maneuver_time=motion.end_time,
                     warnings=tuple(warnings))
    return PrescribedSystem(system, motion, tuple(warnings))


# --- the nonlinear chain (flexsim.model.chain_nl) ---------------------------------------------

def start_nonlinear(scenario: Scenario, build: Builder) -> PrescribedSystem:
    """A prescribed single link on the nonlinear chain (exact kinematics, full energy): the
    chain build (``build``: ``flexsim.build_chain.build_chain``) without the torque input,
    started on the law (undeformed, at rest relative to the joint)."""
    spec = scenario.spec
    if len(spec.links) > 1 or spec.base_rotation:
        raise ScenarioError("input.prescribe", "prescribed motion is implemented for a single "
                                               "link in the horizontal plane")
    system = build(bare(scenario))
    motion = build_motion(scenario)
    q0, qd0, _ = (float(np.ravel(v)[0]) for v in motion(0.0))
    _check_start_rate(scenario, qd0)
    nl = system.nl
    from flexsim.model.chain_nl import encoder_matrix

    c = encoder_matrix(nl)[0]                      # q = c·y (Eq. 27)
    x0 = system.x0.copy()
    n = nl.n
    x0[0, 0] += q0 - float(c @ x0[0, :n])          # θ so that q(0) = q0
    x0[0, n] += qd0 - float(c @ x0[0, n:2 * n])
    system = replace(system, scenario=scenario, x0=x0, theta_final=(None,),
                     maneuver_time=motion.end_time)
    return PrescribedSystem(system, motion, tuple(system.warnings))


def nonlinear_constrained(nl, y: np.ndarray, yd: np.ndarray, q_dd: np.ndarray,
                          ) -> tuple[np.ndarray, np.ndarray]:
    """ÿ (B, n) and the drive torque T (B,) of the nonlinear chain with joint 1 following q̈
    (``plant_constrained`` on ``NLChainPlant.terms``, c the encoder row: equal to the torque's
    column b, with the orientation constraints the torque acts on exactly the joint angle)."""
    from flexsim.model.chain_nl import encoder_matrix
    from flexsim.model.plant import NLChainPlant

    return plant_constrained(NLChainPlant(nl), y, yd, encoder_matrix(nl)[0], q_dd)


def run_nonlinear(ps: PrescribedSystem) -> Log:
    """RK4 over [y, ẏ, W] (``flexsim.rk4.integrate``), the drive's work W = ∫ T q̇ dt, and the
    log of ``flexsim.drivers.simulate_chain.plant_log`` with ``rigid/theta`` the prescribed q, q̇."""
    from flexsim.drivers.simulate_chain import plant_log
    from flexsim.model.chain_nl import encoder_matrix
    from flexsim.rk4 import integrate

    sys_, motion = ps.system, ps.motion
    nl = sys_.nl
    n = nl.n
    c = encoder_matrix(nl)[0]

    def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
        qdd = np.ravel(motion(eval_time(t, t_mid))[2])[:1]
        ydd, T = nonlinear_constrained(nl, x[:n].T, x[n:2 * n].T, qdd)
        out = np.empty_like(x)
        out[:n] = x[n:2 * n]
        out[n:2 * n] = ydd.T
        out[2 * n] = T * (c @ x[n:2 * n])
        return out

    with np.errstate(all="ignore"):
        t, X, n_done = integrate(f, np.ascontiguousarray(sys_.x0.T), sys_.dt, sys_.n_steps,
                                 sys_.record_every)
        X = X.transpose(0, 2, 1)                        # (R, B, 2n+1)
        _, _, qdd = motion(t + 1e-9 * sys_.dt)
        qdd = np.broadcast_to(qdd, t.shape)
        _, T = nonlinear_constrained(nl, X[:, 0, :n], X[:, 0, n:2 * n],
                                     np.ascontiguousarray(qdd))
    q, qd, _ = motion(t)
    XR = np.zeros((t.size, 1, 3))
    XR[:, 0, 0] = np.broadcast_to(q, t.shape)
    XR[:, 0, 1] = np.broadcast_to(qd, t.shape)
    tau = T.reshape(-1, 1, 1)
    log = plant_log(sys_, Trajectory(t, X, tau, n_done), Trajectory(t, XR, tau, n_done))
    attrs = dict(log.attrs)
    attrs.update({"prescribed": one_input(sys_.scenario.spec).prescribe,
                  "complete": n_done == sys_.n_steps})
    log = Log(log.data, log.units, attrs)
    if n_done < sys_.n_steps:
        raise DivergenceError(f"non-finite state at t = {n_done * sys_.dt:.4g} s", log)
    return log


def constrained_solve(M: np.ndarray, G: np.ndarray, b: np.ndarray, c: np.ndarray,
                      q_dd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ÿ (B, n) and the drive torque T (B,) [N m] of M ÿ + G = b T with the joint angle
    q = cᵀ y following q̈ (module doc): [[M, −b], [cᵀ, 0]] [ÿ; T] = [−G; q̈], batched (one
    (n+1)² solve per case).  M (B, n, n), G (B, n), b (B, n) the driven joint's column of the
    plant's input matrix, c (n,) or (B, n) its encoder row (Eq. 27), q_dd (B,)."""
    B, n = G.shape
    A = np.zeros((B, n + 1, n + 1))
    A[:, :n, :n] = M
    A[:, :n, n] = -b
    A[:, n, :n] = c
    r = np.concatenate([-G, np.broadcast_to(q_dd, (B,))[:, None]], axis=1)
    sol = np.linalg.solve(A, r[..., None])[..., 0]
    return sol[:, :n], sol[:, n]


def plant_constrained(plant, y: np.ndarray, yd: np.ndarray, c: np.ndarray | None,
                      q_dd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``constrained_solve`` on ``plant.terms(y, ẏ)`` (y, ẏ (B, n)), joint 1 driven; ``c``
    None: the torque's own column (q = bᵀ y: a moment at the pin does work T δq, Eq. 58)."""
    M, G, Bm = plant.terms(y, yd)
    b = Bm[:, :, 0]
    return constrained_solve(M, G, b, b if c is None else c, q_dd)


def constrained_accelerations(model: SingleLinkModel, u: np.ndarray, th_d: np.ndarray,
                              u_d: np.ndarray, q_dd: np.ndarray,
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """θ̈ (B,), ü (B, N) and the drive torque T (B,) [N m] of the single link under q̈
    prescribed (``plant_constrained`` on ``SingleLinkPlant.terms``: Eqs. 54-55, c = b).

    u, u_d : (B, N) [sqrt(kg) m, /s]; th_d, q_dd : (B,) [rad/s, rad/s²]."""
    from flexsim.model.plant import SingleLinkPlant

    B = u.shape[0]
    y = np.concatenate([np.zeros((B, 1)), u], axis=1)    # M, G, b do not depend on θ
    yd = np.concatenate([th_d[:, None], u_d], axis=1)
    ydd, T = plant_constrained(SingleLinkPlant(model), y, yd, None, q_dd)
    return ydd[:, 0], ydd[:, 1:], T


def prescribed_rhs(model: SingleLinkModel, motion: Motion):
    """ẋ of the state [θ, u, θ̇, u̇, W] (batch-first (B, 2N+3)) under the prescribed law."""
    from flexsim.model.plant import SingleLinkPlant

    N = model.n_modes
    n = N + 1
    d0 = model.dphi0
    plant = SingleLinkPlant(model)

    def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
        B = x.shape[0]
        _, _, qdd = motion(eval_time(t, t_mid))
        qdd = np.broadcast_to(np.ravel(qdd)[:1] if np.size(qdd) == 1 else qdd, (B,))
        th_d, u_d = x[:, n], x[:, n + 1:2 * n]
        ydd, T = plant_constrained(plant, x[:, :n], x[:, n:2 * n], None, qdd)
        out = np.empty_like(x)
        out[:, :n] = x[:, n:2 * n]
        out[:, n:2 * n] = ydd
        out[:, 2 * n] = T * (th_d + np.sum(np.broadcast_to(d0, u_d.shape) * u_d, axis=1))
        return out

    return f


def _compiled_law(motion: Motion) -> tuple[int, float, float] | None:
    """The law as ``flexsim.model.prescribed_numba`` takes it (kind, P0, P1), or None (a table
    of angles, a batch of rest-to-rest laws)."""
    if isinstance(motion, SpinUp):
        return 0, float(motion.omega_s), float(motion.t_s)
    if (isinstance(motion, RestToRest) and np.size(motion.theta_final) == 1
            and np.size(motion.maneuver_time) == 1):
        from flexsim.model.prescribed_numba import PROFILE_KIND

        kind = PROFILE_KIND.get(motion.profile)
        if kind is not None:
            return (kind, float(np.ravel(motion.theta_final)[0]),
                    float(np.ravel(motion.maneuver_time)[0]))
    return None


def run_prescribed(model: SingleLinkModel, motion: Motion, x0: np.ndarray, dt: float,
                   n_steps: int, record_every: int = 1, runaway: float = RUNAWAY_LIMIT,
                   compiled: bool | None = None) -> tuple[Trajectory, Trajectory, str | None]:
    """Integrate a batch (x0 : (B, 2N+3)) with RK4; returns (traj, rigid, reason or None).

    ``traj.torque`` is the drive torque at the recorded states; ``rigid`` holds the prescribed
    q, q̇ in the layout ``simulate.to_log`` reads.  The run stops at the first step where a case
    is non-finite or its |tip deflection| exceeds ``runaway``·L; ``reason`` says which.

    ``compiled``: None (default) steps one case of a spin-up or rest-to-rest law in one
    compiled call (``flexsim.model.prescribed_numba``), else (a batch, a table of angles) the
    numpy loop below; False:
    the numpy loop; True: the compiled call (which must apply).  The two agree to round-off
    (≤ 1e-11 relative, tested).
    """
    N = model.n_modes
    if compiled is not False:
        law = _compiled_law(motion)
        if law is not None:
            from flexsim.model import prescribed_numba

            rec = prescribed_numba.integrate(model, law, x0, dt, n_steps, record_every, runaway)
            if rec is not None:
                X, n_done, reason = rec
                return _prescribed_records(model, motion, X, dt, record_every, n_done, reason)
        if compiled:
            raise TypeError("the compiled prescribed motion runs one case of a spin-up or "
                            "rest-to-rest law")
    f = prescribed_rhs(model, motion)
    n_rec = n_steps // record_every + 1
    X = np.empty((n_rec + 1,) + x0.shape)  # one spare row: the state that stopped the run
    X[0] = x0
    x = np.array(x0, dtype=float)
    L = model.length
    phiL = model.phi_tip

    def record(r: int, x: np.ndarray) -> None:
        X[r] = x

    def stop(s: int, x: np.ndarray) -> str | None:
        if not np.isfinite(x).all():
            return "non-finite state"
        tip = np.abs(np.sum(phiL * x[:, 1:N + 1], axis=1)) / L
        if N and (tip > runaway).any():
            return f"runaway: |tip deflection| > {runaway:g} L"
        return None

    with np.errstate(all="ignore"):
        res = run_steps(f, x, dt, n_steps, record_every, record, stop=stop, divergence="none")
    return _prescribed_records(model, motion, X[:res.n_records], dt, record_every, res.n_done,
                               res.reason)


def _prescribed_records(model: SingleLinkModel, motion: Motion, X: np.ndarray, dt: float,
                        record_every: int, n_done: int, reason: str | None
                        ) -> tuple[Trajectory, Trajectory, str | None]:
    """``run_prescribed``'s result from its records X (R, B, 2N+3): the record times (the
    last one the stopping step's), the drive torque at them and the prescribed q, q̇."""
    N = model.n_modes
    n_rec = X.shape[0]
    t = dt * record_every * np.arange(n_rec)
    if reason is not None:
        t[-1] = n_done * dt
    # drive torque at the records, the time axis taken as a batch (t_mid: continuation forward)
    R, B = X.shape[0], X.shape[1]
    Xf = X.reshape(R * B, -1)
    tt = np.repeat(t, B)
    _, _, qdd = motion(tt + 1e-9 * dt)
    qdd = np.broadcast_to(qdd, tt.shape)
    n = N + 1
    with np.errstate(all="ignore"):
        _, _, T = constrained_accelerations(model, Xf[:, 1:n], Xf[:, n], Xf[:, n + 1:2 * n],
                                            np.ascontiguousarray(qdd))
    tau = T.reshape(R, B)
    q, qd, _ = motion(t)
    XR = np.zeros((R, B, 3))
    XR[:, :, 0] = np.broadcast_to(np.reshape(q, (R, -1)), (R, B))
    XR[:, :, 1] = np.broadcast_to(np.reshape(qd, (R, -1)), (R, B))
    return (Trajectory(t, X, tau, n_done), Trajectory(t, XR, tau, n_done), reason)


def run_link(ps: PrescribedSystem) -> Log:
    """Run one prescribed single link (``run_prescribed``), checked with the joint locked;
    raises ``DivergenceError`` with the partial log."""
    sys_ = ps.system
    traj, rigid, reason = run_prescribed(sys_.model, ps.motion, sys_.x0, sys_.dt, sys_.n_steps,
                                         sys_.record_every)
    with np.errstate(all="ignore"):
        log = to_log(sys_, traj, rigid)
    attrs = dict(log.attrs)
    attrs.update({"prescribed": one_input(sys_.scenario.spec).prescribe,
                  "complete": reason is None})
    log = Log(log.data, log.units, attrs)
    log = attach_monitors(log, ps, joint="locked")
    if reason is not None:
        raise DivergenceError(f"{reason} at t = {traj.n_done * sys_.dt:.4g} s", log)
    return log


