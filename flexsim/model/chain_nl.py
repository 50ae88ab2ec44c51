"""The modal chain beyond the paper's simplifications (issue 15): exact kinematics, the full
kinetic energy and the orientation constraints of Eq. 13 at every revolute joint.

Same links, admissible functions, coordinates y = [ψ?, θ_1..θ_l, q_1, .., q_l] and stiffness
½ qᵀ k q (Eq. 41) as ``flexsim.model.chain``; what changes is how a material point moves.

**Field** (``kinematics``).  The modes describe the rotation of the cross-sections relative to
the link frame, α(x) = φ'_y(x)·q_y in the plane and β(x) = φ'_z(x)·q_z out of it, and the
inextensible centre line is placed by integrating its tangent from the joint end B:

    ρ(x) = ∫_{x_B}^{x} d(α, β) dξ,  d = (cos α cos β, sin α cos β, sin β)        ("exact")
    d = (1 − ½α² − ½β², α, β)                                              ("second-order")

The second-order tangent is the paper's field (Eqs. 35-37: x e1 + φ q e2 − ½ G q q e1); the
exact one adds the third-order term −⅙∫α³ and everything above it.  The cross-section at x is
rotated by Q(x) = R_z(α) R_y(−β) from the link frame (Q e_x = d).

**Frames and joints** (``orientation_constraints``).  Link j's frame R_j has its origin at the
joint point P_j (the previous link's end, Eq. 50).  With the constraints (Eq. 13, Section II:
"the coordinates to be eliminated should be the corresponding rotation angles of the j + 1th
body frame") the root section of link j is the previous end section turned about that
section's joint axis z by the joint angle, Q_B,j = R_E,j−1 R_z(γ_j), so

    R_j = R_E,j−1 R_z(γ_j) R_y(β_B) R_z(−α_B),   R_E,j = R_j R_z(α_E) R_y(−β_E),
    γ_j = θ_j + α_B,j − θ_j−1 − α_E,j−1                                          (Eq. 27)

(R_E,0 the base: R_y(ψ) with a base rotation, else I).  The joint then passes every rotation
of the previous end section — out-of-plane slope and the twist it becomes on an angled next
link — but the one about its own axis.  In the plane R_j = R_z(θ_j): θ_j keeps its meaning of
absolute frame angle, and the encoder reading γ_j is exactly the joint rotation.  Without the
constraints (the paper's simplification, below Eq. 49) R_j = R_y(ψ) R_z(θ_j).

**Kinetic energy** (always the full one here): K = ½ Σ_j ∫ |ṙ|² dm + the payload's rotary
term, exact for the field.  The equations are Kane's form of Lagrange's equations,

    Σ_nodes w_i J_iᵀ (J_i ÿ + a⁰_i + g e_y) + Σ_payload J_ωᵀ (I_b α⁰ + ω × I_b ω)
        + k q + c q̇ = B(y) T,                                                    (Eqs. 18-22)

with J_i = ∂r_i/∂y, a⁰_i = J̇_i ẏ the velocity-product acceleration of node i, by quadrature
over fixed Gauss-Legendre nodes per link (``quadrature``: panels × 6 points; positions at the
nodes from the panel's Lagrange integration matrix, so ρ, its partials Ξ = ∂ρ/∂q and a⁰ cost
O(nodes × points × modes)).  Per link the node sums reduce to a (6+N)² generalised mass of the
frame translation, rotation and modal rates (the floating-frame form with the deformation
field evaluated exactly), assembled as Zᵀ 𝕄 Z.  The payload is a point mass at the last end E
plus a rotary inertia J about that section's z axis (as in ``flexsim.model.exact``).

**Joint torques** act between the bodies about the joint axis: B(y) column j is
axis_jᵀ (J_ω,root_j − J_ω,prev_j) — with the constraints exactly ∂γ_j/∂y (constant); the base
torque T_ψ about the vertical y (with the constraints on the turntable: ∂ψ/∂y).

Everything per case is one compiled function (``_case``, numba ``cache=True``, scratch
arrays from ``_workspace``: no allocation per call); the same Python function is the fallback
when numba is missing.  ``flexsim.model.chain_lanes`` runs the same arithmetic for a block of
cases side by side (a batch's cases each with the bits of its run alone).
``tests/nl_reference.py`` keeps the straightforward form as the oracle.
``integrate`` runs a whole RK4 integration of ``NLChainPlant`` with the open-loop profiles in
one compiled call (``NLChainPlant.integrate``, ``simulate_chain.run_plant_batch``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numba import njit

from flexsim.model.beam import BeamModes, pair_index, unit_panel_data
from flexsim.model.by_address import address_by, call_at
from flexsim.model.chain_numba import _joint_torques
from flexsim.model.cholesky import solve_spd
from flexsim.model.kernel_policy import BORROWED, c_array, not_cached, thread_scratch
from flexsim.model.kernel_policy import use_parallel as _use_parallel
from flexsim.model.linalg import eigvalsh_pair
from flexsim.model.rk4_numba import record_and_check, rk4_stage
from flexsim.model.single_link_nl import _C, _QUARTER_PI, _S

#: the sin/cos polynomials of the section angles (``single_link_nl._sincos``), compiled in
_S1, _S2, _S3, _S4, _S5, _S6 = _S
_C1, _C2, _C3, _C4, _C5, _C6 = _C

#: Gauss points per quadrature panel (``_case`` writes the six of a panel out).
POINTS_PER_PANEL = 6


def default_panels(n_modes: int) -> int:
    """Quadrature panels per link for a link with ``n_modes`` modes per direction: the
    kinetic energy to ~5e-7 relative at tip slopes of 0.5 rad with 3 modes (tested against a
    fine quadrature; 8 panels: 6e-9) — far below the modal truncation error."""
    return max(4, n_modes + 1)


# --- constants -----------------------------------------------------------------------------

@functools.lru_cache(maxsize=16)
def _panel_rules(G: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Legendre points t (G,), weights w (G,) on [−1, 1] and the integration matrix
    Q (G, G): ∫_{−1}^{t_g} f ≈ Σ_k Q_gk f(t_k), exact for polynomials of degree G − 1.
    Computed once per G (read-only arrays: every build of a nonlinear chain asks, ~0.7 ms)."""
    from numpy.polynomial import legendre as leg

    t, w = leg.leggauss(G)
    V = leg.legvander(t, G - 1)
    C = np.linalg.inv(V)                     # column k: Legendre coefficients of ℓ_k
    Q = np.empty((G, G))
    for k in range(G):
        Q[:, k] = leg.legval(t, leg.legint(C[:, k], lbnd=-1.0))
    for a in (t, w, Q):
        a.setflags(write=False)
    return t, w, Q


@dataclass(frozen=True)
class NLChain:
    """Constant data of the nonlinear chain (one arm; links padded to common sizes)."""

    n: int
    n_links: int
    base_rotation: bool
    exact: bool
    constrained: bool
    gravity: float
    panels: int
    points: int
    Ny: np.ndarray          # (l,) in-plane modes per link
    Nz: np.ndarray          # (l,) out-of-plane modes
    qoff: np.ndarray        # (l,) index of the link's first modal coordinate in y
    theta_idx: np.ndarray   # (l,)
    dPy: np.ndarray         # (l, K, Nymax) φ'_y at the nodes
    dPz: np.ndarray         # (l, K, Nzmax)
    wts: np.ndarray         # (l, K) node masses [kg]
    Qm: np.ndarray          # (l, G, G) panel integration matrices [m]
    Fw: np.ndarray          # (l, G) full-panel weights [m]
    cAB: np.ndarray         # (l, n) α_B = cAB·y, α_E, β_B, β_E likewise
    cAE: np.ndarray
    cBB: np.ndarray
    cBE: np.ndarray
    phiBy: np.ndarray       # (l, Nymax) φ_y(x_B), for the tip deflection in the frame
    phiBz: np.ndarray
    K: np.ndarray           # (l, Nmax, Nmax) stiffness, C damping
    C: np.ndarray
    payload_mass: float
    payload_inertia: float
    hub_inertia: np.ndarray | None = None    # (l,) hub inertia at each joint [kg m²]
    joint_damping: np.ndarray | None = None  # (l,) joint friction [N m s/rad]

    @property
    def n_joints(self) -> int:
        return self.n_links + (1 if self.base_rotation else 0)

    def arrays(self) -> tuple:
        return (self.Ny, self.Nz, self.qoff, self.theta_idx, self.dPy, self.dPz, self.wts,
                self.Qm, self.Fw, self.cAB, self.cAE, self.cBB, self.cBE, self.phiBy,
                self.phiBz, self.K, self.C)


