r"""Sampled closed-loop runs on the chain engine: chains of links, the control models of Eqs. 28-29
and the paper's third approach (Eq. 30, point torquers along the links).

Used by ``flexsim run`` for every closed-loop scenario that is more than the paper's single link
in a horizontal plane with the ``rigid``/``modal`` models (those keep ``flexsim.closed_loop``):
a chain (``flexsim.build_chain.needs_chain``), ``model: reduced | top-row | full``,
``actuators``, or a per-coordinate ``reference`` list (``uses_chain_driver``).

Coordinates (``flexsim.model.chain``): y = [ψ?, θ_1..θ_l, q_1, q_2, ...], θ_j absolute frame
angles; the plant obeys M(y) ÿ + G(y, ẏ) = B(y) T (Eqs. 18-22), partitioned as Eq. 20 into the
rigid coordinates r = [ψ?, θ] (p of them, one per joint torquer) and the elastic ones v.

Every ``sample_time`` h the controller

1. reads the encoders q (Eq. 27: relative joint angles, ψ first) with their rates and the
   distributed sensors of each link (``flexsim.sensing``; ``at`` from the link root);
2. extracts each link's modal coordinates û_j = B_M,j⁺ y_j (Eqs. 62-63) for its N_c,j modes
   (``controller.modes``, default: as many as the link has distributed sensors) and the frame
   angles by inverting Eq. 27 link by link with the estimated slopes,

       θ̂_j = θ̂_{j−1} + q_j − φ'_j(B_j)·û_j + φ'_{j−1}(E_{j−1})·û_{j−1}      (feedback: frame)
       θ̂_j = θ̂_{j−1} + q_j                                                 (feedback: joint);

3. evaluates the control model at the estimate ŷ = [ψ̂?, θ̂, û] (a chain of the same links with
   N_c,j in-plane modes each, no out-of-plane modes; ``rigid``: all modes removed, like
   ``ChainSystem.rigid_model``) as M' q̈ + G' = B' T on the controlled coordinates:

   ``rigid``    (Eq. 23) M' = M_rr, G' = G_r of the rigid arm, B' = B_r;
   ``reduced``  (Eq. 28) M' = M_rr − M_rv M_vv⁻¹ M_vr, G' = G_r − M_rv M_vv⁻¹ G_v,
                B' = B_r − M_rv M_vv⁻¹ B_v  (``modal`` on a chain is this model);
   ``top-row``  (Eq. 29) M' = M_rr, G' = G_r + M_rv v̈̂, B' = B_r, with v̈̂ the finite difference
                of the estimated modal rates over the previous sample (zero at the first);
   ``full``     (Eq. 30) all coordinates: M' = M, G' = G, B' = [B, B_act] square (n_c inputs:
                the p joint torquers and the point torquers of ``actuators``); the modal
                coordinates are driven to the reference 0;

   and hands the law (``flexsim.controllers.laws``, Eq. 24 or 26 with gains C·I) the model
   M'' = B'⁻¹ M', G'' = B'⁻¹ G' so that its output is the torque vector itself,
   T = B'⁻¹ M' {…} (Eq. 30's form; for the rigid chain B_r is the bidiagonal map of relative
   joint torques onto absolute frame angles, not the identity of Eq. 23's rigid robot);
4. with ``delay_steps``/``predict`` as ``flexsim.closed_loop`` (Eq. 25 over the pending torques;
   uncontrolled û advanced at constant rate); zero-order hold.

A point torquer at x on link j (frame coordinate, ``at`` from the root) applies a pure moment
about z; its generalised force is M (δθ_j + φ'_j(x)·δq_j) (the point-moment form of Eq. 21), a
constant column of B.  The rigid comparison arm (``rigid/*``) is driven by the same applied
torques (point torquers acting on θ_j).

Log: ``flexsim.simulate_chain.chain_log`` plus ``reference/theta``, ``reference/theta_dot``,
``reference/theta_ddot`` (N, p), ``reference/torque_rigid`` (N, p: B_r⁻¹(M_r θ̈_a + G_r) of the
rigid arm along the reference, Fig. 12's comparison), ``tracking_error`` (θ_a − θ, N, p),
``tracking_error_rate``, ``estimate/theta``, ``estimate/theta_dot`` (N, p), ``estimate/modal``,
``estimate/modal_dot`` (N, Σ N_c,j), ``measurement/q``, ``measurement/q_dot`` (N, p),
``measurement/s<i>_<kind>`` (+ ``_rate``; i the index in ``sensors``) and
``control/torque_computed`` (N, p + a); ``torque`` (N, p + a) is what is applied, joint torquers
first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsim.build_chain import ChainSystem, build_chain, gravity_of, needs_chain
from flexsim.controllers.laws import (
    PointwiseOptimalGains,
    computed_torque,
    pointwise_optimal_gains,
    pointwise_optimal_torque,
    predict,
)
from flexsim.controllers.references import build_reference
from flexsim.errors import ScenarioError
from flexsim.log import Log
from flexsim.model.beam import BeamModes, beam_modes
from flexsim.model.chain import ChainModel, chain_model, dynamics, link_integrals, outputs
from flexsim.rk4 import RK4, rk_step
from flexsim.scenario import Scenario, ScenarioSpec
from flexsim.sensing import UNITS, ModalExtractor, modal_extractor, output_matrix
from flexsim.simulate import Trajectory
from flexsim.simulate_chain import chain_log, chain_summary

B_COND_WARN = 1e3
B_COND_SINGULAR = 1e8


def uses_chain_driver(spec: ScenarioSpec) -> bool:
    """True for the closed-loop scenarios this module runs (module docstring)."""
    c = spec.controller
    return c is not None and (needs_chain(spec) or bool(spec.actuators)
                              or c.model in ("reduced", "top-row", "full")
                              or isinstance(spec.reference, list))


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


@dataclass(frozen=True)
class LinkSensing:
    """The distributed sensors of one link and the extraction of its N_c,j modes (Eq. 62)."""

    kinds: tuple[str, ...]
    at: np.ndarray            # (S_j,) from the link root [m]
    index: tuple[int, ...]    # positions in the scenario's ``sensors``
    C: np.ndarray             # (S_j, N_y) on the plant's in-plane modes (frame coordinates)
    noise: np.ndarray
    rate_noise: np.ndarray
    q_plant: np.ndarray       # in-plane coordinates of the link in the plant's y
    extractor: ModalExtractor | None
    slope_B: np.ndarray       # (N_c,j,) control-mode slopes at the joint end B_j
    slope_E: np.ndarray       # (N_c,j,) and at the free end E_j

    @property
    def n_c(self) -> int:
        return self.slope_B.size


@dataclass(frozen=True)
class ChainClosedLoop:
    """A built closed-loop chain run (module docstring)."""

    chain: ChainSystem
    law: str
    po_gains: PointwiseOptimalGains | None
    ct_gains: tuple[np.ndarray, np.ndarray] | None
    kind: str                 # rigid | reduced | top-row | full
    control: ChainModel       # the control model's chain
    plant_act: np.ndarray     # (n, a) point-torquer columns of B in the plant
    control_act: np.ndarray   # (n_c, a) in the control model
    rigid_act: np.ndarray     # (p, a) on the rigid comparison arm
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
    exact: object = None      # flexsim.exact_run.ExactSystem: the plant, when engine: exact

    @property
    def plant_system(self):
        """The system integrated: the modal ``chain``, or the exact plant."""
        return self.chain if self.exact is None else self.exact

    @property
    def scenario(self):
        return self.chain.scenario

    @property
    def p(self) -> int:
        return self.chain.model.n_joints

    @property
    def n_inputs(self) -> int:
        return self.p + self.plant_act.shape[1]

    @property
    def n_controlled(self) -> int:
        return self.control.n if self.kind == "full" else self.p

    @property
    def dt(self) -> float:
        return self.plant_system.dt

    @property
    def n_steps(self) -> int:
        return self.plant_system.n_steps

    @property
    def record_every(self) -> int:
        return self.plant_system.record_every


def _rigid_index(model: ChainModel) -> np.ndarray:
    return np.concatenate([[0] if model.base_rotation else [], model.theta_index]).astype(int)


def _modal_index(model: ChainModel) -> np.ndarray:
    if not model.links:
        return np.zeros(0, int)
    return np.concatenate([L.q_index for L in model.links]).astype(int)


def _link_modes(spec: ScenarioSpec, j: int, n: int) -> BeamModes:
    link = spec.links[j]
    shape = link.shape or ("pinned-free" if j == 0 else "free-free")
    return beam_modes(shape, n, link.length, link.mass_per_length, link.EI)


def _control_chain(spec: ScenarioSpec, n_c: list[int]) -> tuple[ChainModel, list[BeamModes]]:
    """The chain with n_c[j] in-plane modes per link (no out-of-plane ones), else as the plant."""
    pay = spec.payload
    ints, modes = [], []
    for j, link in enumerate(spec.links):
        my = _link_modes(spec, j, n_c[j])
        last = j == len(spec.links) - 1
        ints.append(link_integrals(my, None, None, link.damping,
                                   payload_mass=pay.mass if (pay and last) else 0.0,
                                   payload_inertia=pay.inertia if (pay and last) else 0.0,
                                   stiffening=spec.model.stiffening))
        modes.append(my)
    return chain_model([ints], spec.base_rotation, gravity_of(spec)), modes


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


def build_chain_closed_loop(scenario: Scenario) -> ChainClosedLoop:
    """Plant (``build_chain``), control model, sensors, estimators, references; checks B."""
    spec = scenario.spec
    c = spec.controller
    if c is None:
        raise ValueError("scenario has no controller")
    cs = build_chain(scenario)
    plant = cs.model
    warnings = list(cs.warnings)
    p = plant.n_joints
    p0 = 1 if spec.base_rotation else 0
    kind = "reduced" if c.model == "modal" else c.model
    if c.model == "modal" and needs_chain(spec):
        warnings.append("controller: model 'modal' on a chain is the reduced model of Eq. 28")
    # encoders
    enc_noise, enc_rate, enc_res = np.zeros(p), np.zeros(p), np.zeros(p)
    for s in spec.sensors:
        if s.kind == "encoder":
            enc_noise[p0 + s.link], enc_rate[p0 + s.link] = s.noise, s.rate_noise
            enc_res[p0 + s.link] = s.resolution or 0.0
    # distributed sensors per link; modes the controller extracts
    per_link = [[(i, s) for i, s in enumerate(spec.sensors)
                 if s.kind != "encoder" and s.link == j] for j in range(len(spec.links))]
    estimating = kind != "rigid" or c.feedback == "frame"
    n_c = [(c.modes if c.modes is not None else len(items)) if estimating else 0
           for items in per_link]
    if kind == "rigid":
        control = cs.rigid_model
        _, modes_c = _control_chain(spec, n_c)
    else:
        control, modes_c = _control_chain(spec, n_c)
    links = []
    for j, items in enumerate(per_link):
        my = cs.modes[j][0]
        kinds = tuple(s.kind for _, s in items)
        at = np.array([s.at for _, s in items], dtype=float)
        idx = tuple(i for i, _ in items)
        off = my.x_range[0]
        Lp = plant.links[j]
        ext = None
        mc = modes_c[j]
        if n_c[j]:
            ext, w = modal_extractor(mc, kinds, at, key="sensors", offset=mc.x_range[0],
                                     index=idx)
            warnings += w
        ends = np.array(mc.x_range)
        sl = mc.phi(ends, 1) if mc.n else np.zeros((0, 2))
        links.append(LinkSensing(
            kinds, at, idx, output_matrix(my, kinds, at, off) if kinds else np.zeros((0, my.n)),
            np.array([s.noise for _, s in items]), np.array([s.rate_noise for _, s in items]),
            Lp.q_index[:Lp.N_y], ext, sl[:, 0], sl[:, 1]))
    plant_modes = [m[0] for m in cs.modes]
    plant_act = _act_columns(plant, plant_modes, spec.actuators)
    control_act = _act_columns(control, modes_c, spec.actuators)
    rigid_act = _act_columns(cs.rigid_model, [_link_modes(spec, j, 0)
                                              for j in range(len(spec.links))], spec.actuators)
    b_cond = None
    if kind == "full":
        b_cond = _check_full_actuation(spec, control, control_act, cs, n_c)
        if b_cond > B_COND_WARN:
            warnings.append(f"actuators: the input matrix B of Eq. 30 is ill-conditioned "
                            f"(condition number {b_cond:.3g}); the torques amplify the "
                            "estimation errors")
    k = control.n if kind == "full" else p
    I = np.eye(k)
    h = c.sample_time
    po = ct = None
    if c.law == "pointwise-optimal":
        w_ = c.weights
        po = pointwise_optimal_gains(h, w_.position * I, w_.velocity * I, w_.effort * I)
    else:
        ct = (c.gains.C1 * I, c.gains.C2 * I)
    refs = _references(scenario, p)
    if c.delay_steps and not c.predict:
        warnings.append(f"controller: the torque is applied {c.delay_steps} sample(s) late "
                        "without prediction (predict: false)")
    ex = None
    if spec.model.engine == "exact":  # the controller as built; the plant it drives is exact
        from flexsim.exact_run import build_exact_plant

        ex = build_exact_plant(scenario)
        warnings += [w for w in ex.warnings if w not in warnings]
    dt = cs.dt if ex is None else ex.dt
    return ChainClosedLoop(cs, c.law, po, ct, kind, control, plant_act, control_act, rigid_act,
                           tuple(links), enc_noise, enc_rate, enc_res, c.feedback, refs, h,
                           int(round(h / dt)), c.delay_steps, c.predict, c.noise_seed, b_cond,
                           tuple(warnings), ex)


def _references(scenario: Scenario, p: int) -> tuple:
    spec = scenario.spec
    ini = spec.initial
    starts = ([ini.psi] if spec.base_rotation else []) + list(ini.theta)
    items = spec.reference if isinstance(spec.reference, list) else [spec.reference]
    return tuple(HoldReference(np.array([starts[i]])) if r is None
                 else build_reference(r, scenario.base_dir) for i, r in enumerate(items))


def _check_full_actuation(spec: ScenarioSpec, control: ChainModel, act: np.ndarray,
                          cs: ChainSystem, n_c: list[int]) -> float:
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
    y: np.ndarray    # (B, n_c) control-model coordinates [ψ?, θ, û]
    y_d: np.ndarray


def measure(cl: ChainClosedLoop, x: np.ndarray, rng: np.random.Generator,
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Encoders q, q̇ (B, p) (Eq. 27) and the distributed readings y, ẏ (B, S) in link order
    (from the exact plant's geometry when ``cl.exact``: ``flexsim.exact_run.measure``)."""
    if cl.exact is not None:
        from flexsim.exact_run import measure as measure_exact

        where = [(j, k, float(a)) for j, ls in enumerate(cl.links)
                 for k, a in zip(ls.kinds, ls.at)]
        q, q_d, y, y_d = measure_exact(cl.exact.plant, x, where)
        B = q.shape[0]
    else:
        n = cl.chain.model.n
        yv, ydv = x[:n].T, x[n:2 * n].T
        q, q_d = outputs(cl.chain.model, yv)["q"], outputs(cl.chain.model, ydv)["q"]
        B = q.shape[0]
        ys, yds = [], []
        for ls in cl.links:
            ys.append(yv[:, ls.q_plant] @ ls.C.T)
            yds.append(ydv[:, ls.q_plant] @ ls.C.T)
        y = np.concatenate(ys, axis=1) if ys else np.zeros((B, 0))
        y_d = np.concatenate(yds, axis=1) if yds else np.zeros((B, 0))
    noisy = (np.any(cl.enc_noise) or np.any(cl.enc_rate_noise)
             or any(np.any(ls.noise) or np.any(ls.rate_noise) for ls in cl.links))
    if noisy:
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
    cm = cl.control
    Y, Yd = np.zeros((B, cm.n)), np.zeros((B, cm.n))
    p0 = 1 if cm.base_rotation else 0
    if p0:
        Y[:, 0], Yd[:, 0] = q[:, 0], q_d[:, 0]
    off = 0
    prev = None  # (slope_E·û, slope_E·û̇) of the previous link
    th, thd = np.zeros(B), np.zeros(B)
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
        Y[:, cm.theta_index[j]], Yd[:, cm.theta_index[j]] = th, thd
        if cl.kind != "rigid" and u.shape[1]:
            qi = cm.links[j].q_index
            Y[:, qi], Yd[:, qi] = u, ud
    if cl.kind == "rigid":
        # the rigid model has no modal coordinates; keep û for the log in a side channel
        mods = [ls.extractor(y[:, o:o + len(ls.kinds)]) for ls, o in _offsets(cl)
                if ls.extractor is not None]
        modd = [ls.extractor(y_d[:, o:o + len(ls.kinds)]) for ls, o in _offsets(cl)
                if ls.extractor is not None]
        U = np.concatenate(mods, axis=1) if mods else np.zeros((B, 0))
        Ud = np.concatenate(modd, axis=1) if modd else np.zeros((B, 0))
        return ChainEstimate(np.concatenate([Y, U], axis=1), np.concatenate([Yd, Ud], axis=1))
    return ChainEstimate(Y, Yd)


