"""The classical RK4 Butcher tableau (paper: dt = 1 ms), its stability limit on the imaginary
axis and the factors the compiled integrators multiply by.  In the model layer because the
compiled kernels (``flexsim.model.chain_numba``, ``prescribed_numba``, ``single_link_numba``)
step with it; ``flexsim.rk4`` steps any right-hand side with the same tableau."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit tableau; checks its own consistency conditions on construction."""

    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    c: tuple[float, ...]
    order: int

    def __post_init__(self) -> None:
        s = len(self.b)
        if len(self.c) != s or len(self.a) != s:
            raise ValueError("tableau sizes disagree")
        for i, row in enumerate(self.a):
            if len(row) != i:
                raise ValueError("explicit tableau: row i must have i entries")
            if abs(sum(row) - self.c[i]) > 1e-14:
                raise ValueError(f"row {i}: c_i must equal Σ_j a_ij")
        if abs(sum(self.b) - 1.0) > 1e-14:
            raise ValueError("Σ b_i must be 1")


RK4 = ButcherTableau(
    a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
    b=(1 / 6, 1 / 3, 1 / 3, 1 / 6),
    c=(0.0, 0.5, 0.5, 1.0),
    order=4,
)

#: RK4's stability region reaches the imaginary axis up to |λ dt| = 2√2 (undamped modes).
RK4_IMAG_LIMIT = 2.0 * np.sqrt(2.0)


def compiled_factors(dt: float) -> tuple[float, float, float, float]:
    """(dt·a21 = dt·a32, dt·a43, dt·b1 = dt·b4, dt·b2 = dt·b3) of ``RK4``: the factors
    ``rk_step`` multiplies by, for the compiled integrators' ``rk4_numba.rk4_stage``."""
    b_, c_ = RK4.b, RK4.c
    assert c_ == (0.0, 0.5, 0.5, 1.0) and b_[0] == b_[3] and b_[1] == b_[2]
    return dt * RK4.a[1][0], dt * RK4.a[3][2], dt * b_[0], dt * b_[1]
