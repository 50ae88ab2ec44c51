r"""The closed-loop driver: every sampled closed loop — the paper's single link, chains of links,
point torquers along the links (Eq. 30), the exact engine — with the control models of Eqs. 23
and 28-30.

The plant, chosen from the scenario once (``build_chain_closed_loop``), is the built system's
``flexsim.model.plant.Plant``: the paper's single link (``flexsim.scenario.kind.loop_closed_form``:
one undamped link in a horizontal plane, in-plane modes only, no point torquers) integrates
Eqs. 54-55 in closed form (``SingleLinkPlant``); any other arm the modal chain (``ChainPlant``,
or ``NLChainPlant`` off the paper's model); ``model.engine: exact`` the exact engine's plant
(``flexsim.drivers.exact_run.ExactPlant``), the controller keeping the modal chain's control
model.  The driver uses the Plant protocol only: ``plant.dynamics(held(T), act)`` (the RK4
right-hand side under the torques T (B, p + a) held over a sample, the point torquers as the
constant input columns ``act``), ``plant.readings(x, sensors)`` (noise-free q, q̇ (B, p), y, ẏ
(B, S)) and ``plant.outputs``; the rigid comparison arm ``rigid/*`` is the system's
``rigid_plant``, driven by the same torques and advanced in the same RK4 step as the plant
(their states stacked); ``reference/torque_rigid`` and ``reference/tip_position`` come from its
``terms`` and ``outputs``; the log is the open-loop driver's ``plant_log`` plus the loop's
datasets.

Coordinates (``flexsim.model.chain``): y = [ψ?, θ_1..θ_l, q_1, q_2, ...], θ_j absolute frame
angles; the plant obeys M(y) ÿ + G(y, ẏ) = B(y) T (Eqs. 18-22), partitioned as Eq. 20 into the
rigid coordinates r = [ψ?, θ] (p of them, one per joint torquer) and the elastic ones v.

Every ``sample_time`` h (a whole number of RK4 steps dt) the controller

1. reads the encoders q (Eq. 27: relative joint angles, ψ first) with their rates and the
   distributed sensors of each link (``flexsim.sensing``; ``at`` from the link root), with
   Gaussian noise from one generator seeded by ``controller.noise_seed`` (drawn per sample for
   q, q̇, y, ẏ in that order) and the encoders' ``resolution``;
2. extracts each link's modal coordinates û_j = B_M,j⁺ y_j (Eqs. 62-63) for its N_c,j modes
   (``controller.modes``, default: as many as the link has distributed sensors; with the rigid
   model only for frame feedback) and the frame angles by inverting Eq. 27 link by link with the
   estimated slopes (one link: θ̂ = q − φ'(0)·û, Eq. 58),

       θ̂_j = θ̂_{j−1} + q_j − φ'_j(B_j)·û_j + φ'_{j−1}(E_{j−1})·û_{j−1}      (feedback: frame)
       θ̂_j = θ̂_{j−1} + q_j                                                 (feedback: joint);

3. evaluates the control model at the estimate ŷ = [ψ̂?, θ̂, û] (a chain of the same links with
   N_c,j in-plane modes each, no out-of-plane modes; ``rigid``: all modes removed, like
   ``ChainSystem.rigid_model``) as M' q̈ + G' = B' T on the controlled coordinates:

   ``rigid``    (Eq. 23) M' = M_rr, G' = G_r of the rigid arm, B' = B_r;
   ``reduced``  (Eq. 28) M' = M_rr − M_rv M_vv⁻¹ M_vr, G' = G_r − M_rv M_vv⁻¹ G_v,
                B' = B_r − M_rv M_vv⁻¹ B_v  (``modal`` is this model);
   ``top-row``  (Eq. 29) M' = M_rr, G' = G_r + M_rv v̈̂, B' = B_r, with v̈̂ the finite difference
                of the estimated modal rates over the previous sample (zero at the first);
   ``full``     (Eq. 30) all coordinates: M' = M, G' = G, B' = [B, B_act] square (n_c inputs:
                the p joint torquers and the point torquers of ``actuators``); the modal
                coordinates are driven to the reference 0;

   and hands the law (``flexsim.controllers.laws``, Eq. 24 or 26 with gains C·I) the model
   M'' = B'⁻¹ M', G'' = B'⁻¹ G' so that its output is the torque vector itself,
   T = B'⁻¹ M' {…} (Eq. 30's form; for the rigid chain B_r is the bidiagonal map of relative
   joint torques onto absolute frame angles, not the identity of Eq. 23's rigid robot).  On the
   closed-form single link ``rigid``, ``reduced`` and ``top-row`` are evaluated in closed form on
   the link's own integrals and model flags (``flexsim.controllers.models``; pinned-free, f = 0:
   Eqs. 28 and 29 are both Eq. 54 on N_c modes);
4. with ``delay_steps: d`` and ``predict: true`` advances the estimate d samples with Eq. 25
   under the torques already committed and evaluates the law there (the paper's remedy for the
   one-step delay; the uncontrolled û advance at constant rate);
5. computes the torque with the law against the reference at the next sample (at the
   evaluation time for computed torque, θ̈_a mid-sample) and queues it: it is applied d samples
   later and held (zero-order hold) for one sample; before the first arrives the torque is 0.

A point torquer at x on link j (frame coordinate, ``at`` from the root) applies a pure moment
about z; its generalised force is M (δθ_j + φ'_j(x)·δq_j) (the point-moment form of Eq. 21), a
constant column of B (on the rigid arm: acting on θ_j).

Log: the plant's log plus ``reference/theta``, ``reference/theta_dot``, ``reference/theta_ddot``
(N, p), ``reference/torque_rigid`` (N, p: B_r⁻¹(M_r θ̈_a + G_r) of the rigid arm along the
reference, I_1 θ̈_a on one link; Fig. 12), ``tracking_error`` (θ_a − θ, N, p),
``tracking_error_rate``, ``estimate/theta``, ``estimate/theta_dot`` (N, p), ``estimate/modal``,
``estimate/modal_dot`` (N, Σ N_c,j), ``measurement/q``, ``measurement/q_dot`` (N, p),
``measurement/s<i>_<kind>`` (+ ``_rate``; i counts the distributed sensors, encoders left out)
and ``control/torque_computed`` (N, p + a: the law's output, before the delay); ``torque``
(N, p + a) is what is applied, joint torquers first.  Values are held from sample to sample.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property, partial
from typing import Any

import numpy as np

from flexsim.build import ENGINES, Engine
from flexsim.controllers.laws import (
    LAWS,
    PointwiseOptimalGains,
    held_references,
    pointwise_optimal_gains,
    predict,
)
from flexsim.controllers.references import build_reference
from flexsim.drivers.closed_loop import single_link_control
from flexsim.drivers.simulate_chain import plant_log
from flexsim.drivers.trajectory import DivergenceError, Trajectory
from flexsim.errors import ScenarioError
from flexsim.model.beam import BeamModes, remember
from flexsim.model.chain import ChainModel, chain_model, dynamics, link_integrals, outputs
from flexsim.model.plant import Plant, Sensors
from flexsim.results.log import Log
from flexsim.rk4 import run_steps
from flexsim.scenario import Scenario, ScenarioSpec
from flexsim.scenario.kind import (
    engine_name,
    exact_engine,
    needs_chain,
    paper_model,
)
from flexsim.sensing import UNITS, ModalExtractor, modal_extractor, output_matrix

B_COND_WARN = 1e3
B_COND_SINGULAR = 1e8


@dataclass(frozen=True)
class HoldReference:
    """θ_a = ``start`` for all t (a ``null`` entry of a reference list)."""

    start: np.ndarray

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = np.zeros(np.broadcast(np.asarray(t), self.start).shape)
        return self.start + z, z, z

    @property
    def end_time(self) -> np.ndarray:
        return np.zeros(1)


# --- the plant under a held torque, the rigid comparison arm -----------------------------------

def held(T: np.ndarray):
    """The torque input of ``Plant.dynamics`` that holds T (B, p + a) over a sample."""
    return lambda t, t_mid: T


def _rigid_index(model: ChainModel) -> np.ndarray:
    return np.concatenate([[0] if model.base_rotation else [], model.theta_index]).astype(int)


def rigid_start(plant: Any, rigid_plant: Any, x0: np.ndarray) -> np.ndarray:
    """The rigid arm's batch-last state (n_state_r, B) at t = 0: the plant's frame angles and
    rates of the cases x0 (B, n_state), zero work."""
    start = plant.outputs(x0)
    nr = (rigid_plant.n_state - 1) // 2
    xr = np.zeros((rigid_plant.n_state, x0.shape[0]))
    xr[:nr], xr[nr:2 * nr] = start["theta"].T, start["theta_dot"].T
    return xr


def torque_rigid(rigid_plant: Any, ref: np.ndarray, ref_d: np.ndarray,
                 ref_dd: np.ndarray) -> np.ndarray:
    """B_r⁻¹ (M_r θ̈_a + G_r) (R, p): the torques the rigid arm needs along the reference
    (``rigid_plant.terms``; I_1 θ̈_a on one link, Fig. 12)."""
    yr = np.array(ref, dtype=float)
    Mr, Gr, Br = rigid_plant.terms(yr, np.array(ref_d, dtype=float))
    return np.linalg.solve(Br, (np.einsum("bij,bj->bi", Mr, ref_dd) + Gr)[..., None])[..., 0]


def tip_rigid(rigid_plant: Any, ref: np.ndarray) -> np.ndarray:
    """The rigid arm's end point (R, 3) at the reference angles (``rigid_plant.outputs``)."""
    X = np.zeros((ref.shape[0], rigid_plant.n_state))
    X[:, :ref.shape[1]] = ref
    return rigid_plant.outputs(X)["tip_position"]


