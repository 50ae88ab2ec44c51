"""Scenario -> inputs: the torque inputs and the prescribed joint laws of a run (issue 22).

The records themselves (``Profile``, ``TableProfile``, ``NoInput``, ``JointInputs``, the one
rest-to-rest shape s(σ)) are physics and live below (``flexsim.model.inputs``,
``flexsim.controllers.profiles``); this module reads a validated scenario's ``input`` into
them, so it sits above ``flexsim.scenario``:

* ``build_input`` / ``input_warnings``: the single link's torque profile (Eqs. 54-55), its
  designed amplitude and the off-grid switching warning;
* ``joint_inputs``: every joint's torque of a chain (or of the exact engine), designed
  rest-to-rest through the rigid arm's inverse dynamics (module docstring of
  ``flexsim.build``);
* ``build_motion``: the prescribed law of the joint (``SpinUp``, ``RestToRest``,
  ``AngleTable``; ``flexsim.drivers.prescribed`` and the exact engine drive it).

Rest-to-rest design for a chain (``theta_final`` of a joint's profile): the rigid arm reaches
θ_f at T exactly, through the rigid inverse dynamics along the profile's rest-to-rest
trajectory (a feed-forward torque table; ``joint_inputs``).  Give ``amplitude`` for the bare
profile instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from flexsim.controllers.profiles import (
    JointInputs,
    NoInput,
    Profile,
    TableProfile,
    design_amplitude,
    read_torque_table,
    torque_table_warning,
)
from flexsim.controllers.references import RestToRest
from flexsim.errors import ScenarioError
from flexsim.model.inputs import rest_to_rest_shape
from flexsim.scenario import Scenario, ScenarioSpec, n_joints, one_input, steps_for
from flexsim.scenario.tables import read_time_table

if TYPE_CHECKING:  # the chain's modules load with the first chain (a single link needs none)
    from flexsim.model.chain import ChainModel


def build_input(scenario: Scenario, I1: float) -> tuple[Profile | TableProfile | NoInput,
                                                        float | None, float | None]:
    """The torque profile, θ_f and T of a scenario's ``input`` (None where they do not apply)."""
    inp = one_input(scenario.spec)
    if inp is None or getattr(inp, "prescribe", None) is not None:  # kinematic: no torque input
        return NoInput(), None, None  # (flexsim.drivers.prescribed drives the joint, issue #6)
    if inp.profile == "table":
        t, tau = read_torque_table(scenario.base_dir / inp.file)
        return TableProfile(t, tau), None, float(t[-1])
    T = np.array([inp.maneuver_time])
    if inp.amplitude is not None:
        A = np.array([inp.amplitude])
        theta_f = None
    else:
        A = design_amplitude(inp.profile, I1, inp.theta_final, T)
        theta_f = float(inp.theta_final)
    return Profile(inp.profile, A, T), theta_f, float(T[0])


def input_warnings(torque: Profile | TableProfile | NoInput, dt: float) -> list[str]:
    """The warnings of a single link's built input (a torque table's, a switching time off the
    step grid); ``ScenarioError`` for a designed amplitude that is not finite.  A sweep
    calls it for every case (its warnings are counted per case)."""
    warnings: list[str] = []
    if isinstance(torque, TableProfile):
        w = torque_table_warning(torque.time, torque.torque, "input.file")
        return [w] if w else []
    if isinstance(torque, Profile):
        if torque.A.size == 1 and torque.T.size == 1:   # one case (a sweep plans 10⁴): floats
            if not math.isfinite(float(torque.A[0])):
                raise ScenarioError("input", "the designed torque amplitude is not finite; "
                                             "check the magnitudes of the link data and "
                                             "theta_final")
            T = float(torque.T[0])
            bp = [0.5 * T, T] if torque.kind == "bang-bang" else [T]
            off = [b for b in bp if abs(b / dt - round(b / dt)) > 1e-6]
        else:
            if not np.all(np.isfinite(torque.A)):
                raise ScenarioError("input", "the designed torque amplitude is not finite; "
                                             "check the magnitudes of the link data and "
                                             "theta_final")
            arr = torque.breakpoints.ravel()
            off = arr[np.abs(arr / dt - np.round(arr / dt)) > 1e-6].tolist()
        if off:
            warnings.append(f"input: switching time {off[0]:g} s is not a multiple of dt; RK4 "
                            "loses accuracy in that step")
    return warnings


