"""Table 1 of the paper: centrifugal stiffening h_ij, modal mass m_ii, stiffness k_ii = ω_i².

Paper values (EI = 756.65 N m², m = 4.015 kg/m, L = 3.657 m, four pinned-free modes).  Our k_ii
come out about 0.05 % above the printed ones: k_ii = λ_i⁴ EI/(m L⁴) with the exact roots λ_i gives
250.48, 2630.50, ...; the printed values correspond to slightly different beam data, not to a
different method (h_ij and m_ii agree to every printed digit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.model.beam import beam_modes
from flexsim.model.integrals import modal_integrals

PAPER = {  # Baruh & Tadikonda, Table 1
    "h": [[6.397, 1.861, -0.366, 0.121],
          [1.861, 17.905, 6.195, -1.480],
          [-0.366, 6.195, 35.999, 12.635],
          [0.121, -1.480, 12.635, 60.673]],
    "m": [1.000, 1.000, 1.000, 1.000],
    "k": [250.37, 2629.13, 11444.72, 33467.04],
}
SEED_BEAM = {"length": 3.657, "mass_per_length": 4.015, "EI": 756.65}


@dataclass(frozen=True)
class Table1:
    h: np.ndarray   # (N, N)
    m: np.ndarray   # (N,) diagonal of m_ab
    k: np.ndarray   # (N,) diagonal of k_ab [1/s²]

    def as_dict(self) -> dict[str, list]:
        return {"h": self.h.tolist(), "m": self.m.tolist(), "k": self.k.tolist()}


def table1(modes: int = 4, shape: str = "pinned-free", length: float = SEED_BEAM["length"],
           mass_per_length: float = SEED_BEAM["mass_per_length"],
           EI: float = SEED_BEAM["EI"]) -> Table1:
    """Compute Table 1 for any uniform beam (the bounds of ``flexsim table1``: 1 .. 50 modes,
    the scenario bounds of the beam data; outside them ``ScenarioError``)."""
    from flexsim.model.beam import SHAPES
    from flexsim.scenario.bounds import check_beam, check_modes

    check_modes(modes, "--modes")
    check_beam(length, mass_per_length, EI)
    if shape not in SHAPES:
        raise ScenarioError("--shape", f"must be one of {', '.join(SHAPES)}, got {shape!r}")
    I = modal_integrals(beam_modes(shape, modes, length, mass_per_length, EI))
    return Table1(h=I.h, m=np.diag(I.m).copy(), k=np.diag(I.k).copy())