def nl_chain(modes: list[tuple[BeamModes, BeamModes | None]], stiffness: list[np.ndarray],
             damping: list[np.ndarray], base_rotation: bool, gravity: float,
             payload_mass: float = 0.0, payload_inertia: float = 0.0, exact: bool = True,
             constrained: bool = True, panels: int | None = None,
             hub_inertia: list[float] | None = None,
             joint_damping: list[float] | None = None) -> NLChain:
    """Build the constants from each link's in-plane and out-of-plane modes and its k, c
    (``flexsim.model.chain.link_integrals``: the same Eq. 41 stiffness and modal damping).

    ``hub_inertia`` J_h,j [kg m²] is the rotor reflected to joint j, ½ J_h,j q̇_j² on the
    encoder rate (``encoder_matrix``; for joint 1 the root section's rotation θ_1 + α_B,1);
    ``joint_damping`` c_j [N m s/rad] is the torque −c_j q̇_j on the encoder rate
    (``encoder_matrix``).  Both are constant rank-one terms of M and G (``_constants``)."""
    l = len(modes)
    p0 = 1 if base_rotation else 0
    Ny = np.array([my.n for my, _ in modes], np.int64)
    Nz = np.array([(mz.n if mz is not None else 0) for _, mz in modes], np.int64)
    n = p0 + l + int(Ny.sum() + Nz.sum())
    qoff = (p0 + l + np.concatenate([[0], np.cumsum(Ny + Nz)[:-1]])).astype(np.int64)
    P = panels or default_panels(int(max(Ny.max(), Nz.max(), 1)))
    G = POINTS_PER_PANEL
    assert G == 6, "_case writes the six points of a panel out"
    t, w, Q = _panel_rules(G)
    K = P * G
    nym, nzm = max(int(Ny.max()), 1), max(int(Nz.max()), 1)
    Nm = max(int((Ny + Nz).max()), 1)
    dPy = np.zeros((l, K, nym))
    dPz = np.zeros((l, K, nzm))
    wts = np.zeros((l, K))
    Qm = np.zeros((l, G, G))
    Fw = np.zeros((l, G))
    cAB, cAE, cBB, cBE = (np.zeros((l, n)) for _ in range(4))
    phiBy, phiBz = np.zeros((l, nym)), np.zeros((l, nzm))
    Km, Cm = np.zeros((l, Nm, Nm)), np.zeros((l, Nm, Nm))
    for j, (my, mz) in enumerate(modes):
        o = qoff[j]
        # the dimensionless link's node data scaled (``beam.unit_panel_data``: the same panels
        # and points on ξ = x/L), or, for modes built by hand, the functions evaluated
        scaled = my.unit is not None and (mz is None or mz.unit is not None)
        if scaled:
            x, lo, hi = None, 0.0, 0.0
            Qm[j], Fw[j], wts[j] = (a[0] for a in _panel_rows(
                P, np.array([my.length]), np.array([my.mass_per_length])))
        else:
            lo, hi = my.x_range
            h = (hi - lo) / P
            x = (lo + h * (np.arange(P)[:, None] + 0.5 * (t[None, :] + 1.0))).ravel()
            Qm[j] = 0.5 * h * Q
            Fw[j] = 0.5 * h * w
            wts[j] = my.mass_per_length * np.tile(Fw[j], P)
        for mo, dP, cB, cE, phB, oo in ((my, dPy, cAB, cAE, phiBy, o),
                                        (mz, dPz, cBB, cBE, phiBz, o + my.n)):
            if mo is not None and mo.n:
                (dP[j, :, :mo.n], cB[j, oo:oo + mo.n], cE[j, oo:oo + mo.n],
                 phB[j, :mo.n]) = _node_data(mo, P, t, x, lo, hi)
        N = int(Ny[j] + Nz[j])
        Km[j, :N, :N] = stiffness[j]
        Cm[j, :N, :N] = damping[j]
    return NLChain(
        n=n, n_links=l, base_rotation=base_rotation, exact=exact, constrained=constrained,
        gravity=float(gravity), panels=P, points=G, Ny=Ny, Nz=Nz, qoff=qoff,
        theta_idx=np.arange(p0, p0 + l, dtype=np.int64), dPy=dPy, dPz=dPz, wts=wts, Qm=Qm,
        Fw=Fw, cAB=cAB, cAE=cAE, cBB=cBB, cBE=cBE, phiBy=phiBy, phiBz=phiBz, K=Km, C=Cm,
        payload_mass=float(payload_mass), payload_inertia=float(payload_inertia),
        hub_inertia=None if hub_inertia is None else np.asarray(hub_inertia, float),
        joint_damping=None if joint_damping is None else np.asarray(joint_damping, float))


def _node_data(mo: BeamModes, P: int, t: np.ndarray, x: np.ndarray | None, lo: float,
               hi: float) -> tuple[np.ndarray, ...]:
    """One mode set's node data for ``nl_chain``: φ' at the nodes (K, n), φ'(x_B), φ'(x_E)
    and φ(x_B) (n,).  With ``x`` None, scaled from the dimensionless link's (slopes
    × 1/(L√(mL)), values × 1/√(mL)); else evaluated at the nodes ``x`` and the ends lo, hi."""
    if x is None:
        return tuple(a[0] for a in _node_rows(mo.unit, P, np.array([mo.length]),
                                              np.array([mo.mass_per_length])))
    return mo.phi(x, 1).T, mo.phi(lo, 1)[:, 0], mo.phi(hi, 1)[:, 0], mo.phi(lo)[:, 0]


def _panel_rows(P: int, L: np.ndarray, rho: np.ndarray) -> tuple[np.ndarray, ...]:
    """The panel rules Qm (B, G, G), Fw (B, G) [m] and node masses (B, P·G) [kg] of links
    of lengths L and masses per length rho (B,) on P equal panels of ``_panel_rules``."""
    _, w, Q = _panel_rules(POINTS_PER_PANEL)
    h = L / P
    Fw = h[:, None] * (0.5 * w)
    return h[:, None, None] * (0.5 * Q), Fw, rho[:, None] * np.tile(Fw, (1, P))


def _node_rows(unit: tuple, P: int, L: np.ndarray, rho: np.ndarray) -> tuple[np.ndarray, ...]:
    """``_node_data`` of the dimensionless functions ``unit`` scaled to links of lengths L and
    masses per length rho (B,): φ' at the nodes (B, K, n), φ'(x_B), φ'(x_E), φ(x_B) (B, n)."""
    t, _, _ = _panel_rules(POINTS_PER_PANEL)
    amp = 1.0 / np.sqrt(rho * L)
    d1, s_B, s_E, p_B = unit_panel_data(unit, P, tuple(t.tolist()))
    a = (amp / L)[:, None]
    return a[:, :, None] * d1.T, a * s_B, a * s_E, amp[:, None] * p_B


def one_link_rows(m: NLChain, modes: list[BeamModes], stiffness: np.ndarray,
                  damping: np.ndarray) -> list[NLChain]:
    """``nl_chain([(modes[b], None)], [stiffness[b]], [damping[b]], ...)`` of each entry, with
    the options of ``m`` (a one-link chain of in-plane ``beam_modes`` functions of one unit
    key, its other data shared: payload, hub, friction, gravity), in one evaluation, the
    same bits (issue 26: a sweep's arms over link data).  stiffness, damping (B, N, N).  The
    chains' arrays are views of (U, ...) arrays, writable as ``nl_chain``'s are (numba
    compiles a read-only array as another type); chains of one length and mass
    (``beam.pair_index``) share every array but K and C, and so do the planar link's kernel
    constants (``_planar``), made here once per length and mass (a batch pickles each
    shared array once)."""
    if m.n_links != 1 or int(m.Nz[0]) or any(mo.unit != modes[0].unit for mo in modes):
        raise ValueError("one_link_rows needs one-link chains of one unit key, in plane")
    B, N = len(modes), int(m.Ny[0])
    L, rho, index, _ = pair_index([mo.length for mo in modes],
                               [mo.mass_per_length for mo in modes])
    U = L.size
    Qm, Fw, wts = _panel_rows(m.panels, L, rho)
    dPy = np.zeros((U, *m.dPy.shape[1:]))
    cAB, cAE = np.zeros((U, m.n)), np.zeros((U, m.n))
    phiBy = np.zeros((U, m.phiBy.shape[1]))
    o = int(m.qoff[0])
    if N:
        dPy[:, :, :N], cAB[:, o:o + N], cAE[:, o:o + N], phiBy[:, :N] = _node_rows(
            modes[0].unit, m.panels, L, rho)
    Km = np.zeros((B, *m.K.shape[1:]))
    Cm = np.zeros((B, *m.C.shape[1:]))
    Km[:, :N, :N] = stiffness
    Cm[:, :N, :N] = damping
    keep = {f: getattr(m, f) for f in ("n", "n_links", "base_rotation", "exact",
                                          "constrained", "gravity", "panels", "points", "Ny",
                                          "Nz", "qoff", "theta_idx", "dPz", "cBB", "cBE",
                                          "phiBz", "payload_mass", "payload_inertia",
                                          "hub_inertia", "joint_damping")}
    rows = [dict(dPy=dPy[r:r + 1], wts=wts[r:r + 1], Qm=Qm[r:r + 1], Fw=Fw[r:r + 1],
                 cAB=cAB[r:r + 1], cAE=cAE[r:r + 1], phiBy=phiBy[r:r + 1]) for r in range(U)]
    out = [NLChain(K=Km[b:b + 1], C=Cm[b:b + 1], **rows[r], **keep)
           for b, r in enumerate(index.tolist())]
    consts: dict[int, tuple | None] = {}
    # ``_planar``'s constants once per pair; K and C, the last two arrays of
    # ``single_link_nl.constants``, each chain's own
    for b, r in enumerate(index.tolist()):
        if r not in consts:
            consts[r] = _planar(out[b])
        elif consts[r] is not None:
            scal, arrs = consts[r]
            kc = tuple(np.ascontiguousarray(a[0, :N, :N], dtype=float)
                       for a in (out[b].K, out[b].C))
            object.__setattr__(out[b], "_planar_constants", (scal, (*arrs[:7], *kc)))
        else:
            object.__setattr__(out[b], "_planar_ok", False)
    return out


