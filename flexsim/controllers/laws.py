r"""Trajectory-following control laws of Section III: computed torque (Eq. 24) and pointwise-optimal
control (Eqs. 25-26).

Both act on a control model of the form of Eq. 23,

    M'(q) q̈ + G'(q, q̇) = T,                                                          (Eq. 23)

evaluated at the sample instants t_k = k h (h = ``sample_time`` [s]) and held over the sample.
Arrays are batch-first: q, q̇ (B, n); M' (B, n, n); G' (B, n); gains (n, n).  For the single link
n = 1 (the frame angle θ).

Computed torque (Eq. 24), C1 [1/s] and C2 [1/s²] diagonal:

    T = M' {q̈_a + C1 (q̇_a − q̇) + C2 (q_a − q)} + G'.

Pointwise-optimal control (Eqs. 25-26) — derivation
----------------------------------------------------
Over one sample M' and G' are frozen, so with the acceleration command a = M'⁻¹ T and the
disturbance d' = M'⁻¹ G' (the Coriolis, centrifugal and elastic terms in acceleration units, so
that the model acceleration is F' = a − d'; the paper writes F' = M'⁻¹T + d', i.e. its d' is
minus ours) the response at the next sample is, exactly for this frozen model (Eq. 25):

    q(k+1) = q + h q̇ + ½ h² (a − d'),      q̇(k+1) = q̇ + h (a − d').

The one-step index, Q1 [1/rad²], Q2 [s²/rad²], R [s⁴/rad²] symmetric (Q1, Q2 ≥ 0, R ≥ 0),

    J = ½ e_qᵀ Q1 e_q + ½ e_vᵀ Q2 e_v + ½ aᵀ R a,
    e_q = q_a(k+1) − q(k+1) = Δq − ½ h² (a − d'),   Δq = q_a(k+1) − q − h q̇,
    e_v = q̇_a(k+1) − q̇(k+1) = Δv − h (a − d'),     Δv = q̇_a(k+1) − q̇,

is quadratic in a; ∂J/∂a = −½h² Q1 e_q − h Q2 e_v + R a = 0 gives

    (h⁴Q1/4 + h²Q2 + R) a = ½ h² Q1 Δq + h Q2 Δv + (h⁴Q1/4 + h²Q2) d'.

With W = h⁴Q1/4 + h²Q2 and T = M' a this is Eq. 26,

    T = M' {C1 [q̇_a(k+1) − q̇] + C2 [q_a(k+1) − q] + C3 q̇ + C4 d'},
    C1 = h (W+R)⁻¹ Q2,   C2 = ½ h² (W+R)⁻¹ Q1,   C3 = −h C2,   C4 = (W+R)⁻¹ W.

(∂²J/∂a² = W + R > 0 when Q1 or Q2 is positive definite, so this is the minimum.)  For R = 0,
C4 = I and M' C4 d' = G': the model's disturbance is cancelled exactly, as in Eq. 24.

Closed loop on an exact rigid model (scalar, R = 0, ρ = Q1 h²/Q2): the tracking error
E = (q_a − q, q̇_a − q̇) at the samples obeys E(k+1) = A E(k) for a reference whose acceleration
is constant over each sample, with

    A = 1/(1 + ρ/4) · [[1, h/2], [−ρ/(2h), −ρ/4]],   det A = 0,   tr A = (4 − ρ)/(4 + ρ),

so one eigenvalue is 0 and the other (4 − ρ)/(4 + ρ): after one sample the error decays by that
factor per sample, and for ρ = 4 (Q1 h² = 4 Q2) A² = 0 — deadbeat, zero error after two samples.
(Tested in tests/test_closed_loop.py.)

The law registry (issue 22)
---------------------------
Each law of ``controller.law`` is one ``Law`` record in ``LAWS``: its own keys' rules
(``check``, run by ``flexsim.scenario.checks``, messages pinned by the tests), the keys only it
takes (``owned``), the feedforwards it accepts, its construction from the built loop
(``build``: the ``ChainClosedLoop`` fields it fills, from the driver's ``LawContext``) and its
torque at a sample (``torque``; ``lqg`` is stepped by the driver with its estimator).  The
schema's ``law`` choices are ``LAWS``'s names.  A new law: its record here and, if it has keys
of its own, their fields in ``flexsim.scenario.schema``, plus docs and tests.  This module
imports nothing above ``flexsim.errors`` (the schema imports it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from flexsim.errors import ScenarioError


@dataclass(frozen=True)
class PointwiseOptimalGains:
    """C1 [1/s], C2 [1/s²], C3 = −h C2 [1/s], C4 [-] of Eq. 26, each (n, n); h [s]."""

    C1: np.ndarray
    C2: np.ndarray
    C3: np.ndarray
    C4: np.ndarray
    h: float


def pointwise_optimal_gains(h: float, Q1: np.ndarray | float, Q2: np.ndarray | float,
                            R: np.ndarray | float = 0.0) -> PointwiseOptimalGains:
    """Gains of Eq. 26 from the one-step index (module docstring); Q1, Q2, R scalars or (n, n)."""
    Q1, Q2, R = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (Q1, Q2, R))
    n = max(Q1.shape[0], Q2.shape[0], R.shape[0])
    Q1, Q2, R = (np.broadcast_to(v, (n, n)) if v.shape == (1, 1) and n > 1 else v
                 for v in (Q1, Q2, R))
    W = 0.25 * h**4 * Q1 + h**2 * Q2
    WR_inv = np.linalg.inv(W + R)
    C2 = 0.5 * h**2 * WR_inv @ Q1
    return PointwiseOptimalGains(C1=h * WR_inv @ Q2, C2=C2, C3=-h * C2, C4=WR_inv @ W, h=h)


def _mv(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """A v with A (n, n) or (B, n, n), v (B, n)."""
    if A.ndim == 2:
        return v @ A.T
    return np.einsum("bij,bj->bi", A, v)


def pointwise_optimal_torque(g: PointwiseOptimalGains, M: np.ndarray, G: np.ndarray,
                             q: np.ndarray, q_d: np.ndarray, q_a_next: np.ndarray,
                             q_a_d_next: np.ndarray) -> np.ndarray:
    """Eq. 26: T [N m] (B, n) from the estimated q, q̇ (B, n) at t_k and the reference at t_k + h.

    M' (B, n, n) [kg m²] and G' (B, n) [N m] are the control model's, frozen at t_k;
    d' = M'⁻¹ G'.
    """
    d = np.linalg.solve(M, G[..., None])[..., 0]
    acc = (_mv(g.C1, q_a_d_next - q_d) + _mv(g.C2, q_a_next - q) + _mv(g.C3, q_d)
           + _mv(g.C4, d))
    return _mv(M, acc)


def computed_torque(C1: np.ndarray, C2: np.ndarray, M: np.ndarray, G: np.ndarray,
                    q: np.ndarray, q_d: np.ndarray, q_a: np.ndarray, q_a_d: np.ndarray,
                    q_a_dd: np.ndarray) -> np.ndarray:
    """Eq. 24: T = M' {q̈_a + C1 (q̇_a − q̇) + C2 (q_a − q)} + G'  [N m], (B, n).

    C1 [1/s], C2 [1/s²] : (n, n) (diagonal in the paper); M' (B, n, n); the rest (B, n).
    """
    return _mv(M, q_a_dd + _mv(C1, q_a_d - q_d) + _mv(C2, q_a - q)) + G


def predict(M: np.ndarray, G: np.ndarray, q: np.ndarray, q_d: np.ndarray, T: np.ndarray,
            h: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 25: the model's state one sample ahead under a held torque T (B, n).

    q(k+1) = q + h q̇ + ½ h² F',  q̇(k+1) = q̇ + h F',  F' = M'⁻¹ (T − G').
    """
    F = np.linalg.solve(M, (T - G)[..., None])[..., 0]
    return q + h * q_d + 0.5 * h**2 * F, q_d + h * F