# --- the control model on a chain -------------------------------------------------------------

@dataclass(frozen=True)
class ChainControl:
    """The control model ``kind`` on the chain ``model`` with point torquers ``act`` (n, a)
    (module docstring, step 3)."""

    kind: str
    model: ChainModel
    act: np.ndarray

    @cached_property
    def _split(self) -> tuple[np.ndarray, np.ndarray]:
        """The rigid coordinates r (frame angles) and the modal ones v of the model."""
        r = _rigid_index(self.model)
        return r, np.setdiff1d(np.arange(self.model.n), r)

    def terms(self, y: np.ndarray, y_d: np.ndarray, v_dd: np.ndarray,
              ) -> tuple[np.ndarray, np.ndarray]:
        """M'' = B'⁻¹ M', G'' = B'⁻¹ G' on the controlled coordinates."""
        M, G, Bj = dynamics(self.model, y, y_d)
        r, v = self._split
        if self.kind == "full":
            Bp = np.concatenate([Bj, np.broadcast_to(self.act, (y.shape[0],) + self.act.shape)],
                                axis=2)
            Mp, Gp = M, G
        else:
            Mrr, Gr, Br = M[:, r][:, :, r], G[:, r], Bj[:, r]
            if self.kind == "reduced" and v.size:
                Mrv, Mvv = M[:, r][:, :, v], M[:, v][:, :, v]
                rhs_ = np.concatenate([M[:, v][:, :, r], G[:, v, None], Bj[:, v]], axis=2)
                X = np.linalg.solve(Mvv, rhs_)
                p = r.size
                Mp = Mrr - Mrv @ X[:, :, :p]
                Gp = Gr - (Mrv @ X[:, :, p:p + 1])[..., 0]
                Bp = Br - Mrv @ X[:, :, p + 1:]
            elif self.kind == "top-row" and v.size:
                Mp, Bp = Mrr, Br
                Gp = Gr + np.einsum("bij,bj->bi", M[:, r][:, :, v], v_dd)
            else:
                Mp, Gp, Bp = Mrr, Gr, Br
        return np.linalg.solve(Bp, Mp), np.linalg.solve(Bp, Gp[..., None])[..., 0]


# --- the built loop ---------------------------------------------------------------------------

@dataclass(frozen=True)
class LinkSensing:
    """The distributed sensors of one link and the extraction of its N_c,j modes (Eq. 62)."""

    kinds: tuple[str, ...]
    at: np.ndarray            # (S_j,) from the link root [m]
    index: tuple[int, ...]    # positions in the scenario's ``sensors``
    noise: np.ndarray
    rate_noise: np.ndarray
    extractor: ModalExtractor | None
    slope_B: np.ndarray       # (N_c,j,) control-mode slopes at the joint end B_j
    slope_E: np.ndarray       # (N_c,j,) and at the free end E_j
    u_index: np.ndarray       # the control model's coordinates of û_j (none on the rigid model)

    @property
    def n_c(self) -> int:
        return self.slope_B.size


@dataclass(frozen=True)
class ChainClosedLoop:
    """A built closed-loop run (module docstring).  ``system``: what the controller is built on
    and (but for the exact engine, ``exact_system``) the plant's system, a
    ``flexsim.build.System`` (closed-form single link) or a ``flexsim.build_chain.ChainSystem``;
    ``plant`` (a ``flexsim.model.plant.Plant``, that system's ``plant``) integrates under the
    held torques with the point torquers' columns ``act`` and is read by ``sensors``;
    ``rigid_plant`` (that system's) is the rigid comparison arm, driven by the same torques
    (``rigid_act``); ``control`` has ``terms(y, ẏ, v̈) -> M'', G''`` on coordinates ``n_c``,
    ``theta_index``, ``rigid_index`` (r), ``modal_index`` (v) and ``controlled`` (r, or all
    for ``full``)."""

    system: Any
    plant: Plant
    kind: str                 # rigid | reduced | top-row | full
    control: Any              # ChainControl | flexsim.controllers.models.*ControlModel
    n_c: int
    theta_index: np.ndarray
    rigid_index: np.ndarray
    modal_index: np.ndarray
    controlled: np.ndarray
    law: str
    po_gains: PointwiseOptimalGains | None
    ct_gains: tuple[np.ndarray, np.ndarray] | None
    links: tuple[LinkSensing, ...]
    enc_noise: np.ndarray     # (p,)
    enc_rate_noise: np.ndarray
    enc_resolution: np.ndarray  # (p,), 0 for none
    feedback: str
    references: tuple
    h: float
    steps_per_sample: int
    delay: int
    predict: bool
    seed: int
    b_cond: float | None
    warnings: tuple[str, ...]
    pd: Any = None            # flexsim.controllers.designs.PDLaw (law: pd)
    damping: Any = None       # flexsim.controllers.designs.PPFLayer (controller.damping)
    user_law: Any = None      # flexsim.controllers.designs.CallableLaw (flexsim.run(law=...))
    lqg: Any = None           # flexsim.controllers.lqg.LQGLaw (law: lqg)
    lqg_x0: Any = None        # its initial estimate (2n,)
    rigid_plant: Plant | None = None
    sensors: Sensors = Sensors()
    act: np.ndarray | None = None        # (n, a) point-torquer columns on the plant
    rigid_act: np.ndarray | None = None  # (p, a) and on the rigid arm
    exact_system: Any = None  # flexsim.drivers.exact_run.ExactSystem (model.engine: exact)

    @property
    def chain(self):
        return self.system

    def lqg_step(self, xp: np.ndarray, t: float, q: np.ndarray, s: np.ndarray) -> tuple:
        """``lqg_torque`` of this loop (for ``flexsim.drivers.loop_map``)."""
        return lqg_torque(self, xp, t, q, s)

    def plant_frequencies(self, joint: str = "free") -> np.ndarray:
        """``plant_frequencies`` of this loop's plant."""
        return plant_frequencies(self.system, self.plant, joint)

    @property
    def driver(self) -> tuple:
        """(measure, estimate, control_torque) of this driver, for
        ``flexsim.drivers.loop_map`` (which does not import this module)."""
        return measure, estimate, control_torque

    @property
    def exact(self):
        """``flexsim.drivers.exact_run.ExactSystem``: the plant, when ``model.engine: exact``."""
        return self.exact_system

    @property
    def plant_system(self):
        """The system integrated (dt, steps, x0): ``system``, or the exact plant."""
        return self.system if self.exact is None else self.exact

    @property
    def scenario(self):
        return self.system.scenario

    @property
    def p(self) -> int:
        return self.rigid_index.size

    @property
    def n_inputs(self) -> int:
        return self.p + len(self.scenario.spec.actuators)

    @cached_property
    def free(self) -> np.ndarray:
        return np.setdiff1d(np.arange(self.n_c), self.controlled)

    @cached_property
    def noisy(self) -> bool:
        """Any sensor noise (its stream is drawn for the whole batch)."""
        return bool(np.any(self.enc_noise) or np.any(self.enc_rate_noise)
                    or any(np.any(ls.noise) or np.any(ls.rate_noise) for ls in self.links))

    @property
    def dt(self) -> float:
        return self.plant_system.dt

    @property
    def n_steps(self) -> int:
        return self.plant_system.n_steps

    @property
    def record_every(self) -> int:
        return self.plant_system.record_every