# --- small helpers of the kernel (also used by the tests' reference kernel) ---------------

def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


def _rot_step(R, w, Jw, aw, axis, sgn, ang, rate, cvec):
    """R ← R R_axis(sgn·ang) for an angle ang = cvec·y with rate anġ: the angular velocity,
    its Jacobian and the velocity-product angular acceleration follow (module docstring)."""
    u0, u1, u2 = R[0, axis], R[1, axis], R[2, axis]
    r = sgn * rate
    # aw += r (w × u) with the angular velocity before this rotation
    aw[0] += r * (w[1] * u2 - w[2] * u1)
    aw[1] += r * (w[2] * u0 - w[0] * u2)
    aw[2] += r * (w[0] * u1 - w[1] * u0)
    w[0] += r * u0
    w[1] += r * u1
    w[2] += r * u2
    n = cvec.shape[0]
    for a in range(n):
        ca = sgn * cvec[a]
        if ca != 0.0:
            Jw[0, a] += u0 * ca
            Jw[1, a] += u1 * ca
            Jw[2, a] += u2 * ca
    c, s = np.cos(sgn * ang), np.sin(sgn * ang)
    i1, i2 = (axis + 1) % 3, (axis + 2) % 3
    for r_ in range(3):
        a1, a2 = R[r_, i1], R[r_, i2]
        R[r_, i1] = c * a1 + s * a2
        R[r_, i2] = -s * a1 + c * a2


# --- the fast per-case kernel ----------------------------------------------------------------
#
# ``_case`` evaluates what ``tests/nl_reference.py`` does (the straightforward form of the module
# docstring, kept as the test oracle) with the same per-node arithmetic, reorganised:
#
# * no allocation: every scratch array comes from ``_workspace`` (one set per batch call, or
#   per chunk of cases and thread);
# * the link's (6+N)² generalised mass from its moments over the nodes, m, S = Σ wρ,
#   Σ wρρᵀ, Σ wΞ, Σ w ρ×Ξ, Σ wΞᵀΞ (the blocks of Σ w Hᵀ H, H = [I, −[ρ]×, Ξ]), and the
#   gravity potential from m and S;
# * Zᵀ 𝕄 Z with loops: Z's first six rows only on the columns where J_P or J_ω is not
#   zero (``act``), its last N rows a selection of the link's modal coordinates;
# * the joint vectors γ_j = cG_j·y precomputed (``_constants``); the in-plane modes' z
#   components of the tangent's partials, identically zero, skipped.

def _workspace(n, l, K, Nm, p):
    """Scratch arrays of ``_case`` / ``_accel_case`` (one set per thread, reused; numpy, made
    in Python: a compiled allocator would be one more kernel to compile on a cold cache,
    ~0.5-0.9 s).  Every entry ``_case`` reads it writes first, so a set serves any chain of
    its sizes (as it serves every case and stage of a batch)."""
    nb = 6 + Nm
    L = 9 + 3 * Nm
    return (np.zeros((23, 3)), np.zeros((4, 3, 3)), np.zeros((5, 3, n)),
            np.zeros((K, L)), np.zeros((K + 1, L)), np.zeros((nb, nb)),
            np.zeros(nb), np.zeros((n, 6)), np.zeros((n, nb)), np.zeros(n, np.int64),
            np.zeros((3, n)), np.zeros((n, n)), np.zeros(n), np.zeros((n, p)),
            np.zeros(4 + 2 * l), np.zeros(n), np.zeros(n), np.zeros((K, 4)),
            np.zeros((K + 1, 3)))


def _scratch(scal: tuple, arrs: tuple, p: int) -> tuple:
    """This thread's ``_workspace`` for the chain of ``scal``, ``arrs`` (``_scal``,
    ``_constants``) with p joint torques (``kernel_policy.thread_scratch``)."""
    n, l, P, G = scal[0], scal[1], scal[6], scal[7]
    return thread_scratch((n, l, P * G, arrs[4].shape[2] + arrs[5].shape[2], p), _workspace)


def _copy_frame(R0, w0, J0, a0, R1, w1, J1, a1):
    """(R1, ω1, J_ω1, α⁰1) ← (R0, ω0, J_ω0, α⁰0)."""
    for r in range(3):
        w1[r] = w0[r]
        a1[r] = a0[r]
        for c in range(3):
            R1[r, c] = R0[r, c]
        for c in range(J0.shape[1]):
            J1[r, c] = J0[r, c]


