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


def rest_to_rest_shape(kind: str, sigma: np.ndarray | float,
                       branch: np.ndarray | float | None = None,
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s, s', s'' (derivatives in σ) of the normalised rest-to-rest displacement of a rigid
    body driven by the profile ``kind`` (``Profile``: s'' = p/κ, so that s(1) = 1 and
    s'(0) = s'(1) = 0), at σ = t/T.  The one copy: the rigid trajectories of rest-to-rest
    references and prescribed laws (``flexsim.controllers.references.RestToRest``) and the
    designed joint torques (``flexsim.inputs.joint_inputs``); the compiled prescribed
    motion evaluates the same s'' formulas in scalar code (``prescribed_numba._qdd``, libm's
    sine: equal to round-off, tested).  With w = 2πσ and c = 8π/3:

        sine:      s = σ − sin w/(2π),   s' = 1 − cos w,   s'' = 2π sin w
        versine:   s = c [σ/(2π) − sin w/(4π²) − σ/(8π) + sin 2w/(32π²)]
                     (= σ − 2 sin w/(3π) + sin 2w/(12π)),
                   s' = c [(1 − cos w)/(2π) − (1 − cos 2w)/(8π)],   s'' = c (sin w − ½ sin 2w)
        bang-bang: s = 2σ², s' = 4σ, s'' = 4 (branch < ½);  1 − 2(1 − σ)², 4(1 − σ), −4

    ``branch`` (default σ; as ``t_mid`` for ``Profile``, the σ at which the piece is chosen)
    selects the bang-bang half and the phase: before 0 s = s' = s'' = 0, from 1 on s = 1 and
    s' = s'' = 0 (the body holds θ_f).
    """
    branch = sigma if branch is None else branch
    s_ = np.clip(sigma, 0.0, 1.0)
    w = 2.0 * np.pi * s_
    if kind == "sine":
        s, d1, d2 = s_ - np.sin(w) / (2 * np.pi), 1.0 - np.cos(w), 2 * np.pi * np.sin(w)
    elif kind == "versine":
        c = 8.0 * np.pi / 3.0
        s = c * (s_ / (2 * np.pi) - np.sin(w) / (4 * np.pi**2) - s_ / (8 * np.pi)
                 + np.sin(2 * w) / (32 * np.pi**2))
        d1 = c * ((1 - np.cos(w)) / (2 * np.pi) - (1 - np.cos(2 * w)) / (8 * np.pi))
        d2 = c * (np.sin(w) - 0.5 * np.sin(2 * w))
    elif kind == "bang-bang":
        first = branch < 0.5
        s = np.where(first, 2.0 * s_**2, 1.0 - 2.0 * (1.0 - s_)**2)
        d1 = np.where(first, 4.0 * s_, 4.0 * (1.0 - s_))
        d2 = np.where(first, 4.0, -4.0)
    else:
        raise ValueError(kind)
    on = branch < 1.0
    started = branch >= 0.0
    s = np.where(on, np.where(started, s, 0.0), 1.0)
    d1 = np.where(on & started, d1, 0.0)
    d2 = np.where(on & started, d2, 0.0)
    return s, d1, d2
