"""Serial chains of flexible links by substructure synthesis (Eqs. 1-22, 31-53).

Each link j has its own body ("shadow") frame: link 1 at the pin, links j ≥ 2 at the mass centre
of the undeformed link (Eqs. 42-47).  In its frame a material point at x sits at

    p_j(x) = x e1 + Σ_c d_c φ_c(x) q_c − ½ e1 Σ_cd G_cd(x) q_c q_d            (Eqs. 35-37, 44-45)

with d_c = e2 for in-plane and e3 for out-of-plane modes.  The joint constraints (Eqs. 12, 50)
eliminate the frame positions R_j: in the frame F_ψ that turns with the base angle ψ about the
vertical y axis,

    r_j(x) = Σ_{i<j} R_z(θ_i) [p_i(E_i) − p_i(B_i)] + R_z(θ_j) [p_j(x) − p_j(B_j)],

absolute frame angles θ_i about z (DESIGN.md conventions), inertial r = R_y(ψ) r_F.

Kinetic energy, truncated as the paper does ("retaining terms only up to quadratic in modal
coordinates", Eq. 38): split r = r⁽⁰⁾ + r⁽¹⁾ + r⁽²⁾ by degree in q.  The Lagrangian
K = ½ Σ_{p+s≤2} ∫ ṙ⁽ᵖ⁾·ṙ⁽ˢ⁾ dm gives, because d/dt ∂r⁽ᵖ⁾/∂y_a = ∂ṙ⁽ᵖ⁾/∂y_a,

    Σ_j Σ_{p+s≤2} ∫ (∂r⁽ᵖ⁾/∂y_a) · r̈⁽ˢ⁾ dm  +  ∂V/∂y_a  =  (B T)_a           (Eqs. 18, 22)

— a Kane form of the truncated Lagrange equations, M(y) ÿ + G(y, ẏ) = B T.  Every integral
over a link reduces to the modal integrals of that link, computed once (Eqs. 39, 41, 47, 49):
position terms are expanded on the "slots" 1 (orders 0, 1, 2), x, φ_c and the contracted
foreshortening terms, whose Gram matrix holds m, ∫x dm, ∫x² dm, t_c, f_c, m_cd, e_cd, h_cd.
No formula is expanded by hand for a particular arm.

As the paper does below Eq. 49, the orientation constraints of Eq. 13 are dispensed with: only
the displacement constraint of Eq. 50 couples the links.  An elbow therefore carries link 1's
tip translation into link 2 but not link 1's out-of-plane tip slope (no out-of-plane bending
moment crosses the joint), and the in-plane slope is absorbed by the revolute joint as it should.

A payload (point mass at the end E of the last link) adds a Dirac mass to that link's
integrals; its rotary inertia J acts about the joint axis: ½ J (θ̇_l + φ'_y(E)·q̇_y)².

A hub (``links[j].hub_inertia`` J_h, the motor's rotor and gearbox reflected to joint j) has
½ J_h q̇_j² on the encoder rate q̇_j = g_j·ẏ of Eq. 27 (joint 1: the root's rotation
θ̇_1 + φ'_y(B_1)·q̇_y; j ≥ 2: link j relative to link j−1's end, as a geared drive reflects its
rotor), a constant rank-one term J_h g_j g_jᵀ of M.  Joint friction
(``links[j].joint_damping`` c) is the torque −c q̇_j on the encoder rate of Eq. 27 (acting like
the joint torque T_j), a constant term c g_j g_jᵀ ẏ of G with q̇_j = g_j·ẏ
(``flexsim.model.chain_fast.joint_rows``).

Generalised forces (Eq. 21-22): the torque T_j of joint j acts about z on link j at B_j and
oppositely on link j−1 at E_{j−1}; the material rotation about z at x is θ + φ'_y(x)·q_y.  The
base torque T_ψ acts about y on link 1 at the pin, where the material rotation about y is
ψ − cos θ_1 φ'_z(0)·q_z.

Shapes: batch-first, y (B, n) = [ψ?, θ_1..θ_l, q_1 (in-plane, then out-of-plane), q_2, ...].
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields, replace

import numpy as np

from flexsim.model.beam import BeamModes, gauss_legendre, pair_index, remember
from flexsim.model.chain_fast import input_matrix  # noqa: F401  (Eq. 22, used here)
from flexsim.model.energy import relative_kinetic
from flexsim.model.integrals import G as G_of
from flexsim.model.linalg import eigvalsh_pair


@dataclass(frozen=True)
class LinkIntegrals:
    """Modal integrals of one link with in-plane and out-of-plane modes, payload included.

    N = N_y + N_z modes; vectors (N,), matrices (N, N); ``dirs`` (N, 3) the direction of each
    mode in the link frame.  x_B, x_E: frame coordinates of the joint end and the free end.
    """

    N_y: int
    N_z: int
    length: float
    mass: float        # ∫ dm (with payload)
    S1: float          # ∫ x dm
    I0: float          # ∫ x² dm
    t: np.ndarray      # ∫ φ_c dm
    f: np.ndarray      # ∫ x φ_c dm
    m: np.ndarray      # ∫ φ_c φ_d dm (full, in-plane × out-of-plane included)
    e: np.ndarray      # ∫ G_cd dm
    h: np.ndarray      # ∫ x G_cd dm
    k: np.ndarray      # stiffness
    c: np.ndarray      # damping 2 ζ ω_c δ_cd
    dirs: np.ndarray
    x_B: float
    x_E: float
    phi_B: np.ndarray
    phi_E: np.ndarray
    slope_B: np.ndarray  # φ'_c at B
    slope_E: np.ndarray
    G_B: np.ndarray
    G_E: np.ndarray
    J_payload: float   # payload rotary inertia about the joint axis [kg m²]
    J_hub: float = 0.0     # hub (rotor) inertia at the joint end B, turning with the root [kg m²]
    c_joint: float = 0.0   # viscous friction of the joint at B [N m s/rad]


def link_integrals(modes_y: BeamModes, modes_z: BeamModes | None, EI_out: float | None,
                   damping: float = 0.0, payload_mass: float = 0.0,
                   payload_inertia: float = 0.0, stiffening: bool = True,
                   hub_inertia: float = 0.0, joint_damping: float = 0.0) -> LinkIntegrals:
    """Modal integrals of one link (Eqs. 39, 41, 47, 49) for the chain engine; the hub inertia
    and joint friction of its joint are carried along (``flexsim.model.chain_fast.joint_rows``:
    they enter M and G as constant terms, not the link's integrals).  Only k (Eq. 41) and the
    modal damping read EI: the rest is made once per mode shapes and payload (``_unit``:
    ``beam_modes`` shares the shapes of every EI), so that a sweep over EI integrates each
    link once; the same bits."""
    my = modes_y
    mz = modes_z if modes_z is not None and modes_z.n else None
    args = (payload_mass, payload_inertia, stiffening, hub_inertia, joint_damping)
    scaled = my.unit is not None and (mz is None or mz.unit is not None)
    if my.coef.flags.writeable or (mz is not None and mz.coef.flags.writeable):
        unit, d2, m_bare = _unit(my, mz, *args)      # (modes built by hand: not remembered)
    else:
        anchors = (my.coef,) if mz is None else (my.coef, mz.coef)
        key = (my.shape, my.length, my.mass_per_length, my.x0,
               None if mz is None else (mz.shape, mz.x0), *args)
        make = _scaled_unit if scaled else _unit
        unit, d2, m_bare = remember(_UNITS, anchors, key, lambda: make(my, mz, *args))
    Ny = my.n
    N = unit.m.shape[0]
    k = np.zeros((N, N))
    if scaled:      # k = EI/(m L⁴) k̂ (``_scaled_unit``: d2 holds k̂ and 1/(m L⁴) per direction)
        k_hat, s = d2[0]
        k[:Ny, :Ny] = (my.EI * s) * k_hat
        if mz:
            k_hat, s = d2[1]
            k[Ny:, Ny:] = (float(EI_out) * s) * k_hat
    else:
        d2yw, d2y = d2[0]
        k[:Ny, :Ny] = my.EI * d2yw @ d2y.T
        if mz:
            d2zw, d2z = d2[1]
            k[Ny:, Ny:] = float(EI_out) * d2zw @ d2z.T
    omega = np.sqrt(np.clip(np.diag(k) / np.diag(m_bare), 0, None)) if N else np.zeros(0)
    return replace(unit, k=k, c=np.diag(2.0 * damping * omega))


@functools.lru_cache(maxsize=256)
def _dimensionless(key_y: tuple, key_z: tuple | None, stiffening: bool,
                   ) -> tuple[LinkIntegrals, tuple, np.ndarray]:
    """``_unit`` of the dimensionless functions (``beam.unit_shapes``: unit length, mass per
    length and EI), without payload, hub or joint friction; k̂ = ∫ φ̂''φ̂'' dξ per direction."""
    from flexsim.model.beam import unit_shapes

    uy = unit_shapes(*key_y)
    uz = unit_shapes(*key_z) if key_z is not None else None
    I, d2, m_bare = _unit(uy, uz, 0.0, 0.0, stiffening, 0.0, 0.0)
    k_hat = tuple(w_ @ d_.T for w_, d_ in d2)
    for a in k_hat:
        a.setflags(write=False)
    return I, k_hat, m_bare



def _with_payload(mp: float, hi: float, pe: np.ndarray, same: np.ndarray, G_E: np.ndarray,
                  mass: float, S1: float, I0: float, t: np.ndarray, f: np.ndarray,
                  m_modal: np.ndarray, e: np.ndarray, h: np.ndarray) -> tuple:
    """A link's integrals with the payload mass mp at its free end x_E = hi (its functions
    pe and G_E there; ``same`` the directions' Gram matrix): mass, S1, I0, t, f, m, e, h."""
    return (mass + mp, S1 + mp * hi, I0 + mp * hi**2, t + mp * pe, f + mp * hi * pe,
            m_modal + mp * (np.outer(pe, pe) * same), e + mp * G_E, h + mp * hi * G_E)

def _scaled_unit(my: BeamModes, mz: BeamModes | None, payload_mass: float,
                 payload_inertia: float, stiffening: bool, hub_inertia: float,
                 joint_damping: float) -> tuple[LinkIntegrals, tuple, np.ndarray]:
    """``_unit`` of modes made by ``beam_modes``: the dimensionless link's integrals
    (``_dimensionless``) scaled by powers of m and L (ξ = x/L, φ = φ̂/√(mL)), as
    ``flexsim.model.integrals.scaled_integrals`` scales the single link's:

        mass = m L,  S1 = m L² Ŝ1,  I0 = m L³ Î0,  t = √(mL) t̂,  f = L √(mL) f̂,  m = m̂,
        e = ê/L,  h = ĥ,  x_B, x_E = L ξ_B, L ξ_E,  φ = φ̂/√(mL),  φ' = φ̂'/(L √(mL)),
        G = Ĝ/(m L²),  k = EI/(m L⁴) k̂ (``link_integrals``),

    then the payload's share added as ``_unit`` adds it (``_scaled_rows`` with one link).  In
    ``d2``: (k̂, 1/(m L⁴)) per direction."""
    U, k_hat, m_bare = _dimensionless(my.unit, None if mz is None else mz.unit, stiffening)
    L, rho = my.length, my.mass_per_length
    out = _scaled_rows(U, np.array([L]), np.array([rho]), payload_mass, payload_inertia,
                       hub_inertia, joint_damping)[0]
    s = 1.0 / (rho * L * L * L * L)
    return out, tuple((kh, s) for kh in k_hat), m_bare


def _scaled_rows(U: LinkIntegrals, L: np.ndarray, rho: np.ndarray, payload_mass: float,
                 payload_inertia: float, hub_inertia: float, joint_damping: float,
                 k: np.ndarray | None = None, c: np.ndarray | None = None,
                 finite: bool = False, index: np.ndarray | None = None,
                 ) -> list[LinkIntegrals] | None:
    """``_scaled_unit``'s integrals of links of the dimensionless integrals U, lengths L and
    masses per length rho (U,) each, in one evaluation: elementwise the operations of one link,
    so each link's numbers are the bits of its own; read-only arrays (rows of shared (U, ...)
    arrays).  ``index`` (B,): the (L, rho) of each of B links (None: one link per entry), whose
    k, c (B, N, N) are their own (None: empty), every other array the row's object (links that
    differ in EI only share them: a batch pickles each once).  With ``finite``: None where a
    number is not finite."""
    n_pairs = L.size
    mL = rho * L
    root = np.sqrt(mL)
    amp = 1.0 / root
    gs = 1.0 / (mL * L)
    mass, S1, I0 = mL * U.mass, (mL * L) * U.S1, (mL * L * L) * U.I0
    t, f = root[:, None] * U.t, (L * root)[:, None] * U.f
    m_modal = np.broadcast_to(U.m, (n_pairs, *U.m.shape))
    e, h = U.e / L[:, None, None], np.broadcast_to(U.h, (n_pairs, *U.h.shape))
    hi = L * U.x_E
    phi_E, slope_E = amp[:, None] * U.phi_E, (amp / L)[:, None] * U.slope_E
    G_E = gs[:, None, None] * U.G_E
    if payload_mass:            # (``_with_payload``'s operations, per link)
        mp = payload_mass
        same = U.dirs @ U.dirs.T
        mass, S1, I0 = mass + mp, S1 + mp * hi, I0 + mp * hi**2
        t, f = t + mp * phi_E, f + (mp * hi)[:, None] * phi_E
        m_modal = m_modal + mp * ((phi_E[:, :, None] * phi_E[:, None, :]) * same)
        e, h = e + mp * G_E, h + (mp * hi)[:, None, None] * G_E
    phi_B, slope_B = amp[:, None] * U.phi_B, (amp / L)[:, None] * U.slope_B
    G_B = gs[:, None, None] * U.G_B
    index = np.arange(n_pairs) if index is None else index
    if k is None:
        k = c = np.broadcast_to(np.zeros((0, 0)), (index.size, 0, 0))
    arrays = (t, f, m_modal, e, h, phi_B, phi_E, slope_B, slope_E, G_B, G_E, k, c)
    if finite and not all(np.isfinite(a).all() for a in (mass, S1, I0, hi, *arrays)):
        return None
    for a in arrays:
        if a.flags.writeable:
            a.setflags(write=False)
    rows = [dict(length=Lb, mass=mb, S1=sb, I0=ib, t=t[r], f=f[r], m=m_modal[r], e=e[r],
                 h=h[r], x_B=xb, x_E=he, phi_B=phi_B[r], phi_E=phi_E[r], slope_B=slope_B[r],
                 slope_E=slope_E[r], G_B=G_B[r], G_E=G_E[r])
            for r, (Lb, mb, sb, ib, xb, he) in enumerate(zip(
                L.tolist(), mass.tolist(), S1.tolist(), I0.tolist(), (L * U.x_B).tolist(),
                hi.tolist()))]
    return [LinkIntegrals(N_y=U.N_y, N_z=U.N_z, k=k[b], c=c[b], dirs=U.dirs,
                          J_payload=float(payload_inertia), J_hub=float(hub_inertia),
                          c_joint=float(joint_damping), **rows[r])
            for b, r in enumerate(index.tolist())]


def scaled_link_integrals(modes: list[BeamModes], damping: float, payload_mass: float = 0.0,
                          payload_inertia: float = 0.0, stiffening: bool = True,
                          hub_inertia: float = 0.0, joint_damping: float = 0.0,
                          ) -> list[LinkIntegrals] | None:
    """``link_integrals(mo, None, None, damping, ...)`` of each in-plane mode set of
    ``modes`` (``beam_modes``' of one shape, count and load ratios: one ``unit`` key; their
    own L, m and EI), in one evaluation, each the bits of its own call (issue 26: a sweep's
    arms over link data); None where a number of any is not finite."""
    key = modes[0].unit
    if key is None or any(mo.unit != key for mo in modes):
        raise ValueError("scaled_link_integrals needs modes of one unit key")
    U, k_hat, m_bare = _dimensionless(key, None, stiffening)
    L = np.array([mo.length for mo in modes])
    rho = np.array([mo.mass_per_length for mo in modes])
    EI = np.array([mo.EI for mo in modes])
    Lu, rhou, index, _ = pair_index(L, rho)
    s = 1.0 / (rho * L * L * L * L)                 # (``_scaled_unit``, ``link_integrals``)
    k = (EI * s)[:, None, None] * k_hat[0]
    N = k.shape[1]
    omega = (np.sqrt(np.clip(np.diagonal(k, axis1=1, axis2=2) / np.diag(m_bare), 0, None))
             if N else np.zeros((L.size, 0)))
    c = np.zeros_like(k)
    i = np.arange(N)
    c[:, i, i] = 2.0 * damping * omega
    return _scaled_rows(U, Lu, rhou, payload_mass, payload_inertia, hub_inertia,
                        joint_damping, k, c, finite=True, index=index)


#: the EI-free integrals of the latest mode shapes (``_unit``; ``beam.remember``)
_UNITS: dict[tuple, tuple] = {}


def _unit(my: BeamModes, mz: BeamModes | None, payload_mass: float, payload_inertia: float,
          stiffening: bool, hub_inertia: float, joint_damping: float,
          ) -> tuple[LinkIntegrals, tuple, np.ndarray]:
    """``link_integrals`` without EI: the integrals (k and c empty), φ'' times the weights and
    φ'' at the nodes per direction (k = EI (φ''w) φ''ᵀ, ``link_integrals``) and the modal mass
    before the payload's share (what the modal damping reads)."""
    lo, hi = my.x_range
    Ny, Nz = my.n, (mz.n if mz else 0)
    N = Ny + Nz
    n_q = max(Ny, Nz)
    x, w = gauss_legendre(my, n_q)
    rho = my.mass_per_length

    def stack(fn):
        parts = [fn(my)] + ([fn(mz)] if mz else [])
        return np.concatenate(parts, axis=0) if parts else np.zeros((0,))

    phi = stack(lambda mo: mo.phi(x))
    d1 = stack(lambda mo: mo.phi(x, 1))
    dirs = np.zeros((N, 3))
    dirs[:Ny, 1] = 1.0
    dirs[Ny:, 2] = 1.0
    same = dirs @ dirs.T  # G couples slopes of the same direction only
    S = 0.5 * rho * (np.where(x >= 0, hi, lo) ** 2 - x**2)
    P = np.where(x >= 0, rho * (hi - x), -rho * (x - lo))
    ends = np.array([lo, hi])
    phi_ends = stack(lambda mo: mo.phi(ends))
    slope_ends = stack(lambda mo: mo.phi(ends, 1))

    def G_at(xx: float) -> np.ndarray:
        out = np.zeros((N, N))
        out[:Ny, :Ny] = G_of(my, xx)[0]
        if mz:
            out[Ny:, Ny:] = G_of(mz, xx)[0]
        return out

    d2 = [(d2_ * w, d2_) for d2_ in [my.phi(x, 2)] + ([mz.phi(x, 2)] if mz else [])]
    m_modal = rho * (phi * w) @ phi.T
    m_bare = m_modal
    e = same * ((d1 * (P * w)) @ d1.T)
    h = same * ((d1 * (S * w)) @ d1.T)
    G_B, G_E = G_at(lo), G_at(hi)
    if not stiffening:
        e, h, G_B, G_E = (np.zeros_like(a) for a in (e, h, G_B, G_E))
    mass, S1, I0 = rho * (hi - lo), rho * (hi**2 - lo**2) / 2, rho * (hi**3 - lo**3) / 3
    t, f = rho * phi @ w, rho * phi @ (x * w)
    if payload_mass:
        mass, S1, I0, t, f, m_modal, e, h = _with_payload(
            payload_mass, hi, phi_ends[:, 1], same, G_E, mass, S1, I0, t, f, m_modal, e, h)
    for a in (t, f, m_modal, m_bare, e, h, dirs, phi_ends, slope_ends, G_B, G_E,
              *(a_ for pair in d2 for a_ in pair)):
        a.setflags(write=False)           # shared by every EI of these shapes
    return LinkIntegrals(
        N_y=Ny, N_z=Nz, length=my.length, mass=mass, S1=S1, I0=I0, t=t, f=f, m=m_modal, e=e,
        h=h, k=np.zeros((0, 0)), c=np.zeros((0, 0)), dirs=dirs, x_B=lo, x_E=hi,
        phi_B=phi_ends[:, 0], phi_E=phi_ends[:, 1], slope_B=slope_ends[:, 0],
        slope_E=slope_ends[:, 1], G_B=G_B, G_E=G_E, J_payload=float(payload_inertia),
        J_hub=float(hub_inertia), c_joint=float(joint_damping)), tuple(d2), m_bare


# --- the assembled model --------------------------------------------------------------------

@dataclass(frozen=True)
class ChainLinkArrays:
    """One link's integrals stacked over the batch (leading axis B or 1) plus its slot data."""

    N_y: int
    N_z: int
    L: np.ndarray          # (B,)
    x_B: np.ndarray
    x_E: np.ndarray
    dirs: np.ndarray       # (N, 3)
    W: np.ndarray          # (B, K, K) slot Gram matrix (order-truncated)
    gw: np.ndarray         # (B, K) gravity weights of the slots
    e: np.ndarray
    h: np.ndarray
    k: np.ndarray
    c: np.ndarray
    phi_B: np.ndarray      # (B, N)
    phi_E: np.ndarray
    slope_B: np.ndarray
    slope_E: np.ndarray
    G_B: np.ndarray        # (B, N, N)
    G_E: np.ndarray
    J_payload: np.ndarray  # (B,)
    q_index: np.ndarray    # coordinates of this link's modes in y
    J_hub: np.ndarray | None = None    # (B,) hub inertia at the joint [kg m²]
    c_joint: np.ndarray | None = None  # (B,) joint friction [N m s/rad]

    @property
    def N(self) -> int:
        return self.N_y + self.N_z


#: a ``ChainModel`` field made on first use (``ChainModel.__post_init__``)
_LAZY = object()


@dataclass(frozen=True)
class ChainModel:
    """Constant data of M(y) ÿ + G(y, ẏ) = B T for a batch of chains of one structure."""

    links: tuple[ChainLinkArrays, ...]
    base_rotation: bool
    gravity: np.ndarray    # (B,) g [m/s²] acting along −y (0 in a horizontal plane)
    n: int                 # coordinates
    psi_index: int | None
    theta_index: np.ndarray  # (l,)
    n_joints: int          # p: ψ (if any) and one per link
    K_total: int           # slots of all links
    W: np.ndarray          # (B, K, K) block-diagonal slot Gram matrix of all links
    gw: np.ndarray         # (B, K) gravity weights of the slots
    terms: tuple           # TermTable per link
    slot_offsets: np.ndarray  # first global slot of each link
    invariants: object = _LAZY  # flexsim.model.chain_fast.Invariants (made on first use)
    packed: object = _LAZY      # flexsim.model.chain_numba.pack(...) (made on first use)

    @property
    def n_modes(self) -> int:
        return self.n - len(self.links) - (1 if self.base_rotation else 0)

    def __post_init__(self) -> None:
        # ``invariants`` and ``packed`` left out are made on first use (``__getattr__``): a
        # nonlinear chain's run reads this model's layout only (its own kernel integrates), so
        # its build does not pay for the paper chain's dynamics data (issue 26); given (None
        # included: the numpy path, as the tests ask for it), they are kept
        for name in ("invariants", "packed"):
            if self.__dict__.get(name, _LAZY) is _LAZY:
                self.__dict__.pop(name, None)

    def __getattr__(self, name: str):
        """``invariants`` (``chain_fast.precompute``) and ``packed`` (``chain_numba.pack``),
        made on first use and kept (the model is frozen: a cache, set once)."""
        if name == "invariants":
            from flexsim.model.chain_fast import precompute

            value = precompute(self)
        elif name == "packed":
            from flexsim.model.chain_numba import pack

            value = pack(self, self.invariants)
        else:
            raise AttributeError(name)
        object.__setattr__(self, name, value)
        return value


# (the class-level defaults would shadow ``__getattr__``)
del ChainModel.invariants, ChainModel.packed


# slot layout per link: 0,1,2 = basis 1 of order 0,1,2; 3 = basis x; 4..4+N-1 = φ_c; then
# we (foreshortening paired with basis 1) and wh (paired with basis x)
def _slot_grams(Is: list[LinkIntegrals]) -> tuple[np.ndarray, np.ndarray]:
    """W (B, K, K) and gw (B, K) of links of one structure (``chain_model``), the integrals
    copied into their slots (one assignment per slot pair for all links)."""
    I = Is[0]
    N = I.m.shape[0]
    K = 6 + N
    B = len(Is)
    mass = np.array([x.mass for x in Is], float)
    S1 = np.array([x.S1 for x in Is], float)
    I0 = np.array([x.I0 for x in Is], float)
    t = np.stack([x.t for x in Is]) if N else np.zeros((B, 0))
    f = np.stack([x.f for x in Is]) if N else np.zeros((B, 0))
    W = np.zeros((B, K, K))
    order = np.array([0, 1, 2, 0] + [1] * N + [2, 2])
    for p in range(3):
        for r in range(3):
            if p + r <= 2:
                W[:, p, r] = mass
        W[:, p, 3] = W[:, 3, p] = S1
        if p + 1 <= 2:
            W[:, p, 4:4 + N] = t
            W[:, 4:4 + N, p] = t
    W[:, 3, 3] = I0
    W[:, 3, 4:4 + N] = W[:, 4:4 + N, 3] = f
    W[:, 4:4 + N, 4:4 + N] = np.stack([x.m for x in Is]) if N else 0.0
    W[:, 0, K - 2] = W[:, K - 2, 0] = 1.0
    W[:, 3, K - 1] = W[:, K - 1, 3] = 1.0
    assert np.all(W[:, np.add.outer(order, order) > 2] == 0)
    gw = np.zeros((B, K))
    gw[:, :3] = mass[:, None]
    gw[:, 3] = S1
    gw[:, 4:4 + N] = t
    gw[:, K - 2] = 1.0
    return W, gw


def chain_model(links: list[list[LinkIntegrals]], base_rotation: bool,
                gravity: float | np.ndarray) -> ChainModel:
    """Stack per-case link integrals into a batch model.  ``links[b][j]``: case b, link j."""
    n_links = len(links[0])
    off = (1 if base_rotation else 0) + n_links
    arrays = []
    for j in range(n_links):
        Is = [case[j] for case in links]
        N = Is[0].m.shape[0]
        if len(Is) == 1:   # one case (every build): its arrays copied, as np.stack copies
            st = lambda name: np.array(getattr(Is[0], name), float)[None]  # noqa: E731
        else:
            st = lambda name: np.stack([np.asarray(getattr(I, name), float) for I in Is])  # noqa
        Ws, gws = _slot_grams(Is)
        arrays.append(ChainLinkArrays(
            N_y=Is[0].N_y, N_z=Is[0].N_z, L=st("length"), x_B=st("x_B"), x_E=st("x_E"),
            dirs=Is[0].dirs, W=Ws, gw=gws, e=st("e"), h=st("h"),
            k=st("k"), c=st("c"), phi_B=st("phi_B"), phi_E=st("phi_E"), slope_B=st("slope_B"),
            slope_E=st("slope_E"), G_B=st("G_B"), G_E=st("G_E"), J_payload=st("J_payload"),
            q_index=np.arange(off, off + N),
            J_hub=np.array([float(getattr(I, "J_hub", 0.0)) for I in Is]),
            c_joint=np.array([float(getattr(I, "c_joint", 0.0)) for I in Is])))
        off += N
    p0 = 1 if base_rotation else 0
    Ks = [6 + L.N for L in arrays]
    offsets = np.concatenate([[0], np.cumsum(Ks)[:-1]]).astype(int)
    Kt = int(sum(Ks))
    Bn = arrays[0].W.shape[0]
    W = np.zeros((Bn, Kt, Kt))
    gw = np.zeros((Bn, Kt))
    for L, o, K in zip(arrays, offsets, Ks):
        W[:, o:o + K, o:o + K] = L.W
        gw[:, o:o + K] = L.gw
    model = ChainModel(links=tuple(arrays), base_rotation=base_rotation,
                      gravity=np.atleast_1d(np.asarray(gravity, float)), n=off,
                      psi_index=0 if base_rotation else None,
                      theta_index=np.arange(p0, p0 + n_links), n_joints=p0 + n_links,
                       K_total=Kt, W=W, gw=gw, terms=_term_tables(tuple(arrays)),
                       slot_offsets=offsets)
    return model


#: the fields of ``ChainLinkArrays`` with a leading batch axis (``model_rows``)
_BATCHED = ("L", "x_B", "x_E", "W", "gw", "e", "h", "k", "c", "phi_B", "phi_E", "slope_B",
            "slope_E", "G_B", "G_E", "J_payload", "J_hub", "c_joint")


def model_rows(model: ChainModel, index: np.ndarray | None = None,
               k: np.ndarray | None = None, c: np.ndarray | None = None) -> list[ChainModel]:
    """Each case of a batch model as a model of its own (leading size 1): what
    ``chain_model([links[b]], ...)`` makes of case b alone, the same bits (issue 26: a sweep's
    arms built at once).  The rows are views of the batch's arrays (writable, as
    ``chain_model``'s own: numba compiles a read-only array as another type).  ``index`` (B,):
    the row of each of B models (None: one per row), a one-link model's k and c (B, N, N) its
    own where given, every other array the row's object (arms that differ in EI only share
    them: a batch pickles each once)."""
    U = model.W.shape[0]
    index = np.arange(U) if index is None else index
    g_one = model.gravity.size == 1
    names = [f.name for f in fields(ChainLinkArrays)]
    own = () if k is None else ("k", "c")
    if own and len(model.links) != 1:
        raise ValueError("model_rows: k and c of their own for one-link models only")
    rows = []
    for r in range(U):
        sl = slice(r, r + 1)
        links = []
        for Lk in model.links:
            d = {}
            for f in names:
                v = getattr(Lk, f)
                d[f] = v[sl] if f in _BATCHED and v is not None else v
            links.append(d)
        rows.append((links, dict(
            base_rotation=model.base_rotation,
            gravity=model.gravity if g_one else model.gravity[sl], n=model.n,
            psi_index=model.psi_index, theta_index=model.theta_index,
            n_joints=model.n_joints, K_total=model.K_total, W=model.W[sl], gw=model.gw[sl],
            terms=tuple(TermTable(T.V0[sl], T.DV1[sl], T.A[sl], T.coef) for T in model.terms),
            slot_offsets=model.slot_offsets)))
    if not own:
        shared = [(tuple(ChainLinkArrays(**d) for d in links), rest) for links, rest in rows]
        return [ChainModel(links=shared[r][0], **shared[r][1]) for r in index.tolist()]
    out = []
    for b, r in enumerate(index.tolist()):
        links, rest = rows[r]
        link = ChainLinkArrays(**{**links[0], "k": k[b:b + 1], "c": c[b:b + 1]})
        out.append(ChainModel(links=(link,), **rest))
    return out


# --- vector helpers (batch-first (B, 3, ...) arrays) ---------------------------------------

def _rot_z(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros(theta.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


@dataclass(frozen=True)
class TermTable:
    """Body vectors v(q) of one link, rotated by R_z(θ_i) into slot coefficients.

    Columns (nt = 9 + N): chord Δ orders 0, 1, 2; root −p(B) orders 0, 1, 2; basis x; φ_c (N);
    the contracted foreshortening terms we, wh.  v = V0 + DV1 q + e1 Σ_r c_r qᵀA_r q, the
    quadratic part on the columns ``QUAD`` = (chord 2, root 2, we, wh).  Columns 3.. map in
    order onto the link's own slots, columns 0..2 onto slots 0..2 of every outboard link.
    """

    V0: np.ndarray     # (B|1, 3, nt)
    DV1: np.ndarray    # (B|1, 3, nt, N)
    A: np.ndarray      # (B|1, 4, N, N)
    coef: np.ndarray   # (4,)


QUAD = np.array([2, 5, -2, -1])


def _term_tables(links: tuple[ChainLinkArrays, ...]) -> tuple[TermTable, ...]:
    out = []
    for L in links:
        N, Bn = L.N, L.L.shape[0]
        nt = 9 + N
        V0 = np.zeros((Bn, 3, nt))
        V0[:, 0, 0] = L.x_E - L.x_B
        V0[:, 0, 3] = -L.x_B
        V0[:, 0, 6] = 1.0
        DV1 = np.zeros((Bn, 3, nt, N))
        DV1[:, :, 1] = L.dirs.T[None] * (L.phi_E - L.phi_B)[:, None, :]
        DV1[:, :, 4] = -L.dirs.T[None] * L.phi_B[:, None, :]
        for c in range(N):
            DV1[:, :, 7 + c, c] = L.dirs[c]
        A = np.stack([L.G_E - L.G_B, L.G_B, L.e, L.h], axis=1)
        out.append(TermTable(V0, DV1, A, np.array([-0.5, 0.5, -0.5, -0.5])))
    return tuple(out)


#: batches of fewer states take numpy in ``mass_matrix`` (no compile for them)
SMALL_BATCH = 8


def mass_matrix(model: ChainModel, y: np.ndarray) -> np.ndarray:
    """M(y) (B, n, n) of Eq. 18 (the compiled kernel when the model is packed for it and the
    batch is large enough to repay its first compile, ~15 s on a cold cache: a handful of
    states, the rest-to-rest design's, takes numpy; the two agree to round-off)."""
    from flexsim.model.chain_fast import dynamics_T

    if np.shape(y)[0] >= SMALL_BATCH and model.packed is not None:
        from flexsim.model.chain_numba import mass_positions_numba

        return mass_positions_numba(model.packed, y)[0]
    yT = np.ascontiguousarray(y.T)
    return dynamics_T(model, yT, np.zeros_like(yT), with_G=False)[0].transpose(2, 0, 1)


def dynamics(model: ChainModel, y: np.ndarray, yd: np.ndarray,
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M (B, n, n), G (B, n) and B (B, n, p) of M ÿ + G = B T (Eqs. 18-22).

    G holds the Coriolis, centrifugal, gravity, elastic, stiffening and damping terms.
    Evaluated from precomputed invariants (``flexsim.model.chain_fast``); equal to
    the dense slot partials of ``tests/oracles/chain_dense.py`` to round-off (tested).
    """
    if model.packed is not None:
        from flexsim.model.chain_numba import dynamics_numba

        M, G = dynamics_numba(model, model.packed, y, yd)
        return M, G, input_matrix(model, y)
    from flexsim.model.chain_fast import dynamics_T

    M, G, _ = dynamics_T(model, np.ascontiguousarray(y.T), np.ascontiguousarray(yd.T))
    return M.transpose(2, 0, 1), G.T, input_matrix(model, y)


def accelerations(model: ChainModel, y: np.ndarray, yd: np.ndarray, T: np.ndarray,
                  ) -> np.ndarray:
    """ÿ (B, n) from M ÿ = B T − G; T (B, p)."""
    M, G, Bm = dynamics(model, y, yd)
    return np.linalg.solve(M, (np.einsum("bnp,bp->bn", Bm, T) - G)[..., None])[..., 0]


def energy(model: ChainModel, y: np.ndarray, yd: np.ndarray) -> dict[str, np.ndarray]:
    """Energy of the chain [J] (``flexsim.model.energy``'s vocabulary), each (B,) for y, ẏ
    (B, n), with M(y) the mass matrix of Eq. 18:

    ``kinetic``    K = ½ ẏᵀ M(y) ẏ, the total kinetic energy (Eq. 38).
    ``strain``     ½ qᵀ k q, the elastic strain energy (Eq. 40, ≥ 0).
    ``gravity``    the gravity potential Σ ∫ g y dm (zero datum at the base pivot height).
    ``vibration``  strain + K_rel, K_rel the kinetic energy relative to the best-fit rigid arm
                   (the frame coordinates ψ, θ_j against the modal ones;
                   ``flexsim.model.energy.relative_kinetic``), ≥ 0.

    For one link ``flexsim.model.single_link.energy`` gives the same numbers (tested).
    """
    heights = None
    if model.packed is not None:  # M and the slot heights of one compiled pass
        from flexsim.model.chain_numba import mass_positions_numba

        M, CS = mass_positions_numba(model.packed, y)
        heights = CS[:, :, 1]
    else:
        M = mass_matrix(model, y)
    kin = 0.5 * np.einsum("ba,bac,bc->b", yd, M, yd)
    pot = np.zeros(y.shape[0])
    grav = np.zeros(y.shape[0])
    for L in model.links:
        q = y[:, L.q_index]
        pot += 0.5 * np.einsum("bc,bcd,bd->b", q, L.k, q)
    if np.any(model.gravity):
        gw = np.broadcast_to(model.gw, (y.shape[0], model.K_total))
        if heights is None:
            from flexsim.model.chain_fast import dynamics_T

            yT = np.ascontiguousarray(y.T)
            heights = dynamics_T(model, yT, np.zeros_like(yT), with_G=False)[2][1].T
        grav = model.gravity * np.einsum("bk,bk->b", heights, gw)
    rig = np.concatenate([[0], model.theta_index] if model.base_rotation
                         else [model.theta_index]).astype(int)
    return {"kinetic": kin, "strain": pot, "gravity": grav,
            "vibration": pot + relative_kinetic(M, yd, rig)}


def rhs(model: ChainModel, torque, act: np.ndarray | None = None) -> callable:
    """Right-hand side in the batch-last layout x (2n+1, B) = [y, ẏ, W]; W = ∫ Tᵀ Bᵀ ẏ dt.

    B(y) is constant but for the base torque's out-of-plane term −cos θ_1 φ'_z(0) (Eq. 22),
    so its constant part is built once here.  With point torquers ``act`` (n, a) (Eq. 30's
    constant columns, ``torque`` then (B|1, p + a)): ``rhs_torquers``.
    """
    if act is not None:
        return rhs_torquers(model, torque, act)
    from flexsim.model.chain_fast import dynamics_T

    n = model.n
    Bc = max(L.slope_B.shape[0] for L in model.links)     # 1 (shared) or B (per case)
    B0 = input_matrix(model, np.zeros((Bc, n)))           # (B|1, n, p) at θ_1 = 0
    psi_rows = None
    if model.base_rotation:
        L = model.links[0]
        psi_rows = L.q_index[L.N_y:]
        B0[:, psi_rows, 0] = 0.0
        slope_z = L.slope_B[:, L.N_y:].T                     # (N_z, B|1)
    shared = B0.shape[0] == 1
    packed = model.packed
    if packed is not None:
        from flexsim.model.chain_numba import accelerations_numba

    def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
        yT, ydT = x[:n], x[n:2 * n]
        T = torque(t, t_mid)
        if T.ndim == 1:
            T = T[:, None]
        T = np.broadcast_to(T, (x.shape[1], B0.shape[2]))
        F = B0[0] @ T.T if shared else np.einsum("bnp,bp->nb", B0, T)
        if psi_rows is not None and psi_rows.size:
            F[psi_rows] -= np.cos(yT[model.theta_index[0]]) * slope_z * T[:, 0]
        if packed is not None:  # compiled kernel: M, G and the Cholesky solve per case
            ydd = accelerations_numba(packed, yT.T, ydT.T, F.T)
        else:
            M, G, _ = dynamics_T(model, yT, ydT)
            ydd = np.linalg.solve(M.transpose(2, 0, 1), (F - G).T[..., None])[..., 0]
        out = np.empty_like(x)
        out[:n] = ydT
        out[n:2 * n] = ydd.T
        out[2 * n] = np.einsum("nb,nb->b", F, ydT)
        return out

    return f


def rhs_torquers(model: ChainModel, torque, act: np.ndarray) -> callable:
    """Batch-last right-hand side of M ÿ + G = [B(y), B_act] T (Eqs. 18-22, 30): the input
    matrix of each state (``chain_fast.input_matrix``) with the point torquers' constant
    columns ``act`` (n, a) appended; ``torque(t, t_mid)`` (B, p + a), joint torquers first
    (the closed-loop driver's held torque); the last row integrates Fᵀ ẏ."""
    n = model.n
    packed = model.packed
    if packed is not None:   # compiled: M, G and the Cholesky solve per case, in one call
        from flexsim.model.chain_numba import accelerations_numba

    def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
        T = torque(t, t_mid)
        y, yd = x[:n].T, x[n:2 * n].T
        Bm = input_matrix(model, y)
        if act.shape[1]:
            Bm = np.concatenate([Bm, np.broadcast_to(act, (y.shape[0],) + act.shape)], axis=2)
        F = np.einsum("bnp,bp->bn", Bm, T)
        if packed is not None:
            ydd = accelerations_numba(packed, y, yd, F)
        else:
            M, G, _ = dynamics(model, y, yd)
            ydd = np.linalg.solve(M, (F - G)[..., None])[..., 0]
        out = np.empty_like(x)
        out[:n] = x[n:2 * n]
        out[n:2 * n] = ydd.T
        out[2 * n] = np.einsum("bn,bn->b", F, yd)
        return out

    return f


def outputs(model: ChainModel, y: np.ndarray) -> dict[str, np.ndarray]:
    """Encoder angles (Eq. 27), tip deflections and the end point, for y (B, n).

    q : (B, p) [ψ?, joint angles θ_j − θ_{j−1} + φ'_y(B_j)·q_j − φ'_y(E_{j−1})·q_{j−1}]
    tip_deflection, tip_deflection_out : (B, l) φ_y(E)·q_y, φ_z(E)·q_z per link
    tip_position : (B, 3) inertial end point of the last link
    """
    B = y.shape[0]
    th = y[:, model.theta_index]
    enc = []
    if model.base_rotation:
        enc.append(y[:, 0])
    tip_y, tip_z = [], []
    r = np.zeros((B, 3))
    R = _rot_z(th)
    for j, L in enumerate(model.links):
        q = y[:, L.q_index]
        a = th[:, j] + np.einsum("bc,bc->b", L.slope_B[:, :L.N_y], q[:, :L.N_y])
        if j > 0:
            P = model.links[j - 1]
            qp = y[:, P.q_index]
            a = a - th[:, j - 1] - np.einsum("bc,bc->b", P.slope_E[:, :P.N_y], qp[:, :P.N_y])
        enc.append(a)
        tip_y.append(np.einsum("bc,bc->b", L.phi_E[:, :L.N_y], q[:, :L.N_y]))
        tip_z.append(np.einsum("bc,bc->b", L.phi_E[:, L.N_y:], q[:, L.N_y:]))
        dphi = (L.phi_E - L.phi_B)
        chord = np.zeros((B, 3))
        chord[:, 0] = (L.x_E - L.x_B) - 0.5 * np.einsum("bc,bcd,bd->b", q, L.G_E - L.G_B, q)
        chord += np.einsum("cj,bc->bj", L.dirs, dphi * q)
        r += np.einsum("bij,bj->bi", R[:, j], chord)
    if model.base_rotation:
        psi = y[:, 0]
        c, s = np.cos(psi), np.sin(psi)
        r = np.stack([c * r[:, 0] + s * r[:, 2], r[:, 1], -s * r[:, 0] + c * r[:, 2]], axis=-1)
    return {"q": np.stack(enc, axis=-1), "tip_deflection": np.stack(tip_y, axis=-1),
            "tip_deflection_out": np.stack(tip_z, axis=-1), "tip_position": r}


def chain_frequencies(model: ChainModel, y: np.ndarray) -> np.ndarray:
    """Elastic frequencies [rad/s] of the chain linearised at configuration y (1, n), at rest."""
    M = mass_matrix(model, y)[0]
    K = np.zeros_like(M)
    for L in model.links:
        K[np.ix_(L.q_index, L.q_index)] = L.k[0]
    lam = eigvalsh_pair(K, M)
    n_rigid = model.n - model.n_modes
    return np.sqrt(np.clip(lam[n_rigid:], 0.0, None))
