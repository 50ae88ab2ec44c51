"""The torque inputs T(t, t_mid) the plants are driven by: a batch of analytic profiles of one
kind (``Profile``: sine, bang-bang, versine of Section V, Fig. 5), a time table
(``TableProfile``), none (``NoInput``) and one per actuated coordinate (``JointInputs``).

Pure functions of time (no scenario, no files): their design from a scenario (the rest-to-rest
amplitude, tables read from files, warnings) is ``flexsim.controllers.profiles``'.  They live in
the model layer because the compiled integrators evaluate them in the step loop
(``flexsim.model.profiles_numba``, same arithmetic) and pack them by kind
(``flexsim.model.chain_numba.pack_inputs``).  ``t_mid`` (the RK4 step's midpoint) selects the
branch of a piecewise profile.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
