"""Open-loop torque profiles F_θ1(t) for a rest-to-rest maneuver (Section V, Fig. 5).

Each profile is A·p(t/T) on 0 ≤ t < T and zero after, with p a unit shape.  Given θ_f and T the
amplitude is chosen so that a *rigid* link (I_1 θ̈ = F, I_1 = m L³/3) goes from rest at θ = 0 to
rest at θ_f at t = T — "from the double integral of F_θ1 / I" (paper, Section V):

=========  =====================================  ===========================  ==============
profile    p(s), s = t/T                          θ_f (rigid) = A T² κ / I_1    continuity
=========  =====================================  ===========================  ==============
sine       sin 2πs                                κ = 1/(2π)                    F; not F'
bang-bang  +1 on s < ½, −1 on ½ ≤ s < 1           κ = 1/4                       F jumps
versine    sin 2πs · (1 − cos 2πs)                κ = 3/(8π)                    F and F'
=========  =====================================  ===========================  ==============

(versine: sine times versine; ∫∫ p = (2π − π/2)/(4π²) = 3/(8π).)  ``table`` reads a two-column
CSV (time [s], torque [N m]) and interpolates linearly, zero outside the table.

Profiles take a leading batch axis: A and T are arrays (B,) and ``torque(t, t_mid)`` returns (B,).
``t_mid`` (the RK4 step's midpoint) selects the branch of a piecewise profile.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexsim.scenario.tables import read_time_table

KAPPA = {"sine": 1.0 / (2.0 * np.pi), "bang-bang": 0.25, "versine": 3.0 / (8.0 * np.pi)}
PROFILES = (*KAPPA, "table")


def design_amplitude(profile: str, inertia: np.ndarray | float, theta_final: np.ndarray | float,
                     maneuver_time: np.ndarray | float) -> np.ndarray:
    """A [N m] so that a rigid link of inertia I_1 [kg m²] goes rest-to-rest to θ_f in T."""
    return np.asarray(theta_final) * np.asarray(inertia) / (KAPPA[profile] * np.asarray(
        maneuver_time) ** 2)


@dataclass(frozen=True)
class Profile:
    """A batch of torque profiles of one kind.  A, T : (B,) [N m], [s]."""

    kind: str
    A: np.ndarray
    T: np.ndarray

    def __call__(self, t: float, t_mid: float) -> np.ndarray:
        s = t / self.T
        on = t_mid < self.T
        if self.kind == "sine":
            val = np.sin(2 * np.pi * s)
        elif self.kind == "versine":
            w = 2 * np.pi * s
            val = np.sin(w) * (1.0 - np.cos(w))
        elif self.kind == "bang-bang":
            val = np.where(t_mid < 0.5 * self.T, 1.0, -1.0)
        else:
            raise ValueError(self.kind)
        return np.where(on, self.A * val, 0.0)

    @property
    def breakpoints(self) -> np.ndarray:
        """Times where the profile or its derivative is not smooth, (B, k)."""
        if self.kind == "bang-bang":
            return np.stack([0.5 * self.T, self.T], axis=-1)
        return self.T[:, None]


@dataclass(frozen=True)
class TableProfile:
    """Torque interpolated linearly in a time table (the same for every case of the batch)."""

    time: np.ndarray
    torque: np.ndarray
    batch: int = 1

    def __call__(self, t: float, t_mid: float) -> np.ndarray:
        return np.full(self.batch, np.interp(t, self.time, self.torque, left=0.0, right=0.0))

    @property
    def breakpoints(self) -> np.ndarray:
        return self.time[None, :]


@dataclass(frozen=True)
class NoInput:
    """Zero torque."""

    batch: int = 1

    def __call__(self, t: float, t_mid: float) -> np.ndarray:
        return np.zeros(self.batch)

    @property
    def breakpoints(self) -> np.ndarray:
        return np.zeros((1, 0))


def read_torque_table(path: Path, key: str = "input.file") -> tuple[np.ndarray, np.ndarray]:
    """Two columns, time [s] and torque [N m]; an optional header line; times increasing.

    After its last row a torque table gives zero torque (like the analytic profiles after T; the
    ``TableProfile`` interpolation, unchanged).  A table that ends at a nonzero torque therefore
    drops to zero there: ``torque_table_warning`` says so, for the run's warnings.
    """
    return read_time_table(path, key, ("time", "torque"))


def torque_table_warning(time: np.ndarray, torque: np.ndarray,
                         key: str = "input.file") -> str | None:
    """The warning for a torque table whose last torque is not zero (None when it is zero).

    flexsim does not hold the last value: the torque drops to 0 after the table's last time, as
    documented in ``read_torque_table``; the builder adds this string to the run's warnings.
    """
    last = float(torque[-1])
    if last == 0.0:
        return None
    return (f"{key}: the table ends at {last:g} N m (t = {float(time[-1]):g} s); the torque "
            "drops to 0 after its last row (end the table with a 0 row to make that explicit)")


@dataclass(frozen=True)
class JointInputs:
    """One open-loop profile per actuated coordinate; ``__call__`` returns (B, p) [N m]."""

    profiles: tuple

    def __call__(self, t: float, t_mid: float) -> np.ndarray:
        return np.stack([p(t, t_mid) for p in self.profiles], axis=-1)

    @property
    def breakpoints(self) -> np.ndarray:
        return np.concatenate([p.breakpoints.ravel() for p in self.profiles])[None, :]


def sample_inputs(torque, t: np.ndarray, t_mid: np.ndarray) -> np.ndarray | None:
    """``torque(t_i, t_mid_i)`` of one case at many times at once: (K, p) [N m] for a
    ``JointInputs`` of batch-1 ``Profile`` / ``TableProfile`` / ``NoInput`` profiles (the
    values of the per-call evaluation, vectorised over the times), None for any other input
    (call it per time instead).  ``t``, ``t_mid`` : (K,) [s]."""
    if type(torque) is not JointInputs:
        return None
    t, t_mid = np.asarray(t, float), np.asarray(t_mid, float)
    cols = []
    for p in torque.profiles:
        if type(p) is Profile and p.A.size == 1:
            cols.append(p(t[:, None], t_mid[:, None])[:, 0])
        elif type(p) is TableProfile and p.batch == 1:
            cols.append(np.interp(t, p.time, p.torque, left=0.0, right=0.0))
        elif type(p) is NoInput and p.batch == 1:
            cols.append(np.zeros(t.size))
        else:
            return None
    return np.stack(cols, axis=-1) if cols else np.zeros((t.size, 0))