def joint_inputs(scenario: Scenario, rigid: ChainModel, x0: np.ndarray,
                 rigid_mass: np.ndarray | None = None,
                 ) -> tuple[JointInputs, tuple[float | None, ...], float | None, list[str]]:
    """The open-loop joint torques of a scenario's ``input`` (one profile per actuated
    coordinate), their targets θ_f, the longest maneuver time and warnings (``rigid_mass``:
    the rigid arm's M at its initial state, when the caller has it).  Shared by every
    plant (modal chain, exact engine); ``rigid`` is the rigid arm (all modes removed).

    Rest-to-rest design (``theta_final`` of a sine, versine or bang-bang profile): the *rigid*
    arm reaches θ_f at T exactly.  Each designed coordinate i (ψ, θ_1, ... in the rigid arm's
    order: frame angles, absolute) follows the rest-to-rest trajectory of its own profile,

        θ_i(t) = θ_i(0) + θ̇_i(0) t + θ_f,i s(t/T_i),     s(1) = 1, s'(0) = s'(1) = 0,

    s the normalised displacement the profile produces on a rigid body (its shape integrated
    twice, ``flexsim.model.inputs.rest_to_rest_shape``; s = 1 after T_i), and the torques are
    the rigid arm's inverse dynamics along it, T = B_r⁻¹ (M_r(θ) θ̈ + G_r(θ, θ̇))
    (``flexsim.model.chain.dynamics`` of ``rigid``; B_r maps the joint torques onto the frame
    angles, as for ``reference/torque_rigid`` in ``flexsim.drivers.closed_loop_chain``).  After
    T_i the torque holds the arm there (zero without gravity, the static gravity torque with
    it).  Coordinates without ``theta_final`` keep their own torque (``amplitude`` profile,
    table, or none):
    where some coordinates are designed and others are not, the inverse dynamics is solved
    for the designed coordinates' torques and the other coordinates' accelerations together,
    M_r[:, F] θ̈_F − B_r[:, D] T_D = B_r[:, F] T_F − G_r − M_r[:, D] θ̈_D, integrating θ_F
    with RK4 at dt (the rigid arm then moves the free coordinates as the given torques make it).

    The designed torque is a ``TableProfile`` sampled at every half step dt/2 (every RK4 stage
    time, so linear interpolation is exact at the stages), with the mean of the two one-sided
    values at a switching time (bang-bang at T/2 and T: RK4 then integrates the jump as the
    analytic ``Profile`` does) and the one-sided values a hair on either side.

    One coordinate without gravity (the single link, also on the exact engine) keeps the
    closed-form amplitude of ``flexsim.controllers.profiles.design_amplitude`` with the rigid
    inertia I = M_r (A = 2π I θ_f / T² for sine, ...): the inverse dynamics there is that
    scalar design, exactly.
    """
    spec = scenario.spec
    dt = spec.simulation.dt
    warnings: list[str] = []
    p = n_joints(spec)
    items = spec.input if isinstance(spec.input, list) else [spec.input] * (p if spec.input
                                                                             else 0)
    items = list(items) + [None] * (p - len(items))
    y0r, yd0r = rigid_initial(spec, rigid)
    from flexsim.model.chain import mass_matrix

    Mr = mass_matrix(rigid, y0r[None])[0] if rigid_mass is None else rigid_mass
    scalar = rigid.n == 1 and not np.any(rigid.gravity)
    profiles: list = []
    theta_f: list[float | None] = []
    designed: dict[int, tuple[str, float, float]] = {}   # i -> (profile, θ_f, T)
    T_max = None
    user_table = False
    for i, inp in enumerate(items):
        key = f"input[{i}]" if isinstance(spec.input, list) else "input"
        if inp is None:
            profiles.append(NoInput())
            theta_f.append(None)
            continue
        profile, th_f, T, design, w = _joint_profile(scenario, key, inp, scalar, Mr[i, i])
        profiles.append(profile)           # None where designed: filled by the inverse dynamics
        theta_f.append(th_f)
        if design is not None:
            designed[i] = design
        user_table |= isinstance(profile, TableProfile)
        warnings += [w] if w else []
        T_max = T if T_max is None else max(T_max, T)
    analytic_bp = _analytic_breakpoints(profiles, designed)
    if designed:
        _fill_designed(profiles, rigid, designed, y0r, yd0r, spec, analytic_bp)
    if not user_table:
        warnings += _off_grid(analytic_bp, dt)
    return JointInputs(tuple(profiles)), tuple(theta_f), T_max, warnings


