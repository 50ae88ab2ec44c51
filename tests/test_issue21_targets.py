"""Issue 21, second pass: the loop map's accuracy on the exact plant, the quasi-static
flexible feedforward (``feedforward: flexible``), lumped multi-frequency shapers, and the
shipped designs against the issue's targets.

References: an elastic mode that frame feedback cannot see keeps the plant's own eigenvalue
e^{±iω₁h} on the unit circle (ω₁ the exact engine's free-joint frequency, computed apart); the
Euler-Bernoulli beam's inertia-relieved static shape under a uniform angular acceleration α
about its pin (closed form: the chord lags the root tangent by 11 ρ L⁴ α / (120 EI) and the
pinned (mass-weighted) frame by 11 ρ L⁴ α / (840 EI)); Singer & Seering's residual V of a
shaper at its design frequencies (0 for ZVD); the issue's targets.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

import flexsim
from flexsim.scenario import validate

ROOT = Path(__file__).resolve().parents[1]
CONTROL = ROOT / "scenarios" / "control"
L, RHO, EI = 3.657, 4.015, 756.65
PAPER = {"kinematics": "second-order", "kinetic_energy": "quadratic",
         "orientation_constraints": False}


def _single(controller: dict, link: dict, model: dict | None = None):
    data = {"links": [{"length": L, "mass_per_length": RHO, "EI": EI, **link}],
            "model": {**PAPER, **(model or {})},
            "simulation": {"duration": 0.1, "dt": 1e-3},
            "controller": {"sample_time": 0.002, "model": "rigid", **controller},
            "reference": {"shape": "triangular-velocity", "peak_rate": 0.5, "duration": 0.2},
            "sensors": [{"kind": "encoder"}, {"kind": "slope", "at": 0.0}]}
    return validate(yaml.safe_load(yaml.safe_dump(data)), Path("."), "t")


def test_loop_map_resolves_an_undamped_mode_on_the_exact_plant():
    """Fig. 9's loop on the exact plant: the first pinned mode is invisible to the frame, so
    its eigenvalue is the plant's e^{iω₁h}; the map resolves |z| = 1 to 1e-9 (it was 1.0003
    with the nested differences).  About the start the verdict is stable with that mode
    named as unreached (third pass: it was "marginal"); along the run it is unstable (the
    deadbeat law's amplitude-dependent divergence, ``test_issue21_verdicts``)."""
    from flexsim.analysis.loop import build_loop, loop_analysis
    from flexsim.drivers.closed_loop_chain import plant_frequencies
    from flexsim.drivers.loop_map import analyse

    sc = flexsim.load_scenario(ROOT / "scenarios" / "closed_loop_fig9_rigid_frame.yaml",
                               ["model.engine=exact", "model.segments=8"])
    cl = build_loop(sc)
    lm = analyse(cl)
    w1 = float(plant_frequencies(cl.system, cl.plant)[0])
    s = lm.s()
    k = int(np.argmin(np.abs(np.abs(s) - w1) + 10 * (lm.eigenvalues.imag < 0)))
    assert abs(s[k]) == pytest.approx(w1, rel=1e-7)
    assert abs(abs(lm.eigenvalues[k]) - 1.0) < 1e-9
    assert abs(lm.spectral_radius - 1.0) < 1e-9 and lm.resolution < 1e-9
    assert lm.unreached[k] and lm.verdict == "stable"
    rep = loop_analysis(sc)
    assert rep.start_verdict == "stable" and rep.band == pytest.approx(1e-6)
    assert rep.verdict == "unstable" and rep.run.verdict == "unstable"


def test_flexible_lead_is_the_beams_static_lag():
    """Λ of ``feedforward: flexible`` on one link against the closed form: encoder feedback
    (clamped-free functions, exact at the root) 11 ρL⁴/(120 EI); frame feedback (pinned-free,
    the mass-weighted frame) 11 ρL⁴/(840 EI)."""
    from flexsim.analysis.loop import build_loop

    c = RHO * L**4 / EI
    ctl = {"law": "pd", "omega": 3.0, "feedforward": "flexible"}
    enc = build_loop(_single({**ctl, "feedback": "encoder"},
                             {"modes": 4, "shape": "clamped-free", "hub_inertia": 6.5}))
    assert enc.pd.lead[0, 0] == pytest.approx(11 * c / 120, rel=1e-4)
    frame = build_loop(_single({**ctl, "feedback": "frame"},
                               {"modes": 8, "shape": "pinned-free", "hub_inertia": 6.5}))
    assert frame.pd.lead[0, 0] == pytest.approx(11 * c / 840, rel=3e-3)


def test_lumped_shaper_keeps_its_zeros():
    """exact_single's ten-frequency ZVD (3^10 impulses) lumped to <= 3000: sum 1, and at each
    design frequency V < 1e-5 (V = 0 unlumped)."""
    from flexsim.controllers.shapers import design, residual

    w = yaml.safe_load((CONTROL / "exact_single.yaml").read_text())["reference"]["shaper"][
        "frequencies"]
    A, t = design("zvd", w)
    assert 1000 < A.size <= 3000 and A.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.all(A > 0) and np.all(np.diff(t) > 0)
    assert max(residual(A, t, x) for x in w) < 1e-5
    assert t[-1] == pytest.approx(sum(2 * np.pi / x for x in w), rel=1e-3)


def test_shipped_exact_two_link_loop_is_stable_with_a_resolved_margin():
    from flexsim.analysis.loop import loop_analysis

    rep = loop_analysis(flexsim.load_scenario(CONTROL / "exact_two_link.yaml",
                                              ["model.segments=8"]))
    assert rep.verdict == "stable"
    assert rep.spectral_radius < 1 - 100 * rep.resolution and rep.resolution < 1e-9


@pytest.mark.slow
def test_two_link_design_holds_at_half_the_stiffness():
    """exact_two_link.yaml's controller frozen on the nominal arm (PD gains, the flexible
    lead Λ, the shaped references), both links at EI/2: no divergence over 3 s, tip-angle
    error and residual tip vibration within twice the targets (0.05 rad, 0.01 m) — the
    issue's robustness target (8 segments per link; before the third pass's frozen ZV at
    3.0 rad/s the residual was 2.06 x the target).  This replaces the nominal check (the
    nominal numbers, 4-5 times inside the targets, are in docs/control.md)."""
    from dataclasses import replace

    from flexsim.drivers.closed_loop_chain import simulate_chain_closed_loop
    from flexsim.results.summary import summary
    from flexsim.system import _build_loop

    f = CONTROL / "exact_two_link.yaml"
    nom = _build_loop(flexsim.load_scenario(f, ["model.segments=8"]))
    soft = _build_loop(flexsim.load_scenario(
        f, ["model.segments=8", f"links.0.EI={EI / 2}", f"links.1.EI={EI / 2}"]))
    assert not np.allclose(soft.pd.lead, nom.pd.lead)   # the frozen lead is not EI/2's own
    log = simulate_chain_closed_loop(replace(soft, pd=nom.pd, references=nom.references))
    t = np.asarray(log.data["time"])
    assert t[-1] == pytest.approx(3.0) and np.all(np.isfinite(log.data["torque"]))
    s = summary(log)
    assert s["max_abs_tip_angle_error_rad"] <= 2 * 0.05
    assert s["residual_tip_vibration_m"] <= 2 * 0.01


@pytest.mark.slow
def test_single_link_design_holds_at_half_the_stiffness():
    """exact_single.yaml's frozen shaper on a link of EI/2 (every frequency × 2^-1/2): the
    targets still hold (8 segments).  This replaces the nominal check (the nominal numbers,
    10-50 times inside the targets, are in docs/control.md): one 3 s run, not two."""
    res = flexsim.run(CONTROL / "exact_single.yaml",
                      ["model.segments=8", f"links.0.EI={EI / 2}"])
    s = res.summary
    assert res.diverged is None
    assert s["max_abs_tracking_error_rad"] <= 1e-3
    assert s["max_abs_tip_angle_error_rad"] <= 0.05
    assert s["residual_tip_vibration_m"] <= 0.005


def test_lqg_flexible_reference_is_the_static_shape_and_bad_feedforward():
    """law lqg with ``feedforward: flexible``: its modal reference S θ̈ bends the pinned link's
    chord off its frame by the closed form −11 ρL⁴ θ̈/(840 EI) (8 pinned-free functions); a
    feedforward a law does not use is refused with the key named."""
    from flexsim.analysis.loop import build_loop
    from flexsim.errors import ScenarioError
    from flexsim.sensing import output_matrix

    sc = _single({"law": "lqg", "feedback": "frame", "feedforward": "flexible",
                  "lqg": {"position": 1e6, "rate": 1e3, "effort": 1e-3}},
                 {"modes": 8, "shape": "pinned-free"})
    cl = build_loop(sc)
    modes = cl.system.modes
    rows = output_matrix(modes, ("deflection", "deflection"), np.array([0.0, L]),
                         modes.x_range[0])
    chord = ((rows[1] - rows[0]) / L) @ cl.lqg.shape[:, 0]
    assert chord == pytest.approx(-11 * RHO * L**4 / (840 * EI), rel=3e-3)
    for law, ff in (("computed-torque", "flexible"), ("lqg", "none")):
        ctl = {"law": law, "omega": 30.0} if law != "lqg" else {
            "law": "lqg", "lqg": {"position": 1.0, "effort": 1.0}}
        with pytest.raises(ScenarioError) as e:
            _single({**ctl, "feedforward": ff}, {"modes": 2})
        assert e.value.key == "controller.feedforward"