def _link_modes(spec: ScenarioSpec, j: int, n: int) -> BeamModes:
    from flexsim.build_chain import link_modes

    return link_modes(spec, j, n, 0)[0]


#: the control chains of the latest loops (``_control_chain``; ``beam.remember``)
_CONTROL_CHAINS: dict[tuple, tuple] = {}


def _control_chain(spec: ScenarioSpec, modes: list[BeamModes]) -> ChainModel:
    """The chain with the in-plane ``modes`` per link (no out-of-plane ones), else as the
    plant.  Made once per frozen modes (``beam_modes``' objects) and link data: the cases of
    a gain sweep and their estimates' variants share it (4.6 ms of each case's build on the
    Fig. 11 loop run on the defaults); the chain is frozen and read only."""
    from flexsim.build_chain import gravity_of

    if any(m.coef.flags.writeable for m in modes):     # modes built by hand: not remembered
        return _make_control_chain(spec, modes)
    key = (spec.base_rotation, gravity_of(spec), spec.model.stiffening, repr(spec.payload),
           tuple((L.damping, L.hub_inertia, L.joint_damping) for L in spec.links))
    return remember(_CONTROL_CHAINS, tuple(modes), key,
                    lambda: _make_control_chain(spec, modes), size=8)


def _make_control_chain(spec: ScenarioSpec, modes: list[BeamModes]) -> ChainModel:
    """``_control_chain``'s build."""
    pay = spec.payload
    ints = []
    for j, link in enumerate(spec.links):
        last = j == len(spec.links) - 1
        ints.append(link_integrals(modes[j], None, None, link.damping,
                                   payload_mass=pay.mass if (pay and last) else 0.0,
                                   payload_inertia=pay.inertia if (pay and last) else 0.0,
                                   stiffening=spec.model.stiffening,
                                   hub_inertia=link.hub_inertia,
                                   joint_damping=link.joint_damping))
    from flexsim.build_chain import gravity_of

    return chain_model([ints], spec.base_rotation, gravity_of(spec))


def _act_columns(model: ChainModel, modes: list[BeamModes], acts) -> np.ndarray:
    """Point-torquer columns (n, a): 1 on θ_j, φ'_j(x) on link j's in-plane coordinates."""
    cols = np.zeros((model.n, len(acts)))
    for i, a in enumerate(acts):
        L = model.links[a.link]
        cols[model.theta_index[a.link], i] = 1.0
        md = modes[a.link]
        if md.n:
            x = md.x_range[0] + a.at
            cols[L.q_index[:L.N_y], i] = md.phi(np.array([x]), 1)[:, 0]
    return cols


def build_chain_closed_loop(scenario: Scenario, modal_chain: bool = False) -> ChainClosedLoop:
    """Plant (``flexsim.build.build`` for the closed-form single link, ``build_chain`` else,
    the exact plant for ``engine: exact``), control model, sensors, estimators, references;
    checks B (Eq. 30).  ``modal_chain``: the modal chain's plant and control model even where
    the closed form applies (the two cross-check each other)."""
    spec = scenario.spec
    c = spec.controller
    if c is None:
        raise ValueError("scenario has no controller")
    engine = ENGINES[engine_name(spec, loop=True, closed_form=not modal_chain)]
    single = engine.name == "single-link"    # the closed form's control model too
    system, plant_modes, p = _loop_system(scenario, engine)
    warnings = list(system.warnings)
    p0 = 1 if spec.base_rotation else 0
    kind = "reduced" if c.model == "modal" else c.model
    if c.model == "modal" and needs_chain(spec):
        warnings.append("controller: model 'modal' on a chain is the reduced model of Eq. 28")
    enc_noise, enc_rate, enc_res = _encoder_noise(spec, p, p0)
    # distributed sensors per link; modes the controller extracts; the control model
    per_link = [[(i, s) for i, s in enumerate(spec.sensors)
                 if s.kind != "encoder" and s.link == j] for j in range(len(spec.links))]
    estimating = kind != "rigid" or c.feedback_kind == "frame"
    n_c = [(c.modes if c.modes is not None else len(items)) if estimating else 0
           for items in per_link]
    modes_c = [_link_modes(spec, j, n) for j, n in enumerate(n_c)]
    control, n, theta_index, u_index = _control_of(spec, system, kind, single, modes_c)
    rigid_index = np.concatenate([[0] if p0 else [], theta_index]).astype(int)
    modal_index = np.concatenate(u_index).astype(int) if u_index else np.zeros(0, int)
    links, C = _link_sensing(per_link, plant_modes, modes_c, n_c, u_index, warnings)
    b_cond = None
    if kind == "full":
        b_cond = _check_full_actuation(spec, control.model, control.act, n_c)
        if b_cond > B_COND_WARN:
            warnings.append(f"actuators: the input matrix B of Eq. 30 is ill-conditioned "
                            f"(condition number {b_cond:.3g}); the torques amplify the "
                            "estimation errors")
    controlled = np.arange(n) if kind == "full" else rigid_index
    I = np.eye(controlled.size)
    h = c.sample_time
    refs = _references(scenario)
    warnings += _law_warnings(spec, c, h)
    fields, dt = _loop_plant(scenario, system, engine, C, links, plant_modes, warnings)
    plant, rigid = fields.pop("plant"), fields["rigid_plant"]
    refs = shape_references(scenario, refs, system, plant)
    law = LAWS[c.law].build(LawContext(spec, c, system, single, plant_modes, rigid, p, I, C,
                                       h))
    damping = None
    if c.damping is not None:
        damping = _damping_layer(spec, c, system, plant, single, links, C, h, p0)
    return ChainClosedLoop(system, plant, kind, control, n, theta_index, rigid_index,
                           modal_index, controlled, c.law, law.pop("po_gains", None),
                           law.pop("ct_gains", None), tuple(links), enc_noise, enc_rate,
                           enc_res, c.feedback_kind, refs, h, int(round(h / dt)),
                           c.delay_steps, c.predict, c.noise_seed, b_cond, tuple(warnings),
                           damping=damping, **law, **fields)


