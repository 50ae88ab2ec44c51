"""Open-loop runs on the geometrically exact plant (``model.engine: exact``, issue 11).

The exact engine (``flexsim.model.exact``: rigid finite elements on Pinocchio) runs the same
scenario files as the modal engine and writes the same log layout with the same definitions
(frame angles, encoders, tip deflections, tip position, energies, work), so that the two can be
compared (``flexsim verify``).  It is driven by the one open-loop driver of every plant
(``flexsim.drivers.simulate_chain.simulate_plant``) with the same joint torques, designed on the
same rigid arm (``flexsim.build_chain.joint_inputs``), and the same rigid comparison arm.

Step.  The highest segment frequency of the exact model grows like N² with the segments per
link; the run keeps the scenario's dt as its record grid and takes ``substeps`` RK4 steps per
dt so that (dt/substeps)·ω_max ≤ ``EXACT_RK4_MARGIN`` (2.5, inside RK4's 2√2 limit).  The log's
``dt`` attribute is the RK4 step used; ``substeps`` and ``segments`` are attributes too.

Not (yet) on the exact engine: closed loops and prescribed motion (refused naming
``model.engine``), initial modal deformation (``initial.modal``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexsim.build import RunSetup
from flexsim.errors import ScenarioError
from flexsim.model import exact
from flexsim.model.plant import COMMON_UNITS, ChainPlant, Torque
from flexsim.results.log import Log
from flexsim.scenario import Scenario, one_input, steps_for

EXACT_RK4_MARGIN = 2.5


@dataclass(frozen=True)
class ExactPlant:
    """The exact engine as a ``flexsim.model.plant.Plant``: x = [α, α̇, W] (2nv + 1 rows).

    ``clamped`` (per link): the link uses clamped-free or clamped-loaded functions in the modal
    engine, whose frame is the root tangent (a joint-tangent frame: θ_j the material root
    angle, the tip deflection measured from it); otherwise the exact engine's frames are those
    of pinned-free / free-free functions (``flexsim.model.exact``).  ``out_mean`` (per link):
    the modal out-of-plane functions are pinned-free or free-free, so the out-of-plane tip
    deflection is measured from the link's out-of-plane mean line
    (``tip_deflection_out_mean``), else from the root tangent.
    """

    model: exact.ExactModel
    engine: str = "exact"
    clamped: tuple[bool, ...] = ()
    out_mean: tuple[bool, ...] = ()

    @property
    def clamped_root(self) -> bool:
        return bool(self.clamped and self.clamped[0])

    @property
    def coordinates(self) -> tuple[str, ...]:
        return (("psi",) if self.model.base_rotation else ()) + tuple(
            f"theta{j + 1}" for j in range(len(self.model.links)))

    @property
    def n_state(self) -> int:
        return 2 * self.model.nv + 1

    def dynamics(self, torque: Torque, work: exact.ExactWork | None = None):
        """f(t, x, t_mid) by Pinocchio's ABA; ``work``: scratch to reuse (a closed loop makes
        one right-hand side per sample), else a fresh ``exact.workspace``."""
        model = self.model
        nv = model.nv
        act = model.actuated
        work = exact.workspace(model) if work is None else work

        def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
            T = np.atleast_2d(torque(t, t_mid))                     # (B|1, p)
            T = np.broadcast_to(T, (x.shape[1], act.size)).T        # (p, B)
            out = np.empty_like(x)
            out[:2 * nv] = exact.rhs(model, t, x[:2 * nv], T, work)
            out[2 * nv] = np.einsum("pb,pb->b", T, x[nv + act])
            return out

        return f

    def terms(self, y: np.ndarray, yd: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M (Pinocchio's CRBA), G (its bias forces ``nle``, gravity included, plus the joint
        springs and dampers K α + C α̇) and B (the actuated joints) of M α̈ + G = B T, at
        y = α, ẏ = α̇ (B, nv); ``dynamics`` integrates them by the ABA."""
        model = self.model
        y, yd = np.atleast_2d(y), np.atleast_2d(yd)
        nb, nv, act = y.shape[0], model.nv, model.actuated
        M, G = np.empty((nb, nv, nv)), np.empty((nb, nv))
        data, f = model.pin_model.createData(), np.empty(nv)
        for b in range(nb):
            q, v = np.ascontiguousarray(y[b]), np.ascontiguousarray(yd[b])
            Mb = np.array(exact.pin.crba(model.pin_model, data, q))
            M[b] = np.triu(Mb) + np.triu(Mb, 1).T
            exact._forces(model, q, v, np.zeros(act.size), f)
            G[b] = np.array(exact.pin.nle(model.pin_model, data, q, v)) - f
        Bm = np.zeros((nb, nv, act.size))
        Bm[:, act, np.arange(act.size)] = 1.0
        return M, G, Bm

    def outputs(self, X: np.ndarray) -> dict[str, np.ndarray]:
        model = self.model
        nv = model.nv
        data = exact.outputs(model, X[:, :2 * nv], clamped=self.clamped)
        data["energy/work"] = X[:, 2 * nv]
        for j, mean in enumerate(self.out_mean):
            if mean:
                data["tip_deflection_out"][:, j] = data["tip_deflection_out_mean"][:, j]
        return data

    def units(self) -> dict[str, str]:
        return {**COMMON_UNITS, "tip_deflection_out_mean": "m", "theta_principal": "rad",
                "tip_deflection_principal": "m"}


