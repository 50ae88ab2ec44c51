"""Modal integrals of one link (Eqs. 39, 41, 47, 49), by Gauss-Legendre quadrature.

Symbols (frame coordinate x [m] measured from the frame origin: the pin for link 1, the mass
centre for free-free links; dm = m dx)
-----------------------------------------------------------------------------------------------
m_ab    = ∫ φ_a φ_b dm                         modal mass (Eq. 39, 47) [-] (=δ_ab, orthonormal)
k_ab    = ∫ EI φ''_a φ''_b dx                  modal stiffness (Eq. 41, 49) [1/s²]
G_ab(x) = ∫_0^x φ'_a φ'_b dσ                   foreshortening, u_x = -½ G_ab u_a u_b (Eqs. 35, 41)
h_ab    = ∫ x G_ab(x) dm                       centrifugal stiffening (Eq. 39, 47) [-]
f_a     = ∫ x φ_a dm                           rotation–elastic coupling (Eq. 39, 47) [sqrt(kg) m]
e_ab    = ∫ G_ab(x) dm                         gravity stiffening (Eq. 41) [1/m]
t_a     = ∫ φ_a dm                             gravity–elastic coupling (Eq. 41) [sqrt(kg)]

The nested integrals are turned into single ones by integrating by parts (exact, not an
approximation): with S(x) = ∫_{|x|}^{x_tip} m σ dσ = m (x_tip² - x²)/2 and the mass outboard of
x measured away from the origin, P(x),

    h_ab = ∫ S(x) φ'_a φ'_b dx,        e_ab = ∫ sign(x) P(x) φ'_a φ'_b dx,

which is the familiar "axial force times slope squared" form of centrifugal stiffening.  The
tests check both against the nested quadrature of the definitions.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields, replace

import numpy as np

from flexsim.model.beam import (
    BeamModes,
    gauss_legendre,
    leggauss,
    of_modes,
    quadrature_order,
    remember,
    unit_shapes,
)
from flexsim.model.linalg import eigvalsh_pair


@dataclass(frozen=True)
class ModalIntegrals:
    """The modal integrals of one link; arrays over its N elastic modes.

    Attributes
    ----------
    m, k, h, e : (N, N)
    f, t : (N,)
    phi_root, dphi_root : (N,) φ_a and φ'_a at the joint end B (x = x0)
    phi_tip, dphi_tip : (N,) φ_a and φ'_a at the free end E (x = x0 + L)
    G_tip, G_root : (N, N) G_ab at the two ends
    I_origin : moment of inertia of the undeformed link about its frame origin [kg m²]
    mass : link mass [kg]
    """

    m: np.ndarray
    k: np.ndarray
    h: np.ndarray
    e: np.ndarray
    f: np.ndarray
    t: np.ndarray
    phi_root: np.ndarray
    dphi_root: np.ndarray
    phi_tip: np.ndarray
    dphi_tip: np.ndarray
    G_root: np.ndarray
    G_tip: np.ndarray
    I_origin: float
    mass: float


def G(modes: BeamModes, x: np.ndarray | float) -> np.ndarray:
    """G_ab(x) = ∫_0^x φ'_a φ'_b dσ (Eq. 41) at frame coordinates ``x``; returns (len(x), N, N).

    Each point gets its own Gauss-Legendre rule on [0, x] (negative x integrates backwards).
    """
    xs = np.atleast_1d(np.asarray(x, dtype=float))
    t, w = leggauss(quadrature_order(modes.n))
    out = np.empty((xs.size, modes.n, modes.n))
    for i, xi in enumerate(xs):
        nodes, weights = 0.5 * xi * (t + 1.0), 0.5 * xi * w
        d = modes.phi(nodes, 1)
        out[i] = (d * weights) @ d.T
    return out


def modal_integrals(modes: BeamModes) -> ModalIntegrals:
    """Evaluate every modal integral of Eqs. 39, 41, 47, 49 for one link.  Modes made by
    ``beam_modes`` are the dimensionless functions scaled (``BeamModes.unit``): their
    integrals are the dimensionless ones scaled by powers of m, L and EI
    (``scaled_integrals``, the one evaluation a sweep runs over its arms at once), and are
    made once per modes object: a sweep's cases and their variants ask for the same links
    again (a gain sweep: each case's control model, ~1.4 ms; ``flexsim.model.beam.of_modes``).
    Modes built by hand are integrated by quadrature (``_modal_integrals``)."""
    if modes.unit is not None:
        return of_modes(modes, ("integrals",), lambda: integrals_row(scaled_integrals(
            modes.unit, np.array([modes.length]), np.array([modes.mass_per_length]),
            np.array([modes.EI])), 0))
    return of_modes(modes, ("integrals",), lambda: _with_stiffness(modes))


@functools.lru_cache(maxsize=256)
def unit_integrals(key: tuple) -> ModalIntegrals:
    """The modal integrals of the dimensionless functions ``beam.unit_shapes(*key)`` (unit
    length, mass per length and EI), by quadrature; read-only arrays."""
    out = _modal_integrals(unit_shapes(*key))
    for f in fields(out):
        a = getattr(out, f.name)
        if isinstance(a, np.ndarray):
            a.setflags(write=False)
    return out


def scaled_integrals(key: tuple, L: np.ndarray, m: np.ndarray, EI: np.ndarray,
                     ) -> ModalIntegrals:
    """The modal integrals (Eqs. 39, 41, 47, 49) of B uniform links of the functions ``key``
    (``BeamModes.unit``), lengths L [m], masses per length m [kg/m] and stiffnesses EI
    [N m²], each (B,): every field with a leading axis B (``I_origin`` and ``mass`` (B,)).

    With ξ = x/L and the mass-normalised functions φ_a(x) = φ̂_a(ξ)/√(mL) (``beam``):

        m_ab = m̂_ab,  k_ab = EI/(m L⁴) k̂_ab,  h_ab = ĥ_ab,  e_ab = ê_ab/L,
        f_a = L √(mL) f̂_a,  t_a = √(mL) t̂_a,  φ = φ̂/√(mL),  φ' = φ̂'/(L √(mL)),
        G_ab = Ĝ_ab/(m L²),  I_origin = m L³ Î,  mass = m L,

    the hats the integrals of ``unit_integrals``.  Elementwise products only, so a link's
    numbers do not depend on which others share the call (a single run is this with B = 1).
    """
    U = unit_integrals(key)
    L, m, EI = (np.asarray(v, dtype=float).reshape(-1) for v in (L, m, EI))
    B = L.size
    mL = m * L
    root = np.sqrt(mL)                  # √(m L)
    amp = 1.0 / root                    # the functions' scale
    v = lambda c: c[:, None]            # noqa: E731  (per case, over modes)
    M = lambda c: c[:, None, None]      # noqa: E731

    def rep(a: np.ndarray) -> np.ndarray:
        return np.repeat(a[None], B, axis=0)

    return ModalIntegrals(
        m=rep(U.m), k=M(EI / (mL * L * L * L)) * U.k, h=rep(U.h), e=U.e / M(L),
        f=v(L * root) * U.f, t=v(root) * U.t, phi_root=v(amp) * U.phi_root,
        dphi_root=v(amp / L) * U.dphi_root, phi_tip=v(amp) * U.phi_tip,
        dphi_tip=v(amp / L) * U.dphi_tip, G_root=U.G_root / M(mL * L),
        G_tip=U.G_tip / M(mL * L), I_origin=(mL * L * L) * U.I_origin, mass=mL * U.mass)


def integrals_row(I: ModalIntegrals, b: int) -> ModalIntegrals:
    """Link ``b`` of batched integrals (``scaled_integrals``) as one link's."""
    return ModalIntegrals(**{f.name: (float(getattr(I, f.name)[b]) if f.name in
                                      ("I_origin", "mass") else getattr(I, f.name)[b])
                             for f in fields(I)})


#: the integrals of the latest mode shapes (``_with_stiffness``; ``beam.remember``)
_OF_SHAPES: dict[tuple, tuple] = {}


def _with_stiffness(modes: BeamModes) -> ModalIntegrals:
    """``_modal_integrals`` of frozen modes.  Only k reads EI, as EI · ∫φ''φ'': the rest, and
    that integral, are made once per mode shapes (``beam_modes`` shares the coefficients of
    every EI), so that a sweep over EI integrates its link once; the same bits."""
    def make() -> tuple[ModalIntegrals, np.ndarray, np.ndarray]:
        x, w = gauss_legendre(modes)
        d2 = modes.phi(x, 2)
        return _modal_integrals(modes, stiffness=False), d2 * w, d2.T

    unit, d2w, d2T = remember(_OF_SHAPES, (modes.coef,),
                              (modes.shape, modes.length, modes.mass_per_length, modes.x0),
                              make)
    return replace(unit, k=_stiffness(modes.EI, d2w, d2T))


def _stiffness(EI: float, d2w: np.ndarray, d2T: np.ndarray) -> np.ndarray:
    """k_ab = EI ∫ φ''_a φ''_b dx (Eq. 39) from φ'' times the weights (N, K) and φ''ᵀ (K, N)
    at the nodes, in ``_modal_integrals``' order of operations."""
    return EI * d2w @ d2T


def _modal_integrals(modes: BeamModes, stiffness: bool = True) -> ModalIntegrals:
    """``modal_integrals``'s evaluation (without ``stiffness``: k left empty)."""
    m_l, EI, L = modes.mass_per_length, modes.EI, modes.length
    x, w = gauss_legendre(modes)
    phi, d1, d2 = modes.phi(x), modes.phi(x, 1), modes.phi(x, 2)
    lo, hi = modes.x_range
    S = 0.5 * m_l * (np.where(x >= 0, hi, lo) ** 2 - x**2)
    P = np.where(x >= 0, m_l * (hi - x), -m_l * (x - lo))
    r0, r1 = np.array([lo]), np.array([hi])
    I_origin = m_l * (hi**3 - lo**3) / 3.0
    return ModalIntegrals(
        m=m_l * (phi * w) @ phi.T,
        k=_stiffness(EI, d2 * w, d2.T) if stiffness else np.zeros((modes.n, modes.n)),
        h=(d1 * (S * w)) @ d1.T,
        e=(d1 * (P * w)) @ d1.T,
        f=m_l * phi @ (x * w),
        t=m_l * phi @ w,
        phi_root=modes.phi(r0)[:, 0],
        dphi_root=modes.phi(r0, 1)[:, 0],
        phi_tip=modes.phi(r1)[:, 0],
        dphi_tip=modes.phi(r1, 1)[:, 0],
        G_root=G(modes, lo)[0],
        G_tip=G(modes, hi)[0],
        I_origin=float(I_origin),
        mass=float(m_l * L),
    )


def stiffening_matrix(integrals: ModalIntegrals, stiffening: bool = True,
                      softening: bool | None = None) -> np.ndarray:
    """S = Sm m − Sh h of ``flexsim.model.single_link`` for the model flags, (N, N)."""
    softening = stiffening if softening is None else softening
    return float(softening) * integrals.m - float(stiffening) * integrals.h


#: the joint of a single link's frequencies: held (``locked``) or free to turn
JOINTS = ("locked", "free")


def _freq(lam: np.ndarray) -> np.ndarray:
    """√λ with NaN for negative (unstable) eigenvalues; tiny negatives from round-off -> 0."""
    lam = np.where(np.abs(lam) < 1e-12 * max(1.0, float(np.max(np.abs(lam)))), 0.0, lam)
    with np.errstate(invalid="ignore"):
        return np.where(lam >= 0.0, np.sqrt(np.abs(lam)), np.nan)


def reduced_mass(integrals: ModalIntegrals, joint: str) -> np.ndarray:
    """The elastic mass matrix once the rigid rotation is constrained (locked) or eliminated."""
    m, f, d, I1 = integrals.m, integrals.f, integrals.dphi_root, integrals.I_origin
    if joint == "locked":
        return m - np.outer(d, f) - np.outer(f, d) + I1 * np.outer(d, d)
    if joint == "free":
        return m - np.outer(f, f) / I1
    raise ValueError(f"joint must be one of {JOINTS}, got {joint!r}")


def in_plane_frequencies(integrals: ModalIntegrals, speeds: np.ndarray | list[float],
                         S: np.ndarray | None = None, joint: str = "locked") -> np.ndarray:
    """In-plane frequencies [rad/s] at each steady speed Ω [rad/s]: (n_speeds, N), ascending.

    ``S`` defaults to m − h (stiffening and softening); K(Ω) = k − S Ω² (module doc).
    """
    S = integrals.m - integrals.h if S is None else S
    Mr = reduced_mass(integrals, joint)
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    N = integrals.m.shape[0]
    out = np.empty((speeds.size, N))
    for i, W in enumerate(speeds):
        out[i] = _freq(eigvalsh_pair(integrals.k - S * W**2, Mr)) if N else []
    return out