# --- the law registry (module docstring) ------------------------------------------------------

def _check_pointwise(spec: Any) -> None:
    c = spec.controller
    if c.weights is None:
        raise ScenarioError("controller.weights", "required for law 'pointwise-optimal'")
    if c.gains is not None:
        raise ScenarioError("controller.gains", "only for law 'computed-torque' (the "
                                                "pointwise-optimal gains follow from weights)")
    w = c.weights
    if w.position == 0 and w.velocity == 0:
        raise ScenarioError("controller.weights", "position or velocity must be > 0")


def _check_computed_torque(spec: Any) -> None:
    c = spec.controller
    if (c.gains is None) == (c.omega is None):
        raise ScenarioError("controller.gains", "law 'computed-torque' takes gains "
                                                "(C1, C2) or omega (with zeta), one of them")
    if c.weights is not None:
        raise ScenarioError("controller.weights", "only for law 'pointwise-optimal'")


def _check_lqg(spec: Any) -> None:
    c = spec.controller
    if c.lqg is None:
        raise ScenarioError("controller.lqg", "required for law 'lqg'")
    for key in ("weights", "gains", "omega"):
        if getattr(c, key) is not None:
            raise ScenarioError(f"controller.{key}", "not used by law 'lqg' (controller.lqg)")
    if c.delay_steps:
        raise ScenarioError("controller.delay_steps", "law 'lqg' is designed without delay: "
                                                      "0")
    if c.damping is not None:
        raise ScenarioError("controller.damping", "law 'lqg' damps the modes of its model "
                                                  "itself")