def _analytic_breakpoints(profiles: list, designed: dict[int, tuple[str, float, float]],
                          ) -> list[float]:
    """The switching times of the analytic profiles and of the designed ones (T/2 and T of a
    bang-bang design, T of the others)."""
    bp = [float(b) for pr in profiles if isinstance(pr, Profile)
          for b in pr.breakpoints.ravel()]
    return bp + [b for kind, _, T in designed.values()
                 for b in ((0.5 * T, T) if kind == "bang-bang" else (T,))]


def _fill_designed(profiles: list, rigid: ChainModel,
                   designed: dict[int, tuple[str, float, float]], y0r: np.ndarray,
                   yd0r: np.ndarray, spec: ScenarioSpec, analytic_bp: list[float]) -> None:
    """Put the rigid arm's inverse-dynamics torques of the designed coordinates into
    ``profiles`` (``TableProfile`` on the half-step grid up to the run's end, see
    ``joint_inputs``); a non-finite design is refused."""
    dt = spec.simulation.dt
    t_end = steps_for(spec.simulation.duration, dt) * dt
    time, tau = _designed_torques(rigid, designed, profiles, y0r, yd0r, dt, t_end, analytic_bp)
    if not np.all(np.isfinite(tau)):
        raise ScenarioError("input", "the designed joint torques are not finite; check the "
                                     "magnitudes of the link data and theta_final")
    for c, i in enumerate(sorted(designed)):
        profiles[i] = TableProfile(time, np.ascontiguousarray(tau[:, c]))


def _off_grid(breakpoints: list[float], dt: float) -> list[str]:
    """The warning for the first switching time off the step grid (none if all are on it)."""
    bp = np.array(breakpoints)
    off = bp[np.abs(bp / dt - np.round(bp / dt)) > 1e-6]
    return ([f"input: switching time {off[0]:g} s is not a multiple of dt; RK4 loses accuracy "
             "in that step"] if off.size else [])


def _joint_profile(scenario: Scenario, key: str, inp, scalar: bool, inertia: float):
    """One coordinate's open-loop input of ``joint_inputs``: (profile, or None where the inverse
    dynamics designs it; θ_f or None; its maneuver time T; (profile kind, θ_f, T) where designed,
    else None; a torque table's warning or None)."""
    if getattr(inp, "prescribe", None) is not None:
        raise ScenarioError(f"{key}.prescribe", "prescribed motion drives the single link "
                                                "only so far; a chain's joints take torque "
                                                "profiles (theta_final designs them)")
    if inp.profile == "table":
        t, tau = read_torque_table(scenario.base_dir / inp.file, f"{key}.file")
        return (TableProfile(t, tau), None, float(t[-1]), None,
                torque_table_warning(t, tau, f"{key}.file"))
    T = float(inp.maneuver_time)
    th_f = None if inp.theta_final is None else float(inp.theta_final)
    if inp.amplitude is None and not scalar:
        return None, th_f, T, (inp.profile, float(inp.theta_final), T), None
    A = (inp.amplitude if inp.amplitude is not None
         else float(design_amplitude(inp.profile, inertia, inp.theta_final, T)))
    return Profile(inp.profile, np.array([A]), np.array([T])), th_f, T, None, None


def rigid_initial(spec: ScenarioSpec, rigid: ChainModel) -> tuple[np.ndarray, np.ndarray]:
    """The rigid arm's initial coordinates and rates (n_r,) from ``spec.initial``."""
    y, yd = np.zeros(rigid.n), np.zeros(rigid.n)
    ini = spec.initial
    if rigid.base_rotation:
        y[rigid.psi_index], yd[rigid.psi_index] = ini.psi, ini.psi_dot
    y[rigid.theta_index] = ini.theta
    yd[rigid.theta_index] = ini.theta_dot
    return y, yd