def _case(n, l, base, exact, constrained, g, P, G, mp, Jp, arrs, y, yd, M, Gv, Bm, out, ws):
    """M (n, n), G (n,), B (n, p) of one case into the given arrays; out (4 + 2l,): gravity
    potential [J], end point (3) [m], tip deflections per link.  ``arrs``: ``_constants``;
    ``ws``: ``_workspace`` (overwritten)."""
    (Ny, Nz, qoff, thi, dPy, dPz, wts, Qm, Fw, cAB, cAE, cBB, cBE, phiBy, phiBz, Km, Cm,
     cG, cpsi, jrows, jcoef) = arrs
    (V3, R3, J3, FI, CI, MM, gg, Zr, Yz, act, Jv, _M, _G, _B, _o, _r, _z, AN, Fn) = ws
    K = P * G
    p = Bm.shape[1]
    for a in range(n):
        Gv[a] = 0.0
        for b in range(n):
            M[a, b] = 0.0
        for b in range(p):
            Bm[a, b] = 0.0
    p0 = 1 if base else 0
    Rb, RE, R, Rr = R3[0], R3[1], R3[2], R3[3]
    Jwb, JwE, Jw, Jwr, JP = J3[0], J3[1], J3[2], J3[3], J3[4]
    wb, awb, wE, awE, w, aw, wr, awr = V3[0], V3[1], V3[2], V3[3], V3[4], V3[5], V3[6], V3[7]
    Pp, aP, tmp, v1, v2, v3, wl, awl, aPl = (V3[8], V3[9], V3[10], V3[11], V3[12], V3[13],
                                             V3[14], V3[15], V3[16])
    cum, cumd, cumdd, Rr_, Rrd, Rrdd = V3[17], V3[18], V3[19], V3[20], V3[21], V3[22]
    # base body (turntable): R_y(ψ)
    for r in range(3):
        wb[r] = 0.0
        awb[r] = 0.0
        Pp[r] = 0.0
        aP[r] = 0.0
        for c in range(3):
            Rb[r, c] = 1.0 if r == c else 0.0
        for a in range(n):
            Jwb[r, a] = 0.0
            JP[r, a] = 0.0
    if base:
        _rot_step(Rb, wb, Jwb, awb, 1, 1.0, y[0], yd[0], cpsi)
        Bm[0, 0] = 1.0
    # previous end section (starts as the base)
    _copy_frame(Rb, wb, Jwb, awb, RE, wE, JwE, awE)
    aP[1] = g          # gravity as a uniform upward acceleration of the base (d'Alembert)
    Vg = 0.0
    for j in range(l):
        ny, nz = Ny[j], Nz[j]
        N = ny + nz
        o = qoff[j]
        aB = 0.0
        aE = 0.0
        bB = 0.0
        bE = 0.0
        aBd = 0.0
        aEd = 0.0
        bBd = 0.0
        bEd = 0.0
        for a in range(n):
            aB += cAB[j, a] * y[a]
            aE += cAE[j, a] * y[a]
            bB += cBB[j, a] * y[a]
            bE += cBE[j, a] * y[a]
            aBd += cAB[j, a] * yd[a]
            aEd += cAE[j, a] * yd[a]
            bBd += cBB[j, a] * yd[a]
            bEd += cBE[j, a] * yd[a]
        # link frame R_j, ω_j, J_ω, α⁰ and the joint axis (J_ω of the previous body: JwE,
        # the base's before the first link)
        if constrained:
            _copy_frame(RE, wE, JwE, awE, R, w, Jw, aw)
            ax0, ax1, ax2 = RE[0, 2], RE[1, 2], RE[2, 2]
            gam = 0.0
            gamd = 0.0
            for a in range(n):
                gam += cG[j, a] * y[a]
                gamd += cG[j, a] * yd[a]
            _rot_step(R, w, Jw, aw, 2, 1.0, gam, gamd, cG[j])
            _rot_step(R, w, Jw, aw, 1, 1.0, bB, bBd, cBB[j])
            _rot_step(R, w, Jw, aw, 2, -1.0, aB, aBd, cAB[j])
        else:
            _copy_frame(Rb, wb, Jwb, awb, R, w, Jw, aw)
            ax0, ax1, ax2 = Rb[0, 2], Rb[1, 2], Rb[2, 2]
            t_ = thi[j]
            _rot_step(R, w, Jw, aw, 2, 1.0, y[t_], yd[t_], cG[j])
        # root section (for the joint torques): R_j R_z(α_B) R_y(−β_B)
        _copy_frame(R, w, Jw, aw, Rr, wr, Jwr, awr)
        _rot_step(Rr, wr, Jwr, awr, 2, 1.0, aB, aBd, cAB[j])
        _rot_step(Rr, wr, Jwr, awr, 1, -1.0, bB, bBd, cBB[j])
        col = p0 + j
        for a in range(n):
            Bm[a, col] = (ax0 * (Jwr[0, a] - JwE[0, a]) + ax1 * (Jwr[1, a] - JwE[1, a])
                          + ax2 * (Jwr[2, a] - JwE[2, a]))
        if base and j == 0 and not constrained:
            # the paper: T_ψ acts about the vertical on link 1 at the pin
            for a in range(n):
                Bm[a, 0] = Jwr[1, a]
        # the section angles at the nodes, AN[i] = [α, α̇, β, β̇], and their cos/sin: fdlibm's
        # kernel polynomials where the link is bent less than 45° everywhere (they vectorise
        # in the lanes, ``flexsim.model.chain_lanes``, which choose per lane and link the
        # same way), else libm
        amx = 0.0
        bmx = 0.0
        for i in range(K):
            al = 0.0
            ald = 0.0
            for c in range(ny):
                al += dPy[j, i, c] * y[o + c]
                ald += dPy[j, i, c] * yd[o + c]
            be = 0.0
            bed = 0.0
            for c in range(nz):
                be += dPz[j, i, c] * y[o + ny + c]
                bed += dPz[j, i, c] * yd[o + ny + c]
            AN[i, 0], AN[i, 1], AN[i, 2], AN[i, 3] = al, ald, be, bed
            amx = max(amx, abs(al))
            bmx = max(bmx, abs(be))
        poly = amx <= _QUARTER_PI and bmx <= _QUARTER_PI
        # tangent field at the nodes, one row per node: FI[i] = [d, ḋ, d̈⁰, ∂d/∂q_c ..]
        # (∂d/∂q_c at columns 9 + 3c ..; the z part of the in-plane ones is 0)
        for i in range(K):
            al, ald, be, bed = AN[i, 0], AN[i, 1], AN[i, 2], AN[i, 3]
            if exact:
                if poly:
                    z = al * al
                    sa = al + al * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (
                        _S5 + z * _S6)))))
                    r = _C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))
                    ca = 1.0 - 0.5 * z + z * z * r
                    z = be * be
                    sb = be + be * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (
                        _S5 + z * _S6)))))
                    r = _C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))
                    cb = 1.0 - 0.5 * z + z * z * r
                else:
                    ca, sa, cb, sb = np.cos(al), np.sin(al), np.cos(be), np.sin(be)
                d0, d1, d2 = ca * cb, sa * cb, sb
                da0, da1 = -sa * cb, ca * cb
                db0, db1, db2 = -ca * sb, -sa * sb, cb
                FI[i, 0], FI[i, 1], FI[i, 2] = d0, d1, d2
                FI[i, 3] = da0 * ald + db0 * bed
                FI[i, 4] = da1 * ald + db1 * bed
                FI[i, 5] = db2 * bed
                # ∂²d: daa = (−ca cb, −sa cb, 0), dab = (sa sb, −ca sb, 0), dbb = −d
                FI[i, 6] = (-ca * cb * ald * ald + 2.0 * (sa * sb) * ald * bed
                            - ca * cb * bed * bed)
                FI[i, 7] = (-sa * cb * ald * ald + 2.0 * (-ca * sb) * ald * bed
                            - sa * cb * bed * bed)
                FI[i, 8] = -sb * bed * bed
            else:
                da0, da1 = -al, 1.0
                db0, db1, db2 = -be, 0.0, 1.0
                FI[i, 0], FI[i, 1], FI[i, 2] = 1.0 - 0.5 * al * al - 0.5 * be * be, al, be
                FI[i, 3] = da0 * ald + db0 * bed
                FI[i, 4] = ald
                FI[i, 5] = bed
                FI[i, 6] = -ald * ald - bed * bed
                FI[i, 7] = 0.0
                FI[i, 8] = 0.0
            for c in range(ny):
                f = dPy[j, i, c]
                FI[i, 9 + 3 * c] = da0 * f
                FI[i, 10 + 3 * c] = da1 * f
                FI[i, 11 + 3 * c] = 0.0
            for c in range(ny, N):
                f = dPz[j, i, c - ny]
                FI[i, 9 + 3 * c] = db0 * f
                FI[i, 10 + 3 * c] = db1 * f
                FI[i, 11 + 3 * c] = db2 * f
        # cumulative integrals from the joint end, one row per node: CI[i] = [ρ, ρ̇, ρ̈⁰, Ξ]
        # (Ξ_c at columns 9 + 3c ..), the running end values (ρ_E, Ξ_E, ...) in CI[K]
        # (the six points of a panel written out, ``POINTS_PER_PANEL``: the loop over the
        # columns then vectorises, each sum in the points' order as in the lanes)
        L = 9 + 3 * N
        CK = CI[K]
        for col in range(L):
            CK[col] = 0.0
        for p_ in range(P):
            b0 = p_ * G
            F0, F1, F2, F3, F4, F5 = (FI[b0], FI[b0 + 1], FI[b0 + 2], FI[b0 + 3], FI[b0 + 4],
                                      FI[b0 + 5])
            for gg_ in range(G):
                Ci = CI[b0 + gg_]
                Qg = Qm[j, gg_]
                q0, q1, q2, q3, q4, q5 = Qg[0], Qg[1], Qg[2], Qg[3], Qg[4], Qg[5]
                for col in range(L):
                    Ci[col] = (((((CK[col] + q0 * F0[col]) + q1 * F1[col]) + q2 * F2[col])
                                + q3 * F3[col]) + q4 * F4[col]) + q5 * F5[col]
            Fg = Fw[j]
            q0, q1, q2, q3, q4, q5 = Fg[0], Fg[1], Fg[2], Fg[3], Fg[4], Fg[5]
            for col in range(L):
                CK[col] = (((((CK[col] + q0 * F0[col]) + q1 * F1[col]) + q2 * F2[col])
                            + q3 * F3[col]) + q4 * F4[col]) + q5 * F5[col]
        for k in range(3):
            cum[k] = CI[K, k]
            cumd[k] = CI[K, 3 + k]
            cumdd[k] = CI[K, 6 + k]
        # frame quantities in link coordinates
        for k in range(3):
            wl[k] = R[0, k] * w[0] + R[1, k] * w[1] + R[2, k] * w[2]
            awl[k] = R[0, k] * aw[0] + R[1, k] * aw[1] + R[2, k] * aw[2]
            aPl[k] = R[0, k] * aP[0] + R[1, k] * aP[1] + R[2, k] * aP[2]
        # the moments of the nodes (the payload the last node of the last link); every entry
        # of 𝕄 and g read below is assigned (the modal block's lower triangle is not read)
        nb = 6 + N
        last = j == l - 1
        n_nodes = K + 1 if (last and mp > 0.0) else K
        ms = 0.0
        S0 = S1 = S2 = 0.0
        I00 = I11 = I22 = I01 = I02 = I12 = 0.0
        F0 = F1 = F2 = 0.0
        T0 = T1 = T2 = 0.0
        wl0, wl1, wl2 = wl[0], wl[1], wl[2]
        al0, al1, al2 = awl[0], awl[1], awl[2]
        for i in range(n_nodes):
            wi = wts[j, i] if i < K else mp
            r0, r1, r2 = CI[i, 0], CI[i, 1], CI[i, 2]
            rd0, rd1, rd2 = CI[i, 3], CI[i, 4], CI[i, 5]
            # a⁰ = aP + α⁰ × ρ + ω × (ω × ρ) + 2 ω × ρ̇ + ρ̈⁰ (link frame)
            a0 = aPl[0] + (al1 * r2 - al2 * r1) + CI[i, 6]
            a1 = aPl[1] + (al2 * r0 - al0 * r2) + CI[i, 7]
            a2 = aPl[2] + (al0 * r1 - al1 * r0) + CI[i, 8]
            c0 = wl1 * r2 - wl2 * r1
            c1 = wl2 * r0 - wl0 * r2
            c2 = wl0 * r1 - wl1 * r0
            a0 += wl1 * c2 - wl2 * c1
            a1 += wl2 * c0 - wl0 * c2
            a2 += wl0 * c1 - wl1 * c0
            a0 += 2.0 * (wl1 * rd2 - wl2 * rd1)
            a1 += 2.0 * (wl2 * rd0 - wl0 * rd2)
            a2 += 2.0 * (wl0 * rd1 - wl1 * rd0)
            f0, f1, f2 = wi * a0, wi * a1, wi * a2
            Fn[i, 0], Fn[i, 1], Fn[i, 2] = f0, f1, f2
            ms += wi
            S0 += wi * r0
            S1 += wi * r1
            S2 += wi * r2
            I00 += wi * (r0 * r0)
            I11 += wi * (r1 * r1)
            I22 += wi * (r2 * r2)
            I01 += wi * (r0 * r1)
            I02 += wi * (r0 * r2)
            I12 += wi * (r1 * r2)
            F0 += f0
            F1 += f1
            F2 += f2
            T0 += r1 * f2 - r2 * f1
            T1 += r2 * f0 - r0 * f2
            T2 += r0 * f1 - r1 * f0
        # the modal columns, one mode (and three partners) at a time over the nodes: the sums
        # in registers, each over the nodes in order from 0.0 (as the lanes sum them)
        for c in range(N):
            c0, c1, c2 = 9 + 3 * c, 10 + 3 * c, 11 + 3 * c
            m0 = m1 = m2 = m3 = m4 = m5 = g_ = 0.0
            for i in range(n_nodes):
                wi = wts[j, i] if i < K else mp
                r0, r1, r2 = CI[i, 0], CI[i, 1], CI[i, 2]
                x0, x1, x2 = CI[i, c0], CI[i, c1], CI[i, c2]
                m0 += wi * x0
                m1 += wi * x1
                m2 += wi * x2
                m3 += wi * (r1 * x2 - r2 * x1)
                m4 += wi * (r2 * x0 - r0 * x2)
                m5 += wi * (r0 * x1 - r1 * x0)
                g_ += x0 * Fn[i, 0] + x1 * Fn[i, 1] + x2 * Fn[i, 2]
            q = 6 + c
            MM[0, q], MM[1, q], MM[2, q], MM[3, q], MM[4, q], MM[5, q] = m0, m1, m2, m3, m4, m5
            gg[q] = g_
            d = c
            while d + 2 < N:
                e0, e1, e2 = 9 + 3 * d, 12 + 3 * d, 15 + 3 * d
                m0 = m1 = m2 = 0.0
                for i in range(n_nodes):
                    wi = wts[j, i] if i < K else mp
                    x0, x1, x2 = CI[i, c0], CI[i, c1], CI[i, c2]
                    m0 += wi * (x0 * CI[i, e0] + x1 * CI[i, e0 + 1] + x2 * CI[i, e0 + 2])
                    m1 += wi * (x0 * CI[i, e1] + x1 * CI[i, e1 + 1] + x2 * CI[i, e1 + 2])
                    m2 += wi * (x0 * CI[i, e2] + x1 * CI[i, e2 + 1] + x2 * CI[i, e2 + 2])
                MM[q, 6 + d], MM[q, 7 + d], MM[q, 8 + d] = m0, m1, m2
                d += 3
            while d < N:
                e0 = 9 + 3 * d
                m0 = 0.0
                for i in range(n_nodes):
                    wi = wts[j, i] if i < K else mp
                    m0 += wi * (CI[i, c0] * CI[i, e0] + CI[i, c1] * CI[i, e0 + 1]
                                + CI[i, c2] * CI[i, e0 + 2])
                MM[q, 6 + d] = m0
                d += 1
        # the 6 × 6 block: m I, −[S]×, Σ w (|ρ|² I − ρρᵀ)
        for a in range(6):
            for b in range(6):
                MM[a, b] = 0.0
        MM[0, 0] = MM[1, 1] = MM[2, 2] = ms
        MM[0, 4] = MM[4, 0] = S2
        MM[0, 5] = MM[5, 0] = -S1
        MM[1, 3] = MM[3, 1] = -S2
        MM[1, 5] = MM[5, 1] = S0
        MM[2, 3] = MM[3, 2] = S1
        MM[2, 4] = MM[4, 2] = -S0
        MM[3, 3] = I11 + I22
        MM[4, 4] = I00 + I22
        MM[5, 5] = I00 + I11
        MM[3, 4] = MM[4, 3] = -I01
        MM[3, 5] = MM[5, 3] = -I02
        MM[4, 5] = MM[5, 4] = -I12
        gg[0], gg[1], gg[2] = F0, F1, F2
        gg[3], gg[4], gg[5] = T0, T1, T2
        # gravity potential: g × height of the nodes (inertial y)
        Vg += g * (ms * Pp[1] + R[1, 0] * S0 + R[1, 1] * S1 + R[1, 2] * S2)
        # Z = [Rᵀ J_P; Rᵀ J_ω; E] on its nonzero columns: M += Zᵀ 𝕄 Z, G += Zᵀ g
        na = 0
        for a in range(n):
            if (JP[0, a] != 0.0 or JP[1, a] != 0.0 or JP[2, a] != 0.0 or Jw[0, a] != 0.0
                    or Jw[1, a] != 0.0 or Jw[2, a] != 0.0):
                act[na] = a
                for k in range(3):
                    Zr[na, k] = R[0, k] * JP[0, a] + R[1, k] * JP[1, a] + R[2, k] * JP[2, a]
                    Zr[na, 3 + k] = R[0, k] * Jw[0, a] + R[1, k] * Jw[1, a] + R[2, k] * Jw[2, a]
                na += 1
        # (Yz[ia] = column ia of 𝕄 Z, each sum over r in order from 0.0; the 6 × 6 block of 𝕄
        # is symmetric, so its rows 0-5 serve every s; Zr[ia], Z's column ia, read once)
        M0, M1, M2, M3, M4, M5 = MM[0], MM[1], MM[2], MM[3], MM[4], MM[5]
        for ia in range(na):
            Zi = Zr[ia]
            z0, z1, z2, z3, z4, z5 = Zi[0], Zi[1], Zi[2], Zi[3], Zi[4], Zi[5]
            Yi = Yz[ia]
            for s in range(nb):
                Yi[s] = (((((0.0 + M0[s] * z0) + M1[s] * z1) + M2[s] * z2) + M3[s] * z3)
                         + M4[s] * z4) + M5[s] * z5
        for ia in range(na):
            a = act[ia]
            Zi = Zr[ia]
            z0, z1, z2, z3, z4, z5 = Zi[0], Zi[1], Zi[2], Zi[3], Zi[4], Zi[5]
            for ib in range(na):
                Yb = Yz[ib]
                M[a, act[ib]] += (((((0.0 + z0 * Yb[0]) + z1 * Yb[1]) + z2 * Yb[2]) + z3 * Yb[3])
                                  + z4 * Yb[4]) + z5 * Yb[5]
            Gv[a] += (((((0.0 + z0 * gg[0]) + z1 * gg[1]) + z2 * gg[2]) + z3 * gg[3])
                      + z4 * gg[4]) + z5 * gg[5]
        for c in range(N):
            q = o + c
            for ib in range(na):
                b = act[ib]
                v = Yz[ib, 6 + c]
                M[q, b] += v
                M[b, q] += v
            M[q, q] += MM[6 + c, 6 + c]
            for d in range(c + 1, N):
                v = MM[6 + c, 6 + d]
                M[q, o + d] += v
                M[o + d, q] += v
            # elastic and damping forces
            s = 0.0
            for d in range(N):
                s += Km[j, c, d] * y[o + d] + Cm[j, c, d] * yd[o + d]
            Gv[q] += gg[6 + c] + s
        # next joint point P ← P + R ρ_E, its Jacobian and a⁰
        for k in range(3):
            Rr_[k] = R[k, 0] * cum[0] + R[k, 1] * cum[1] + R[k, 2] * cum[2]
            Rrd[k] = R[k, 0] * cumd[0] + R[k, 1] * cumd[1] + R[k, 2] * cumd[2]
            Rrdd[k] = R[k, 0] * cumdd[0] + R[k, 1] * cumdd[1] + R[k, 2] * cumdd[2]
        _cross(aw, Rr_, v2)
        _cross(w, Rr_, v1)
        _cross(w, v1, v3)
        _cross(w, Rrd, tmp)
        for k in range(3):
            aP[k] += v2[k] + v3[k] + 2.0 * tmp[k] + Rrdd[k]
            Pp[k] += Rr_[k]
        # J_P ← J_P − [Rρ_E]× J_ω + R Ξ_E E
        for a in range(n):
            j0, j1, j2 = Jw[0, a], Jw[1, a], Jw[2, a]
            JP[0, a] -= Rr_[1] * j2 - Rr_[2] * j1
            JP[1, a] -= Rr_[2] * j0 - Rr_[0] * j2
            JP[2, a] -= Rr_[0] * j1 - Rr_[1] * j0
        for c in range(N):
            for k in range(3):
                JP[k, o + c] += (R[k, 0] * CI[K, 9 + 3 * c] + R[k, 1] * CI[K, 10 + 3 * c]
                                 + R[k, 2] * CI[K, 11 + 3 * c])
        # end section R_E = R R_z(α_E) R_y(−β_E)
        _copy_frame(R, w, Jw, aw, RE, wE, JwE, awE)
        _rot_step(RE, wE, JwE, awE, 2, 1.0, aE, aEd, cAE[j])
        _rot_step(RE, wE, JwE, awE, 1, -1.0, bE, bEd, cBE[j])
        if last and Jp > 0.0:
            # payload rotary inertia diag(0, 0, J) in the end section: I α⁰ + ω × I ω
            wbx = 0.0
            wby = 0.0
            wbz = 0.0
            abz = 0.0
            for m_ in range(3):
                wbx += RE[m_, 0] * wE[m_]
                wby += RE[m_, 1] * wE[m_]
                wbz += RE[m_, 2] * wE[m_]
                abz += RE[m_, 2] * awE[m_]
            tx = wby * Jp * wbz
            ty = -wbx * Jp * wbz
            tz = Jp * abz
            for a in range(n):
                jx = RE[0, 0] * JwE[0, a] + RE[1, 0] * JwE[1, a] + RE[2, 0] * JwE[2, a]
                jy = RE[0, 1] * JwE[0, a] + RE[1, 1] * JwE[1, a] + RE[2, 1] * JwE[2, a]
                jz = RE[0, 2] * JwE[0, a] + RE[1, 2] * JwE[1, a] + RE[2, 2] * JwE[2, a]
                Jv[2, a] = jz
                Gv[a] += jx * tx + jy * ty + jz * tz
            for a in range(n):
                za = Jv[2, a]
                if za != 0.0:
                    for b in range(n):
                        M[a, b] += Jp * za * Jv[2, b]
        if last:
            out[0] = Vg
            out[1], out[2], out[3] = Pp[0], Pp[1], Pp[2]
        # per-link tip deflection in its frame: φ(x_B)·q + ρ_E
        tyv = cum[1]
        tzv = cum[2]
        for c in range(ny):
            tyv += phiBy[j, c] * y[o + c]
        for c in range(nz):
            tzv += phiBz[j, c] * y[o + ny + c]
        if 4 + 2 * j + 1 < out.shape[0]:
            out[4 + 2 * j] = tyv
            out[5 + 2 * j] = tzv
    # hubs and joint friction: M += jcoef[0, r] s_r s_rᵀ, G += jcoef[1, r] s_r (s_r·ẏ)
    for r in range(jrows.shape[0]):
        jr = jcoef[0, r]
        if jr != 0.0:
            for a in range(n):
                sa = jrows[r, a]
                if sa != 0.0:
                    for b in range(n):
                        M[a, b] += jr * sa * jrows[r, b]
        cr = jcoef[1, r]
        if cr != 0.0:
            s = 0.0
            for b in range(n):
                s += jrows[r, b] * yd[b]
            s *= cr
            for a in range(n):
                Gv[a] += s * jrows[r, a]