def _offsets(cl: ChainClosedLoop):
    off = 0
    for ls in cl.links:
        yield ls, off
        off += len(ls.kinds)


def model_terms(cl: ChainClosedLoop, y: np.ndarray, y_d: np.ndarray, v_dd: np.ndarray,
                ) -> tuple[np.ndarray, np.ndarray]:
    """M'' = B'⁻¹ M', G'' = B'⁻¹ G' of the control model on the controlled coordinates."""
    cm = cl.control
    M, G, Bj = dynamics(cm, y, y_d)
    r, v = _rigid_index(cm), _modal_index(cm)
    if cl.kind == "full":
        Bp = np.concatenate([Bj, np.broadcast_to(cl.control_act, (y.shape[0],)
                                                 + cl.control_act.shape)], axis=2)
        Mp, Gp = M, G
    else:
        Mrr, Gr, Br = M[:, r][:, :, r], G[:, r], Bj[:, r]
        if cl.kind == "reduced" and v.size:
            Mrv, Mvv = M[:, r][:, :, v], M[:, v][:, :, v]
            rhs_ = np.concatenate([M[:, v][:, :, r], G[:, v, None], Bj[:, v]], axis=2)
            X = np.linalg.solve(Mvv, rhs_)
            p = r.size
            Mp = Mrr - Mrv @ X[:, :, :p]
            Gp = Gr - (Mrv @ X[:, :, p:p + 1])[..., 0]
            Bp = Br - Mrv @ X[:, :, p + 1:]
        elif cl.kind == "top-row" and v.size:
            Mp, Bp = Mrr, Br
            Gp = Gr + np.einsum("bij,bj->bi", M[:, r][:, :, v], v_dd)
        else:
            Mp, Gp, Bp = Mrr, Gr, Br
    return np.linalg.solve(Bp, Mp), np.linalg.solve(Bp, Gp[..., None])[..., 0]


