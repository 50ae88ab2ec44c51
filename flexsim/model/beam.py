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

from dataclasses import dataclass
from typing import Literal

import numpy as np

from flexsim.errors import ScenarioError

Shape = Literal["pinned-free", "clamped-free", "free-free"]
SHAPES: tuple[str, ...] = ("pinned-free", "clamped-free", "free-free")


def _characteristic(shape: str, lam: float) -> float:
    """Frequency equation in a form bounded for large λ (divided by cosh λ)."""
    if shape == "pinned-free":  # tan λ = tanh λ  <=>  sin λ - cos λ tanh λ = 0
        return np.sin(lam) - np.cos(lam) * np.tanh(lam)
    if shape == "clamped-free":  # cos λ cosh λ = -1
        return np.cos(lam) + 1.0 / np.cosh(lam)
    if shape == "free-free":  # cos λ cosh λ = 1
        return np.cos(lam) - 1.0 / np.cosh(lam)
    raise ValueError(f"unknown shape {shape!r}; expected one of {', '.join(SHAPES)}")


def _bracket(shape: str, a: int) -> tuple[float, float]:
    """Interval holding exactly the a-th elastic root (a = 1, 2, ...)."""
    if shape == "pinned-free":
        return a * np.pi, a * np.pi + 0.5 * np.pi
    if shape == "clamped-free":
        return (a - 1) * np.pi + 1e-9, a * np.pi
    return a * np.pi, (a + 1) * np.pi  # free-free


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
    from scipy.optimize import brentq  # here: scipy.optimize costs 0.3 s of start-up

    if shape not in SHAPES:
        raise ValueError(f"unknown shape {shape!r}; expected one of {', '.join(SHAPES)}")
    out = np.empty(n)
    for a in range(1, n + 1):
        lo, hi = _bracket(shape, a)
        out[a - 1] = brentq(lambda z: _characteristic(shape, z), lo, hi, xtol=1e-15, rtol=1e-15,
                            maxiter=200)
    return out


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


_BOUNDARY = {
    # (derivative orders imposed zero at s = 0, at s = L)
    "pinned-free": ((0, 2), (2, 3)),
    "clamped-free": ((0, 1), (2, 3)),
    "free-free": ((2, 3), (2, 3)),
}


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
    """

    shape: str
    length: float
    mass_per_length: float
    EI: float
    lam: np.ndarray
    coef: np.ndarray
    x0: float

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


def beam_modes(shape: str, n: int, length: float, mass_per_length: float, EI: float,
               ) -> BeamModes:
    """Build ``n`` mass-orthonormal elastic modes of a uniform beam (see module docstring)."""
    lam = roots(shape, n)
    L = float(length)
    beta = lam / L
    at0, atL = _BOUNDARY[shape]
    coef = np.empty((n, 4))
    for a in range(n):
        rows = [_basis(beta[a:a + 1], L, np.array([0.0]), d)[0, 0] / beta[a] ** d for d in at0]
        rows += [_basis(beta[a:a + 1], L, np.array([L]), d)[0, 0] / beta[a] ** d for d in atL]
        _, _, vt = np.linalg.svd(np.array(rows))
        coef[a] = vt[-1]
    x0 = -0.5 * L if shape == "free-free" else 0.0
    modes = BeamModes(shape, L, float(mass_per_length), float(EI), lam, coef, x0)
    # unit modal mass with a Gauss-Legendre rule fine enough for the highest mode
    xq, wq = gauss_legendre(modes, n)
    norms = np.sqrt(mass_per_length * np.einsum("ap,p->a", modes.phi(xq) ** 2, wq))
    coef = coef / norms[:, None]
    # sign convention
    if shape == "pinned-free":
        ref = _basis(beta, L, np.array([0.0]), 1)[:, 0] @ np.eye(4)
        ref = np.einsum("ak,ak->a", ref, coef)
    elif shape == "clamped-free":
        ref = np.einsum("ak,ak->a", _basis(beta, L, np.array([L]), 0)[:, 0], coef)
    else:
        ref = np.einsum("ak,ak->a", _basis(beta, L, np.array([L]), 0)[:, 0], coef)
    coef = coef * np.where(ref < 0, -1.0, 1.0)[:, None]
    return BeamModes(shape, L, float(mass_per_length), float(EI), lam, coef, x0)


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
    t, w = np.polynomial.legendre.leggauss(order)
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
    xg, wg = np.polynomial.legendre.leggauss(8 * N + 64)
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