@dataclass(frozen=True)
class ExactPrescribedPlant(ExactPlant):
    """The exact plant with joint 1 following a prescribed law ``motion``
    (``flexsim.drivers.prescribed``:
    q(t), q̇(t), q̈(t)); the drive torque is the constraint force (module docstring of
    ``flexsim.drivers.prescribed``).  With M the mass matrix (``pin.crba``), h the nonlinear effects
    (``pin.nonLinearEffects``) and f the spring and damping forces, the other coordinates o
    obey M_oo α̈_o = f_o − h_o − M_oj q̈ and the drive torque is T = (M α̈ + h − f)_j."""

    motion: object = None

    def accelerations(self, q: np.ndarray, v: np.ndarray, qdd: float, work
                      ) -> tuple[np.ndarray, float]:
        """α̈ (nv,) and the drive torque [N m] at one state under q̈_j = ``qdd``."""
        import pinocchio as pin

        model = self.model
        pm, d, f = model.pin_model, work.data, work.f
        exact._forces(model, q, v, np.zeros(model.actuated.size), f)
        M = pin.crba(pm, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(pm, d, q, v)
        j = int(model.actuated[0])
        o = np.arange(model.nv) != j
        a = np.empty(model.nv)
        a[j] = qdd
        a[o] = np.linalg.solve(M[np.ix_(o, o)], f[o] - h[o] - M[o, j] * qdd)
        return a, float(M[j] @ a + h[j] - f[j])

    def dynamics(self, torque: Torque):
        from flexsim.drivers.prescribed import _eval_time

        model = self.model
        nv, j = model.nv, int(model.actuated[0])
        work = exact.workspace(model)

        def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
            qdd = float(np.ravel(self.motion(_eval_time(t, t_mid))[2])[0])
            out = np.empty_like(x)
            out[:nv] = x[nv:2 * nv]
            for b in range(x.shape[1]):
                a, T = self.accelerations(x[:nv, b], x[nv:2 * nv, b], qdd, work)
                out[nv:2 * nv, b] = a
                out[2 * nv, b] = T * x[nv + j, b]
            return out

        return f

    def drive_torque(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        """The drive torque [N m] at records X (R, n_state) at times t (R,)."""
        nv = self.model.nv
        work = exact.workspace(self.model)
        qdd = np.broadcast_to(np.ravel(self.motion(t)[2]), t.shape)
        return np.array([self.accelerations(X[i, :nv], X[i, nv:2 * nv], float(qdd[i]),
                                            work)[1] for i in range(t.size)])


def sensor_readings(plant: ExactPlant, Q: np.ndarray, kinds_at: list[tuple[int, str, float]],
                    ) -> np.ndarray:
    """Distributed sensor readings (B, S) of the exact plant at coordinates Q (B, nv), with the
    modal engine's meaning (``flexsim.sensing``: on link j at ``at`` [m] from its root, in
    the link's frame): ``deflection`` e2(θ_j)·(r(s) − o_j) [m] (a point of the rigid-element
    polygon, whose hinges lie on the centre line: second order in Δ), ``slope`` the material
    angle at s minus θ_j [rad], ``curvature`` the in-plane spring angles over Δ [1/m].

    Slope and curvature are read at the sensor's position, not as the value of the element
    (part) holding it, which is first order in Δ (issue 21: a sensor at 0.3 m of a 1.8 m link
    with 8 segments read the slope at 0.3375 m).  A rigid element's angle is the continuum's
    slope at its centre to O(Δ²), so the slope is interpolated linearly between element
    centres; the first and the last element (Δ/2 long, at the joint and the free end) are
    taken at the ends s = 0 and s = L instead of their centres, where the continuum's slope is
    flat to first order (no bending moment at a pin or a free end) and where the root element
    *is* the joint's material angle (so θ̂ = q − slope(0) stays exact).  The curvature is
    interpolated linearly between the springs at s_k = (k − ½)Δ, held outside [s_1, s_N].
    """
    model = plant.model
    B = Q.shape[0]
    theta, _, org, _, _ = exact.frame_angles(model, Q, None, clamped=plant.clamped)
    Qf, _ = exact._zero_psi(model, Q, None)
    R, p, _, _ = exact.kinematics(model, Qf, None)
    out = np.zeros((B, len(kinds_at)))
    for i, (j, kind, at) in enumerate(kinds_at):
        lk = model.links[j]
        if kind == "curvature":
            zs = lk.spring_index[lk.spring_axis == 2]
            s_k = (np.arange(lk.parts) + 0.5) * lk.delta
            out[:, i] = _interp_rows(Q[:, zs], s_k, at) / lk.delta
            continue
        g, u, ell, _, _, _ = exact._elements(model, R, p, None, None, j)
        start = np.concatenate([[0.0], np.cumsum(ell)[:-1]])
        e = int(np.clip(np.searchsorted(start, at, side="right") - 1, 0, ell.size - 1))
        th = theta[:, j]
        if kind == "slope":
            ang = np.unwrap(np.arctan2(u[:, :, 1], u[:, :, 0]), axis=1)
            nodes = start + 0.5 * ell
            nodes[0], nodes[-1] = 0.0, lk.length
            a = _interp_rows(ang, nodes, at) - th
            out[:, i] = (a + np.pi) % (2.0 * np.pi) - np.pi
        else:  # deflection
            r = g[:, e] + (at - start[e] - 0.5 * ell[e]) * u[:, e]
            rel = r - org[:, j]
            out[:, i] = -np.sin(th) * rel[:, 0] + np.cos(th) * rel[:, 1]
    return out


def _interp_rows(V: np.ndarray, nodes: np.ndarray, at: float) -> np.ndarray:
    """Row-wise linear interpolation of V (B, n) given at ``nodes`` (n,), held outside."""
    if nodes.size == 1 or at <= nodes[0]:
        return V[:, 0]
    if at >= nodes[-1]:
        return V[:, -1]
    k = int(np.searchsorted(nodes, at, side="right") - 1)
    w = (at - nodes[k]) / (nodes[k + 1] - nodes[k])
    return (1.0 - w) * V[:, k] + w * V[:, k + 1]


def measure(plant: ExactPlant, x: np.ndarray, kinds_at: list[tuple[int, str, float]],
            eps: float = 1e-6) -> tuple[np.ndarray, ...]:
    """Encoders q, q̇ (B, p) (the joint coordinates) and the distributed readings y, ẏ (B, S)
    of the batch-last state x (n_state, B); ẏ by a central difference along the velocity
    (y(α + ε α̇) − y(α − ε α̇)) / 2ε, ε = ``eps`` [s] (error O(ε²))."""
    model = plant.model
    nv = model.nv
    Q, V = x[:nv].T, x[nv:2 * nv].T
    act = model.actuated
    y = sensor_readings(plant, Q, kinds_at)
    y_d = (sensor_readings(plant, Q + eps * V, kinds_at)
           - sensor_readings(plant, Q - eps * V, kinds_at)) / (2.0 * eps)
    return Q[:, act], V[:, act], y, y_d


@dataclass(frozen=True)
class ExactSystem(RunSetup):
    """A built exact-engine run (open loop; ``flexsim.build.RunSetup``'s fields and these).
    ``x0`` : (1, 2nv+1); ``dt`` the RK4 step (the scenario's dt / ``substeps``)."""

    plant: ExactPlant
    rigid_plant: ChainPlant
    joint_names: tuple[str, ...]
    segments: tuple[int, ...]
    substeps: int

    @property
    def rigid_model(self):
        """The rigid comparison arm's ``ChainModel`` (as ``ChainSystem.rigid_model``)."""
        return self.rigid_plant.model


def segments_of(spec) -> list[int]:
    """Segments per link: ``links[j].segments``, else ``model.segments``, else the engine's
    default (``flexsim.model.exact.default_segments``)."""
    default = exact.default_segments(spec)
    return [L.segments or spec.model.segments or default[j] for j, L in enumerate(spec.links)]


def build_exact(scenario: Scenario) -> ExactSystem:
    """Assemble an exact-engine run (open loop, prescribed motion).  Closed loops around the
    exact plant are the closed-loop driver's (``flexsim.drivers.closed_loop_chain``): it keeps the
    controller's control model and builds this plant with ``build_exact_plant``."""
    return build_exact_plant(scenario)


def build_exact_plant(scenario: Scenario, segments: list[int] | None = None) -> ExactSystem:
    """The exact plant of a scenario (its controller, if any, is the caller's), with
    ``segments`` per link (default ``segments_of``); raises ``ScenarioError`` for what the exact
    engine cannot run."""
    from flexsim.build_chain import (
        gravity_of,
        joint_inputs,
        joint_names,
        link_data,
        link_shapes,
    )
    from flexsim.model.chain import chain_model

    spec = scenario.spec
    if spec.actuators:
        raise ScenarioError("actuators", "point torquers along the links (Eq. 30) are not "
                                         "modelled by the exact engine yet")
    inp = one_input(spec)
    prescribed = (spec.controller is None and inp is not None and not isinstance(inp, list)
                  and getattr(inp, "prescribe", None) is not None)
    if prescribed and (len(spec.links) > 1 or spec.base_rotation):
        raise ScenarioError("input.prescribe", "prescribed motion is implemented for a single "
                                               "link in the horizontal plane")
    for key in ("modal", "modal_dot", "tip_deflection"):
        val = getattr(spec.initial, key, None)
        if val is not None and np.any(np.asarray(val) != 0.0):
            raise ScenarioError(f"initial.{key}", "the exact engine starts undeformed; give "
                                                  "no initial modal coordinates")
    segs = list(segments) if segments is not None else segments_of(spec)
    model = exact.exact_model(spec, segs)
    shapes = [link_shapes(spec, j) for j in range(len(spec.links))]
    clamped_shapes = ("clamped-free", "clamped-loaded")
    out_mean = tuple(so not in clamped_shapes for _, so in shapes)
    plant = ExactPlant(model, clamped=tuple(si in clamped_shapes for si, _ in shapes),
                       out_mean=out_mean)
    if prescribed:
        from flexsim.drivers.prescribed import build_motion

        plant = ExactPrescribedPlant(model, clamped=plant.clamped, out_mean=out_mean,
                                     motion=build_motion(scenario))
    _, rigid_ints = link_data(spec, rigid=True)
    rigid = chain_model([rigid_ints], spec.base_rotation, gravity_of(spec))
    x0 = np.zeros((1, plant.n_state))
    x0[0, :2 * model.nv] = exact.initial_state(model, spec)
    xr = np.zeros((1, 2 * rigid.n + 1))
    if spec.base_rotation:
        xr[0, 0] = spec.initial.psi
    xr[0, rigid.theta_index] = spec.initial.theta
    if prescribed:  # start on the law: the joint angle and rate at t = 0, no torque input
        from flexsim.build_chain import JointInputs
        from flexsim.controllers.profiles import NoInput

        q0, qd0, _ = (float(np.ravel(v)[0]) for v in plant.motion(0.0))
        j1 = model.links[0].joint
        x0[0, j1], x0[0, model.nv + j1] = q0, qd0
        torque, theta_f, T_max, warnings = (JointInputs((NoInput(),)), (None,),
                                            plant.motion.end_time, [])
    elif spec.controller is not None:  # the controller's torques replace the input
        from flexsim.build_chain import JointInputs
        from flexsim.controllers.profiles import NoInput

        torque, theta_f, T_max, warnings = (JointInputs(tuple(NoInput() for _ in
                                                              joint_names(spec))),
                                            tuple(None for _ in joint_names(spec)), None, [])
    else:
        torque, theta_f, T_max, warnings = joint_inputs(scenario, rigid, xr)
    dt = spec.simulation.dt
    sub = max(1, math.ceil(dt * model.omega_max / EXACT_RK4_MARGIN - 1e-12))
    warnings = list(warnings)
    if spec.gravity and gravity_of(spec) == 0.0:
        warnings.append("gravity: the arm moves in a horizontal plane; gravity does not act "
                        "(plane: vertical or base_rotation: true to include it)")
    return ExactSystem(scenario=scenario, torque=torque, x0=x0, dt=dt / sub,
                       n_steps=steps_for(spec.simulation.duration, dt) * sub,
                       record_every=spec.simulation.log_every * sub, theta_final=theta_f,
                       maneuver_time=T_max, warnings=tuple(warnings), plant=plant,
                       rigid_plant=ChainPlant(rigid), joint_names=joint_names(spec),
                       segments=tuple(segs), substeps=sub)


def simulate_exact(system: ExactSystem, estimate: bool = True) -> Log:
    """Run one exact-engine scenario (the open-loop driver of every plant; prescribed motion:
    the same driver, then the drive torque at the records and the prescribed law as the rigid
    arm, as ``flexsim.drivers.prescribed`` logs them).  ``estimate``: add the Richardson error
    estimate of the discretisation (``error_estimate``) to the log's attributes."""
    from flexsim.drivers.simulate import DivergenceError, Trajectory
    from flexsim.drivers.simulate_chain import plant_log, run_plant_batch, simulate_plant

    if isinstance(system.plant, ExactPrescribedPlant):
        plant = system.plant
        traj = run_plant_batch(plant, system.torque, system.x0, system.dt, system.n_steps,
                               system.record_every)
        t = traj.t
        tau = plant.drive_torque(t + 1e-9 * system.dt, traj.X[:, 0, :])
        q, qd, _ = plant.motion(t)
        XR = np.zeros((t.size, 1, 3))
        XR[:, 0, 0], XR[:, 0, 1] = q, qd
        traj = Trajectory(t, traj.X, tau[:, None, None], traj.n_done)
        log = plant_log(system, traj, Trajectory(t, XR, traj.torque, traj.n_done))
        log.attrs["prescribed"] = one_input(system.scenario.spec).prescribe
        if traj.n_done < system.n_steps:
            raise DivergenceError(f"the state became non-finite by t = "
                                  f"{traj.n_done * system.dt:.4g} s", log)
    else:
        log = simulate_plant(system)
    log.attrs.update({"engine": "exact", "segments": np.array(system.segments),
                      "substeps": system.substeps})
    if estimate:
        log.attrs.update(error_estimate(system, log))
    tf = log.attrs.get("theta_final")
    if tf is not None and np.size(tf) == 1:  # one coordinate: a number, as the single link's
        log.attrs["theta_final"] = float(np.ravel(tf)[0])
    return log


def error_estimate(system: ExactSystem, log: Log) -> dict[str, float]:
    """The exact engine's own discretisation error, by Richardson's estimate from N and N/2
    segments per link (the method converges at order 2 in N, measured): |f_N − f_{N/2}| / 3
    over the run, for the frame angles [rad] and the tip deflections [m]
    (``error_estimate_theta_rad``, ``error_estimate_tip_deflection_m``).  The N/2 run costs
    about 1/8 of the main one."""
    coarse = [max(2, n // 2) for n in system.segments]
    if coarse == list(system.segments):
        return {}
    try:
        small = build_exact_plant(system.scenario, coarse)
        other = simulate_exact(small, estimate=False)
    except Exception:  # the coarse run diverged or cannot run: no estimate
        return {}
    R = min(len(log["time"]), len(other["time"]))
    if not np.allclose(log["time"][:R], other["time"][:R], atol=1e-9):
        return {}
    out = {}
    for key, name in (("theta", "error_estimate_theta_rad"),
                      ("tip_deflection", "error_estimate_tip_deflection_m")):
        d = np.abs(log[key][:R] - other[key][:R])
        out[name] = float(np.max(d)) / 3.0 if d.size else 0.0
    return out


def exact_summary(log: Log) -> dict[str, float]:
    """The summary the modal engine reports for the same scenario (single link: the Eqs.
    54-55 summary; chains: the chain summary), so the two compare key by key."""
    from flexsim.drivers.simulate import summary
    from flexsim.drivers.simulate_chain import chain_summary

    if "prescribed" in log.attrs:
        from flexsim.drivers.prescribed import prescribed_summary

        return prescribed_summary(log) | {
            f"exact_{k}": float(log.attrs[k]) for k in ("error_estimate_theta_rad",
                                                        "error_estimate_tip_deflection_m")
            if k in log.attrs}
    est = {f"exact_{k}": float(log.attrs[k]) for k in ("error_estimate_theta_rad",
                                                       "error_estimate_tip_deflection_m")
           if k in log.attrs}
    if log["theta"].shape[1] == 1 and log["tip_deflection"].shape[1] == 1:
        return summary(log) | est
    return chain_summary(log) | est