def _accel_case(addr, tok, n, l, base, exact, constrained, g, P, G, mp, Jp, arrs, y, yd, T,
                Fx, acc, ws):
    """ÿ = M⁻¹ (B T + F_x − G) into acc (n,) for one case; returns the power (B T + F_x)ᵀ ẏ.
    ``_case`` called at addr, tok (``by_address``)."""
    M, Gv, Bm, out, rhs = ws[11], ws[12], ws[13], ws[14], ws[15]
    call_at(addr, tok, n, l, base, exact, constrained, g, P, G, mp, Jp, arrs, y, yd, M, Gv, Bm,
            out, ws)
    p = T.shape[0]
    pw = 0.0
    for a in range(n):
        s = Fx[a]
        for k in range(p):
            s += Bm[a, k] * T[k]
        pw += s * yd[a]
        rhs[a] = s - Gv[a]
    _solve_spd(M, rhs, acc)
    return pw


def _terms(addr, tok, scal, arrs, mode, Y, YD, T, Fx, Ms, Gs, Bs, outs, Acc, Pw, ws):
    """One entry for the terms of a batch, serial, in one workspace ws (``_scratch``),
    ``_case`` called at addr, tok (``by_address``: not linked in):

    mode 0  M, G, B and the outputs of every case into Ms, Gs, Bs, outs      (``_batch``)
    mode 1  ÿ (B, n) = M⁻¹ (B T + F_x − G) into Acc and the power (B T + F_x)ᵀ ẏ
            into Pw                                                          (``_accel_batch``)
    """
    n, l, base, exact, constrained, g, P, G, mp, Jp = scal
    for b in range(Y.shape[0]):
        if mode == 0:
            call_at(addr, tok, n, l, base, exact, constrained, g, P, G, mp, Jp, arrs, Y[b],
                    YD[b], Ms[b], Gs[b], Bs[b], outs[b], ws)
        else:
            Pw[b] = _accel_case(addr, tok, n, l, base, exact, constrained, g, P, G, mp, Jp,
                                arrs, Y[b], YD[b], T[b], Fx[b], Acc[b], ws)


