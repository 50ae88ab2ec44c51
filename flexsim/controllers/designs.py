r"""Laws beyond the paper's (issue 21): each one small object from (reference, measurements or
estimate) to the joint torques, called by the closed-loop driver once per sample
(``flexsim.drivers.closed_loop_chain``).  Arrays are batch-first: (B, p) for p joints.

``PDLaw``  joint PD with optional rigid feedforward,

    T = K_p D (θ_a − θ̂) + K_d D (θ̇_a − θ̂̇) + T_ff,       T_ff = B_r⁻¹ (M_r θ̈_a + G_r)

with θ̂ the absolute angles from the encoders (``feedback: encoder``: θ̂_j = Σ_{i≤j} q_i) or the
frame estimate (``feedback: frame``, Eq. 27 inverted), D the map of absolute angles onto the
relative joint angles (the angle each joint torque works on), and T_ff the rigid arm's inverse
dynamics along the reference (``feedforward: rigid``; I_1 θ̈_a on one link, hub included).
Gains K_p [N m/rad], K_d [N m s/rad] per joint, or from a bandwidth: K_p = J ω², K_d = 2ζω J
with J the diagonal of the rigid arm's joint-space inertia at the start.  On a collocated
encoder the continuous loop is passive (stable for any positive gains); sampled, it needs a
hub (or joint) inertia at the motor — without one the pinned beam's root admittance does not
roll off and the loop is unstable at any gain (|z| ≈ 3 on the seed link, issue 21).

``quasi_static_lead``  (``feedforward: flexible``) the rigid feedforward plus a lead of the
tracked angles that puts each link's chord, not its frame, on the reference.  On the linear
model at the start (M ÿ + K y = B T, rigid coordinates r = the absolute frame angles, elastic
v), a rigid acceleration a = θ̈_a driven by the torque T = B_r⁻¹ M_rr a bends the links
quasi-statically (v̈ ≈ 0, the move slower than the first mode) into

    v = S a,     S = K_vv⁻¹ (B_v B_r⁻¹ M_rr − M_vr),

and link j's chord angle is χ_j = θ_j + (w_j(end) − w_j(root))/L_j = θ_j + (W v)_j.  Asking
χ = θ_a gives θ = θ_a − W S θ̈_a: the frame leads by W S θ̈_a.  The law tracks
θ_a + Λ θ̈_a (rate θ̇_a + Λ θ⃛_a) with Λ = −W S on the frame estimate and
Λ = D⁻¹ (E_v − E_r W) S on the encoders (q = E_r θ + E_v v, θ̂ = D⁻¹ q).  The tip then lags
the reference only by the dynamic part of the bending (which a shaper keeps small) and the
PD's own error.

``PPFLayer``  positive position feedback (Goh & Caughey 1985; Fanson & Caughey 1990) of one
distributed sensor y, added to any law's torque:

    ξ̈ + 2 ζ_f ω_f ξ̇ + ω_f² ξ = ω_f² (y − G_s T),      T_ppf = (g / G_s) ξ,

G_s the sensor's quasi-static reading per unit torque of the linear model at the start (the
static part of the reading that the torque itself causes, ``static_gains``), so the filter
sees the vibration alone; 0 < g < 1 keeps the static stiffness of the loop positive (the PPF
stability condition for a collocated pair).  The filter rolls off as ω_f²/ω² above ω_f, so the
high modes the sampled loop cannot see get no gain (no spillover).  It is discretised exactly
for a zero-order-held input (ξ updated with the sample's reading, then applied).

``CallableLaw``  a Python law: ``law(t, measurements, reference) -> torques (p,)`` with
``measurements`` a mapping (``q``, ``q_dot``, ``theta_hat``, ``theta_hat_dot``, and per
distributed sensor ``s<i>_<kind>`` and ``s<i>_<kind>_rate``) and ``reference`` one (``theta``,
``theta_dot``, ``theta_ddot``), each an array (p,) (or one value per sensor); called once per
case and sample.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from flexsim.errors import ScenarioError


def relative_map(p: int, base_rotation: bool) -> np.ndarray:
    """D (p, p): relative joint angles D θ from the absolute ones [ψ?, θ_1..θ_l]."""
    D = np.eye(p)
    p0 = 1 if base_rotation else 0
    for j in range(p0 + 1, p):
        D[j, j - 1] = -1.0
    return D


@dataclass(frozen=True)
class PDLaw:
    """Joint PD with optional rigid feedforward (module docstring)."""

    kp: np.ndarray          # (p,) [N m/rad]
    kd: np.ndarray          # (p,) [N m s/rad]
    D: np.ndarray           # (p, p)
    feedforward: Callable | None   # (ref, ref_d, ref_dd) (B, p) -> T_ff (B, p)
    lead: np.ndarray | None = None  # (p, p) Λ of ``feedforward: flexible`` (quasi_static_lead)

    def __call__(self, th: np.ndarray, thd: np.ndarray, r: np.ndarray, r_d: np.ndarray,
                 r_dd: np.ndarray) -> np.ndarray:
        e, ed = (r - th) @ self.D.T, (r_d - thd) @ self.D.T
        T = self.kp * e + self.kd * ed
        if self.feedforward is not None:
            T = T + self.feedforward(r, r_d, r_dd)
        return T


@dataclass(frozen=True)
class PPFLayer:
    """PPF of one sensor onto the torques (module docstring)."""

    sensor: int             # column of the distributed readings
    Gs: np.ndarray          # (p,) the sensor's static reading per unit torque of each joint
    out: np.ndarray         # (p,) torque per unit ξ: g / G_s on the sensor's joint
    Phi: np.ndarray         # (2, 2) the filter over one sample
    Gam: np.ndarray         # (2,)
    omega: float
    zeta: float
    gain: float
    static: bool
    joint: int = 0
    Phi_w: np.ndarray | None = None   # (2, 2) the frame compensation over one sample ...
    Gam_w: np.ndarray | None = None   # (2,) ... per unit torque (1/J of the joint)

    n_state = 4

    def init(self, B: int) -> np.ndarray:
        """[ξ, ξ̇, θ_p, θ̇_p] per case."""
        return np.zeros((B, 4))

    def __call__(self, xi: np.ndarray, y: np.ndarray, T_applied: np.ndarray,
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(torques (B, p), next state) from the readings y (B, S) and the torque held over the
        sample that ended (B, p + a); the state's θ_p, θ̇_p (``offset``) before this sample's
        PPF torque."""
        e = y[:, self.sensor]
        if self.static:
            e = e - T_applied[:, :self.Gs.size] @ self.Gs
        f = xi[:, :2] @ self.Phi.T + e[:, None] * self.Gam
        T = f[:, :1] * self.out
        nxt = np.empty_like(xi)
        nxt[:, :2] = f
        if self.Phi_w is not None:
            nxt[:, 2:] = xi[:, 2:] @ self.Phi_w.T + T[:, self.joint:self.joint + 1] * self.Gam_w
        else:
            nxt[:, 2:] = 0.0
        return T, nxt

    def offset(self, xi: np.ndarray, p: int) -> tuple[np.ndarray, np.ndarray]:
        """The reference offset (B, p) of the frame compensation: θ_p, θ̇_p on the joint."""
        off, off_d = np.zeros((xi.shape[0], p)), np.zeros((xi.shape[0], p))
        off[:, self.joint], off_d[:, self.joint] = xi[:, 2], xi[:, 3]
        return off, off_d


