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

The input records (``Profile``, ``TableProfile``, ``NoInput``, ``JointInputs``) are defined in
``flexsim.model.inputs``, beside the compiled kernels that evaluate them
(``flexsim.model.profiles_numba``); this module designs them from a scenario (amplitudes,
tables, warnings) and names them for its callers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexsim.model.inputs import (  # noqa: F401  (the input records, defined in the model layer)
    JointInputs,
    NoInput,
    Profile,
    TableProfile,
    sample_inputs,
)
from flexsim.scenario.tables import read_time_table

KAPPA = {"sine": 1.0 / (2.0 * np.pi), "bang-bang": 0.25, "versine": 3.0 / (8.0 * np.pi)}
PROFILES = (*KAPPA, "table")


def design_amplitude(profile: str, inertia: np.ndarray | float, theta_final: np.ndarray | float,
                     maneuver_time: np.ndarray | float) -> np.ndarray:
    """A [N m] so that a rigid link of inertia I_1 [kg m²] goes rest-to-rest to θ_f in T."""
    return np.asarray(theta_final) * np.asarray(inertia) / (KAPPA[profile] * np.asarray(
        maneuver_time) ** 2)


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