_E1, _E2, _E3 = np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0, 0))   # unused arrays of a mode


def _batch(n, l, base, exact, constrained, g, P, G, mp, Jp, arrs, Y, YD, Ms, Gs, Bs, outs):
    """M, G, B and the outputs of every case (``_terms`` mode 0)."""
    scal = (n, l, base, exact, constrained, g, P, G, mp, Jp)
    ws = _scratch(scal, arrs, Bs.shape[2])
    _terms(*_address(scal, arrs, ws), scal, arrs, 0, Y, YD, _E2, _E2, Ms, Gs, Bs, outs, _E2, _E1,
           ws)


def _accel_batch(n, l, base, exact, constrained, g, P, G, mp, Jp, arrs, Y, YD, T, Fx, Acc,
                 Pw):
    """ÿ (B, n) = M⁻¹ (B T + F_x − G) and the power (B T + F_x)ᵀ ẏ (``_terms`` mode 1)."""
    scal = (n, l, base, exact, constrained, g, P, G, mp, Jp)
    ws = _scratch(scal, arrs, T.shape[1])
    _terms(*_address(scal, arrs, ws), scal, arrs, 1, Y, YD, T, Fx, _E3, _E2, _E3, _E2, Acc, Pw,
           ws)


#: M ÿ = r by Cholesky (``flexsim.model.cholesky``)
_solve_spd = solve_spd

_cross = njit(cache=True, inline="always")(_cross)
_rot_step = njit(cache=True, **BORROWED)(_rot_step)
_copy_frame = njit(cache=True, inline="always")(_copy_frame)
_case = njit(cache=True, **BORROWED)(_case)
_accel_case = njit(cache=True, inline="always")(_accel_case)
# serial; threads only in ``integrate``, which runs chunks of cases of its one serial
# compile on them (``kernel_policy.run_cases``)
_terms = njit(cache=True, **BORROWED)(_terms)


def _address(scal: tuple, arrs: tuple, ws: tuple) -> tuple[int, int]:
    """``_case``'s address and type token (``by_address``) for the arguments its compiled
    callers pass (the workspace's own rows as the values of their types), once per chain (by
    the identity of its constants, ``_constants``)."""
    return address_by(_case, arrs, lambda: (*scal, arrs, ws[12], ws[12], ws[11], ws[12], ws[13],
                                            ws[14], ws))


#: batches smaller than this run serially (``kernel_policy.use_parallel``)
PARALLEL_MIN_CASES = 32


def use_parallel(B: int) -> bool:
    """Threads for a batch of B cases (``flexsim.model.kernel_policy.use_parallel``)."""
    return _use_parallel(B, PARALLEL_MIN_CASES)


# --- batch entry points --------------------------------------------------------------------

def _scal(m: NLChain) -> tuple:
    return (m.n, m.n_links, m.base_rotation, m.exact, m.constrained, m.gravity, m.panels,
            m.points, m.payload_mass, m.payload_inertia)


