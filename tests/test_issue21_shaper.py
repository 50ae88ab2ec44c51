"""Issue 21, item 2: reference shaping.

References: the exact response of a linear undamped link (matrix exponential over the pieces
of the piecewise-constant rigid feedforward torque, an independent integration), the residual
vibration V of Singer & Seering for ZV / ZVD / EI, and the design frequencies against the
plant's own (the Euler-Bernoulli pinned-free value 15.83 rad/s of the seed link).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
import yaml

from flexsim.controllers.shapers import design, impulses, residual
from flexsim.errors import ScenarioError
from flexsim.scenario import validate

L, RHO, EI = 3.657, 4.015, 756.65


def _loop(shaper=None, modes=1, stiffening=False, dt=1e-3, h=2e-3, duration=3.0, extra=None):
    ref = {"shape": "triangular-velocity", "peak_rate": 1.5, "duration": 0.6}
    if shaper:
        ref["shaper"] = shaper
    data = {"links": [{"length": L, "mass_per_length": RHO, "EI": EI, "modes": modes}],
            "model": {"stiffening": stiffening, "kinematics": "second-order",
                      "kinetic_energy": "quadratic", "orientation_constraints": False},
            "simulation": {"duration": duration, "dt": dt, "estimates": False},
            "controller": {"law": "computed-torque", "sample_time": h, "model": "rigid",
                           "feedback": "joint", "gains": {"C1": 0.0, "C2": 0.0}},
            "reference": ref, "sensors": [{"kind": "encoder"}]}
    for k, v in (extra or {}).items():
        data[k] = v
    return validate(yaml.safe_load(yaml.safe_dump(data)), Path("."), "t")


@pytest.mark.parametrize("kind", ["zv", "zvd", "ei"])
@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_residual_vibration_at_the_design_frequency(kind, zeta):
    A, t = impulses(kind, 10.0, zeta)
    assert A.sum() == pytest.approx(1.0, abs=1e-14)
    V = residual(A, t, 10.0, zeta)
    assert V == (pytest.approx(0.05, abs=1e-9) if kind == "ei" else pytest.approx(0, abs=1e-15))
    # robustness: ZVD and EI keep V below 5 % for ±10 % frequency error, ZV does not
    worst = max(residual(A, t, 10.0 * s, zeta) for s in (0.9, 1.1))
    assert (worst > 0.1) if kind == "zv" else (worst < 0.05 + 1e-9)


def test_two_mode_shaper_is_the_convolution():
    A, t = design("zv", [10.0, 31.0])
    assert t.size == 4 and A.sum() == pytest.approx(1.0)
    assert residual(A, t, 10.0) < 1e-15 and residual(A, t, 31.0) < 1e-15


def _exact_residual(ref, I1, m, k, d0, t_end):
    """Elastic energy left after the move, by exact propagation of the linear mode
    m ü + k u = φ'(0) T with T = I1 θ̈_s piecewise constant (f = 0: the link's θ decouples)."""
    D = 0.6
    breaks = np.unique(np.concatenate([ti + np.array([0.0, 0.5 * D, D]) for ti in ref.times]))
    breaks = np.concatenate([breaks, [t_end]])
    w = np.sqrt(k / m)
    Aug = np.zeros((3, 3))
    Aug[0, 1], Aug[1, 0] = 1.0, -w * w
    x = np.zeros(2)
    peak = 0.0
    for a, b in zip(breaks[:-1], breaks[1:]):
        T = I1 * float(np.ravel(ref(0.5 * (a + b))[2])[0])
        Aug[1, 2] = d0 * T / m
        x = (sla.expm(Aug * (b - a)) @ np.concatenate([x, [1.0]]))[:2]
        peak = max(peak, 0.5 * (m * x[1] ** 2 + k * x[0] ** 2))
    return 0.5 * (m * x[1] ** 2 + k * x[0] ** 2), peak


def test_rigid_feedforward_move_leaves_no_vibration_with_zv():
    from flexsim.drivers.closed_loop_chain import build_chain_closed_loop
    from flexsim.model.beam import beam_modes
    from flexsim.model.integrals import modal_integrals

    ig = modal_integrals(beam_modes("pinned-free", 1, L, RHO, EI))
    m, k, d0, I1 = ig.m[0, 0], ig.k[0, 0], ig.dphi_root[0], ig.I_origin
    assert abs(ig.f[0]) < 1e-12 * I1
    shaped = build_chain_closed_loop(_loop({"kind": "zv", "modes": [1]})).references[0]
    assert shaped.omegas[0] == pytest.approx(np.sqrt(k / m), rel=1e-12)
    assert shaped.omegas[0] == pytest.approx(15.83, abs=0.01)
    bare = build_chain_closed_loop(_loop()).references[0]
    e_zv, peak = _exact_residual(shaped, I1, m, k, d0, 3.0)
    from flexsim.controllers.shapers import ShapedReference

    e_0, _ = _exact_residual(ShapedReference(bare, np.ones(1), np.zeros(1)), I1, m, k, d0, 3.0)
    assert e_0 > 1e-3 * peak
    assert e_zv < 1e-26 * peak       # round-off


def test_sampled_loop_residual_drops_with_the_shaper():
    """The same move run by flexsim (sampled rigid feedforward, h = dt = 0.5 ms) on the linear
    link: ZV on the first mode leaves < 1e-4 of the unshaped residual vibration (measured
    2.5e-6: the reference's breaks fall on samples; the shaped ones do not)."""
    import flexsim
    from flexsim.results.summary import loop_summary

    res = {}
    for name, sh in (("none", None), ("zv", {"kind": "zv"})):
        log = flexsim.simulate(_loop(sh, dt=5e-4, h=5e-4, duration=1.2))
        res[name] = loop_summary(log)["residual_tip_vibration_m"]
    assert res["none"] > 0.05
    assert res["zv"] < 1e-4 * res["none"]


def test_exact_plant_frequencies_and_bad_modes():
    from flexsim.drivers.closed_loop_chain import build_chain_closed_loop

    sc = _loop({"kind": "zvd", "modes": [1, 2]}, stiffening=True,
               extra={"model": {"engine": "exact", "segments": 16}})
    cl = build_chain_closed_loop(sc)
    assert cl.references[0].omegas == pytest.approx((15.83, 51.29), abs=0.05)
    with pytest.raises(ScenarioError) as e:
        build_chain_closed_loop(_loop({"kind": "zv", "modes": [2]}))
    assert e.value.key == "reference.shaper.modes"