def _ref(cl: ChainClosedLoop, t: float, B: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference of the controlled coordinates (B, k); zero for the modal ones (``full``)."""
    out = [np.zeros((B, cl.n_controlled)) for _ in range(3)]
    for i, f in enumerate(cl.references):
        for o, v in zip(out, f(t)):
            o[:, i] = np.broadcast_to(v, (B,))
    return tuple(out)


def control_torque(cl: ChainClosedLoop, est: ChainEstimate, t_k: float,
                   pending: list[np.ndarray], v_dd: np.ndarray) -> np.ndarray:
    """The law's torques (B, p + a) from the estimate at t_k (``pending``: queued torques)."""
    cm = cl.control
    y, y_d = est.y[:, :cm.n].copy(), est.y_d[:, :cm.n].copy()
    B = y.shape[0]
    ctl = np.arange(cm.n) if cl.kind == "full" else _rigid_index(cm)
    free = np.setdiff1d(np.arange(cm.n), ctl)
    M, G = model_terms(cl, y, y_d, v_dd)
    t_eval = t_k
    if cl.predict:
        for T_j in pending:
            th, thd = predict(M, G, y[:, ctl], y_d[:, ctl], T_j, cl.h)
            y[:, ctl], y_d[:, ctl] = th, thd
            y[:, free] += cl.h * y_d[:, free]
            M, G = model_terms(cl, y, y_d, v_dd)
            t_eval = t_eval + cl.h
    th, thd = y[:, ctl], y_d[:, ctl]
    if cl.po_gains is not None:
        r, r_d, _ = _ref(cl, t_eval + cl.h, B)
        return pointwise_optimal_torque(cl.po_gains, M, G, th, thd, r, r_d)
    r, r_d, _ = _ref(cl, t_eval, B)
    _, _, r_dd = _ref(cl, t_eval + 0.5 * cl.h, B)
    C1, C2 = cl.ct_gains
    return computed_torque(C1, C2, M, G, th, thd, r, r_d, r_dd)


# --- the run ----------------------------------------------------------------------------------

def _rhs(model: ChainModel, act: np.ndarray, held: list[np.ndarray]):
    """Batch-last right-hand side of M ÿ + G = [B, B_act] T with the held torque held[0]."""
    n = model.n

    def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
        y, yd = x[:n].T, x[n:2 * n].T
        T = held[0]
        M, G, Bm = dynamics(model, y, yd)
        if act.shape[1]:
            Bm = np.concatenate([Bm, np.broadcast_to(act, (y.shape[0],) + act.shape)], axis=2)
        F = np.einsum("bnp,bp->bn", Bm, T)
        ydd = np.linalg.solve(M, (F - G)[..., None])[..., 0]
        out = np.empty_like(x)
        out[:n] = x[n:2 * n]
        out[n:2 * n] = ydd.T
        out[2 * n] = np.einsum("bn,bn->b", F, yd)
        return out

    return f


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


def run_chain_closed_loop(cl: ChainClosedLoop, x0: np.ndarray, n_steps: int,
                          record_every: int = 1) -> ChainClosedLoopTrajectory:
    """Integrate closed-loop chains (x0 : (B, 2n+1)) for ``n_steps`` RK4 steps of dt."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _run(cl, x0, n_steps, record_every)


def _run(cl: ChainClosedLoop, x0: np.ndarray, n_steps: int,
         record_every: int) -> ChainClosedLoopTrajectory:
    rigid = cl.chain.rigid_model
    nr = rigid.n
    dt, sps = cl.dt, cl.steps_per_sample
    B = x0.shape[0]
    P = cl.n_inputs
    held = [np.zeros((B, P))]
    if cl.exact is None:
        f = _rhs(cl.chain.model, cl.plant_act, held)
    else:  # the exact plant, driven by the held joint torques
        f = cl.exact.plant.dynamics(lambda t, t_mid: held[0])
    fr = _rhs(rigid, cl.rigid_act, held)
    rng = np.random.default_rng(cl.seed)
    x = np.ascontiguousarray(x0.T, dtype=float)
    start = cl.plant_system.plant.outputs(np.asarray(x0, float))   # frame angles, rates
    xr = np.zeros((2 * nr + 1, B))
    xr[:nr], xr[nr:2 * nr] = start["theta"].T, start["theta_dot"].T
    n_rec = n_steps // record_every + 1
    X, XR = np.empty((n_rec, B, x.shape[0])), np.empty((n_rec, B, 2 * nr + 1))
    rec: dict[str, list] = {k: [] for k in ("tau", "tau_c", "y", "yd", "q", "qd", "s", "sd")}
    pending = [np.zeros((B, P)) for _ in range(cl.delay)]
    nv = _modal_index(cl.control).size
    v_dd, ud_prev = np.zeros((B, nv)), None
    n_done, r = n_steps, 0
    for k in range(n_steps + 1):
        t = k * dt
        if k % sps == 0:
            if not np.isfinite(x).all():
                n_done = k
                break
            q, q_d, s, s_d = measure(cl, x, rng)
            est = estimate(cl, q, q_d, s, s_d)
            if cl.kind == "top-row":
                ud = est.y_d[:, _modal_index(cl.control)]
                v_dd = np.zeros_like(ud) if ud_prev is None else (ud - ud_prev) / cl.h
                ud_prev = ud
            try:
                T_c = control_torque(cl, est, t, pending, v_dd)
            except np.linalg.LinAlgError:  # the estimate ran away (a singular M'' or B')
                n_done = k
                break
            pending.append(T_c)
            held[0] = pending.pop(0)
        if k % record_every == 0:
            X[r], XR[r] = x.T, xr.T
            for key, v in (("tau", held[0]), ("tau_c", T_c), ("y", est.y), ("yd", est.y_d),
                           ("q", q), ("qd", q_d), ("s", s), ("sd", s_d)):
                rec[key].append(v)
            r += 1
        if k < n_steps:
            x = rk_step(RK4, f, t, x, dt)
            xr = rk_step(RK4, fr, t, xr, dt)
    tt = dt * record_every * np.arange(r)
    R = {key: np.stack(v) for key, v in rec.items()}
    traj = Trajectory(tt, X[:r], R["tau"], n_done)
    rig = Trajectory(tt, XR[:r], R["tau"], n_done)
    return ChainClosedLoopTrajectory(traj, rig, R["tau_c"], ChainEstimate(R["y"], R["yd"]),
                                     R["q"], R["qd"], R["s"], R["sd"])


def to_chain_closed_loop_log(cl: ChainClosedLoop, res: ChainClosedLoopTrajectory) -> Log:
    """Case 0 of a closed-loop chain run as the log (module docstring)."""
    cs = cl.chain
    log = chain_log(cl.plant_system, res.traj, res.rigid)
    data, units, attrs = dict(log.data), dict(log.units), dict(log.attrs)
    t = res.traj.t
    p = cl.p
    refs = [np.zeros((t.size, p)) for _ in range(3)]
    for i, fn in enumerate(cl.references):
        for o, v in zip(refs, fn(t[:, None])):
            o[:, i] = np.broadcast_to(v, (t.size, 1))[:, 0]
    ref, ref_d, ref_dd = refs
    rm = cs.rigid_model
    ri = _rigid_index(rm)
    yr, yrd = np.zeros((t.size, rm.n)), np.zeros((t.size, rm.n))
    yr[:, ri], yrd[:, ri] = ref, ref_d
    Mr, Gr, Br = dynamics(rm, yr, yrd)
    tau_rigid = np.linalg.solve(Br, (np.einsum("bij,bj->bi", Mr, ref_dd) + Gr)[..., None])[..., 0]
    cm = cl.control
    n_c = cm.n
    if cl.kind == "rigid":
        U, Ud = res.est.y[:, 0, n_c:], res.est.y_d[:, 0, n_c:]
    else:
        mi = _modal_index(cm)
        U, Ud = res.est.y[:, 0, mi], res.est.y_d[:, 0, mi]
    eri = _rigid_index(cm)
    data.update({
        "reference/theta": ref, "reference/theta_dot": ref_d, "reference/theta_ddot": ref_dd,
        "reference/torque_rigid": tau_rigid,
        "tracking_error": ref - data["theta"], "tracking_error_rate": ref_d - data["theta_dot"],
        "estimate/theta": res.est.y[:, 0, eri], "estimate/theta_dot": res.est.y_d[:, 0, eri],
        "estimate/modal": U, "estimate/modal_dot": Ud,
        "measurement/q": res.q[:, 0], "measurement/q_dot": res.q_d[:, 0],
        "control/torque_computed": res.torque_computed[:, 0],
    })
    units.update({"reference/theta": "rad", "reference/theta_dot": "rad/s",
                  "reference/theta_ddot": "rad/s^2", "reference/torque_rigid": "N m",
                  "tracking_error": "rad", "tracking_error_rate": "rad/s",
                  "estimate/theta": "rad", "estimate/theta_dot": "rad/s",
                  "estimate/modal": "sqrt(kg) m", "estimate/modal_dot": "sqrt(kg) m/s",
                  "measurement/q": "rad", "measurement/q_dot": "rad/s",
                  "control/torque_computed": "N m"})
    col = 0
    for ls in cl.links:
        for i, k in zip(ls.index, ls.kinds):
            key = f"measurement/s{i}_{k}"
            data[key], data[key + "_rate"] = res.y[:, 0, col:col + 1], res.y_d[:, 0, col:col + 1]
            units[key], units[key + "_rate"] = UNITS[k], UNITS[k] + "/s"
            col += 1
    c = cs.scenario.spec.controller
    spec = cs.scenario.spec
    T_end = max(float(np.max(fn.end_time)) for fn in cl.references)
    attrs.update({"closed_loop": True, "law": cl.law, "control_model": c.model,
                  "control_model_used": cl.kind, "feedback": cl.feedback,
                  "modes_estimated": int(sum(ls.n_c for ls in cl.links)),
                  "sample_time": cl.h, "delay_steps": cl.delay, "predict": cl.predict,
                  "sensors": ", ".join(f"{s.kind}@{s.link}:{s.at:g}" for s in spec.sensors
                                       if s.kind != "encoder"),
                  "actuators": ", ".join(f"{a.link}:{a.at:g}" for a in spec.actuators),
                  "maneuver_time": T_end, "warnings": "\n".join(cl.warnings),
                  "complete": res.traj.n_done == cl.n_steps})
    if cl.b_cond is not None:
        attrs["input_matrix_cond"] = cl.b_cond
    return Log(data, units, attrs)


def simulate_chain_closed_loop(cl: ChainClosedLoop) -> Log:
    """Run one closed-loop chain scenario; raises ``DivergenceError`` (with the partial log)."""
    from flexsim.closed_loop import run_to_log

    return run_to_log(run_chain_closed_loop, to_chain_closed_loop_log, cl, cl.plant_system)


def chain_closed_loop_summary(log: Log) -> dict[str, float]:
    """``chain_summary`` plus max/RMS tracking error (all and per coordinate), peak torques and
    the residual vibration after the maneuver (max |tip deflection| for t ≥ T)."""
    out = chain_summary(log)
    e, e_d = log["tracking_error"], log["tracking_error_rate"]
    t = log["time"]
    names = str(log.attrs.get("coordinates", "")).split(",")
    out.update({
        "max_abs_tracking_error_rad": float(np.max(np.abs(e))),
        "rms_tracking_error_rad": float(np.sqrt(np.mean(e**2))),
        "max_abs_rate_error_rad_s": float(np.max(np.abs(e_d))),
        "max_abs_rigid_torque_Nm": float(np.max(np.abs(log["reference/torque_rigid"]))),
    })
    for i, name in enumerate(names):
        if i < e.shape[1]:
            out[f"max_abs_tracking_error_{name}_rad"] = float(np.max(np.abs(e[:, i])))
            out[f"rms_tracking_error_{name}_rad"] = float(np.sqrt(np.mean(e[:, i] ** 2)))
    tau = log["torque"]
    for i in range(tau.shape[1]):
        out[f"max_abs_torque_input{i}_Nm"] = float(np.max(np.abs(tau[:, i])))
    T = log.attrs.get("maneuver_time")
    if T is not None and t[-1] >= T:
        after = t >= T - 1e-12
        out["residual_max_abs_tip_deflection_m"] = float(
            np.max(np.abs(log["tip_deflection"][after])))
        out["residual_max_abs_tracking_error_rad"] = float(np.max(np.abs(e[after])))
    return out
