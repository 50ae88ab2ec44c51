"""Sensors and modal-coordinate extraction (Section V, Eqs. 27, 58-63).

Measurements of one link (frame coordinate x from the pin, plant modes φ_a, a = 1..N):

* joint encoder:  q = θ + φ'_a(0) u_a (Eq. 27) [rad] and q̇ [rad/s]; optional quantisation to a
  ``resolution`` [rad] (q only) and Gaussian noise;
* distributed sensors at x_i, each with its rate, of a kind of
  ``flexsim.model.sensor_kinds.SENSOR_KINDS`` (the d-th derivative of the deflection):
  ``slope``       u'(x_i)  = φ'_a(x_i) u_a   [rad]      (the paper's strain sensor, Eq. 59)
  ``deflection``  u(x_i)   = φ_a(x_i) u_a    [m]
  ``curvature``   u''(x_i) = φ''_a(x_i) u_a  [1/m]      (what a strain gauge reads: ε = −y u'')

so y = C u, ẏ = C u̇ with C_ia = φ_a^{(d_i)}(x_i).  Noise is ``noise`` [unit of the reading] and
``rate_noise`` [unit/s] standard deviation, from one seeded generator (reproducible;
drawn by the closed-loop driver, ``flexsim.drivers.closed_loop_chain.measure``).

Modal extraction (Eqs. 62-63): the controller assumes N_c modes, B_M,ia = φ_a^{(d_i)}(x_i) for
a ≤ N_c, and estimates û = B_M⁺ y, û̇ = B_M⁺ ẏ — B_M⁻¹ when there are as many sensors as modes
(Eq. 63: û = u_M + B_M⁻¹ B_R u_R, exact when the plant has no more modes than N_c), least
squares when there are more sensors.  Rows are scaled to unit norm first, so mixed kinds
(different units) weigh alike and the condition number is unit-free.  A singular B_M (two
identical sensors; curvature at a pinned end, which reads zero for every mode) is an error
naming the sensors; a condition number above ``COND_WARN`` a warning naming them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.model.beam import BeamModes, of_modes
from flexsim.model.sensor_kinds import SENSOR_KINDS

#: the derivative order and unit of each distributed kind (``flexsim.model.sensor_kinds``)
DERIV = {k: s.deriv for k, s in SENSOR_KINDS.items()}
UNITS = {k: s.unit for k, s in SENSOR_KINDS.items()}
COND_WARN = 1e3
COND_SINGULAR = 1e10


def output_matrix(modes: BeamModes, kinds: list[str] | tuple[str, ...],
                  at: np.ndarray, offset: float = 0.0) -> np.ndarray:
    """C_ia = φ_a^{(d_i)}(x_i) (S, N) for sensors of ``kinds`` at frame positions
    x_i = ``at`` + ``offset`` [m] (``offset``: the frame coordinate of the link root, −L/2 for
    the mass-centre frames of links 2, 3, ... of a chain).  A copy of the remembered matrix
    (``flexsim.model.beam.of_modes``)."""
    at = np.asarray(at, dtype=float)
    return of_modes(modes, ("C", tuple(kinds), at.tobytes(), float(offset)),
                 lambda: _output_matrix(modes, kinds, at, offset)).copy()


def _output_matrix(modes: BeamModes, kinds: list[str] | tuple[str, ...],
                   at: np.ndarray, offset: float) -> np.ndarray:
    C = np.zeros((len(kinds), modes.n))
    for i, (k, x) in enumerate(zip(kinds, at)):
        C[i] = modes.phi(np.array([x + offset]), DERIV[k])[:, 0]
    return C


@dataclass(frozen=True)
class ModalExtractor:
    """û = E y (Eqs. 62-63); E = B_M⁺ (N_c, S); ``cond`` of the row-scaled B_M."""

    E: np.ndarray
    B_M: np.ndarray
    cond: float

    def __call__(self, y: np.ndarray) -> np.ndarray:
        """y (B, S) -> û (B, N_c)."""
        return y @ self.E.T


def modal_extractor(modes_c: BeamModes, kinds: tuple[str, ...], at: np.ndarray,
                    key: str = "sensors", offset: float = 0.0,
                    index: tuple[int, ...] | None = None,
                    ) -> tuple[ModalExtractor, list[str]]:
    """B_M⁻¹ (square) or the least-squares B_M⁺ for the control model's N_c modes.

    Raises ``ScenarioError`` for fewer sensors than modes or a singular B_M; returns warnings
    for an ill-conditioned one.  ``key`` names the sensor list in the messages; ``at`` is
    measured from the link root, ``offset`` is the root's frame coordinate
    (``output_matrix``); ``index``: the sensors' positions in the scenario's list, for the
    messages (default 0, 1, ...).  Remembered per frozen modes and arguments
    (``flexsim.model.beam.of_modes``; an error is raised again each time).
    """
    at = np.asarray(at, dtype=float)
    ext, warnings = of_modes(modes_c, ("E", tuple(kinds), at.tobytes(), key, float(offset),
                                    None if index is None else tuple(index)),
                          lambda: _modal_extractor(modes_c, kinds, at, key, offset, index))
    return ext, list(warnings)


def _modal_extractor(modes_c: BeamModes, kinds: tuple[str, ...], at: np.ndarray, key: str,
                     offset: float, index: tuple[int, ...] | None,
                     ) -> tuple[ModalExtractor, list[str]]:
    Nc, S = modes_c.n, len(kinds)
    if S < Nc:
        raise ScenarioError("controller.modes", f"{Nc} modes cannot be extracted from {S} "
                                                "distributed sensor(s); give at least as many "
                                                "sensors as modes (Eq. 62)")
    B_M = output_matrix(modes_c, kinds, at, offset)
    idx = tuple(range(S)) if index is None else tuple(index)
    names = [f"{key}[{idx[i]}] ({k} at {x:g} m)" for i, (k, x) in enumerate(zip(kinds, at))]
    grid = np.linspace(*modes_c.x_range, 201)
    norms = np.linalg.norm(B_M, axis=1)
    for i, nrm in enumerate(norms):
        ref = np.max(np.linalg.norm(modes_c.phi(grid, DERIV[kinds[i]]), axis=0))
        if nrm <= 1e-9 * ref:
            raise ScenarioError(f"{key}[{idx[i]}].at", f"a {kinds[i]} sensor at {at[i]:g} m reads "
                                                  "zero for every mode of the control model; "
                                                  "modal extraction (Eq. 62) is singular there")
    Bs = B_M / norms[:, None]
    sv = np.linalg.svd(Bs, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf
    if cond > COND_SINGULAR:
        raise ScenarioError(key, "modal extraction matrix B_M (Eq. 62) is singular for "
                                 + ", ".join(names) + "; move or remove sensors")
    warnings = []
    if cond > COND_WARN:
        warnings.append(f"{key}: modal extraction matrix B_M (Eq. 62) is ill-conditioned "
                        f"(condition number {cond:.3g}) for " + ", ".join(names)
                        + "; the estimated modal coordinates amplify noise and residual modes")
    E = np.linalg.pinv(Bs) / norms[None, :]
    for a in (E, B_M):
        a.setflags(write=False)
    return ModalExtractor(E, B_M, cond), warnings