def _constants(m: NLChain) -> tuple:
    """The kernel's constant arrays: ``NLChain.arrays`` and the joint vectors cG (l, n)
    (γ_j = cG_j·y with the constraints, θ_j without) and e_ψ (n,); built once per chain."""
    c = m.__dict__.get("_kernel_constants")
    if c is None:
        l, n = m.n_links, m.n
        cG = np.zeros((l, n))
        for j in range(l):
            if m.constrained:
                cG[j] = m.cAB[j]
                if j > 0:
                    cG[j] -= m.cAE[j - 1]
                cG[j, m.theta_idx[j]] += 1.0
                if j > 0:
                    cG[j, m.theta_idx[j - 1]] -= 1.0
            else:
                cG[j, m.theta_idx[j]] = 1.0
        cpsi = np.zeros(n)
        if m.base_rotation:
            cpsi[0] = 1.0
        rows, coef = [], []
        E = encoder_matrix(m)
        p0 = 1 if m.base_rotation else 0
        for j in range(l):
            for vals, k in ((m.hub_inertia, 0), (m.joint_damping, 1)):
                if vals is not None and vals[j] != 0.0:
                    rows.append(E[p0 + j])
                    coef.append((float(vals[j]), 0.0) if k == 0 else (0.0, float(vals[j])))
        jrows = np.ascontiguousarray(np.array(rows, float).reshape(len(rows), n))
        jcoef = np.ascontiguousarray(np.array(coef, float).reshape(len(rows), 2).T)
        c = tuple(np.ascontiguousarray(a) for a in m.arrays()) + (cG, cpsi, jrows, jcoef)
        object.__setattr__(m, "_kernel_constants", c)   # frozen: a cache, not a field
    return c


def _planar(m: NLChain) -> tuple | None:
    """The arguments of ``flexsim.model.single_link_nl``'s kernel when the chain is one planar
    link (its own compiled kernel: the same equations, ~6x faster), else None; built once."""
    if not m.__dict__.get("_planar_ok", True):
        return None
    c = m.__dict__.get("_planar_constants")
    if c is None:
        from flexsim.model import single_link_nl as one

        if not one.applies(m.n_links, m.base_rotation, int(m.Nz[0]), m.points):
            object.__setattr__(m, "_planar_ok", False)
            return None
        N = int(m.Ny[0])
        hub = 0.0 if m.hub_inertia is None else float(m.hub_inertia[0])
        fr = 0.0 if m.joint_damping is None else float(m.joint_damping[0])
        c = one.constants(N, m.exact, m.gravity, m.panels, m.points, m.payload_mass,
                          m.payload_inertia, m.dPy[0, :, :N], m.wts[0], m.Qm[0], m.Fw[0],
                          m.cAB[0], m.cAE[0], m.phiBy[0, :N], m.K[0, :N, :N], m.C[0, :N, :N],
                          hub, fr)
        object.__setattr__(m, "_planar_constants", c)   # frozen: a cache, not a field
    return c


def general_kernel(m: NLChain) -> NLChain:
    """The same chain on the general kernel only (``_case``), never the planar single link's:
    the oracle of ``flexsim.model.single_link_nl`` in the tests and benchmarks."""
    from dataclasses import replace

    g = replace(m)
    object.__setattr__(g, "_planar_ok", False)
    return g


def _writable(a: np.ndarray) -> np.ndarray:
    """(B, n) C-contiguous, writable float64 (``kernel_policy.c_array``)."""
    return c_array(np.atleast_2d(a))


def evaluate(m: NLChain, y: np.ndarray, yd: np.ndarray) -> dict[str, np.ndarray]:
    """M (B, n, n), G (B, n), B (B, n, p), the gravity potential (B,) [J], the end point of
    the last link (B, 3) in F_ψ... inertial [m] and the tip deflections in each link's frame
    (B, l) in and out of plane, for y, ẏ (B, n); on the planar single link's kernel also
    ``records``, the log's values of ``integrate(records=True)`` (B, N_RECORD), else None."""
    y, yd = _writable(y), _writable(yd)
    B = y.shape[0]
    Ms = np.empty((B, m.n, m.n))
    Gs = np.empty((B, m.n))
    Bs = np.empty((B, m.n, m.n_joints))
    outs = np.zeros((B, 4 + 2 * m.n_links))
    one = _planar(m)
    recs = None
    if one is not None:
        from flexsim.model.single_link_nl import N_RECORD, batch

        recs = np.empty((B, N_RECORD))
        batch(*one, y, yd, Ms, Gs, Bs, outs, recs)
    else:
        _batch(*_scal(m), _constants(m), y, yd, Ms, Gs, Bs, outs)
    return {"M": Ms, "G": Gs, "B": Bs, "gravity": outs[:, 0], "end": outs[:, 1:4],
            "tip_deflection": outs[:, 4::2], "tip_deflection_out": outs[:, 5::2],
            "records": recs}