#: the open-loop systems of the latest loops, by what their builders read (``_loop_system``)
_LOOP_SYSTEMS: dict[tuple, tuple[Any, list, int]] = {}


def _loop_system(scenario: Scenario, engine: Engine) -> tuple[Any, list, int]:
    """The built open-loop system the loop controls with (``engine.loop_system``: the
    closed-form single link or the chain), its in-plane modes per link and its number of
    actuated coordinates.  The open-loop builders read nothing of ``controller``, so loops
    that differ there only (a gain sweep: every case and its estimates' variants) share one
    build (frozen, with each its own ``scenario``): ~4 ms of each case's build on the Fig. 11
    loop."""
    key = (engine.name, scenario.spec.model_dump_json(exclude={"controller"}),
           str(scenario.base_dir), scenario.allow_outside)
    hit = _LOOP_SYSTEMS.get(key)
    if hit is None:
        system = engine.loop_system(scenario)
        hit = system, system.plane_modes, len(system.joint_names)
        if len(_LOOP_SYSTEMS) >= 8:
            _LOOP_SYSTEMS.pop(next(iter(_LOOP_SYSTEMS)))
        _LOOP_SYSTEMS[key] = hit
    system, modes, p = hit
    return replace(system, scenario=scenario), modes, p


def _encoder_noise(spec: ScenarioSpec, p: int, p0: int,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per actuated coordinate: the encoders' angle noise, rate noise and resolution (zero
    where a joint has no encoder)."""
    enc_noise, enc_rate, enc_res = np.zeros(p), np.zeros(p), np.zeros(p)
    for s in spec.sensors:
        if s.kind == "encoder":
            enc_noise[p0 + s.link], enc_rate[p0 + s.link] = s.noise, s.rate_noise
            enc_res[p0 + s.link] = s.resolution or 0.0
    return enc_noise, enc_rate, enc_res


def _control_of(spec: ScenarioSpec, system: Any, kind: str, single: bool, modes_c: list,
                ) -> tuple[Any, int, np.ndarray, list[np.ndarray]]:
    """The control model (single link's or chain's), its size n, the rigid coordinates'
    indices in it and each link's modal indices."""
    if single:
        control = single_link_control(spec, system, kind, modes_c[0])
        n = 1 + control.n_modes
        return control, n, np.array([0]), [np.arange(1, n)]
    cm = system.rigid_model if kind == "rigid" else _control_chain(spec, modes_c)
    control = ChainControl(kind, cm, _act_columns(cm, modes_c, spec.actuators))
    return (control, cm.n, np.asarray(cm.theta_index),
            [np.asarray(L.q_index, int) for L in cm.links])


def _link_sensing(per_link: list, plant_modes: list, modes_c: list, n_c: list[int],
                  u_index: list[np.ndarray], warnings: list[str],
                  ) -> tuple[list[LinkSensing], list[np.ndarray]]:
    """Each link's distributed sensors (``LinkSensing``: kinds, positions, noise, the modal
    extractor of the controller's modes) and the plant's output matrix C of them; the
    extractors' warnings are appended to ``warnings``."""
    links, C = [], []
    for j, items in enumerate(per_link):
        my, mc = plant_modes[j], modes_c[j]
        kinds = tuple(s.kind for _, s in items)
        at = np.array([s.at for _, s in items], dtype=float)
        idx = tuple(i for i, _ in items)
        ext = None
        if n_c[j]:
            ext, w = modal_extractor(mc, kinds, at, key="sensors", offset=mc.x_range[0],
                                     index=idx)
            warnings += w
        sl = mc.phi(np.array(mc.x_range), 1) if mc.n else np.zeros((0, 2))
        C.append(output_matrix(my, kinds, at, my.x_range[0]) if kinds else np.zeros((0, my.n)))
        links.append(LinkSensing(kinds, at, idx, np.array([s.noise for _, s in items]),
                                 np.array([s.rate_noise for _, s in items]), ext, sl[:, 0],
                                 sl[:, 1], u_index[j]))
    return links, C


def _law_warnings(spec: ScenarioSpec, c: Any, h: float) -> list[str]:
    """The law's warnings: the paper's pointwise-optimal law on a plant its control model is
    not, and a delay without prediction."""
    warnings = []
    if c.law == "pointwise-optimal":
        why = paper_law_mismatch(spec)
        if why:
            g = pointwise_optimal_gains(h, c.weights.position, c.weights.velocity,
                                        c.weights.effort)
            warnings.append(f"controller: the paper's pointwise-optimal law (Eq. 26, velocity "
                            f"gain C1 = {float(g.C1[0, 0]):.4g} 1/s, about 1/h = {1 / h:.4g}) "
                            f"assumes its control model is the plant, but {why}: the torque "
                            "the model misses is fed back at that gain (issue 21: the Fig. 9 "
                            "loop diverges on the exact plant at 0.08 s)")
    if c.delay_steps and not c.predict:
        warnings.append(f"controller: the torque is applied {c.delay_steps} sample(s) late "
                        "without prediction (predict: false)")
    return warnings


def _loop_plant(scenario: Scenario, system: Any, engine: Engine, C: list[np.ndarray],
                links: list[LinkSensing], plant_modes: list, warnings: list[str],
                ) -> tuple[dict, float]:
    """The plant the controller drives (``engine.loop_plant``: the built system's own
    ``plant``, or the exact engine's built run), its rigid comparison arm (``rigid_plant``),
    the point torquers' columns on those that take them (``Plant.point_torquers``), the
    sensors, as ``ChainClosedLoop`` fields; and the step dt.  A plant built apart from
    ``system`` brings its new warnings (appended) and is the loop's ``exact_system``."""
    spec = scenario.spec
    where = tuple((j, k, float(a)) for j, ls in enumerate(links) for k, a in zip(ls.kinds, ls.at))
    run = engine.loop_plant(scenario, system)
    plant, rigid = run.plant, run.rigid_plant
    fields: dict[str, Any] = dict(
        plant=plant, rigid_plant=rigid,
        sensors=Sensors(where, tuple(C), system.sensor_index, rate_eps=engine.rate_eps))
    if rigid.point_torquers:
        fields["rigid_act"] = _act_columns(system.rigid_model,
                                           [_link_modes(spec, j, 0)
                                            for j in range(len(spec.links))], spec.actuators)
    if plant.point_torquers:
        fields["act"] = _act_columns(system.model, plant_modes, spec.actuators)
    if run is not system:   # the controller as built; the plant it drives is its own
        warnings += [w for w in run.warnings if w not in warnings]
        fields["exact_system"] = run
    return fields, run.dt


@dataclass(slots=True)     # (made once per loop build: not frozen, its init is cheaper)
class LawContext:
    """What a law's construction (``flexsim.controllers.laws.Law.build``) takes of the loop
    being built: the spec, its controller ``c``, the system the loop controls with (the
    closed-form link where ``single``), its in-plane modes, the rigid comparison arm, the p
    actuated coordinates, I on the controlled ones, the plant's output matrices C and the
    sample time h; and the driver's designs on them (below)."""

    spec: ScenarioSpec
    c: Any
    system: Any
    single: bool
    plant_modes: list
    rigid_plant: Plant
    p: int
    I: np.ndarray
    C: list
    h: float

    @property
    def rigid_torque(self):
        """The rigid arm's inverse dynamics along a reference (``torque_rigid``)."""
        return partial(torque_rigid, self.rigid_plant)

    def joint_inertia(self) -> np.ndarray:
        return rigid_joint_inertia(self.spec, self.system, self.single)

    def flexible_lead(self, D: np.ndarray) -> np.ndarray:
        return _flexible_lead(self.spec, self.c, self.system, self.single, self.plant_modes, D)

    def linear_start(self) -> tuple:
        return linear_start(self.system, self.single, self.C)

    def encoder_rows(self) -> np.ndarray:
        return encoder_rows(self.system, self.single)


