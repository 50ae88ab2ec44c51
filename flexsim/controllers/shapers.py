r"""Input shapers (issue 21): the reference convolved with impulses that cancel the residual
vibration of chosen modes (Singer & Seering 1990; Singhose, Seering & Singer 1994).

For a mode of frequency ω [rad/s] and damping ratio ζ, ω_d = ω√(1 − ζ²), T_d = 2π/ω_d,
K = exp(−ζπ/√(1 − ζ²)):

=====  ===========================================  =====================================
kind   amplitudes                                   times
=====  ===========================================  =====================================
zv     [1, K] / (1 + K)                             [0, T_d/2]
zvd    [1, 2K, K²] / (1 + K)²                       [0, T_d/2, T_d]
ei     [A₁, A₂, A₃] (V = 5 %; ζ = 0: A₁ = A₃ =      [0, t₂, T_d] (ζ = 0: t₂ = T_d/2)
       (1 + V)/4; ζ > 0: solved, ``_ei_damped``)
=====  ===========================================  =====================================

A ZV shaper puts the second impulse half a damped period after the first, so a linear mode of
exactly that frequency driven by the shaped input ends at rest (its response to the two
impulses cancels); ZVD also zeroes the derivative with respect to ω (robust to ±~15 % error
in ω for 5 % residual, ZV only ±~4 %); EI (extra insensitive) allows V = 5 % residual at the
design frequency for a wider insensitivity band.  Several modes: the shapers are convolved
(every combination of their impulses), so the shaped move is longer by the sum of their
durations.  The amplitudes sum to 1, so the shaped reference ends where the reference does.

``ShapedReference`` applies the impulses to a reference θ_a(t) (``flexsim.controllers.
references``): θ_s(t) = Σ_i A_i θ_a(t − t_i) with θ_a(t < 0) = θ_a(0) at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SHAPER_KINDS = ("zv", "zvd", "ei")
EI_V = 0.05  # the EI shaper's tolerated residual vibration at the design frequency


def impulses(kind: str, omega: float, zeta: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Amplitudes and times [s] of one mode's shaper (module docstring)."""
    if not omega > 0:
        raise ValueError(f"shaper frequency must be > 0, got {omega}")
    if not 0.0 <= zeta < 1.0:
        raise ValueError(f"shaper damping must be in [0, 1), got {zeta}")
    wd = omega * np.sqrt(1.0 - zeta * zeta)
    Td = 2.0 * np.pi / wd
    K = np.exp(-zeta * np.pi / np.sqrt(1.0 - zeta * zeta))
    if kind == "zv":
        return np.array([1.0, K]) / (1.0 + K), np.array([0.0, 0.5 * Td])
    if kind == "zvd":
        return np.array([1.0, 2.0 * K, K * K]) / (1.0 + K) ** 2, np.array([0.0, 0.5 * Td, Td])
    if kind == "ei":
        if zeta == 0.0:
            a1 = a3 = 0.25 * (1.0 + EI_V)
            return np.array([a1, 1.0 - a1 - a3, a3]), np.array([0.0, 0.5 * Td, Td])
        return _ei_damped(omega, zeta, Td)
    raise ValueError(f"shaper kind: one of {SHAPER_KINDS}, got {kind!r}")


def residual(amplitudes: np.ndarray, times: np.ndarray, omega: float, zeta: float = 0.0,
             ) -> float:
    """Residual vibration of a mode (ω, ζ) after the impulses, relative to one unit impulse
    (Singer & Seering's V: 0 = no vibration left, 1 = as much as without the shaper)."""
    wd = omega * np.sqrt(1.0 - zeta * zeta)
    e = np.exp(zeta * omega * (times - times[-1]))
    return float(abs(np.sum(amplitudes * e * np.exp(1j * wd * times))))


