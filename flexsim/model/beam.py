"""Admissible functions of a uniform Euler-Bernoulli beam (the φ_a of Eqs. 3, 15, 37, 45).

Symbols (SI units)
------------------
L      link length [m]
m      mass per unit length [kg/m]
EI     bending stiffness [N m^2]
β_a    wavenumber of mode a [1/m]; λ_a = β_a L is the tabulated root
ω_a    natural frequency ω_a = β_a^2 sqrt(EI/m) [rad/s]
φ_a(x) mode shape, mass-orthonormal: ∫ m φ_a φ_b dx = δ_ab [1/sqrt(kg)]

Shapes (rigid-body modes are never included; the body frame carries them):

``pinned-free``  tan λ = tanh λ (λ = 3.9266, 7.0686, 10.2102, ...), x ∈ [0, L], frame at the pin.
``clamped-free`` cos λ cosh λ = -1 (λ = 1.8751, 4.6941, 7.8548, ...), x ∈ [0, L], frame at the root.
``free-free``    cos λ cosh λ = 1 (λ = 4.7300, 7.8532, 10.9956, ...), x ∈ [-L/2, L/2], frame at
                 the mass centre (Eq. 47: the link treated as rotating about its midpoint).
``clamped-loaded`` clamped at the joint end (frame along the root tangent: a joint-tangent
                 frame) and loaded at the free end by a rigid body of mass m_t, first moment
                 S_t and rotary inertia J_t about that end (the outboard arm and payload held
                 straight): EI φ'' = ω² (S_t φ + J_t φ'), EI φ''' = −ω² (m_t φ + S_t φ') at
                 s = L ("clamped-mass" assumed modes, as in De Luca & Siciliano 1991).
                 Without a load they are the clamped-free functions.  They carry a bending
                 moment and a shear force at both ends, so the joint torque at the root and
                 the outboard link's moment at the tip converge fast (4 modes per link put the
                 Fig. 2 arm's locked- and free-joint frequencies within 0.1 % of an FE model).
                 Unit modal mass on the beam alone, ∫ m φ_a² dx = 1; orthogonal on the loaded
                 operator, not on the beam's mass alone (m_ab and k_ab are full matrices).

Numerical form
--------------
The textbook form ``cosh βs - cos βs - σ (sinh βs - sin βs)`` subtracts numbers of size e^{βL}
and loses every digit past mode ~8 in double precision.  Here each mode is written in the bounded
basis

    φ(s) = a1 cos βs + a2 sin βs + a3 e^{-βs} + a4 e^{-β(L-s)},     s = x - x0 ∈ [0, L],

whose four functions never exceed 1 in magnitude; the coefficients are the null vector of the
4×4 boundary-condition matrix (computed by SVD), then scaled to unit modal mass.  Orthonormality
holds to ~1e-13 at mode 20 and beyond (tested).

Sign convention: pinned-free modes have φ'_a(0) > 0 (the classic form ``sin βx + (sin βL /
sinh βL) sinh βx``, which reproduces the signs of the paper's Table 1); clamped-free modes have
φ_a(L) > 0; free-free modes have φ_a(L/2) > 0.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from flexsim.errors import ScenarioError

Shape = Literal["pinned-free", "clamped-free", "free-free", "clamped-loaded"]


def _pinned_free(lam: float) -> float:      # tan λ = tanh λ  <=>  sin λ - cos λ tanh λ = 0
    return np.sin(lam) - np.cos(lam) * np.tanh(lam)


def _clamped_free(lam: float) -> float:     # cos λ cosh λ = -1
    return np.cos(lam) + 1.0 / np.cosh(lam)


def _free_free(lam: float) -> float:        # cos λ cosh λ = 1
    return np.cos(lam) - 1.0 / np.cosh(lam)


@dataclass(frozen=True)
class ShapeDef:
    """One family of admissible functions: everything flexsim needs to know of it, here
    alone (a new family is a new entry of ``SHAPE_DEFS``; the schema, the log labels, the
    builders and the exact engine's damped modes read these fields).

    ``characteristic(λ)``  the frequency equation, bounded for large λ (divided by cosh λ)
    ``bracket(a)``         an interval holding exactly the a-th elastic root (a = 1, 2, ...)
    ``boundary``           the derivative orders imposed zero at s = 0 and at s = L
    ``root``               the joint end: ``"pinned"`` (φ = 0, free to turn: no curvature
                           there), ``"clamped"`` (φ = φ' = 0) or ``"free"`` (not held: not on
                           a pinned first link)
    ``frame``              the reference line of the tip deflection: ``"mean-axis"`` or
                           ``"root-tangent"`` (``flexsim.results.labels``)
    ``centred``            the frame at the link's middle, x ∈ [−L/2, L/2] (Eq. 47)
    (the sign convention: φ' > 0 at a pinned root, else φ > 0 at the free end)
    ``loaded``             the tip condition carries the outboard arm and payload
                           (``flexsim.build_chain.tip_load``; without a load the roots are
                           ``unloaded``'s)
    """

    name: str
    characteristic: Any
    bracket: Any
    boundary: tuple[tuple[int, ...], tuple[int, ...]]
    root: str
    frame: str
    centred: bool = False
    loaded: bool = False
    unloaded: str | None = None

    @property
    def curvature_at_root(self) -> bool:
        """Whether the functions can bend at the joint (a hub's bending moment needs it)."""
        return self.root == "clamped"


SHAPE_DEFS: dict[str, ShapeDef] = {d.name: d for d in (
    ShapeDef("pinned-free", _pinned_free, lambda a: (a * np.pi, a * np.pi + 0.5 * np.pi),
             ((0, 2), (2, 3)), root="pinned", frame="mean-axis"),
    ShapeDef("clamped-free", _clamped_free, lambda a: ((a - 1) * np.pi + 1e-9, a * np.pi),
             ((0, 1), (2, 3)), root="clamped", frame="root-tangent"),
    ShapeDef("free-free", _free_free, lambda a: (a * np.pi, (a + 1) * np.pi),
             ((2, 3), (2, 3)), root="free", frame="mean-axis", centred=True),
    ShapeDef("clamped-loaded", None, None, ((0, 1), (2, 3)), root="clamped",
             frame="root-tangent", loaded=True, unloaded="clamped-free"),
)}
SHAPES: tuple[str, ...] = tuple(SHAPE_DEFS)


def shape_def(shape: str) -> ShapeDef:
    """The ``ShapeDef`` of a family name; a one-line error for an unknown one."""
    try:
        return SHAPE_DEFS[shape]
    except KeyError:
        raise ValueError(f"unknown shape {shape!r}; expected one of {', '.join(SHAPES)}"
                         ) from None


def roots(shape: str, n: int) -> np.ndarray:
    """The first ``n`` elastic roots λ_a = β_a L of the shape's frequency equation.

    Parameters
    ----------
    shape : one of ``SHAPES``
    n : number of elastic modes

    Returns
    -------
    lam : (n,) roots, e.g. pinned-free 3.9266, 7.0686, 10.2102 (Blevins, Table 8-1).
    """
    shape_def(shape)
    return _roots(shape, int(n)).copy()


@functools.lru_cache(maxsize=256)
def _roots(shape: str, n: int) -> np.ndarray:
    """``roots``, solved once per shape and count (a sweep over link data builds an arm per
    case: three Brent solves each, ~60 µs)."""
    d = SHAPE_DEFS[shape]
    if d.unloaded is not None:          # without a load
        d = SHAPE_DEFS[d.unloaded]
    out = np.empty(n)
    for a in range(1, n + 1):
        lo, hi = d.bracket(a)
        out[a - 1] = _brentq(d.characteristic, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200)
    return out


def _brentq(f, xa: float, xb: float, xtol: float, rtol: float, maxiter: int) -> float:
    """Brent's method, step for step the C code of ``scipy.optimize.brentq`` (Charles Harris's
    ``brentq.c``), so the roots are the same to the bit (tested against scipy).  Here rather
    than scipy's: importing ``scipy.optimize`` costs ~0.15 s of every command's start, for a
    dozen evaluations of a scalar function."""
    xpre, xcur = float(xa), float(xb)
    xblk = fblk = spre = scur = 0.0
    fpre, fcur = float(f(xpre)), float(f(xcur))
    if fpre == 0:
        return xpre
    if fcur == 0:
        return xcur
    if math.copysign(1.0, fpre) == math.copysign(1.0, fcur):
        raise ValueError("f(a) and f(b) must have different signs")
    for _ in range(maxiter):
        if fpre != 0 and fcur != 0 and math.copysign(1.0, fpre) != math.copysign(1.0, fcur):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # interpolate
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # extrapolate
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            lim = 3 * abs(sbis) - delta
            if 2 * abs(stry) < (abs(spre) if abs(spre) < lim else lim):  # good short step
                spre, scur = scur, stry
            else:  # bisect
                spre = scur = sbis
        else:  # bisect
            spre = scur = sbis
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = float(f(xcur))
    raise RuntimeError(f"brentq: no convergence in {maxiter} iterations")


def _basis(beta: np.ndarray, L: float, s: np.ndarray, deriv: int) -> np.ndarray:
    """Bounded basis [cos βs, sin βs, e^{-βs}, e^{-β(L-s)}] and its ``deriv``-th derivative.

    Returns (n_modes, n_points, 4), scaled by β^deriv.
    """
    bs = beta[:, None] * s[None, :]
    c, sn = np.cos(bs), np.sin(bs)
    e1 = np.exp(-bs)
    e2 = np.exp(-beta[:, None] * (L - s[None, :]))
    trig = [(c, sn), (-sn, c), (-c, -sn), (sn, -c)][deriv % 4]
    sgn1 = -1.0 if deriv % 2 else 1.0
    out = np.stack([trig[0], trig[1], sgn1 * e1, e2], axis=-1)
    return out * (beta[:, None, None] ** deriv)


@dataclass(frozen=True)
class BeamModes:
    """Mass-orthonormal elastic modes of one uniform link.

    Attributes
    ----------
    shape : admissible-function family
    length, mass_per_length, EI : L [m], m [kg/m], EI [N m^2]
    lam : (N,) roots λ_a = β_a L
    coef : (N, 4) coefficients on the bounded basis (see module docstring)
    x0 : frame coordinate of the root end: 0 (pinned/clamped-free) or -L/2 (free-free)
    unit : the key (shape, n, load ratios) of the dimensionless functions these are scaled
           from (``unit_shapes``; ``beam_modes``'s modes), None for modes built by hand
    """

    shape: str
    length: float
    mass_per_length: float
    EI: float
    lam: np.ndarray
    coef: np.ndarray
    x0: float
    unit: tuple | None = field(default=None, compare=False, repr=False)

    @property
    def n(self) -> int:
        return int(self.lam.size)

    @property
    def beta(self) -> np.ndarray:
        return self.lam / self.length

    @property
    def omega(self) -> np.ndarray:
        """Natural frequencies ω_a = λ_a² sqrt(EI / (m L⁴)) [rad/s], (N,)."""
        return self.lam**2 * np.sqrt(self.EI / (self.mass_per_length * self.length**4))

    @property
    def x_range(self) -> tuple[float, float]:
        return self.x0, self.x0 + self.length

    def phi(self, x: np.ndarray | float, deriv: int = 0) -> np.ndarray:
        """φ_a^{(deriv)}(x) at frame coordinates ``x`` [m]; returns (N, len(x))."""
        s = np.atleast_1d(np.asarray(x, dtype=float)) - self.x0
        if self.n == 0:
            return np.zeros((0, s.size))
        B = _basis(self.beta, self.length, s, deriv)
        return np.einsum("apk,ak->ap", B, self.coef)


def _loaded_rows(lam: float, L: float, m: float, tip: tuple[float, float, float],
                 ) -> np.ndarray:
    """The 4 boundary rows of a clamped-loaded beam at root λ, each of unit length."""
    b = lam / L
    ba = np.array([b])
    mt, St, Jt = tip
    at = [_basis(ba, L, np.array([L]), d)[0, 0] / b**d for d in range(4)]
    rows = [_basis(ba, L, np.array([0.0]), d)[0, 0] / b**d for d in (0, 1)]
    # phi2 - (b^4/m)(St phi + Jt phi1) = 0 and phi3 + (b^4/m)(mt phi + St phi1) = 0, / b^2, b^3
    rows.append(at[2] - (b**2 / m) * St * at[0] - (b**3 / m) * Jt * at[1])
    rows.append(at[3] + (b / m) * mt * at[0] + (b**2 / m) * St * at[1])
    A = np.array(rows)
    return A / np.linalg.norm(A, axis=1, keepdims=True)


def loaded_roots(n: int, L: float, m: float, tip: tuple[float, float, float]) -> np.ndarray:
    """The first ``n`` roots λ = βL of a clamped-loaded beam (det of ``_loaded_rows`` = 0),
    bracketed on a grid of π/64 and polished by Brent's method."""
    def f(z: float) -> float:
        return float(np.linalg.det(_loaded_rows(z, L, m, tip)))

    out: list[float] = []
    step = np.pi / 64
    z0, f0 = 1e-3, f(1e-3)
    while len(out) < n:
        z1 = z0 + step
        f1 = f(z1)
        if f0 * f1 < 0.0:
            out.append(_brentq(f, z0, z1, xtol=1e-15, rtol=1e-15, maxiter=200))
        z0, f0 = z1, f1
        if z0 > (n + 4) * np.pi + 50:  # pragma: no cover - not for a physical load
            raise ValueError("clamped-loaded roots not found")
    return np.array(out[:n])


def beam_modes(shape: str, n: int, length: float, mass_per_length: float, EI: float,
               tip: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> BeamModes:
    """Build ``n`` elastic modes of unit modal mass of a uniform beam (module docstring).

    ``tip``: the clamped-loaded end load (m_t [kg], S_t [kg m], J_t [kg m²]); the other
    shapes take none.  Built once per argument set (the modes are frozen, their arrays
    read-only): a sweep's cases and their variants build the same links again and again."""
    shape_def(shape)
    return _beam_modes(shape, int(n), float(length), float(mass_per_length), float(EI),
                       tuple(float(v) for v in tip))


@functools.lru_cache(maxsize=256)
def _beam_modes(shape: str, n: int, length: float, mass_per_length: float, EI: float,
                tip: tuple[float, float, float]) -> BeamModes:
    m = _mode_shapes(shape, n, length, mass_per_length, tip)
    return BeamModes(shape, m.length, m.mass_per_length, float(EI), m.lam, m.coef, m.x0,
                     unit=m.unit)


@functools.lru_cache(maxsize=256)
def _mode_shapes(shape: str, n: int, length: float, mass_per_length: float,
                 tip: tuple[float, float, float]) -> BeamModes:
    """The roots and coefficients of ``_beam_modes``, which do not depend on EI (the
    frequency equations, boundary rows and unit modal mass read λ, L, m and the load only).
    A uniform link's functions are functions of ξ = x/L: φ_a(x) = φ̂_a(ξ)/√(m L), with φ̂ the
    dimensionless functions of unit length and mass (``unit_shapes``, solved once per shape,
    count and load ratios m_t/(mL), S_t/(mL²), J_t/(mL³)), so only the scale 1/√(m L) is
    computed here.  (Its ``EI`` is a placeholder.)"""
    L, m = float(length), float(mass_per_length)
    key = (shape, int(n), load_ratios(shape, L, m, tip))
    u = unit_shapes(*key)
    coef = u.coef * (1.0 / math.sqrt(m * L))
    return _frozen(BeamModes(shape, L, m, 1.0, u.lam, coef, u.x0 * L, unit=key))


def pair_index(length: np.ndarray, mass_per_length: np.ndarray,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The distinct (length, mass per length) pairs of B links, in order of first appearance,
    (U,) each, the pair of each link (B,) and each pair's first link (U,): what a sweep's
    arms share where only their EI (or damping) differs (``scaled_modes``,
    ``chain.scaled_link_integrals``, ``chain_nl.one_link_rows``: one array object per pair,
    pickled once per batch)."""
    L, m = np.asarray(length, float).reshape(-1), np.asarray(mass_per_length, float).reshape(-1)
    first: dict[tuple[float, float], int] = {}
    index = np.array([first.setdefault(p, len(first)) for p in zip(L.tolist(), m.tolist())],
                     dtype=np.int64)
    rows = np.unique(index, return_index=True)[1]     # (each pair's first link)
    return L[rows], m[rows], index, rows


def scaled_modes(shape: str, n: int, length: np.ndarray, mass_per_length: np.ndarray,
                 EI: np.ndarray) -> list[BeamModes]:
    """``beam_modes(shape, n, L_b, m_b, EI_b)`` of unloaded links (no end load, or a shape
    that takes none), one per entry of the (B,) arrays, in one evaluation: the same
    dimensionless functions scaled by 1/√(m L) (``_mode_shapes``), the same bits (issue 26: a
    sweep's arms over link data); links of one length and mass share their coefficients'
    array (``pair_index``)."""
    shape_def(shape)
    key = (shape, int(n), (0.0, 0.0, 0.0))
    u = unit_shapes(*key)
    Lu, mu, index, _ = pair_index(length, mass_per_length)
    coef = u.coef[None] * (1.0 / np.sqrt(mu * Lu))[:, None, None]
    coef.setflags(write=False)
    rows = list(coef)
    x0 = (u.x0 * Lu).tolist()
    L, m = Lu.tolist(), mu.tolist()
    return [BeamModes(shape, L[r], m[r], float(eb), u.lam, rows[r], x0[r], unit=key)
            for r, eb in zip(index.tolist(), np.asarray(EI, float).reshape(-1).tolist())]


def load_ratios(shape: str, length: float, mass_per_length: float,
                tip: tuple[float, float, float]) -> tuple[float, float, float]:
    """The dimensionless end load (m_t/(mL), S_t/(mL²), J_t/(mL³)) of a clamped-loaded link
    (zeros for an unloaded one: its functions are ``unloaded``'s)."""
    if not (SHAPE_DEFS[shape].loaded and any(float(v) != 0.0 for v in tip)):
        return (0.0, 0.0, 0.0)
    mL = float(mass_per_length) * float(length)
    return (float(tip[0]) / mL, float(tip[1]) / (mL * length),
            float(tip[2]) / (mL * length * length))


@functools.lru_cache(maxsize=256)
def unit_shapes(shape: str, n: int, ratios: tuple[float, float, float] = (0.0, 0.0, 0.0),
                ) -> BeamModes:
    """The dimensionless functions φ̂_a(ξ) of a link of unit length, unit mass per length and
    EI = 1 (ξ ∈ [0, 1], or [−½, ½] centred), with the end load ``ratios``
    (``load_ratios``): every link of the shape is these scaled (``_mode_shapes``)."""
    L, m, EI = 1.0, 1.0, 1.0
    sd = SHAPE_DEFS[shape]
    if sd.loaded and any(float(v) != 0.0 for v in ratios):
        return _frozen(_loaded_modes(n, L, m, EI, ratios))
    lam = roots(shape, n)
    beta = lam / L
    at0, atL = sd.boundary
    coef = np.empty((n, 4))
    for a in range(n):
        rows = [_basis(beta[a:a + 1], L, np.array([0.0]), d)[0, 0] / beta[a] ** d for d in at0]
        rows += [_basis(beta[a:a + 1], L, np.array([L]), d)[0, 0] / beta[a] ** d for d in atL]
        _, _, vt = np.linalg.svd(np.array(rows))
        coef[a] = vt[-1]
    x0 = -0.5 * L if sd.centred else 0.0
    return _frozen(_normalised(shape, L, m, EI, lam, coef, x0))


@functools.lru_cache(maxsize=256)
def unit_panel_data(key: tuple, panels: int, t: tuple[float, ...],
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The dimensionless functions ``unit_shapes(*key)`` on ``panels`` equal panels of the unit
    link, each with the points ``t`` (on [−1, 1]): φ̂' at the nodes (N, panels·len(t)), and
    φ̂'(ξ_B), φ̂'(ξ_E), φ̂(ξ_B) (N,) at the joint and free ends; read-only.  A link's are these
    times 1/(L √(mL)) (slopes) and 1/√(mL) (values): the nonlinear chain's node data
    (``flexsim.model.chain_nl.nl_chain``)."""
    u = unit_shapes(*key)
    lo, hi = u.x_range
    h = (hi - lo) / panels
    tt = np.asarray(t, dtype=float)
    x = (lo + h * (np.arange(panels)[:, None] + 0.5 * (tt[None, :] + 1.0))).ravel()
    out = (u.phi(x, 1), u.phi(lo, 1)[:, 0], u.phi(hi, 1)[:, 0], u.phi(lo)[:, 0])
    for a in out:
        a.setflags(write=False)
    return out


def _frozen(modes: BeamModes) -> BeamModes:
    """``modes`` with read-only arrays (``beam_modes`` hands the same object to every
    caller)."""
    modes.lam.setflags(write=False)
    modes.coef.setflags(write=False)
    return modes


def remember(store: dict, anchors: tuple, key: tuple, make: Any, size: int = 256) -> Any:
    """``make()``, once per ``key`` and the objects ``anchors`` (by identity: frozen modes or
    read-only arrays, kept in the entry so that no identity is reused while it lives); at
    most ``size`` values in ``store``, the oldest dropped first.  The one bounded memo of the
    builds a sweep repeats (``of_modes``, the integrals per mode shapes, the loops' control
    chains)."""
    full = (tuple(id(a) for a in anchors), *key)
    hit = store.get(full)
    if hit is not None and all(a is b for a, b in zip(hit[0], anchors)):
        return hit[1]
    out = make()
    if len(store) >= size:
        store.pop(next(iter(store)))
    store[full] = (anchors, out)
    return out


#: what ``of_modes`` remembers (``remember``)
_OF_MODES: dict[tuple, tuple] = {}


def of_modes(modes: BeamModes, args: tuple, make: Any) -> Any:
    """``make()``, once per frozen modes (``beam_modes``'s: one object per argument set,
    read-only arrays) and ``args``: a sweep's cases and their variants ask for the same
    links' integrals and sensors again (a gain sweep: ~3 ms of each case's build).  Modes
    built by hand (writable arrays: they could change under the memo) are not remembered;
    at most 256 values are kept."""
    if modes.coef.flags.writeable:
        return make()
    return remember(_OF_MODES, (modes,), args, make)


def _loaded_modes(n: int, L: float, m: float, EI: float, tip: tuple[float, float, float],
                  ) -> BeamModes:
    lam = loaded_roots(n, L, m, tip)
    coef = np.empty((n, 4))
    for a in range(n):
        _, _, vt = np.linalg.svd(_loaded_rows(lam[a], L, m, tip))
        coef[a] = vt[-1]
    return _normalised("clamped-loaded", L, m, EI, lam, coef, 0.0)


def _normalised(shape: str, L: float, mass_per_length: float, EI: float, lam: np.ndarray,
                coef: np.ndarray, x0: float) -> BeamModes:
    """Unit modal mass on the beam, and the sign convention of the module docstring."""
    beta = lam / L
    n = lam.size
    modes = BeamModes(shape, L, float(mass_per_length), float(EI), lam, coef, x0)
    # unit modal mass with a Gauss-Legendre rule fine enough for the highest mode
    xq, wq = gauss_legendre(modes, n)
    norms = np.sqrt(mass_per_length * np.einsum("ap,p->a", modes.phi(xq) ** 2, wq))
    coef = coef / norms[:, None]
    # sign convention: φ' > 0 at a pinned root, else φ > 0 at the free end
    if SHAPE_DEFS[shape].root == "pinned":
        ref = _basis(beta, L, np.array([0.0]), 1)[:, 0] @ np.eye(4)
        ref = np.einsum("ak,ak->a", ref, coef)
    else:
        ref = np.einsum("ak,ak->a", _basis(beta, L, np.array([L]), 0)[:, 0], coef)
    coef = coef * np.where(ref < 0, -1.0, 1.0)[:, None]
    return BeamModes(shape, L, float(mass_per_length), float(EI), lam, coef, x0)


@functools.lru_cache(maxsize=64)
def _leggauss(order: int) -> tuple[np.ndarray, np.ndarray]:
    t, w = np.polynomial.legendre.leggauss(order)
    t.setflags(write=False)
    w.setflags(write=False)
    return t, w


def leggauss(order: int) -> tuple[np.ndarray, np.ndarray]:
    """``numpy.polynomial.legendre.leggauss(order)``, computed once per order (its
    eigenvalue problem costs ~5 ms at the orders used here, and every build asks again);
    read-only arrays."""
    return _leggauss(int(order))


def quadrature_order(n_modes: int) -> int:
    """Gauss-Legendre points that integrate products of two mode-``n_modes`` shapes to round-off."""
    return 48 + 8 * max(n_modes, 1)


def gauss_legendre(modes: BeamModes, n_modes: int | None = None,
                   a: float | None = None, b: float | None = None,
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Nodes [m] and weights [m] of a Gauss-Legendre rule on [a, b] (default: the whole link).

    A range that contains the frame origin x = 0 is split there (two rules), because the
    integrands of e_ab jump at the origin of a free-free link."""
    lo, hi = modes.x_range
    a = lo if a is None else a
    b = hi if b is None else b
    order = quadrature_order(modes.n if n_modes is None else n_modes)
    t, w = leggauss(order)
    if a < 0.0 < b:  # free-free links: split at the frame origin, where ∫_0^x kernels kink
        xs, ws = zip(*(gauss_legendre(modes, n_modes, lo_, hi_) for lo_, hi_ in ((a, 0.0),
                                                                                (0.0, b))))
        return np.concatenate(xs), np.concatenate(ws)
    return 0.5 * (b - a) * t + 0.5 * (a + b), 0.5 * (b - a) * w


def tip_deflection_coordinates(modes: BeamModes, tip: float) -> np.ndarray:
    """Modal coordinates (N,) [√kg m] of a link bent into the static shape of a tip force,
    with its in-plane tip deflection φ(E)·u equal to ``tip`` [m] (``initial.tip_deflection``).

    The shape is that of the link clamped at its root under a force at its free end,
    w(ξ) = (3ξ²L − ξ³)/(2L³) (ξ from the root, 1 at the tip), projected onto the link's
    admissible functions in the mass inner product (u = G⁻¹ ∫ m φ w dξ, G = ∫ m φ φᵀ dξ = I
    for the mass-orthonormal modes; what the functions cannot represent, the rigid rotation
    (pinned-free) or rotation and translation (free-free) of the link's frame, drops out), then
    scaled so that the tip deflection in the link frame, as the log reports it, is ``tip``
    exactly.  For clamped-free functions the scale is 1 to the accuracy of the projection
    (≈ 0.5 % with 3 modes)."""
    N = modes.n
    if N == 0 or tip == 0.0:
        return np.zeros(N)
    L, m = modes.length, modes.mass_per_length
    xg, wg = leggauss(8 * N + 64)
    xi, wq = 0.5 * L * (xg + 1.0), 0.5 * L * wg
    shape = (3.0 * xi**2 * L - xi**3) / (2.0 * L**3)
    phi = modes.phi(modes.x0 + xi)                          # (N, G)
    gram = m * (phi * wq) @ phi.T
    u = np.linalg.solve(gram, m * phi @ (wq * shape))
    end = float(modes.phi(np.array([modes.x0 + L]))[:, 0] @ u)
    if not np.isfinite(end) or abs(end) < 1e-9:
        raise ScenarioError("initial.tip_deflection", "the link's modes cannot represent a tip "
                                                      "deflection; give initial.modal instead")
    return u * (tip / end)


def link_shapes(spec: Any, j: int) -> tuple[str, str]:
    """(in-plane, out-of-plane) admissible functions of link j of a scenario spec: the link's
    ``shape`` / ``shape_out``, by default clamped-loaded (joint-tangent frames) when the joints
    carry the orientation constraints, else the paper's pinned-free (link 1) / free-free
    (Sec. II: the outer links' functions are free at both ends).  Every engine's builder
    (modal chain, exact engine, closed form) and the log labels read the shapes here."""
    link = spec.links[j]
    default = ("clamped-loaded" if spec.model.orientation_constraints
               else ("pinned-free" if j == 0 else "free-free"))
    shape = link.shape or default
    return shape, link.shape_out or shape