def paper_law_mismatch(spec: ScenarioSpec) -> str:
    """Why the paper's model is not the plant ('' where it is: the modal engine with the
    paper's second-order, quadratic-energy model and no hub or joint friction)."""
    if exact_engine(spec):
        return "the plant is the exact engine (geometrically exact links)"
    if not paper_model(spec):
        return ("the plant is the nonlinear modal chain (model.kinematics exact or full "
                "kinetic energy or orientation constraints)")
    if any(lk.hub_inertia or lk.joint_damping for lk in spec.links):
        return "the plant has hub inertia or joint friction the paper's model lacks"
    return ""


def with_user_law(cl: ChainClosedLoop, fn: Any) -> ChainClosedLoop:
    """The loop with a Python law in place of its own (``flexsim.api.run(..., law=fn)``)."""
    from dataclasses import replace

    from flexsim.controllers.designs import CallableLaw

    kinds = [k for ls in cl.links for k in ls.kinds]
    names = tuple(f"s{i}_{k}" for i, k in enumerate(kinds))
    return replace(cl, user_law=CallableLaw(fn, cl.n_inputs, names), law="python")


def rigid_joint_inertia(spec: ScenarioSpec, system: Any, single: bool) -> np.ndarray:
    """J (p,): the diagonal of the rigid arm's joint-space inertia B_r⁻¹ M_r D⁻¹ at the start
    (I_1 on the closed-form single link)."""
    if single:
        return np.array([float(system.integrals.I_origin)])
    from flexsim.controllers.designs import relative_map

    rm = system.rigid_model
    y0 = np.zeros((1, rm.n))
    ri = _rigid_index(rm)
    y0[0, ri] = ([spec.initial.psi] if spec.base_rotation else []) + list(spec.initial.theta)
    Mr, _, Br = dynamics(rm, y0, np.zeros_like(y0))
    D = relative_map(ri.size, bool(spec.base_rotation))
    Mq = np.linalg.solve(Br[0][ri], Mr[0][np.ix_(ri, ri)]) @ np.linalg.inv(D)
    return np.diag(Mq).copy()


def encoder_rows(system: Any, single: bool) -> np.ndarray:
    """E (p, n): the encoders q = E y (Eq. 27) of the plant's modal model."""
    if single:
        return np.concatenate([[1.0], system.integrals.dphi_root])[None, :]
    if system.nl is not None:
        from flexsim.model.chain_nl import encoder_matrix

        return encoder_matrix(system.nl)
    return outputs(system.model, np.eye(system.model.n))["q"].T


def linear_start(system: Any, single: bool, C: list) -> tuple:
    """M, K, B of the plant model linearised at rest at the start, its rigid and elastic
    coordinates and the map Cv (S, n_v) of the distributed sensors off the elastic ones."""
    if single:
        ig = system.integrals
        N = ig.m.shape[0]
        M = np.zeros((N + 1, N + 1))
        M[0, 0], M[0, 1:], M[1:, 0], M[1:, 1:] = ig.I_origin, ig.f, ig.f, ig.m
        K = np.zeros_like(M)
        K[1:, 1:] = ig.k
        Bm = np.concatenate([[1.0], ig.dphi_root])[:, None]
        return M, K, Bm, np.array([0]), np.arange(1, N + 1), C[0]
    model = system.model
    y0 = np.asarray(system.x0[:1, :model.n], float)
    if system.nl is not None:
        from flexsim.model.chain_nl import evaluate, stiffness_matrix

        ev = evaluate(system.nl, y0, np.zeros_like(y0))
        M, Bm, K = ev["M"][0], ev["B"][0], stiffness_matrix(system.nl)
    else:
        M, _, Bm = dynamics(model, y0, np.zeros_like(y0))
        M, Bm = M[0], Bm[0]
        K = np.zeros_like(M)
        for L in model.links:
            K[np.ix_(L.q_index, L.q_index)] = L.k[0]
    r = _rigid_index(model)
    v = np.setdiff1d(np.arange(model.n), r)
    rows = []
    for L, Cj in zip(model.links, C):
        block = np.zeros((Cj.shape[0], model.n))
        block[:, L.q_index[:L.N_y]] = Cj
        rows.append(block[:, v])
    Cv = np.concatenate(rows, axis=0) if rows else np.zeros((0, v.size))
    return M, K, Bm, r, v, Cv


def _flexible_lead(spec: ScenarioSpec, c: Any, system: Any, single: bool, plant_modes: list,
                   D: np.ndarray) -> np.ndarray:
    """Λ of ``feedforward: flexible`` (``flexsim.controllers.designs.quasi_static_lead``) on
    the scenario's modal model at the start: the chord rows (w(end) − w(root))/L per link."""
    from flexsim.controllers.designs import quasi_static_lead

    W = []
    for my, lk in zip(plant_modes, spec.links):
        rows = output_matrix(my, ("deflection", "deflection"), np.array([0.0, lk.length]),
                             my.x_range[0])
        W.append((rows[1:] - rows[:1]) / lk.length)
    M, K, Bm, r, v, Wv = linear_start(system, single, W)
    E = None if c.feedback_kind == "frame" else encoder_rows(system, single)
    if v.size == 0:
        raise ScenarioError("controller.feedforward", "'flexible' needs elastic modes "
                                                      "(links[j].modes > 0)")
    try:
        return quasi_static_lead(M, K, Bm, r, v, Wv, E, D)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ScenarioError("controller.feedforward", f"'flexible': {exc}") from None


def _damping_layer(spec: ScenarioSpec, c: Any, system: Any, plant: Any, single: bool,
                   links: list, C: list, h: float, p0: int):
    """The PPF layer of ``controller.damping`` (``flexsim.controllers.designs``)."""
    from flexsim.controllers.designs import ppf_layer, static_gains

    d = c.damping
    col = [i for ls in links for i in ls.index].index(d.sensor)
    M, K, Bm, r, v, Cv = linear_start(system, single, C)
    Gs = static_gains(M, K, Bm, r, v, Cv)[col]
    omega = d.omega if d.omega is not None else float(plant_frequencies(system, plant)[0])
    joint = p0 + spec.sensors[d.sensor].link
    J = float(rigid_joint_inertia(spec, system, single)[joint]) if d.compensate else None
    return ppf_layer(col, Gs, joint, omega, d.zeta, d.gain, d.static, h, J, d.washout)


@dataclass(frozen=True)
class PendingShape:
    """A reference whose shaper is designed on the closed loop's modes (``shaper.joint:
    loop``): ``flexsim.drivers.loop_map.build_loop`` replaces it once the loop is built."""

    base: Any
    shaper: Any
    key: str
    pending: bool = True

    def __call__(self, t):
        raise RuntimeError("a shaper on the loop's modes: build with "
                           "flexsim.drivers.loop_map.build_loop")

    @property
    def end_time(self) -> np.ndarray:
        return np.asarray(self.base.end_time)