def _ei_damped(omega: float, zeta: float, Td: float) -> tuple[np.ndarray, np.ndarray]:
    """The EI shaper of a damped mode, solved for (Singhose et al. 1994's conditions): three
    impulses at 0, t₂, T_d, amplitudes summing to 1, the residual vector at ω real with
    length V, and dV/dω = 0 there (the insensitivity hump centred on ω)."""
    from scipy.optimize import fsolve

    def eqs(x):
        a1, a2, t2 = x
        A, t = np.array([a1, a2, 1.0 - a1 - a2]), np.array([0.0, t2, Td])
        wd = omega * np.sqrt(1.0 - zeta * zeta)
        r = np.sum(A * np.exp(zeta * omega * (t - Td)) * np.exp(1j * wd * t))
        h = 1e-6 * omega
        dV = (residual(A, t, omega + h, zeta) - residual(A, t, omega - h, zeta)) / (2 * h)
        return [r.real - EI_V, r.imag, dV * omega]

    a = 0.25 * (1.0 + EI_V)
    x, _, ok, _ = fsolve(eqs, [a, 1.0 - 2 * a, 0.5 * Td], full_output=True, xtol=1e-13)
    if ok != 1:
        raise ValueError(f"no EI shaper for damping {zeta} (try zvd)")
    return np.array([x[0], x[1], 1.0 - x[0] - x[1]]), np.array([0.0, x[2], Td])


def convolve(shapers: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """The convolution of several shapers (amplitudes multiply, times add), coincident
    impulses merged, sorted by time."""
    A, t = np.array([1.0]), np.array([0.0])
    for a, s in shapers:
        A = np.outer(A, a).ravel()
        t = np.add.outer(t, s).ravel()
    order = np.argsort(t, kind="stable")
    A, t = A[order], t[order]
    # coincident impulses (within 1e-12 relative) merged
    new = np.ones(t.size, bool)
    new[1:] = np.diff(t) > 1e-12 * np.maximum(1.0, np.abs(t[1:]))
    group = np.cumsum(new) - 1
    return np.bincount(group, weights=A), t[new]


#: above this many impulses a convolved shaper is lumped (``lump``)
MAX_IMPULSES = 1024
#: the lumping window times the highest design frequency [rad]
LUMP_PHASE = 0.2


def lump(amplitudes: np.ndarray, times: np.ndarray, window: float,
         ) -> tuple[np.ndarray, np.ndarray]:
    """The impulses in each time bin of width ``window`` [s] replaced by one impulse of their
    summed amplitude at their amplitude-weighted mean time.  Sum and first moment are kept, so
    at a frequency ω the residual vector changes by at most ~(ω·window)²/8 of the amplitudes
    (positive amplitudes, as ZV, ZVD and EI have): 5e-3 with ω·window = ``LUMP_PHASE`` at the
    highest design frequency (measured: 1e-6 on the ten-frequency shaper of exact_single)."""
    k = np.floor((times - times[0]) / window).astype(np.int64)
    _, inv = np.unique(k, return_inverse=True)
    A = np.bincount(inv, weights=amplitudes)
    t = np.bincount(inv, weights=amplitudes * times) / A
    return A, t


def design(kind: str, omegas: list[float] | np.ndarray, zeta: float = 0.0,
           ) -> tuple[np.ndarray, np.ndarray]:
    """One ``kind`` shaper per frequency in ``omegas`` [rad/s], convolved; with more than
    ``MAX_IMPULSES`` impulses (3^n for n ZVD shapers) lumped in windows of
    ``LUMP_PHASE``/max ω (``lump``), so that a robust multi-frequency shaper stays cheap to
    evaluate at every sample."""
    A, t = convolve([impulses(kind, float(w), zeta) for w in omegas])
    if A.size > MAX_IMPULSES:
        A, t = lump(A, t, LUMP_PHASE / float(np.max(omegas)))
    return A, t


@dataclass(frozen=True)
class ShapedReference:
    """θ_s(t) = Σ_i A_i θ_a(t − t_i), θ_a at rest at its start before t = 0."""

    base: object                 # a reference of flexsim.controllers.references
    amplitudes: np.ndarray
    times: np.ndarray
    omegas: tuple[float, ...] = ()   # the design frequencies [rad/s], for the summary

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """θ_s, θ̇_s, θ̈_s at t (any shape; the impulses on one more, last axis, summed)."""
        tt = np.asarray(t, dtype=float)[..., None] - self.times
        x, xd, xdd = (np.broadcast_to(v, tt.shape) for v in self.base(np.maximum(tt, 0.0)))
        after = tt >= 0.0
        A = self.amplitudes
        return (np.sum(A * x, axis=-1), np.sum(A * np.where(after, xd, 0.0), axis=-1),
                np.sum(A * np.where(after, xdd, 0.0), axis=-1))

    @property
    def end_time(self) -> np.ndarray:
        return np.asarray(self.base.end_time) + float(self.times[-1])