def accelerations(m: NLChain, y: np.ndarray, yd: np.ndarray, T: np.ndarray,
                  F: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """ÿ (B, n) from M ÿ = B T + F − G and the input power (B T + F)ᵀ ẏ (B,) [W]; joint
    torques T (B, p) [N m], further generalised forces F (B, n) (point torquers, Eq. 30).
    NaN rows where M is not positive definite.  Serial: the batches that pay for threads
    run through ``integrate``."""
    y, yd = _writable(y), _writable(yd)
    B = y.shape[0]
    T = _writable(np.broadcast_to(T, (B, m.n_joints)))
    F = np.zeros((B, m.n)) if F is None else _writable(np.broadcast_to(F, (B, m.n)))
    acc = np.empty_like(y)
    pw = np.empty(B)
    one = _planar(m)
    if one is not None:
        from flexsim.model.single_link_nl import accel_batch

        accel_batch(*one, y, yd, T, F, acc, pw)
    else:
        _accel_batch(*_scal(m), _constants(m), y, yd, T, F, acc, pw)
    return acc, pw


# --- whole integration ---------------------------------------------------------------------
#
# ``integrate`` runs rk4.integrate(NLChainPlant(m).dynamics(torque), ...) in one compiled
# call: the RK4 steps and stages, the open-loop joint torques evaluated inside by the packed
# profiles of ``flexsim.model.chain_numba`` (``pack_inputs``, ``_joint_torques``: sine,
# versine, bang-bang with per-case A and T, the branch chosen by the step midpoint, tables,
# none), the accelerations and the work row by ``_accel_case`` (what ``accelerations``
# runs), the records and the divergence checks every max(record_every, 50) steps and at the
# last step — the operations of the numpy path in its order, so the two agree to round-off
# (sin/cos of the profiles from libm where numpy may use its own).


def _run(lo: int, hi: int, x0: np.ndarray, steps: tuple, profiles: tuple, scal: tuple,
         arrs: tuple, X: np.ndarray, done: np.ndarray) -> None:
    """The cases lo <= b < hi, in order (``run_cases`` runs chunks of them on threads);
    packed as ``chain_numba.run_compiled(..., packed=True)`` passes them: steps = (dt,
    n_steps, re, chk, ca, cc, cb1, cb2), the six arrays of the profiles, scal =
    ``_scal``.  This wrapper (Python: one call per chunk, on its thread) allocates the
    scratch (the workspace: this thread's, ``_scratch``); the compiled loops
    (``_run_cases``) count no references (``kernel_policy.BORROWED``, as
    ``single_link_nl.run``)."""
    n = scal[0]
    S = x0.shape[1]
    p = profiles[0].shape[0]
    ws = _scratch(scal, arrs, p)
    _run_cases(*_address(scal, arrs, ws), lo, hi, x0, steps, profiles, scal, arrs, X, done, ws,
               np.empty((4, S)), np.empty(n), np.empty(p), np.zeros(n))


@njit(cache=True, nogil=True, **BORROWED)
def _run_cases(addr, tok, lo, hi, x0, steps, profiles, scal, arrs, X, done, ws, buf, ydd, Tq,
               Fx):
    """rk4.integrate of the plant's dynamics for the cases lo <= b < hi, records into
    X[:, b]; done[b] the steps completed (``_run``'s loops, in its scratch: ws
    ``_workspace``, buf (4, S) the state, stage state, RK4 sum and stage derivative);
    ``_case`` called at addr, tok (``by_address``: not linked in)."""
    dt, n_steps, re, chk, ca, cc, cb1, cb2 = steps
    kinds, PA, PT, tab_ptr, tab_t, tab_v = profiles
    n, l, base, exact, constrained, g, P, G, mp, Jp = scal
    S = x0.shape[1]
    x, xs, acc, kb = buf[0], buf[1], buf[2], buf[3]
    y_s, yd_s = xs[:n], xs[n:2 * n]
    half = 0.5 * dt
    for b in range(lo, hi):
        ci = b if PA.shape[1] > 1 else 0
        for i in range(S):
            x[i] = x0[b, i]
            X[0, b, i] = x[i]
        done[b] = n_steps
        for s in range(1, n_steps + 1):
            t = (s - 1) * dt
            tm = t + half
            for i in range(S):
                xs[i] = x[i]
            for stg in range(4):
                ts = t if stg == 0 else (t + half if stg < 3 else t + dt)
                _joint_torques(ci, ts, tm, kinds, PA, PT, tab_ptr, tab_t, tab_v, Tq)
                pw = _accel_case(addr, tok, n, l, base, exact, constrained, g, P, G, mp, Jp,
                                 arrs, y_s, yd_s, Tq, Fx, ydd, ws)
                for i in range(n):
                    kb[i] = xs[n + i]
                    kb[n + i] = ydd[i]
                kb[2 * n] = pw
                rk4_stage(stg, x, xs, acc, kb, ca, cc, cb1, cb2)
            if not record_and_check(s, re, chk, n_steps, x, X, b, done):
                break


def _lanes_for(B: int, n_steps: int, n: int) -> bool:
    """Whether a batch of B cases of the planar single link (n coordinates) runs in lanes
    (``flexsim.model.single_link_lanes.use_lanes``: the same bits per case)."""
    from flexsim.model.single_link_lanes import use_lanes

    return use_lanes(B, n_steps, n)


def _chain_lanes_for(B: int, n_steps: int) -> bool:
    """Whether a batch of B cases of the general chain runs in lanes
    (``flexsim.model.chain_lanes.use_lanes``: the same bits per case)."""
    from flexsim.model.chain_lanes import use_lanes

    return use_lanes(B, n_steps)


def integrate(m: NLChain, torque, x0: np.ndarray, dt: float, n_steps: int,
              record_every: int = 1, parallel: bool | None = None, records: bool = False,
              cases: tuple[NLChain, ...] | None = None):
    """``flexsim.rk4.integrate(NLChainPlant(m).dynamics(torque), x0.T, dt, n_steps,
    record_every)`` and the torque records of ``simulate_chain.run_plant_batch`` in one
    compiled call.

    x0 (B, 2n+1); ``torque`` a ``JointInputs`` of sine / versine / bang-bang / table /
    no-input profiles (one per joint, or one for all).  Returns (t (R,), X (R, B, 2n+1),
    tau (R, Bt, p), n_done) with the records cut after a non-finite state as
    ``rk4.integrate`` cuts them (``flexsim.model.chain_numba.integrate``'s tuple).  None where
    it does not apply (another torque, inconsistent sizes): the caller steps the plant's
    dynamics.  ``parallel``: threads over
    cases; None chooses by ``use_parallel``.  With ``records`` a fifth element: the log's
    values of every record that need the terms (R, B, ``single_link_nl.N_RECORD``), made by
    the integration itself on the planar single link's kernel, else None.  There a batch of
    at least ``single_link_lanes.MIN_CASES`` cases runs in lanes (``run_lanes``: each case
    the bits of its run alone; ``use_lanes``); a single run never does.  On the general
    kernel likewise a batch of at least ``chain_lanes.MIN_CASES`` cases
    (``chain_lanes.run_lanes``, ``chain_lanes.use_lanes``; threaded chunks in whole blocks).
    ``cases``: one planar single link per case of x0, m the first (a sweep's batch over link
    data: each case's node weights, K, C, gravity, payload inertia, hub and friction its own,
    ``single_link_lanes.PER_CASE``; the rest shared, ``single_link_lanes.shared_key``, else
    ValueError): always in lanes, each case the bits of its run alone."""
    from flexsim.model.chain_numba import run_compiled

    one = _planar(m)
    if cases is not None:
        consts = [_planar(c) for c in cases]
        if (one is None or any(c is None for c in consts) or np.ndim(x0) != 2
                or len(consts) != np.shape(x0)[0]):
            raise ValueError("per-case arms need one planar single link per case")
        from flexsim.model.single_link_lanes import shared_key

        key = shared_key(*one)
        if any(shared_key(*c) != key for c in consts):
            raise ValueError("per-case arms differ beyond single_link_lanes.PER_CASE")
    if one is not None:
        from flexsim.model.single_link_nl import N_RECORD, run

        kernel, align, per = run, 1, None
        if cases is not None or (np.ndim(x0) == 2
                                 and _lanes_for(np.shape(x0)[0], n_steps, m.n)):
            from flexsim.model.single_link_lanes import LANES as align
            from flexsim.model.single_link_lanes import per_case
            from flexsim.model.single_link_lanes import run_lanes as kernel

            per = per_case(consts if cases is not None else [one])
        n_rec = int(n_steps) // max(int(record_every), 1) + 1
        O = np.empty((0, 0, N_RECORD))

        def args(B):
            nonlocal O
            O = np.empty((n_rec, B, N_RECORD)) if records else O
            return (*one, O) if per is None else (*one, per, O)

        res = run_compiled(kernel, torque, x0, m.n, m.n_joints, dt, n_steps, record_every,
                           parallel, use_parallel, args, packed=True, align=align)
        if res is None or not records:
            return res
        return (*res, O[:res[0].size])
    kernel, align = _run, 1
    if np.ndim(x0) == 2 and _chain_lanes_for(np.shape(x0)[0], n_steps):
        from flexsim.model.chain_lanes import LANES as align
        from flexsim.model.chain_lanes import run_lanes as kernel
    res = run_compiled(kernel, torque, x0, m.n, m.n_joints, dt, n_steps, record_every,
                       parallel, use_parallel, lambda B: (_scal(m), _constants(m)), packed=True,
                       align=align)
    return res if res is None or not records else (*res, None)


def stiffness_matrix(m: NLChain) -> np.ndarray:
    """The block-diagonal elastic stiffness (n, n) of all links (Eq. 41)."""
    K = np.zeros((m.n, m.n))
    for j in range(m.n_links):
        o, N = int(m.qoff[j]), int(m.Ny[j] + m.Nz[j])
        K[o:o + N, o:o + N] = m.K[j, :N, :N]
    return K


def frequencies(m: NLChain, y: np.ndarray) -> np.ndarray:
    """Elastic frequencies [rad/s] linearised at rest at configuration y (n,), joints free,
    no gravity stiffness (as ``flexsim.build_chain.chain_frequencies``).  Kept per chain and
    configuration (the monitors ask for every case of a sweep on one arm; a copy is
    returned)."""
    y = np.atleast_2d(np.asarray(y, float))
    w = m.__dict__.get("_frequencies", {}).get(y.tobytes())
    return (mass_and_frequencies(m, y)[1] if w is None else w.copy())


def mass_and_frequencies(m: NLChain, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M(y) (n, n) at rest at configuration y (1, n) and ``frequencies``' elastic
    frequencies [rad/s] from it: one evaluation (a build's start check needs both; it
    evaluated M twice, ~0.3 ms of every case of a sweep over link data); the frequencies
    kept as ``frequencies`` keeps them."""
    M, w = masses_and_frequencies([m], y)
    return M[0], w[0]


def masses_and_frequencies(ms: list[NLChain], y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``mass_and_frequencies`` of chains of one structure at one configuration y (1, n): M
    (B, n, n) and the frequencies (B, N), one eigen solve for all (each chain's the bits of
    its own; a sweep's arms over link data, issue 26), kept per chain as ``frequencies``
    keeps them."""
    y = np.atleast_2d(np.asarray(y, float))
    yd = np.zeros_like(y)
    M = np.stack([evaluate(m, y, yd)["M"][0] for m in ms])
    lam = eigvalsh_pair(np.stack([stiffness_matrix(m) for m in ms]), M)
    w = np.sqrt(np.clip(lam[:, ms[0].n_joints:], 0.0, None))
    key = y.tobytes()
    for m, wb in zip(ms, w):
        cache = m.__dict__.setdefault("_frequencies", {})   # (``frequencies``' cache)
        if len(cache) > 64:
            cache.clear()
        cache[key] = wb
    return M, w.copy()


def encoder_matrix(m: NLChain) -> np.ndarray:
    """E (p, n): the encoder readings q = E y, [ψ?, γ_1, .., γ_l] (Eq. 27; with the
    orientation constraints γ_j is exactly the joint's rotation).  Made once per chain (a
    copy returned)."""
    E = m.__dict__.get("_encoder_matrix")
    if E is None:
        E = _encoder_matrix(m)
        object.__setattr__(m, "_encoder_matrix", E)
    return E.copy()


def _encoder_matrix(m: NLChain) -> np.ndarray:
    p0 = 1 if m.base_rotation else 0
    E = np.zeros((m.n_joints, m.n))
    if p0:
        E[0, 0] = 1.0
    for j in range(m.n_links):
        E[p0 + j] += m.cAB[j]
        E[p0 + j, m.theta_idx[j]] += 1.0
        if j > 0:
            E[p0 + j] -= m.cAE[j - 1]
            E[p0 + j, m.theta_idx[j - 1]] -= 1.0
    return E


def modal_index(m: NLChain) -> np.ndarray:
    """The coordinates of y that are modal (link 1 in-plane, out-of-plane, link 2, ...)."""
    return np.concatenate([np.arange(int(o), int(o + ny + nz)) for o, ny, nz in
                           zip(m.qoff, m.Ny, m.Nz)]).astype(int)


def first_use_compiles(stepped: bool = False, planar: bool = False) -> bool:
    """True when the nonlinear chain's kernel of a run is not in numba's disk cache yet (a
    first run on this machine compiles it: ~5 s for the planar single link's, 20-60 s for
    the general one): the whole integration, or with ``stepped`` the accelerations a
    Python-stepped run (a closed loop) calls; ``planar``: the planar single link's kernel
    (``_planar``)."""
    if planar:
        from flexsim.model import single_link_nl as one

        return not_cached(one.terms, one.terms_batch,
                          one._accel_rows if stepped else one._run_cases)
    return not_cached(_case, _terms, *(() if stepped else (_run_cases,)))