def _check_pd(spec: Any) -> None:
    """Law 'pd': kp (and kd) or omega, one gain or one per joint, on the rigid model."""
    c = spec.controller
    for key in ("weights", "gains"):
        if getattr(c, key) is not None:
            raise ScenarioError(f"controller.{key}", "not used by law 'pd' (kp, kd or "
                                                     "omega, zeta)")
    if (c.kp is None) == (c.omega is None):
        raise ScenarioError("controller.kp", "law 'pd' takes kp (and kd) or omega (with "
                                             "zeta), one of them")
    p = len(spec.links) + (1 if spec.base_rotation else 0)
    for key in ("kp", "kd"):
        v = getattr(c, key)
        if isinstance(v, list) and len(v) != p:
            raise ScenarioError(f"controller.{key}", f"one gain per joint ({p}), got "
                                                     f"{len(v)}")
        if isinstance(v, float) and v < 0:
            raise ScenarioError(f"controller.{key}", f"must be >= 0, got {v:g}")
    if c.model != "rigid":
        raise ScenarioError("controller.model", "law 'pd' uses no control model "
                                                "(its feedforward is the rigid arm's)")


def _build_pointwise(ctx: Any) -> dict:
    """Eq. 26's gains C1..C4 of the weights (times I on the controlled coordinates)."""
    w, I = ctx.c.weights, ctx.I
    return {"po_gains": pointwise_optimal_gains(ctx.h, w.position * I, w.velocity * I,
                                                w.effort * I)}


def _build_computed_torque(ctx: Any) -> dict:
    """Eq. 24's gains: (C1, C2) given, or 2ζω and ω² of the bandwidth omega (ζ default 1)."""
    c, I = ctx.c, ctx.I
    if c.gains is not None:
        return {"ct_gains": (c.gains.C1 * I, c.gains.C2 * I)}
    z = 1.0 if c.zeta is None else c.zeta
    return {"ct_gains": (2.0 * z * c.omega * I, c.omega**2 * I)}


def _build_pd(ctx: Any) -> dict:
    """``PDLaw``: kp, kd given or J ω², 2ζω J on the rigid arm's joint inertia J at the start;
    its feedforward (the rigid arm's inverse dynamics, and the flexible lead)."""
    from flexsim.controllers.designs import PDLaw, relative_map

    c, p = ctx.c, ctx.p
    J = ctx.joint_inertia()
    z = 1.0 if c.zeta is None else c.zeta
    if c.omega is not None:
        kp, kd = J * c.omega**2, 2.0 * z * c.omega * J
    else:
        kp = np.broadcast_to(np.asarray(c.kp, float), (p,)).copy()
        kd = np.broadcast_to(np.asarray(0.0 if c.kd is None else c.kd, float),
                             (p,)).copy()
    D = relative_map(p, bool(ctx.spec.base_rotation))
    lead = ctx.flexible_lead(D) if c.feedforward == "flexible" else None
    ff = None if c.feedforward == "none" else ctx.rigid_torque
    return {"pd": PDLaw(kp, kd, D, ff, lead)}


def _build_lqg(ctx: Any) -> dict:
    """``flexsim.controllers.lqg.design`` on the linearised start (encoders and distributed
    sensors as outputs) and its estimator's initial state [y, ẏ]."""
    from flexsim.controllers.lqg import design

    M_l, K_l, B_l, r_l, v_l, Cv = ctx.linear_start()
    E = ctx.encoder_rows()
    n_l = M_l.shape[0]
    Cz = np.zeros((E.shape[0] + Cv.shape[0], 2 * n_l))
    Cz[:E.shape[0], :n_l] = E
    Cz[E.shape[0]:, v_l] = Cv
    try:
        lqg = design(M_l, K_l, B_l, Cz, r_l, v_l, ctx.h, ctx.c.lqg, ctx.rigid_torque,
                     ctx.c.feedforward == "flexible")
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ScenarioError("controller.feedforward", f"'flexible': {exc}") from None
    return {"lqg": lqg, "lqg_x0": np.asarray(ctx.system.x0[0, :2 * n_l], float).copy()}


def held_references(cl: Any, t: float, ref: Callable, offset: tuple | None) -> tuple:
    """r, ṙ at t (plus the damping layer's frame compensation ``offset``), r̈ at t and r̈ at
    mid-sample t + h/2 (the laws that follow the reference through the sample)."""
    r, r_d, r_dd_k = ref(t)
    _, _, r_dd = ref(t + 0.5 * cl.h)
    if offset is not None and cl.damping.Phi_w is not None:
        r, r_d = r + offset[0], r_d + offset[1]
    return r, r_d, r_dd_k, r_dd


