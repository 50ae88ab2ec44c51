"""Issue 21, item 7: the exact plant's distributed sensors read at the sensor's position.

Reference: a continuum link in the static shape of a tip force on a cantilever,
curvature κ(s) = κ0 (1 − s/L), so that its slope relative to the root tangent is
β(s) = κ0 (s − s²/2L).  The rigid-finite-element state that represents it puts on each spring
(at s_k = (k − ½)Δ) the bend of its part, α_k = κ(s_k) Δ (exact for a linear κ).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from flexsim.drivers.exact_run import build_exact_plant, sensor_readings
from flexsim.scenario import validate

KAPPA0 = 0.02  # [1/m], small: the frame angle moves by O(κ0 L)


def _plant(N: int):
    text = f"""
links:
  - {{length: 1.8, mass_per_length: 4.015, EI: 756.65, modes: 1, segments: {N}}}
model: {{engine: exact}}
simulation: {{duration: 0.01, dt: 0.0005}}
"""
    return build_exact_plant(validate(yaml.safe_load(text), Path('.'), 'x')).plant


def _bent(plant) -> np.ndarray:
    model = plant.model
    lk = model.links[0]
    Q = np.zeros((1, model.nv))
    zs = lk.spring_index[lk.spring_axis == 2]
    s_k = (np.arange(lk.parts) + 0.5) * lk.delta
    Q[0, zs] = KAPPA0 * (1.0 - s_k / lk.length) * lk.delta
    return Q


def _beta(s: float, L: float = 1.8) -> float:
    return KAPPA0 * (s - s * s / (2 * L))


@pytest.mark.parametrize("at", [0.3, 1.13])
def test_slope_between_element_centres_is_second_order(at):
    errors = []
    for N in (8, 16, 32):
        plant = _plant(N)
        y = sensor_readings(plant, _bent(plant), [(0, "slope", at), (0, "slope", 0.0)])
        err = abs((y[0, 0] - y[0, 1]) - _beta(at))
        delta = 1.8 / N
        # linear interpolation of a quadratic: |β''| Δ²/8 at most (β'' = −κ0/L)
        assert err <= KAPPA0 / 1.8 * delta**2 / 8 * (1 + 1e-9) + 1e-15
        # the element holding s (the old reading): off by κ·(distance to its centre)
        lk = plant.model.links[0]
        starts = np.concatenate([[0.0], np.cumsum(lk.element_length)[:-1]])
        e = np.searchsorted(starts, at, side="right") - 1
        c = starts[e] + 0.5 * lk.element_length[e]
        errors.append((err, abs(_beta(c) - _beta(at))))
    if at == 0.3:  # the example: 8 segments on 1.8 m read the slope at 0.3375 m
        assert errors[0][1] > 15 * errors[0][0]
        assert errors[0][0] / errors[1][0] > 3.5 and errors[1][0] / errors[2][0] > 3.5


def test_slope_at_element_centre_exact_and_curvature_interpolated():
    plant = _plant(8)
    lk = plant.model.links[0]
    c3 = 3 * lk.delta  # centre of element 3
    s_mid = 2.5 * lk.delta + 0.3 * lk.delta  # between springs 3 and 4
    y = sensor_readings(plant, _bent(plant), [(0, "slope", c3), (0, "slope", 0.0),
                                              (0, "curvature", s_mid)])
    assert y[0, 0] - y[0, 1] == pytest.approx(_beta(c3), rel=1e-12)
    assert y[0, 2] == pytest.approx(KAPPA0 * (1 - s_mid / 1.8), rel=1e-12)
