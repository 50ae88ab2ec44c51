"""Reference (desired) trajectories θ_a(t), θ̇_a(t), θ̈_a(t) for closed-loop tracking (Section V).

Shapes
------
``triangular-velocity``  the paper's closed-loop reference (Figs. 9-11): θ̇_a rises linearly to
    ``peak_rate`` at D/2 and falls back to zero at D (paper: θ̇_a = 5t, then 5(0.6 − t), D = 0.6 s,
    peak 1.5 rad/s); θ̈_a = ±2 peak/D; θ_a(D) = peak·D/2 (0.45 rad for the paper's numbers).
``rest-to-rest``  the rigid-link trajectory of an open-loop profile of ``flexsim.controllers.
    profiles`` (the "gentle" reference of the paper's last paragraph of Sec. V): θ̈_a = F(t)/I_1 with
    F designed for θ_f in T, so θ̈_a = θ_f p(t/T)/(κ T²) and θ_a(T) = θ_f, θ̇_a(T) = 0.  Closed forms:

    ===========  =========================================  ===================================
    profile      θ̇_a · T/θ_f                                 θ_a/θ_f (s = t/T, w = 2πs)
    ===========  =========================================  ===================================
    sine         1 − cos w                                   s − sin w/(2π)
    versine      (4/3)[(1 − cos w) − (1 − cos 2w)/4]          (8π/3)[s/(2π) − sin w/(4π²)
                                                               − s/(8π) + sin 2w/(32π²)]
    bang-bang    4s (s < ½),  4(1 − s)                       2s² (s < ½),  1 − 2(1 − s)²
    ===========  =========================================  ===================================

``table``  a CSV of time [s], θ_a [rad], θ̇_a [rad/s] (optional header), interpolated by cubic
    Hermite segments (so θ̈_a is the derivative of the interpolated θ̇_a); after the last row θ̇_a is
    held and θ_a continues linearly.

All references start at θ_a(0) = ``start`` [rad] and hold their final angle after the maneuver.
Parameters may be arrays (B,) for a batch; calls return arrays broadcast to the parameter shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexsim.model.inputs import rest_to_rest_shape
from flexsim.scenario.tables import read_time_table


@dataclass(frozen=True)
class TriangularVelocity:
    """θ̇_a triangular, peak ``peak_rate`` [rad/s] at D/2, zero at and after D = ``duration`` [s]."""

    peak_rate: np.ndarray
    duration: np.ndarray
    start: np.ndarray

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        P, D, s0 = self.peak_rate, self.duration, self.start
        slope = 2.0 * P / D
        tc = np.minimum(t, D)
        up = tc < 0.5 * D
        th_d = np.where(up, slope * tc, slope * (D - tc))
        th_up = 0.5 * slope * tc**2
        th_dn = 0.25 * P * D + P * (tc - 0.5 * D) - 0.5 * slope * (tc - 0.5 * D) ** 2
        th = s0 + np.where(up, th_up, th_dn)
        th_dd = np.where(t >= D, 0.0, np.where(up, slope, -slope))
        return th, th_d, th_dd

    @property
    def end_time(self) -> np.ndarray:
        return self.duration


@dataclass(frozen=True)
class RestToRest:
    """The rigid-link trajectory of an open-loop profile (sine, versine, bang-bang):
    θ_a = start + θ_f s(t/T), s the one rest-to-rest shape
    (``flexsim.model.inputs.rest_to_rest_shape``)."""

    profile: str
    theta_final: np.ndarray
    maneuver_time: np.ndarray
    start: np.ndarray

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        thf, T = self.theta_final, self.maneuver_time
        x, xd, xdd = rest_to_rest_shape(self.profile, t / T)
        return self.start + thf * x, thf * xd / T, thf * xdd / T**2

    @property
    def end_time(self) -> np.ndarray:
        return self.maneuver_time


@dataclass(frozen=True)
class TableReference:
    """θ_a, θ̇_a from a table, cubic Hermite in between (same for every case of a batch)."""

    time: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    start: float = 0.0

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicHermiteSpline  # (scipy.interpolate: ~0.2 s to import)

        object.__setattr__(self, "_spline", CubicHermiteSpline(self.time, self.theta,
                                                                self.theta_dot))

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        t_end, sp = self.time[-1], self._spline
        tc = np.minimum(t, t_end)
        late = t > t_end
        th_d_end = self.theta_dot[-1]
        th = self.start + sp(tc) + np.where(late, th_d_end * (t - t_end), 0.0)
        return th, np.where(late, th_d_end, sp(tc, 1)), np.where(late, 0.0, sp(tc, 2))

    @property
    def end_time(self) -> np.ndarray:
        return np.asarray(self.time[-1])


Reference = TriangularVelocity | RestToRest | TableReference


def read_reference_table(path: Path, key: str = "reference.file",
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Three columns time [s], θ_a [rad], θ̇_a [rad/s]; optional header; starts at t = 0."""
    return read_time_table(path, key, ("time", "theta", "theta_dot"), start_at_zero=True)



def build_reference(spec, base_dir: Path) -> Reference:
    """The reference of a validated ``reference`` scenario block (``ReferenceSpec``)."""
    start = np.array([spec.start])
    if spec.shape == "triangular-velocity":
        peak = 1.5 if spec.peak_rate is None else spec.peak_rate
        dur = 0.6 if spec.duration is None else spec.duration
        return TriangularVelocity(np.array([peak]), np.array([dur]), start)
    if spec.shape == "rest-to-rest":
        return RestToRest(spec.profile, np.array([spec.theta_final]),
                          np.array([spec.maneuver_time]), start)
    t, th, thd = read_reference_table(base_dir / spec.file)
    return TableReference(t, th, thd, float(spec.start))