def plant_frequencies(system: Any, plant: Plant, joint: str = "free") -> np.ndarray:
    """The plant's elastic frequencies [rad/s] linearised at the start configuration of
    ``system`` (the controller's built system), at rest, with the joints ``free`` (torque
    driven) or ``locked``, ascending (``Plant.frequencies``: the closed-form single link, the
    modal chain (M(y0), K), the nonlinear chain (its M at y0) or the exact engine)."""
    return plant.frequencies(np.asarray(system.x0[0], float), joint)


def shape_references(scenario: Scenario, refs: tuple, system: Any, plant: Any) -> tuple:
    """Each reference with a ``shaper`` convolved with its impulses
    (``flexsim.controllers.shapers``), designed on the plant's frequencies
    (``plant_frequencies``) of the listed modes, or on the given ``frequencies``."""
    from flexsim.controllers.shapers import ShapedReference, design

    spec = scenario.spec
    items = spec.reference if isinstance(spec.reference, list) else [spec.reference]
    out, cache = [], {}
    for i, (r, fn) in enumerate(zip(items, refs)):
        sh = getattr(r, "shaper", None)
        if sh is None:
            out.append(fn)
            continue
        key = "reference" + (f".{i}" if isinstance(spec.reference, list) else "") + ".shaper"
        if sh.frequencies is None and sh.joint == "loop":
            out.append(PendingShape(fn, sh, key))   # flexsim.drivers.loop_map.build_loop
            continue
        if sh.frequencies is not None:
            omegas = list(sh.frequencies)
        else:
            if sh.joint not in cache:
                cache[sh.joint] = plant_frequencies(system, plant, sh.joint)
            w = cache[sh.joint]
            bad = [k for k in sh.modes if k > w.size]
            if bad:
                raise ScenarioError(key + ".modes", f"mode {bad[0]} is above the plant's "
                                                    f"{w.size} elastic mode(s)")
            omegas = [float(w[k - 1]) for k in sh.modes]
            if not all(x > 0 for x in omegas):
                raise ScenarioError(key + ".modes", "the plant has a zero frequency there")
        try:
            A, t = design(sh.kind, omegas, sh.damping)
        except ValueError as exc:
            raise ScenarioError(key, str(exc)) from None
        out.append(ShapedReference(fn, A, t, tuple(omegas)))
    return tuple(out)


def _references(scenario: Scenario) -> tuple:
    spec = scenario.spec
    ini = spec.initial
    starts = ([ini.psi] if spec.base_rotation else []) + list(ini.theta)
    items = spec.reference if isinstance(spec.reference, list) else [spec.reference]
    return tuple(HoldReference(np.array([starts[i]])) if r is None
                 else build_reference(r, scenario.base_dir) for i, r in enumerate(items))