def _torque_pointwise(cl: Any, M: np.ndarray, G: np.ndarray, th: np.ndarray, thd: np.ndarray,
                      t: float, ref: Callable, offset: tuple | None) -> np.ndarray:
    """Eq. 26 against the reference at the next sample t + h."""
    r, r_d, _ = ref(t + cl.h)
    return pointwise_optimal_torque(cl.po_gains, M, G, th, thd, r, r_d)


def _torque_computed(cl: Any, M: np.ndarray, G: np.ndarray, th: np.ndarray, thd: np.ndarray,
                     t: float, ref: Callable, offset: tuple | None) -> np.ndarray:
    """Eq. 24 with r̈ at mid-sample."""
    r, r_d, _, r_dd = held_references(cl, t, ref, offset)
    C1, C2 = cl.ct_gains
    return computed_torque(C1, C2, M, G, th, thd, r, r_d, r_dd)


def _torque_pd(cl: Any, M: np.ndarray, G: np.ndarray, th: np.ndarray, thd: np.ndarray,
               t: float, ref: Callable, offset: tuple | None) -> np.ndarray:
    """``PDLaw`` (with the flexible lead: the reference moved by the lead times r̈ and the
    jerk over one sample)."""
    r, r_d, r_dd_k, r_dd = held_references(cl, t, ref, offset)
    if cl.pd.lead is not None:   # feedforward: flexible (the jerk over one sample)
        jerk = (r_dd - ref(t - 0.5 * cl.h)[2]) / cl.h
        r, r_d = r + r_dd_k @ cl.pd.lead.T, r_d + jerk @ cl.pd.lead.T
    return cl.pd(th, thd, r, r_d, r_dd)


@dataclass(frozen=True)
class Law:
    """One control law (module docstring, "The law registry").  ``check(spec)``: its own keys'
    rules on a validated spec; ``owned``: the controller keys only it takes;
    ``feedforwards``: the values of ``controller.feedforward`` it accepts; ``omega``: whether
    it reads ``controller.omega``; ``build(ctx)``: the ``ChainClosedLoop`` fields it fills
    from the driver's ``LawContext`` (``spec``, ``c``, ``system``, ``p``, ``I``, ``h``,
    ``rigid_torque``, ``joint_inertia()``, ``flexible_lead(D)``, ``linear_start()``,
    ``encoder_rows()``); ``torque(cl, M, G, θ, θ̇, t, ref, offset)``: its torques (B, p + a) at
    the sample t from the control model's M'', G'' (``ref(t)`` -> r, ṙ, r̈; None: stepped by
    the driver)."""

    name: str
    check: Callable[[Any], None]
    build: Callable[[Any], dict]
    torque: Callable[..., np.ndarray] | None
    owned: tuple[str, ...] = ()
    feedforwards: tuple[str, ...] = ("rigid",)
    omega: bool = True


#: every law of ``controller.law``, in the order the schema lists them
LAWS: dict[str, Law] = {law.name: law for law in (
    Law("pointwise-optimal", _check_pointwise, _build_pointwise, _torque_pointwise,
        omega=False),
    Law("computed-torque", _check_computed_torque, _build_computed_torque, _torque_computed),
    Law("pd", _check_pd, _build_pd, _torque_pd, owned=("kp", "kd"),
        feedforwards=("none", "rigid", "flexible")),
    Law("lqg", _check_lqg, _build_lqg, None, owned=("lqg",),
        feedforwards=("rigid", "flexible"), omega=False),
)}


def check_law_keys(spec: Any) -> None:
    """The keys of the chosen law (``Law.check``), then the other laws' keys (``owned``), the
    feedforward and omega it takes, and zeta only with omega (``flexsim.scenario.checks``)."""
    c = spec.controller
    law = LAWS[c.law]
    law.check(spec)
    for other in reversed(LAWS.values()):
        for key in other.owned:
            if c.law != other.name and getattr(c, key) is not None:
                raise ScenarioError(f"controller.{key}", f"only for law '{other.name}'")
    if c.feedforward not in law.feedforwards:
        takers = [f"'{x.name}'" for x in LAWS.values() if c.feedforward in x.feedforwards]
        laws = (f"laws {' and '.join(takers)}" if len(takers) > 1 else f"law {takers[0]}")
        raise ScenarioError("controller.feedforward", f"{c.feedforward!r} is for {laws}, "
                                                      f"not {c.law!r}")
    if not law.omega and c.omega is not None:
        raise ScenarioError("controller.omega", f"not used by law '{c.law}'")
    if c.zeta is not None and c.omega is None:
        raise ScenarioError("controller.zeta", "only with controller.omega")
