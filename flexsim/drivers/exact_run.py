"""The exact engine's plant, builder and runs (``model.engine: exact``, issue 11; its record in
``flexsim.build.ENGINES``: ``build_exact_plant`` builds it, ``EXACT_READINGS`` reads its
sensors).

The exact engine (``flexsim.model.exact``: rigid finite elements on Pinocchio) runs the same
scenario files as the modal engine and writes the same log layout with the same definitions
(frame angles, encoders, tip deflections, tip position, energies, work), so that the two can be
compared (``flexsim verify``).  It is driven by the one open-loop driver of every plant
(``flexsim.drivers.simulate_chain.simulate_plant``) with the same joint torques, designed on the
same rigid arm (``flexsim.inputs.joint_inputs``), and the same rigid comparison arm.

Step.  The highest segment frequency of the exact model grows like N² with the segments per
link; the run keeps the scenario's dt as its record grid and takes ``substeps`` RK4 steps per
dt so that (dt/substeps)·ω_max ≤ ``EXACT_RK4_MARGIN`` (2.5, inside RK4's 2√2 limit).  The log's
``dt`` attribute is the RK4 step used; ``substeps`` and ``segments`` are attributes too.

Not on the exact engine (refused naming the key): point torquers along the links
(``actuators``), prescribed motion of a chain or with a base rotation (``input.prescribe``: the
single link only) and an initial deformation (``initial.modal``, ``modal_dot``,
``tip_deflection``: the links start undeformed).  Closed loops run the exact plant in the
closed-loop driver (``flexsim.drivers.closed_loop_chain``: the engine record's
``loop_plant``, ``build_exact_plant``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.model import exact
from flexsim.model.plant import (
    COMMON_UNITS,
    ChainPlant,
    Sensors,
    Torque,
    chain_log_attrs,
    coordinate_names,
    no_point_torquers,
)
from flexsim.progress import report
from flexsim.results.log import Log
from flexsim.run_setup import RunSetup
from flexsim.scenario import MAX_STEPS, Scenario, one_input, steps_for
from flexsim.scenario.kind import prescribes_motion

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
    point_torquers = False   # (a class attribute: not a field)
    clamped: tuple[bool, ...] = ()
    out_mean: tuple[bool, ...] = ()

    @property
    def clamped_root(self) -> bool:
        return bool(self.clamped and self.clamped[0])

    @property
    def coordinates(self) -> tuple[str, ...]:
        return coordinate_names(self.model.base_rotation, len(self.model.links))

    @property
    def actuated_index(self) -> np.ndarray:
        """Its actuated joints' coordinates in α (``ExactModel.actuated``)."""
        return np.asarray(self.model.actuated, int)

    @property
    def n_state(self) -> int:
        return 2 * self.model.nv + 1

    def dynamics(self, torque: Torque, act: np.ndarray | None = None):
        """f(t, x, t_mid) by Pinocchio's ABA, joint torques only (``act``: none; the scenario
        refuses point torquers on this engine).  The scratch (``exact.workspace``, ~0.1 ms to
        make) is the plant's own, made on first use: a closed loop makes one right-hand side
        per sample."""
        no_point_torquers(act, self.engine)
        model = self.model
        nv = model.nv
        act = model.actuated
        work = self._work()

        def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
            T = np.atleast_2d(torque(t, t_mid))                     # (B|1, p)
            T = np.broadcast_to(T, (x.shape[1], act.size)).T        # (p, B)
            out = np.empty_like(x)
            out[:2 * nv] = exact.rhs(model, t, x[:2 * nv], T, work)
            out[2 * nv] = np.einsum("pb,pb->b", T, x[nv + act])
            return out

        return f

    def _work(self) -> exact.ExactWork:
        work = self.__dict__.get("_scratch")
        if work is None:
            work = exact.workspace(self.model)
            object.__setattr__(self, "_scratch", work)   # frozen plant: a cache, not state
        return work

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_scratch"}

    def frequencies(self, x0: np.ndarray | None = None, joint: str = "free") -> np.ndarray:
        """The in-plane frequencies of the model linearised about its undeformed rest
        (``flexsim.model.exact.frequencies``; all of them where the parts cannot be told
        apart); x0 unused."""
        try:
            return exact.frequencies(self.model, locked=joint == "locked", part="in")
        except ValueError:
            return exact.frequencies(self.model, locked=joint == "locked")

    def readings(self, x: np.ndarray, sensors: Sensors) -> tuple[np.ndarray, ...]:
        """Encoders (the joint coordinates) and the distributed sensors ``sensors.where``
        (``measure``: rates by a central difference of step ``sensors.rate_eps``)."""
        eps = 1e-6 if sensors.rate_eps is None else sensors.rate_eps
        return measure(self, x, list(sensors.where), eps)

    def integrate(self, torque: Torque, x0: np.ndarray, dt: float, n_steps: int,
                  record_every: int = 1):
        """The open-loop integration with the torques sampled beforehand
        (``flexsim.model.exact.integrate_stages``): (t (R,), X (R, 1, n_state), torque records
        (R, 1, p), n_done), the scheme of stepping ``dynamics`` with ``flexsim.rk4.integrate``;
        None for a batch or an input ``flexsim.controllers.profiles.sample_inputs`` cannot
        sample (then the driver steps ``dynamics``)."""
        from flexsim.controllers.profiles import sample_inputs

        if x0.shape[0] != 1:
            return None
        chunk = record_every * max(1, 4096 // record_every)   # a progress report per chunk
        X, x, done = [np.asarray(x0[0], float)[None]], np.asarray(x0[0], float), 0
        while done < n_steps:
            k = done + np.arange(min(chunk, n_steps - done))
            tk = k * dt
            stages = np.stack([tk, tk + 0.5 * dt, tk + dt], axis=-1).ravel()
            tau = self._stage_inputs(torque, stages, np.repeat(tk + 0.5 * dt, 3))
            if tau is None:
                return None
            Xc, n = exact.integrate_stages(self.model, tau.reshape(k.size, 3, -1), x, dt,
                                           k.size, record_every, self._drive)
            X.append(Xc[1:])
            done += n
            report(done / n_steps)
            if n < k.size:
                break
            x = Xc[-1]
        X = np.concatenate(X)
        t = dt * record_every * np.arange(X.shape[0])
        tau_rec = sample_inputs(torque, t, t + 0.5 * dt)
        return t, X[:, None, :], tau_rec[:, None, :], done

    _drive = None   # the driven coordinate of prescribed motion (``ExactPrescribedPlant``)

    @staticmethod
    def _stage_inputs(torque: Torque, t: np.ndarray, t_mid: np.ndarray) -> np.ndarray | None:
        """What ``integrate_stages`` takes at the stage times: the joint torques (K, p)."""
        from flexsim.controllers.profiles import sample_inputs

        return sample_inputs(torque, t, t_mid)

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

    def open_loop_log(self, system) -> Log:
        """The open-loop run of ``system`` (its plant: this one), by the open-loop driver of
        every plant (``flexsim.drivers.simulate_chain.simulate_plant``)."""
        from flexsim.drivers.simulate_chain import simulate_plant

        return simulate_plant(system)

    def log_attrs(self, system) -> dict:
        """``chain_log_attrs`` (``engine: exact``) and the run's ``segments`` per link and RK4
        ``substeps`` per record step (``system``: an ``ExactSystem``)."""
        return {**chain_log_attrs(self, system), "engine": self.engine,
                "segments": np.array(system.segments),
                "substeps": system.substeps}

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

    @property
    def _drive(self) -> int | None:
        """The driven coordinate for ``integrate_stages`` (None where gravity acts: then
        ``dynamics`` is stepped)."""
        if np.any(np.asarray(self.model.pin_model.gravity.linear) != 0.0):
            return None
        return int(self.model.actuated[0])

    def integrate(self, torque: Torque, x0: np.ndarray, dt: float, n_steps: int,
                  record_every: int = 1):
        """``ExactPlant.integrate`` with the prescribed q̈ at the stages (the drive torque the
        constraint force, ``integrate_stages``); None where gravity acts."""
        if self._drive is None:
            return None
        return ExactPlant.integrate(self, torque, x0, dt, n_steps, record_every)

    def _stage_inputs(self, torque: Torque, t: np.ndarray, t_mid: np.ndarray) -> np.ndarray:
        from flexsim.inputs import eval_time

        return np.ravel(self.motion(eval_time(t, t_mid))[2]) * np.ones(t.size)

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

    def dynamics(self, torque: Torque, act: np.ndarray | None = None):
        from flexsim.inputs import eval_time

        model = self.model
        nv, j = model.nv, int(model.actuated[0])
        work = exact.workspace(model)

        def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
            qdd = float(np.ravel(self.motion(eval_time(t, t_mid))[2])[0])
            out = np.empty_like(x)
            out[:nv] = x[nv:2 * nv]
            for b in range(x.shape[1]):
                a, T = self.accelerations(x[:nv, b], x[nv:2 * nv, b], qdd, work)
                out[nv:2 * nv, b] = a
                out[2 * nv, b] = T * x[nv + j, b]
            return out

        return f

    def open_loop_log(self, system) -> Log:
        """The prescribed run of ``system``: the open-loop driver of every plant
        (``run_plant_batch``), then the drive torque at the records and the prescribed law as
        the rigid arm, as ``flexsim.drivers.prescribed`` logs them."""
        from flexsim.drivers.simulate_chain import plant_log, run_plant_batch
        from flexsim.drivers.trajectory import DivergenceError, Trajectory

        traj = run_plant_batch(self, system.torque, system.x0, system.dt, system.n_steps,
                               system.record_every)
        t = traj.t
        tau = self.drive_torque(t + 1e-9 * system.dt, traj.X[:, 0, :])
        q, qd, _ = self.motion(t)
        XR = np.zeros((t.size, 1, 3))
        XR[:, 0, 0], XR[:, 0, 1] = q, qd
        traj = Trajectory(t, traj.X, tau[:, None, None], traj.n_done)
        log = plant_log(system, traj, Trajectory(t, XR, traj.torque, traj.n_done))
        log.attrs["prescribed"] = one_input(system.scenario.spec).prescribe
        if traj.n_done < system.n_steps:
            raise DivergenceError(f"the state became non-finite by t = "
                                  f"{traj.n_done * system.dt:.4g} s", log)
        return log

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
    if not kinds_at:
        return np.zeros((B, 0))
    theta, _, org, _, _ = exact.frame_angles(model, Q, None, clamped=plant.clamped)
    Qf, _ = exact._zero_psi(model, Q, None)
    R, p, _, _ = exact.kinematics(model, Qf, None)
    at_state = _ExactState(model, Q, theta, org, R, p)
    out = np.zeros((B, len(kinds_at)))
    for i, (j, kind, at) in enumerate(kinds_at):
        out[:, i] = EXACT_READINGS[kind](at_state, j, at)
    return out


@dataclass(frozen=True)
class _ExactState:
    """What every reading of ``sensor_readings`` takes of the exact plant at Q (B, nv): its
    model, Q, the frame angles θ (B, l) and origins, the elements' rotations R and positions
    p (``exact.kinematics``)."""

    model: object
    Q: np.ndarray
    theta: np.ndarray
    org: np.ndarray
    R: np.ndarray
    p: np.ndarray


def _element_at(st: _ExactState, j: int, at: float) -> tuple:
    """Link j's elements (centres g, axes u, lengths ℓ), their start positions and the index
    of the element holding ``at``."""
    g, u, ell, _, _, _ = exact._elements(st.model, st.R, st.p, None, None, j)
    start = np.concatenate([[0.0], np.cumsum(ell)[:-1]])
    e = int(np.clip(np.searchsorted(start, at, side="right") - 1, 0, ell.size - 1))
    return g, u, ell, start, e


def _read_curvature(st: _ExactState, j: int, at: float) -> np.ndarray:
    """The in-plane spring angles over Δ, interpolated between the springs at
    s_k = (k − ½)Δ [1/m]."""
    lk = st.model.links[j]
    zs = lk.spring_index[lk.spring_axis == 2]
    s_k = (np.arange(lk.parts) + 0.5) * lk.delta
    return _interp_rows(st.Q[:, zs], s_k, at) / lk.delta


def _read_slope(st: _ExactState, j: int, at: float) -> np.ndarray:
    """The material angle at s minus θ_j [rad], interpolated between element centres (the
    ends at s = 0 and L)."""
    lk = st.model.links[j]
    _, u, ell, start, _ = _element_at(st, j, at)
    ang = np.unwrap(np.arctan2(u[:, :, 1], u[:, :, 0]), axis=1)
    nodes = start + 0.5 * ell
    nodes[0], nodes[-1] = 0.0, lk.length
    a = _interp_rows(ang, nodes, at) - st.theta[:, j]
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _read_deflection(st: _ExactState, j: int, at: float) -> np.ndarray:
    """e2(θ_j)·(r(s) − o_j) [m], r(s) on the element polygon."""
    g, u, ell, start, e = _element_at(st, j, at)
    th = st.theta[:, j]
    r = g[:, e] + (at - start[e] - 0.5 * ell[e]) * u[:, e]
    rel = r - st.org[:, j]
    return -np.sin(th) * rel[:, 0] + np.cos(th) * rel[:, 1]


#: the exact engine's reading of each distributed sensor kind
#: (``flexsim.model.sensor_kinds.SENSOR_KINDS``, tested to cover them all)
EXACT_READINGS = {"slope": _read_slope, "deflection": _read_deflection,
                  "curvature": _read_curvature}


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
    B = Q.shape[0]
    Y = sensor_readings(plant, np.concatenate([Q, Q + eps * V, Q - eps * V]), kinds_at)
    y, y_d = Y[:B], (Y[B:2 * B] - Y[2 * B:]) / (2.0 * eps)   # one batch: 1/3 of the calls
    return Q[:, act], V[:, act], y, y_d


@dataclass(frozen=True)
class ExactSystem(RunSetup):
    """A built exact-engine run (open loop; ``flexsim.run_setup.RunSetup``'s fields and these).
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

    def monitors(self, log: Log, joint: str = "free") -> None:
        """None: the exact engine has no validity monitors (it is the judge; its own error is
        its discretisation's, ``converged_log``)."""
        return None


#: peak memory of an exact-engine run per (total segments)³ [bytes]: measured 0.1 GB at 100
#: segments, 0.78 GB at 200 (6.4 GB at 400)
EXACT_BYTES_PER_SEGMENT3 = 100
EXACT_MEMORY_FRACTION = 0.5


def check_exact_memory(segs: list[int]) -> None:
    """Refuse, before the model is built, segments whose run would take more than
    ``EXACT_MEMORY_FRACTION`` of the available memory (key ``model.segments``)."""
    from flexsim.scenario import available_memory

    n = int(sum(segs))
    need = EXACT_BYTES_PER_SEGMENT3 * n ** 3
    avail = available_memory()
    if need > EXACT_MEMORY_FRACTION * avail:
        raise ScenarioError("model.segments", f"{n} segments in all would take about "
                                              f"{need / 2**30:.3g} GiB, more than "
                                              f"{EXACT_MEMORY_FRACTION:.0%} of the available "
                                              f"memory ({avail / 2**30:.3g} GiB); use fewer "
                                              "segments")


def build_exact_plant(scenario: Scenario, segments: list[int] | None = None) -> ExactSystem:
    """The exact plant of a scenario (its controller, if any, is the caller's), with
    ``segments`` per link (default ``flexsim.model.exact.segments_of``); raises
    ``ScenarioError`` for what the exact engine cannot run."""
    from flexsim.build_chain import gravity_of, joint_names, link_data
    from flexsim.inputs import joint_inputs
    from flexsim.model.beam import SHAPE_DEFS, link_shapes
    from flexsim.model.chain import chain_model

    spec = scenario.spec
    prescribed = _exact_prescribed(spec)
    segs = list(segments) if segments is not None else exact.segments_of(spec)
    check_exact_memory(segs)
    model = exact.exact_model(spec, segs)
    shapes = [link_shapes(spec, j) for j in range(len(spec.links))]
    tangent = lambda sh: SHAPE_DEFS[sh].frame == "root-tangent"  # noqa: E731
    out_mean = tuple(not tangent(so) for _, so in shapes)
    plant = ExactPlant(model, clamped=tuple(tangent(si) for si, _ in shapes),
                       out_mean=out_mean)
    if prescribed:
        from flexsim.inputs import build_motion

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
        from flexsim.controllers.profiles import JointInputs, NoInput

        q0, qd0, _ = (float(np.ravel(v)[0]) for v in plant.motion(0.0))
        j1 = model.links[0].joint
        x0[0, j1], x0[0, model.nv + j1] = q0, qd0
        torque, theta_f, T_max, warnings = (JointInputs((NoInput(),)), (None,),
                                            plant.motion.end_time, [])
    elif spec.controller is not None:  # the controller's torques replace the input
        from flexsim.controllers.profiles import JointInputs, NoInput

        torque, theta_f, T_max, warnings = (JointInputs(tuple(NoInput() for _ in
                                                              joint_names(spec))),
                                            tuple(None for _ in joint_names(spec)), None, [])
    else:
        torque, theta_f, T_max, warnings = joint_inputs(scenario, rigid, xr)
    dt = spec.simulation.dt
    sub = _substeps(spec, model)
    warnings = list(warnings)
    if spec.gravity and gravity_of(spec) == 0.0:
        warnings.append("gravity: the arm moves in a horizontal plane; gravity does not act "
                        "(plane: vertical or base_rotation: true to include it)")
    system = ExactSystem(scenario=scenario, torque=torque, x0=x0, dt=dt / sub,
                         n_steps=steps_for(spec.simulation.duration, dt) * sub,
                         record_every=spec.simulation.log_every * sub, theta_final=theta_f,
                         maneuver_time=T_max, warnings=tuple(warnings), plant=plant,
                         rigid_plant=ChainPlant(rigid), joint_names=joint_names(spec),
                         segments=tuple(segs), substeps=sub)
    if spec.initial.equilibrium == "static" and spec.controller is None and not prescribed:
        from flexsim.model.statics import static_start  # every segment level starts static

        system = static_start(system)[0]
    return system


def _exact_prescribed(spec) -> bool:
    """Whether an exact-engine scenario prescribes its joint's motion; ``ScenarioError`` for
    what the engine does not model (point torquers, prescribed chains, initial deformation)."""
    if spec.actuators:
        raise ScenarioError("actuators", "point torquers along the links (Eq. 30) are not "
                                         "modelled by the exact engine yet")
    inp = one_input(spec)
    prescribed = (spec.controller is None and inp is not None and not isinstance(inp, list)
                  and prescribes_motion(spec))
    if prescribed and (len(spec.links) > 1 or spec.base_rotation):
        raise ScenarioError("input.prescribe", "prescribed motion is implemented for a single "
                                               "link in the horizontal plane")
    for key in ("modal", "modal_dot", "tip_deflection"):
        val = getattr(spec.initial, key, None)
        if val is not None and np.any(np.asarray(val) != 0.0):
            raise ScenarioError(f"initial.{key}", "the exact engine starts undeformed; give "
                                                  "no initial modal coordinates")
    return prescribed


def _substeps(spec, model) -> int:
    """RK4 substeps per dt so that (dt/substeps)·ω_max ≤ ``EXACT_RK4_MARGIN``; ``ScenarioError``
    where the run would take more than ``MAX_STEPS`` RK4 steps in all."""
    dt = spec.simulation.dt
    sub = max(1, math.ceil(dt * model.omega_max / EXACT_RK4_MARGIN - 1e-12))
    total = steps_for(spec.simulation.duration, dt) * sub
    if total > MAX_STEPS:             # the substeps count: the cap is on the RK4 steps taken
        raise ScenarioError("simulation.duration", f"the exact engine needs {sub} RK4 substeps "
                            f"per dt (its stiffest segment: ω_max = {model.omega_max:.3g} "
                            f"rad/s), {total:.3g} steps in all, more than the {MAX_STEPS:.3g} of "
                            "one run; shorten the duration, use fewer segments "
                            "(model.segments) or check the stiffness (EI, GJ)")
    return sub


def simulate_exact(system: ExactSystem, estimate: bool = True) -> Log:
    """Run one exact-engine scenario, converged to ``model.tolerance`` (``converged_log``);
    ``estimate=False``: the one run at ``system.segments`` (``run_exact``), no estimate."""
    if not estimate:
        return run_exact(system)
    return converged_log(system)


def run_exact(system: ExactSystem) -> Log:
    """One exact-engine run at ``system.segments``: its plant's ``open_loop_log`` (the
    open-loop driver of every plant; prescribed motion: the same driver, then the drive torque
    at the records and the prescribed law as the rigid arm)."""
    log = system.plant.open_loop_log(system)
    tf = log.attrs.get("theta_final")
    if tf is not None and np.size(tf) == 1:  # one coordinate: a number, as the single link's
        log.attrs["theta_final"] = float(np.ravel(tf)[0])
    return log


#: the datasets whose estimated error is held against ``model.tolerance``
ANGLE_KEYS = ("theta", "q")
TIP_KEYS = ("tip_deflection", "tip_deflection_out", "tip_position")
#: Richardson's factors: the rigid-element method converges at order 2 in N for smooth inputs
#: (measured 1.93-2.01 on the seed maneuver); after one extrapolation the encoder converged at
#: order ~3 (3.03, 3.24) and the tip deflection at 4 (3.92, 3.97) there, but at ~2.5 on the
#: maneuver's first 0.5 s and from 4 segments up: the estimate of the extrapolated answer
#: assumes order 2 (``ORDER_AFTER``), so that it over- rather than under-estimates (measured
#: 2.0-9.6x the true encoder error, 2.9-4.5x the tip's, on three maneuvers at 16 segments;
#: 2.9x and 4.8x on the seed maneuver at the default levels, tests/test_estimates.py).  A
#: torque that jumps (bang-bang) excites the highest segment modes, which RK4 at
#: dt·ω_max = 2.5 integrates stably but not accurately: there the observed order falls below
#: ``MIN_ORDER`` (measured 1.7, 1.6, 0.8 between successive levels from 8 to 128 segments),
#: Richardson does not apply, and the answer is the
#: finest run with the estimate |f_N − f_{N/2}| / (2^p − 1) at the observed order p (at least
#: 0.5).
ORDER, ORDER_AFTER, MIN_ORDER = 2.0, 2.0, 1.8


def levels_of(system: ExactSystem) -> tuple[list[list[int]], bool]:
    """The segment levels to run first (coarsest first, each twice the last) and whether the
    finest may be refined: with no ``segments`` in the scenario, ½, 1 and 2 × the default
    (8, 16, 32 per link), refined while ``model.tolerance`` is not met and the finest stays
    within ``model.max_segments``; with ``segments`` N given, N/4, N/2 and N (those ≥ 2)."""
    spec = system.scenario.spec
    fixed = spec.model.segments is not None or any(L.segments for L in spec.links)
    top = list(system.segments) if fixed else [2 * n for n in system.segments]
    lv = [[max(1, n // 4) for n in top], [max(1, n // 2) for n in top], top]
    out = []
    for segs in lv:
        if min(segs) >= 2 and segs not in out:
            out.append(segs)
    return (out or [top]), not fixed


def _at(system: ExactSystem, segs: list[int]) -> ExactSystem:
    """``system`` rebuilt with ``segs`` segments per link (itself at its own)."""
    return system if segs == list(system.segments) else build_exact_plant(system.scenario, segs)


def _series(log: Log) -> dict[str, np.ndarray]:
    """The float datasets of a log along its records (those Richardson applies to)."""
    R = len(log["time"])
    return {k: np.asarray(v, float) for k, v in log.data.items()
            if k != "time" and np.ndim(v) and len(v) == R and np.asarray(v).dtype.kind == "f"}


def richardson_log(coarse: Log, fine: Log) -> Log:
    """The log of (2^p f_N − f_{N/2}) / (2^p − 1), p = ``ORDER``, dataset by dataset and record
    by record (datasets equal in both, such as an open loop's torque, are kept as they are)."""
    a, b = _series(coarse), _series(fine)
    data = dict(fine.data)
    for k, v in b.items():
        if k in a and a[k].shape == v.shape and not np.array_equal(a[k], v):
            data[k] = exact.richardson(a[k], v, ORDER)
    return Log(data, dict(fine.units), dict(fine.attrs))


def observed_order(logs: list[Log]) -> float:
    """The order of convergence the last three levels show, log2(d₁/d₂) with d the largest
    difference between successive levels over the encoders, frame angles and tip positions
    (NaN with fewer than three levels; inf where the finest two agree exactly)."""
    if len(logs) < 3:
        return float("nan")
    s = [_series(lg) for lg in logs[-3:]]

    def gap(a: dict, b: dict) -> float:
        return max(float(np.max(np.abs(b[k] - a[k]))) for k in (*ANGLE_KEYS, "tip_position")
                   if k in a and k in b and a[k].size)

    d1, d2 = gap(s[0], s[1]), gap(s[1], s[2])
    return float("inf") if d2 == 0.0 else float(np.log2(d1 / d2)) if d1 > 0 else 0.0


def extrapolates(logs: list[Log]) -> bool:
    """Whether Richardson applies to the finest two levels: two levels (nothing to say
    otherwise), or an observed order of at least ``MIN_ORDER``."""
    p = observed_order(logs)
    return len(logs) >= 2 and (len(logs) == 2 or p >= MIN_ORDER)


def estimated_errors(logs: list[Log], extrapolated: bool = True) -> dict[str, np.ndarray]:
    """The estimated error of the answer ``converged_log`` gives from ``logs`` (coarsest
    first), per dataset: its maximum over the records per column (``tip_position``: the
    distance), and at the last record as ``<dataset>@end``.  The extrapolated answer from three
    levels or more: |R(N/2, N) − R(N/4, N/2)| / (2^q − 1), q = ``ORDER_AFTER``; from two, or
    the finest run (``extrapolated=False``): |f_N − f_{N/2}| / (2^p − 1) with p the observed
    order (``ORDER`` with two levels; at least 0.5)."""
    if len(logs) < 2:
        return {}
    if extrapolated and len(logs) >= 3:
        lo, hi = richardson_log(logs[-3], logs[-2]), richardson_log(logs[-2], logs[-1])
        div = 2.0**ORDER_AFTER - 1.0
    else:
        p = observed_order(logs)
        p = ORDER if not np.isfinite(p) else float(np.clip(p, 0.5, ORDER))
        lo, hi, div = logs[-2], logs[-1], 2.0**p - 1.0
    a, b = _series(lo), _series(hi)
    out = {}
    for k, v in b.items():
        if k not in a or a[k].shape != v.shape:
            continue
        d = np.abs(v - a[k]) / div
        if k == "tip_position":
            d = np.sqrt(np.sum(d**2, axis=-1, keepdims=True))
        d = d.reshape(d.shape[0], -1)
        out[k] = np.max(d, axis=0) if d.size else np.zeros(0)
        if d.size:
            out[k + "@end"] = d[-1]
    return out


def tip_scale(log: Log, spec) -> float:
    """The peak tip deflection [m] the tip tolerance is a fraction of (at least 1e-4 of the
    arm length)."""
    peak = max((float(np.nanmax(np.abs(log[k]))) for k in ("tip_deflection",
               "tip_deflection_out") if k in log.data and np.size(log[k])), default=0.0)
    return max(peak, 1e-4 * sum(L.length for L in spec.links))


def error_summary(errors: dict[str, np.ndarray], log: Log, spec) -> dict[str, float]:
    """The angle and tip estimates against ``model.tolerance``: ``error_estimate_angle_rad``,
    ``error_estimate_tip_m``, ``error_estimate_tip_relative`` and ``tolerance_met`` (1/0)."""
    nan = float("nan")
    ang = max((float(np.max(errors[k])) for k in ANGLE_KEYS if k in errors
               and errors[k].size), default=nan)
    tip = max((float(np.max(errors[k])) for k in TIP_KEYS if k in errors
               and errors[k].size), default=nan)
    rel = tip / tip_scale(log, spec)
    tol = spec.model.tolerance
    met = bool(ang <= tol.angle and rel <= tol.tip)
    return {"error_estimate_angle_rad": ang, "error_estimate_tip_m": tip,
            "error_estimate_tip_relative": rel, "tolerance_met": float(met)}


def converged_log(system: ExactSystem) -> Log:
    """The exact engine's answer with its own error (issue 23).

    Runs the segment levels of ``levels_of`` (each level one ``run_exact``), refines while the
    estimated error exceeds ``model.tolerance`` and the finest stays within
    ``model.max_segments``, and returns the Richardson extrapolation of the finest two levels
    (``richardson_log``; ``model.extrapolate: false``: the finest run) with the estimate of its
    error (``estimated_errors``) in the attributes: ``error_estimate_*`` (``error_summary``),
    ``error_estimates`` (per dataset and column, a JSON object), ``segments`` (the finest
    level), ``segment_levels``, ``extrapolated``, and a warning where the tolerance is not met.
    A coarse level that diverges drops it and the coarser ones (Richardson needs successive
    levels); the finest level's divergence is the run's (``DivergenceError``)."""
    import json

    from flexsim.drivers.trajectory import DivergenceError
    from flexsim.progress import phase

    spec = system.scenario.spec
    levels, refine = levels_of(system)
    cost = np.cumsum([0.0] + [float(sum(segs)) ** 3 for segs in levels])   # ~ N³ per level
    cost /= cost[-1]
    logs: list[Log] = []
    for i, segs in enumerate(levels[:-1]):
        try:
            with phase(cost[i], cost[i + 1]):
                logs.append(run_exact(_at(system, segs)))
        except DivergenceError:
            logs = []
    with phase(cost[-2], 1.0):
        logs.append(run_exact(_at(system, levels[-1])))
    used = levels[len(levels) - len(logs):]
    wanted = spec.model.extrapolate

    def estimate() -> dict[str, np.ndarray]:
        return estimated_errors(logs, wanted and extrapolates(logs))

    errors = estimate()
    summ = error_summary(errors, logs[-1], spec) if errors else {}
    while (refine and summ and not summ["tolerance_met"]
           and 2 * max(used[-1]) <= spec.model.max_segments):
        segs = [2 * n for n in used[-1]]
        try:
            logs.append(run_exact(build_exact_plant(system.scenario, segs)))
        except DivergenceError:
            break
        used.append(segs)
        errors = estimate()
        summ = error_summary(errors, logs[-1], spec)
    extrapolate = wanted and extrapolates(logs)
    out = richardson_log(logs[-2], logs[-1]) if extrapolate else logs[-1]
    attrs = out.attrs
    order = observed_order(logs)
    attrs.update({"segments": np.array(used[-1]),
                  "segment_levels": ";".join(",".join(map(str, s)) for s in used),
                  "extrapolated": bool(extrapolate), "observed_order": order,
                  "error_estimates": json.dumps({k: [float(x) for x in v]
                                                 for k, v in errors.items()}), **summ})
    warns = [_tolerance_warning(summ, spec, used[-1])]
    if wanted and len(logs) >= 3 and not extrapolate:
        warns.append(f"exact engine: the levels converge at order {order:.2g} (below "
                     f"{MIN_ORDER:g}: an input that jumps excites segment modes RK4 does not "
                     "resolve), so the answer is the finest run, not its Richardson "
                     "extrapolation, with the estimate at that order")
    attrs["warnings"] = "\n".join(x for x in (str(attrs.get("warnings", "") or ""), *warns)
                                   if x)
    return out


def _tolerance_warning(summ: dict[str, float], spec, finest: list[int]) -> str | None:
    """The warning of an exact run whose estimate misses ``model.tolerance`` (or has none)."""
    if not summ:
        return ("exact engine: no estimate of its discretisation error (too few segments, or "
                "a coarser level diverged)")
    if summ["tolerance_met"]:
        return None
    tol = spec.model.tolerance
    return (f"exact engine: estimated discretisation error "
            f"{summ['error_estimate_angle_rad']:.3g} rad, "
            f"{100 * summ['error_estimate_tip_relative']:.3g} % of the peak tip deflection at "
            f"{max(finest)} segments per link, above model.tolerance ({tol.angle:g} rad, "
            f"{100 * tol.tip:g} %): raise model.max_segments or model.segments")