def _check_full_actuation(spec: ScenarioSpec, control: ChainModel, act: np.ndarray,
                          n_c: list[int]) -> float:
    """Eq. 30 needs B square and nonsingular: one input per control-model coordinate."""
    p, a = control.n_joints, act.shape[1]
    names = ["the joint torquer(s)"] + [f"actuators[{i}] (link {x.link} at {x.at:g} m)"
                                        for i, x in enumerate(spec.actuators)]
    if p + a != control.n:
        raise ScenarioError("actuators", f"model 'full' (Eq. 30) needs as many inputs as "
                                         f"control-model coordinates: {control.n} ({p} rigid "
                                         f"+ {sum(n_c)} modes, controller.modes per link), got "
                                         f"{p} joint torquer(s) + {a} actuator(s)")
    y0 = np.zeros((1, control.n))
    ri = _rigid_index(control)
    y0[0, ri] = ([spec.initial.psi] if spec.base_rotation else []) + list(spec.initial.theta)
    _, _, Bj = dynamics(control, y0, np.zeros_like(y0))
    Bf = np.concatenate([Bj[0], act], axis=1)
    sv = np.linalg.svd(Bf, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf
    if cond > B_COND_SINGULAR:
        raise ScenarioError("actuators", "the input matrix B of Eq. 30 is singular (condition "
                                         f"number {cond:.3g}) for " + ", ".join(names)
                                         + "; move the actuators apart or off the joints")
    return cond


# --- one sample of the controller -------------------------------------------------------------

@dataclass(frozen=True)
class ChainEstimate:
    y: np.ndarray    # (B, n_c) control-model coordinates [ψ?, θ, û] (rigid model: û appended)
    y_d: np.ndarray


def measure(cl: ChainClosedLoop, x: np.ndarray, rng: np.random.Generator,
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Encoders q, q̇ (B, p) (Eq. 27) and the distributed readings y, ẏ (B, S) in link order,
    with their noise and the encoder resolution (module docstring, step 1)."""
    q, q_d, y, y_d = cl.plant.readings(x, cl.sensors)
    if cl.noisy:
        q = q + cl.enc_noise * rng.standard_normal(q.shape)
        q_d = q_d + cl.enc_rate_noise * rng.standard_normal(q.shape)
        nz = np.concatenate([ls.noise for ls in cl.links])
        rnz = np.concatenate([ls.rate_noise for ls in cl.links])
        y = y + nz * rng.standard_normal(y.shape)
        y_d = y_d + rnz * rng.standard_normal(y.shape)
    res = cl.enc_resolution
    if np.any(res):
        step = np.where(res > 0, res, 1.0)
        q = np.where(res > 0, step * np.round(q / step), q)
    return q, q_d, y, y_d


def estimate(cl: ChainClosedLoop, q: np.ndarray, q_d: np.ndarray, y: np.ndarray,
             y_d: np.ndarray) -> ChainEstimate:
    """û_j (Eqs. 62-63) and the frame angles by Eq. 27 inverted (module docstring, step 2)."""
    B = q.shape[0]
    Y, Yd = np.zeros((B, cl.n_c)), np.zeros((B, cl.n_c))
    p0 = cl.p - len(cl.links)
    if p0:
        Y[:, 0], Yd[:, 0] = q[:, 0], q_d[:, 0]
    off = 0
    prev = None  # (slope_E·û, slope_E·û̇) of the previous link
    th, thd = np.zeros(B), np.zeros(B)
    side, side_d = [Y], [Yd]  # the rigid model has no û: they follow, for the log
    for j, ls in enumerate(cl.links):
        S = len(ls.kinds)
        if ls.extractor is not None:
            u, ud = ls.extractor(y[:, off:off + S]), ls.extractor(y_d[:, off:off + S])
        else:
            u = ud = np.zeros((B, 0))
        off += S
        th = th + q[:, p0 + j]
        thd = thd + q_d[:, p0 + j]
        if cl.feedback == "frame":
            th = th - u @ ls.slope_B
            thd = thd - ud @ ls.slope_B
            if prev is not None:
                th, thd = th + prev[0], thd + prev[1]
            prev = (u @ ls.slope_E, ud @ ls.slope_E)
        Y[:, cl.theta_index[j]], Yd[:, cl.theta_index[j]] = th, thd
        if ls.u_index.size:
            Y[:, ls.u_index], Yd[:, ls.u_index] = u, ud
        elif u.shape[1]:
            side.append(u)
            side_d.append(ud)
    if len(side) > 1:
        return ChainEstimate(np.concatenate(side, axis=1), np.concatenate(side_d, axis=1))
    return ChainEstimate(Y, Yd)


def lqg_torque(cl: ChainClosedLoop, xp: np.ndarray, t: float, q: np.ndarray,
               s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Law ``lqg`` at t (``flexsim.controllers.lqg``): torques and the next estimate."""
    B = q.shape[0]
    r, r_d, _ = _ref(cl, t, B)
    _, _, r_dd = _ref(cl, t + 0.5 * cl.h, B)
    return cl.lqg(xp, q, s, r, r_d, r_dd)


def _ref(cl: ChainClosedLoop, t: float, B: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference of the controlled coordinates (B, k); zero for the modal ones (``full``)."""
    out = np.zeros((3, B, cl.controlled.size))
    for i, f in enumerate(cl.references):
        out[0, :, i], out[1, :, i], out[2, :, i] = f(t)
    return out[0], out[1], out[2]


def control_torque(cl: ChainClosedLoop, est: ChainEstimate, t_k: float,
                   pending: list[np.ndarray], v_dd: np.ndarray,
                   meas: tuple | None = None, offset: tuple | None = None) -> np.ndarray:
    """The law's torques (B, p + a) from the estimate at t_k (``pending``: queued torques;
    ``meas``: the readings q, q̇, y, ẏ, for a Python law; ``offset``: θ_p, θ̇_p (B, p) added to
    the reference, the damping layer's frame compensation)."""
    y, y_d = est.y[:, :cl.n_c].copy(), est.y_d[:, :cl.n_c].copy()
    B = y.shape[0]
    ctl, free = cl.controlled, cl.free
    M, G = cl.control.terms(y, y_d, v_dd)
    t_eval = t_k
    if cl.predict:
        for T_j in pending:
            th, thd = predict(M, G, y[:, ctl], y_d[:, ctl], T_j, cl.h)
            y[:, ctl], y_d[:, ctl] = th, thd
            y[:, free] += cl.h * y_d[:, free]
            M, G = cl.control.terms(y, y_d, v_dd)
            t_eval = t_eval + cl.h
    th, thd = y[:, ctl], y_d[:, ctl]
    ref = partial(_ref_at, cl, B)
    if cl.user_law is None:       # the law's own torque (flexsim.controllers.laws.LAWS)
        return LAWS[cl.law].torque(cl, M, G, th, thd, t_eval, ref, offset)
    r, r_d, _, r_dd = held_references(cl, t_eval, ref, offset)
    q, q_d, s, s_d = meas
    return cl.user_law(t_eval, q, q_d, th, thd, s, s_d, r, r_d, r_dd)


def _ref_at(cl: ChainClosedLoop, B: int, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``_ref`` with the batch first (a law's ``ref(t)``)."""
    return _ref(cl, t, B)


# --- the run ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class ChainClosedLoopTrajectory:
    """Records (time first) of ``run_chain_closed_loop``."""

    traj: Trajectory
    rigid: Trajectory
    torque_computed: np.ndarray  # (R, B, p + a)
    est: ChainEstimate           # (R, B, n_c [+ û])
    q: np.ndarray                # (R, B, p)
    q_d: np.ndarray
    y: np.ndarray                # (R, B, S)
    y_d: np.ndarray
    #: (B,) the sample step at which each case ended, its state no longer finite (as it would
    #: end alone, while the others went on), -1 for a case that ran to ``traj.n_done``
    ended: np.ndarray | None = None


def run_chain_closed_loop(cl: ChainClosedLoop, x0: np.ndarray, n_steps: int,
                          record_every: int = 1) -> ChainClosedLoopTrajectory:
    """Integrate a batch of closed-loop cases (x0 : (B, n_state)) for ``n_steps`` RK4 steps.

    Python work per sample and per step is independent of the batch size B.  A case that
    diverges ends at the next sample (``ended``; its records after that are not its own): its
    state is zeroed and the other cases go on, so a batch gives each case what it gives
    alone; the run ends when every case has ended (``traj.n_done``), or for all at once when
    the estimate runs away (a singular matrix).  The overflow on
    the way there is expected and not warned about."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _run(cl, x0, n_steps, record_every)


def _end_diverged(x: np.ndarray, k: int, ended: np.ndarray) -> bool:
    """The cases (columns of the batch-last state x) not finite at sample step k end there
    (``ended``, -1 while a case runs); their state is zeroed so that the batch goes on
    without them.  True when every case has ended: the run stops."""
    bad = ~np.isfinite(x).all(axis=0)
    if bad.any():
        ended[bad & (ended < 0)] = k
        if (ended >= 0).all():
            return True
        x[:, bad] = 0.0
    return False


def _with_rigid(cl: ChainClosedLoop, T: np.ndarray, nx: int):
    """The right-hand side of the plant (rows :nx) and its rigid arm (the rest) under the held
    torque T: one RK4 step advances both (its combinations act row by row: the same numbers
    as stepping each alone)."""
    f = cl.plant.dynamics(held(T), cl.act)
    fr = cl.rigid_plant.dynamics(held(T), cl.rigid_act)

    def both(t: float, z: np.ndarray, t_mid: float) -> np.ndarray:
        return np.concatenate((f(t, z[:nx], t_mid), fr(t, z[nx:], t_mid)))

    return both


def warm_kernels(cl: ChainClosedLoop, part: str) -> None:
    """Evaluate once, at the start, what the sampled loop (``_run``) evaluates, so that a cold
    numba cache compiles those kernels with the loop's signatures: ``part`` "plant", the
    plant's terms (the rigid arm's start) and the accelerations of the plant and its rigid
    arm; "control", the control model's terms.  The warm-up of a cold paper-model run splits
    the two between its child and itself (``flexsim.system._compile_model_variant``,
    ``_prebuild_model_variant``)."""
    x0 = np.asarray(cl.plant_system.x0, float)
    B = x0.shape[0]
    if part == "plant":
        xr = rigid_start(cl.plant, cl.rigid_plant, x0)
        z = np.ascontiguousarray(np.concatenate([x0.T, xr]))
        _with_rigid(cl, np.zeros((B, cl.n_inputs)), x0.shape[1])(0.0, z, 0.5 * cl.dt)
    elif cl.control is not None:
        n_c = cl.n_c
        cl.control.terms(np.zeros((B, n_c)), np.zeros((B, n_c)),
                         np.zeros((B, cl.modal_index.size)))


def _run(cl: ChainClosedLoop, x0: np.ndarray, n_steps: int,
         record_every: int) -> ChainClosedLoopTrajectory:
    dt, sps = cl.dt, cl.steps_per_sample
    B = x0.shape[0]
    P = cl.n_inputs
    rng = np.random.default_rng(cl.seed)
    xr = rigid_start(cl.plant, cl.rigid_plant, np.asarray(x0, float))
    nx = x0.shape[1]
    z = np.ascontiguousarray(np.concatenate([np.asarray(x0, float).T, xr]))  # [x; x_r]
    n_rec = n_steps // record_every + 1
    X, XR = np.empty((n_rec, B, nx)), np.empty((n_rec, B, xr.shape[0]))
    rec: dict[str, list] = {k: [] for k in ("tau", "tau_c", "y", "yd", "q", "qd", "s", "sd")}
    pending = [np.zeros((B, P)) for _ in range(cl.delay)]
    vi = cl.modal_index
    v_dd, ud_prev = np.zeros((B, vi.size)), None
    state: dict = {"xi": cl.damping.init(B) if cl.damping is not None else None,
                   "lqg": cl.lqg.init(B, cl.lqg_x0) if cl.lqg is not None else None}
    ended = np.full(B, -1)               # the sample step at which each case ended (-1: runs)

    def sample(k: int, t: float, z: np.ndarray):
        """Measure, estimate, control; the right-hand side of the plant and its rigid arm
        under the (delayed) torque held until the next sample, or None: the run ends."""
        nonlocal v_dd, ud_prev
        x = z[:nx]
        if _end_diverged(x, k, ended):
            return None
        q, q_d, s, s_d = measure(cl, x, rng)
        est = estimate(cl, q, q_d, s, s_d)
        if cl.kind == "top-row":
            ud = est.y_d[:, vi]
            v_dd = np.zeros_like(ud) if ud_prev is None else (ud - ud_prev) / cl.h
            ud_prev = ud
        if cl.lqg is not None and cl.user_law is None:
            T_c, state["lqg"] = lqg_torque(cl, state["lqg"], t, q, s)
            pending.append(T_c)
            T = pending.pop(0)
            state.update(T=T, T_c=T_c, est=est, q=q, q_d=q_d, s=s, s_d=s_d)
            return _with_rigid(cl, T, nx)
        off = None
        if cl.damping is not None:
            T_held = state.get("T")
            off = cl.damping.offset(state["xi"], cl.p)
            add, state["xi"] = cl.damping(state["xi"], s,
                                          np.zeros((B, P)) if T_held is None else T_held)
        try:
            T_c = control_torque(cl, est, t, pending, v_dd, (q, q_d, s, s_d), off)
        except np.linalg.LinAlgError:  # the estimate ran away (a singular M'' or B')
            return None
        if cl.damping is not None:
            T_c = T_c.copy()
            T_c[:, :add.shape[1]] += add
        pending.append(T_c)
        T = pending.pop(0)
        state.update(T=T, T_c=T_c, est=est, q=q, q_d=q_d, s=s, s_d=s_d)
        return _with_rigid(cl, T, nx)

    def record(r: int, z: np.ndarray) -> None:
        X[r], XR[r] = z[:nx].T, z[nx:].T
        est = state["est"]
        for key, v in (("tau", state["T"]), ("tau_c", state["T_c"]), ("y", est.y),
                       ("yd", est.y_d), ("q", state["q"]), ("qd", state["q_d"]),
                       ("s", state["s"]), ("sd", state["s_d"])):
            rec[key].append(v)

    res = run_steps(None, z, dt, n_steps, record_every, record, sample=sample, sample_every=sps,
                    divergence="none")
    n_done, r = res.n_done, res.n_records
    tt = dt * record_every * np.arange(r)
    R = {key: np.stack(v) for key, v in rec.items()}
    traj = Trajectory(tt, X[:r], R["tau"], n_done)
    rig = Trajectory(tt, XR[:r], R["tau"], n_done)
    return ChainClosedLoopTrajectory(traj, rig, R["tau_c"], ChainEstimate(R["y"], R["yd"]),
                                     R["q"], R["qd"], R["s"], R["sd"], ended)


def to_chain_closed_loop_log(cl: ChainClosedLoop, res: ChainClosedLoopTrajectory) -> Log:
    """Case 0 of a closed-loop run as the log (module docstring)."""
    log = plant_log(cl.plant_system, res.traj, res.rigid)
    data, units, attrs = dict(log.data), dict(log.units), dict(log.attrs)
    t = res.traj.t
    refs = [np.zeros((t.size, cl.p)) for _ in range(3)]
    for i, fn in enumerate(cl.references):
        for o, v in zip(refs, fn(t[:, None])):
            o[:, i] = np.broadcast_to(v, (t.size, 1))[:, 0]
    ref, ref_d, ref_dd = refs
    mi = slice(cl.n_c, None) if cl.kind == "rigid" else cl.modal_index
    eri = cl.rigid_index
    data.update({
        "reference/theta": ref, "reference/theta_dot": ref_d, "reference/theta_ddot": ref_dd,
        "reference/torque_rigid": torque_rigid(cl.rigid_plant, ref, ref_d, ref_dd),
        "reference/tip_position": tip_rigid(cl.rigid_plant, ref),
        "tracking_error": ref - data["theta"], "tracking_error_rate": ref_d - data["theta_dot"],
        "estimate/theta": res.est.y[:, 0, eri], "estimate/theta_dot": res.est.y_d[:, 0, eri],
        "estimate/modal": res.est.y[:, 0, mi], "estimate/modal_dot": res.est.y_d[:, 0, mi],
        "measurement/q": res.q[:, 0], "measurement/q_dot": res.q_d[:, 0],
        "control/torque_computed": res.torque_computed[:, 0],
    })
    units.update({"reference/theta": "rad", "reference/theta_dot": "rad/s",
                  "reference/theta_ddot": "rad/s^2", "reference/torque_rigid": "N m",
                  "reference/tip_position": "m",
                  "tracking_error": "rad", "tracking_error_rate": "rad/s",
                  "estimate/theta": "rad", "estimate/theta_dot": "rad/s",
                  "estimate/modal": "sqrt(kg) m", "estimate/modal_dot": "sqrt(kg) m/s",
                  "measurement/q": "rad", "measurement/q_dot": "rad/s",
                  "control/torque_computed": "N m"})
    kinds = [k for ls in cl.links for k in ls.kinds]
    for i, k in enumerate(kinds):
        key = f"measurement/s{i}_{k}"
        data[key], data[key + "_rate"] = res.y[:, 0, i:i + 1], res.y_d[:, 0, i:i + 1]
        units[key], units[key + "_rate"] = UNITS[k], UNITS[k] + "/s"
    spec = cl.scenario.spec
    one = len(spec.links) == 1
    attrs.update({"closed_loop": True, "law": cl.law, "control_model": spec.controller.model,
                  "control_model_used": cl.kind, "feedback": cl.feedback,
                  "modes_estimated": int(sum(ls.n_c for ls in cl.links)),
                  "sample_time": cl.h, "delay_steps": cl.delay, "predict": cl.predict,
                  "sensors": ", ".join(f"{s.kind}@{'' if one else f'{s.link}:'}{s.at:g}"
                                       for s in spec.sensors if s.kind != "encoder"),
                  "actuators": ", ".join(f"{a.link}:{a.at:g}" for a in spec.actuators),
                  "maneuver_time": max(float(np.max(fn.end_time)) for fn in cl.references),
                  "warnings": "\n".join(cl.warnings), "complete": res.traj.n_done == cl.n_steps})
    shaped = [(i, fn) for i, fn in enumerate(cl.references) if hasattr(fn, "omegas")]
    for i, fn in shaped:
        tag = "" if len(cl.references) == 1 else f"{i}_"
        attrs[f"shaper_{tag}frequencies_rad_s"] = np.array(fn.omegas)
        attrs[f"shaper_{tag}impulse_times_s"] = np.array(fn.times)
        attrs[f"shaper_{tag}impulse_amplitudes"] = np.array(fn.amplitudes)
    if cl.po_gains is not None:  # the gains are C·I: their diagonal value
        g = cl.po_gains
        attrs.update({k: float(getattr(g, k)[0, 0]) for k in ("C1", "C2", "C3", "C4")})
    conds = [ls.extractor.cond for ls in cl.links if ls.extractor is not None]
    if conds:
        attrs["extraction_cond"] = max(conds)
    if cl.b_cond is not None:
        attrs["input_matrix_cond"] = cl.b_cond
    return Log(data, units, attrs)


def finish_log(cl: ChainClosedLoop, res: ChainClosedLoopTrajectory) -> Log:
    """The log of a run (case 0 of ``res``); ``DivergenceError`` with it if it stopped early."""
    with np.errstate(over="ignore", invalid="ignore"):
        log = to_chain_closed_loop_log(cl, res)
    if res.traj.n_done < cl.n_steps:
        raise DivergenceError(f"the state became non-finite by t = "
                              f"{res.traj.n_done * cl.dt:.4g} s", log)
    return log


def simulate_chain_closed_loop(cl: ChainClosedLoop) -> Log:
    """Run one closed-loop scenario; raises ``DivergenceError`` (with the partial log)."""
    return finish_log(cl, run_chain_closed_loop(cl, cl.plant_system.x0, cl.n_steps,
                                                cl.record_every))