def _designed_motion(designed: dict, y0: np.ndarray, yd0: np.ndarray, t: np.ndarray,
                     tb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """θ_D, θ̇_D, θ̈_D (K, |D|) of the designed coordinates at times t (branch times tb)."""
    cols = [[], [], []]
    for i in sorted(designed):
        kind, th_f, T = designed[i]
        s, d1, d2 = rest_to_rest_shape(kind, t / T, tb / T)
        cols[0].append(y0[i] + yd0[i] * t + th_f * s)
        cols[1].append(yd0[i] + th_f * d1 / T)
        cols[2].append(th_f * d2 / T**2)
    return tuple(np.stack(c, axis=-1) for c in cols)


def _designed_torques(rigid: ChainModel, designed: dict, profiles: list, y0: np.ndarray,
                      yd0: np.ndarray, dt: float, t_end: float, breakpoints: list[float],
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The table (time (K,), torques (K, |D|)) of the designed coordinates (``joint_inputs``)."""
    from flexsim.model.chain import dynamics

    D = sorted(designed)
    F = [i for i in range(rigid.n) if i not in designed]
    eps = 1e-9 * dt                     # one-sided branches at a node
    hair = 1e-4 * dt                    # the extra nodes beside a switching time
    bps = sorted({b for b in breakpoints if 0.0 < b < t_end + dt})
    if F:
        return _designed_torques_mixed(rigid, designed, profiles, D, F, y0, yd0, dt, t_end,
                                       bps, hair)
    resting = not np.any(yd0)
    t_stop = min(t_end + dt, max(T for _, _, T in designed.values())) if resting else t_end + dt
    k = int(np.ceil(t_stop / (0.5 * dt) - 1e-9))
    extra = [b + h for b in bps if b <= t_stop for h in (-hair, hair)]
    t = np.unique(np.concatenate([0.5 * dt * np.arange(k + 1), extra]))

    def tau_at(tb: np.ndarray) -> np.ndarray:
        out = np.empty((t.size, len(D)))
        for a in range(0, t.size, 50_000):              # bounded intermediates
            sl = slice(a, a + 50_000)
            y = np.broadcast_to(y0, (t[sl].size, rigid.n)).copy()
            yd = np.broadcast_to(yd0, y.shape).copy()
            yD, ydD, yddD = _designed_motion(designed, y0, yd0, t[sl], tb[sl])
            y[:, D], yd[:, D] = yD, ydD
            M, G, Bm = dynamics(rigid, y, yd)
            out[sl] = np.linalg.solve(Bm, (np.einsum("bij,bj->bi", M, yddD) + G)[..., None]
                                      )[..., 0]
        return out

    right = tau_at(t + eps)
    tau = 0.5 * (tau_at(t - eps) + right)   # the mean of both sides at a switching time
    tau[0] = right[0]                   # t = 0: the maneuver starts (nothing before it)
    if resting and t[-1] < t_end + dt:  # at rest after the maneuvers: hold the last torque
        t = np.append(t, t_end + dt)
        tau = np.vstack([tau, tau[-1:]])
    return t, tau


def _profile_values(pr, t: np.ndarray, tb: np.ndarray) -> np.ndarray:
    """A one-case profile (``Profile``, ``TableProfile``, ``NoInput``) at times t (branch tb)."""
    if isinstance(pr, TableProfile):
        return np.interp(t, pr.time, pr.torque, left=0.0, right=0.0)
    if isinstance(pr, Profile):
        return np.broadcast_to(pr(t, tb), t.shape).astype(float)
    return np.zeros(t.shape)


def _designed_torques_mixed(rigid: ChainModel, designed: dict, profiles: list, D: list,
                            F: list, y0: np.ndarray, yd0: np.ndarray, dt: float, t_end: float,
                            bps: list[float], hair: float) -> tuple[np.ndarray, np.ndarray]:
    """``_designed_torques`` with free coordinates F (given torques): RK4 on θ_F at dt, the
    stages at the times and branches ``flexsim.rk4.rk_step`` uses.

    The rigid arm's ÿ is affine in the joint torques, ÿ = a₀ + C T (one call of the
    accelerations for T_D = 0 and one per unit T_D), so T_D = C_DD⁻¹ (θ̈_D − a₀_D) and
    θ̈_F = a₀_F + C_FD T_D."""
    from flexsim.model.chain import input_matrix

    n, nD = rigid.n, len(D)
    Bm = input_matrix(rigid, y0[None])[0]          # constant on the rigid arm
    n_steps = int(round(t_end / dt))
    k = np.arange(n_steps + 1)
    tb = k * dt + 0.5 * dt
    stages = {1: k * dt, 2: k * dt + 0.5 * dt, 4: (k + 1) * dt}
    motion = {c: _designed_motion(designed, y0, yd0, ts, tb) for c, ts in stages.items()}
    force = {c: np.stack([_profile_values(profiles[i], ts, tb) for i in F], axis=-1) @ Bm[:, F].T
             for c, ts in stages.items()}
    Y = np.broadcast_to(y0, (nD + 1, n)).copy()
    Yd = np.broadcast_to(yd0, (nD + 1, n)).copy()
    unit = np.vstack([np.zeros(n), Bm[:, D].T])    # rows: T_D = 0, then each unit T_D
    if rigid.packed is not None:
        from flexsim.model.chain_numba import accelerations_numba

        def acc(Fg: np.ndarray) -> np.ndarray:
            return accelerations_numba(rigid.packed, Y, Yd, Fg)
    else:
        from flexsim.model.chain_fast import dynamics_T

        def acc(Fg: np.ndarray) -> np.ndarray:
            M, G, _ = dynamics_T(rigid, np.ascontiguousarray(Y.T), np.ascontiguousarray(Yd.T))
            return np.linalg.solve(M.transpose(2, 0, 1), (Fg - G.T)[..., None])[..., 0]

    def stage(c: int, j: int, yF: np.ndarray, ydF: np.ndarray):
        yD, ydD, yddD = (v[j] for v in motion[c])
        Y[:, D], Yd[:, D], Y[:, F], Yd[:, F] = yD, ydD, yF, ydF
        a = acc(force[c][j] + unit)
        C = (a[1:] - a[0]).T                       # (n, |D|)
        TD = np.linalg.solve(C[D], yddD - a[0, D])
        return a[0, F] + C[F] @ TD, TD

    K = 2 * n_steps + 1
    left = np.full((K, nD), np.nan)
    right = np.full((K, nD), np.nan)
    mid = np.zeros((K, nD))
    zF, zFd = y0[F].copy(), yd0[F].copy()
    h = 0.5 * dt
    try:
        for j in range(n_steps + 1):
            a1, right[2 * j] = stage(1, j, zF, zFd)
            if j == n_steps:
                break
            v2 = zFd + h * a1
            a2, T2 = stage(2, j, zF + h * zFd, v2)
            v3 = zFd + h * a2
            a3, T3 = stage(2, j, zF + h * v2, v3)
            v4 = zFd + dt * a3
            a4, left[2 * j + 2] = stage(4, j, zF + dt * v3, v4)
            mid[2 * j + 1] = 0.5 * (T2 + T3)
            zF = zF + dt / 6.0 * (zFd + 2 * v2 + 2 * v3 + v4)
            zFd = zFd + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
    except np.linalg.LinAlgError:
        raise ScenarioError("input", "theta_final cannot be met with the other joints' given "
                                     "torques here (the designed coordinates do not respond "
                                     "independently to their torques); give theta_final or "
                                     "amplitude on every joint") from None
    return _stage_table(left, right, mid, bps, dt, t_end, hair)


def _stage_table(left: np.ndarray, right: np.ndarray, mid: np.ndarray, bps: list[float],
                 dt: float, t_end: float, hair: float) -> tuple[np.ndarray, np.ndarray]:
    """The designed torque table of ``_designed_torques_mixed`` from its stage values
    (K = 2 n_steps + 1 half-step nodes): the mid-step stages' mean at the odd nodes, the mean
    of the two one-sided values at the even ones (the one side where only one exists), the
    one-sided values a ``hair`` beside each switching time, the last value held to t_end + dt."""
    K = mid.shape[0]
    h = 0.5 * dt
    t = h * np.arange(K)
    tau = mid
    even = slice(0, K, 2)
    tau[even] = np.where(np.isnan(left[even]), right[even], 0.5 * (left[even] + right[even]))
    extra_t, extra_v = [], []
    for b in bps:                                  # one-sided values beside a switching time
        i = int(round(b / h))
        if i % 2 == 0 and 0 < i < K and abs(i * h - b) < 1e-6 * dt:
            extra_t += [b - hair, b + hair]
            extra_v += [left[i], right[i]]
    if extra_t:
        t = np.concatenate([t, extra_t])
        tau = np.vstack([tau, np.array(extra_v)])
        order = np.argsort(t, kind="stable")
        t, tau = t[order], tau[order]
    return np.append(t, t_end + dt), np.vstack([tau, tau[-1:]])


@dataclass(frozen=True)
class SpinUp:
    """Kane-Ryan-Banerjee spin-up law: rate Ω_s [rad/s] reached smoothly at T_s [s]."""

    omega_s: float
    t_s: float
    start: float = 0.0

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q [rad], q̇ [rad/s], q̈ [rad/s²] at time(s) t [s]."""
        t = np.asarray(t, dtype=float)
        W, Ts = self.omega_s, self.t_s
        tc = np.minimum(t, Ts)
        a = 2.0 * np.pi / Ts
        q = (W / Ts) * (0.5 * tc**2 + (np.cos(a * tc) - 1.0) / a**2)
        qd = (W / Ts) * (tc - np.sin(a * tc) / a)
        qdd = np.where(t < Ts, (W / Ts) * (1.0 - np.cos(a * tc)), 0.0)
        q = q + W * (t - tc)
        return self.start + q, qd, qdd

    @property
    def end_time(self) -> float:
        return self.t_s


@dataclass(frozen=True)
class AngleTable:
    """q(t) from a table of angles, a not-a-knot cubic spline; the final rate is held after."""

    time: np.ndarray
    angle: np.ndarray
    start: float = 0.0

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline  # (scipy.interpolate: ~0.2 s to import)

        object.__setattr__(self, "_spline", CubicSpline(self.time, self.angle))

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        sp, t_end = self._spline, self.time[-1]
        tc = np.clip(t, self.time[0], t_end)
        rate_end = sp(t_end, 1)
        q = self.start + sp(tc) + rate_end * (t - tc)
        return q, sp(tc, 1), np.where(t > t_end, 0.0, sp(tc, 2))

    @property
    def end_time(self) -> float:
        return float(self.time[-1])


Motion = SpinUp | RestToRest | AngleTable


def build_motion(scenario: Scenario) -> Motion:
    """The prescribed law of a scenario's ``input`` (validated by ``flexsim.scenario``)."""
    inp = one_input(scenario.spec)
    start = float(scenario.spec.initial.theta[0])
    if inp.prescribe == "spin-up":
        return SpinUp(float(inp.omega_s), float(inp.t_s), start)
    if inp.prescribe == "rest-to-rest":
        return RestToRest(inp.profile, np.array([inp.theta_final]),
                          np.array([inp.maneuver_time]), np.array([start]))
    t, q = read_time_table(scenario.base_dir / inp.file, "input.file", ("time", "angle"))
    if t[0] != 0.0:
        raise ScenarioError("input.file", f"the first time must be 0, got {t[0]:g}")
    if t.size < 3:
        raise ScenarioError("input.file", "needs at least three rows of time, angle")
    return AngleTable(t, q - q[0], start + float(q[0]))


def motion_breaks(motion: Motion) -> list[float]:
    if isinstance(motion, SpinUp):
        return [motion.t_s]
    if isinstance(motion, RestToRest):
        T = float(np.ravel(motion.maneuver_time)[0])
        return [0.5 * T, T] if motion.profile == "bang-bang" else [T]
    return [float(motion.time[-1])]


def eval_time(t: float, t_mid: float) -> float:
    """A stage time nudged into its step, so piecewise q̈ takes the branch inside the step."""
    return t + 1e-9 * (t_mid - t)