def _zoh(A: np.ndarray, Bv: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    import scipy.linalg as sla

    n = A.shape[0]
    E = sla.expm(np.block([[A, Bv[:, None]], [np.zeros((1, n + 1))]]) * h)
    return E[:n, :n], E[:n, n]


def ppf_layer(sensor: int, Gs: np.ndarray, joint: int, omega: float, zeta: float, gain: float,
              static: bool, h: float, J: float | None = None,
              washout: float | None = None) -> PPFLayer:
    """The PPF layer on joint ``joint`` with its filter discretised at the sample time h; with
    ``J`` the frame compensation (module docstring): θ̈_p = T_ppf/J − 2 ω_w θ̇_p − ω_w² θ_p,
    ω_w = ``washout`` [rad/s]."""

    if not abs(Gs[joint]) > 0:
        raise ScenarioError("controller.damping.sensor", "the sensor does not respond to "
                                                         "the joint's torque (static gain 0)")
    Phi, Gam = _zoh(np.array([[0.0, 1.0], [-omega**2, -2.0 * zeta * omega]]),
                    np.array([0.0, omega**2]), h)
    out = np.zeros(Gs.size)
    out[joint] = gain / Gs[joint]
    Pw = Gw = None
    if J is not None:
        ww = 0.1 * omega if washout is None else washout
        Pw, Gw = _zoh(np.array([[0.0, 1.0], [-ww**2, -2.0 * ww]]), np.array([0.0, 1.0 / J]), h)
    return PPFLayer(sensor, np.asarray(Gs, float), out, Phi, Gam, float(omega), float(zeta),
                    float(gain), bool(static), int(joint), Pw, Gw)


def quasi_static_shape(M: np.ndarray, K: np.ndarray, Bm: np.ndarray, rigid: np.ndarray,
                       elastic: np.ndarray) -> np.ndarray:
    """S (n_v, p): the elastic coordinates v = S a of the inertia-relieved quasi-static shape
    under a rigid acceleration a driven by the joint torques (module docstring,
    ``quasi_static_lead``).  Raises ValueError where B_r is not square."""
    r, v = rigid, elastic
    Br = Bm[r]
    if Br.shape[0] != Br.shape[1]:
        raise ValueError("the rigid coordinates are not one per joint torque")
    Mrr, Mvr = M[np.ix_(r, r)], M[np.ix_(v, r)]
    return np.linalg.solve(K[np.ix_(v, v)], Bm[v] @ np.linalg.solve(Br, Mrr) - Mvr)


def quasi_static_lead(M: np.ndarray, K: np.ndarray, Bm: np.ndarray, rigid: np.ndarray,
                      elastic: np.ndarray, W: np.ndarray, E: np.ndarray | None,
                      D: np.ndarray) -> np.ndarray:
    """Λ (p, p) of ``feedforward: flexible`` (module docstring): W (l, n_v) the links' chord
    rows off the elastic coordinates, E (p, n) the encoder rows (None: frame feedback), D the
    relative-angle map.  Raises ValueError where B_r is not square."""
    r, v = rigid, elastic
    S = quasi_static_shape(M, K, Bm, r, v)
    WS = W @ S
    if E is None:
        return -WS
    return np.linalg.solve(D, (E[:, v] - E[:, r] @ W) @ S)


def static_gains(M: np.ndarray, K: np.ndarray, Bm: np.ndarray, rigid: np.ndarray,
                 elastic: np.ndarray, Cv: np.ndarray) -> np.ndarray:
    """G_s (S, p): the quasi-static readings per unit joint torque of the linear model
    M ÿ + K y = B T at the start.  With the elastic accelerations neglected the rigid ones are
    a = M_rr⁻¹ B_r T and the elastic coordinates v = K_vv⁻¹ (B_v − M_vr M_rr⁻¹ B_r) T (the
    inertia-relieved static shape); ``Cv`` (S, n_v) reads the sensors off v."""
    r, v = rigid, elastic
    Mrr, Mvr = M[np.ix_(r, r)], M[np.ix_(v, r)]
    load = Bm[v] - Mvr @ np.linalg.solve(Mrr, Bm[r])
    return Cv @ np.linalg.solve(K[np.ix_(v, v)], load)


@dataclass(frozen=True)
class CallableLaw:
    """A user's Python law (module docstring)."""

    fn: Callable
    p: int
    sensor_names: tuple[str, ...]

    def __call__(self, t: float, q: np.ndarray, q_d: np.ndarray, th: np.ndarray,
                 thd: np.ndarray, s: np.ndarray, s_d: np.ndarray, r: np.ndarray,
                 r_d: np.ndarray, r_dd: np.ndarray) -> np.ndarray:
        B = q.shape[0]
        out = np.empty((B, self.p))
        for b in range(B):
            meas: dict[str, np.ndarray | float] = {
                "q": q[b].copy(), "q_dot": q_d[b].copy(), "theta_hat": th[b].copy(),
                "theta_hat_dot": thd[b].copy()}
            for i, name in enumerate(self.sensor_names):
                meas[name], meas[name + "_rate"] = float(s[b, i]), float(s_d[b, i])
            ref = {"theta": r[b].copy(), "theta_dot": r_d[b].copy(),
                   "theta_ddot": r_dd[b].copy()}
            val = self.fn(float(t), MappingView(meas), MappingView(ref))
            arr = np.asarray(val, dtype=float).reshape(-1) if np.ndim(val) <= 1 else None
            if arr is None or arr.size != self.p or not np.all(np.isfinite(arr)):
                raise ScenarioError("law", f"the callable must return {self.p} finite "
                                           f"torque(s) [N m], got {_shown(val)}")
            out[b] = arr
        return out


class MappingView(Mapping):
    """A read-only mapping handed to a callable law."""

    def __init__(self, d: dict) -> None:
        self._d = d

    def __getitem__(self, k):
        return self._d[k]

    def __iter__(self):
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __repr__(self) -> str:
        return f"MappingView({self._d!r})"


def _shown(v) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."
