"""Issue 21, third pass: what ``flexsim loop`` decides on, checked against independent
references.

References: a linear time-invariant loop's product of sample-to-sample Jacobians grows like
its spectral radius to the N-th power (the deadbeat law on a rigid link: (4 − ρ)/(4 + ρ), the
closed form of ``flexsim.controllers.laws``); an elastic mode that frame feedback cannot see
keeps the plant's own eigenvalue e^{iω_k h} (ω_k the exact engine's free-joint frequencies,
computed apart), while a PPF layer on the pin's slope moves the first of them; the paper's
deadbeat law (Fig. 11) runs on the paper's modal plant and diverges on the exact one (the
issue's own runs: at 0.06 s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

import flexsim
from flexsim.scenario import validate

ROOT = Path(__file__).resolve().parents[1]
L, RHO, EI = 3.657, 4.015, 756.65
PAPER = {"kinematics": "second-order", "kinetic_energy": "quadratic",
         "orientation_constraints": False}


def _single(controller: dict, link: dict, model: dict | None = None, sensors=None):
    data = {"links": [{"length": L, "mass_per_length": RHO, "EI": EI, **link}],
            "model": {**PAPER, **(model or {})},
            "simulation": {"duration": 0.1, "dt": 1e-3},
            "controller": {"sample_time": 0.002, "model": "rigid", **controller},
            "reference": {"shape": "triangular-velocity", "peak_rate": 0.5, "duration": 0.2},
            "sensors": sensors or [{"kind": "encoder"}, {"kind": "slope", "at": 0.0}]}
    return validate(yaml.safe_load(yaml.safe_dump(data)), Path("."), "t")


def test_along_the_run_a_linear_loop_grows_at_its_spectral_radius():
    """Deadbeat law on a rigid link (linear, time-invariant along any reference): the product
    of the Jacobians along the moving run has ρ(Φ)^N, ρ(Φ) = (4 − ρ)/(4 + ρ)."""
    from flexsim.analysis.loop import build_loop
    from flexsim.drivers.loop_map import along_run

    rho, h = 0.5, 0.002
    sc = _single({"law": "pointwise-optimal", "feedback": "joint",
                  "weights": {"position": rho / h**2, "velocity": 1.0}},
                 {"modes": 0}, sensors=[{"kind": "encoder"}])
    run = along_run(build_loop(sc), 0.05)
    assert run.n_samples == 25
    assert run.rate == pytest.approx((4 - rho) / (4 + rho), abs=1e-6)
    assert run.verdict == "stable"


def test_frame_loop_leaves_the_plants_modes_and_ppf_reaches_the_first():
    """Computed torque on the frame (exact plant, 8 segments): the elastic modes near the
    circle are the plant's own e^{iω_k h} (unreached, k = 1, 2), the loop's verdict is stable
    with them named; a PPF layer on the pin's slope moves mode 1 off the plant's eigenvalue."""
    from flexsim.analysis.loop import build_loop, loop_analysis
    from flexsim.drivers.closed_loop_chain import plant_frequencies
    from flexsim.drivers.loop_map import analyse

    ctl = {"law": "computed-torque", "omega": 30.0, "feedback": "frame"}
    model = {"engine": "exact", "segments": 8}
    sc = _single(ctl, {"modes": 3}, model)
    cl = build_loop(sc)
    lm = analyse(cl)
    w_plant = plant_frequencies(cl.system, cl.plant)[:2]
    lam = lm.eigenvalues[lm.unreached]
    w_un = np.abs(lm.s()[lm.unreached])
    for w in w_plant:
        k = int(np.argmin(np.abs(w_un - w)))
        assert w_un[k] == pytest.approx(w, rel=1e-7)
        assert abs(abs(lam[k]) - 1.0) < 1e-8
    assert lm.verdict == "stable" and lm.reached_radius < 1 - lm.band
    rep = loop_analysis(sc, span=0.0)
    assert rep.verdict == "stable" and rep.n_unreached == lm.n_unreached >= 2
    ppf = analyse(build_loop(_single({**ctl, "damping": {"kind": "ppf", "sensor": 1,
                                                         "gain": 0.1}},
                                     {"modes": 3}, model)))
    w_ppf = np.abs(ppf.s()[ppf.unreached])
    assert np.all(np.abs(w_ppf / w_plant[0] - 1) > 1e-3)   # mode 1 reached: moved


def test_paper_deadbeat_loop_is_unstable_along_the_run_on_the_exact_plant():
    """Fig. 11 (modal model, 3 modes, deadbeat gains): about the start every mode it reaches
    is damped and the first pinned mode is unreached, on the exact plant as on the paper's;
    along the first 0.05 s of its run small errors grow more than tenfold per 10 samples on
    the exact plant (it diverges at 0.06 s), and shrink on the paper's."""
    from flexsim.analysis.loop import format_report, loop_analysis

    f = ROOT / "scenarios" / "closed_loop_fig11_modal3.yaml"
    exact = loop_analysis(flexsim.load_scenario(f, []), plant="exact")  # default segments
    assert exact.start_verdict == "stable" and exact.n_unreached >= 1
    assert exact.run.rate > 1.1 and exact.run.growth > 100
    assert exact.verdict == "unstable"
    assert "unstable along the run" in format_report(exact)
    paper = loop_analysis(flexsim.load_scenario(f, []))
    assert paper.run.rate < 1.0 and paper.verdict != "unstable"


@pytest.mark.slow
def test_two_link_design_is_stable_at_twice_the_segments():
    """exact_two_link.yaml at 32 segments per link (twice the default): every mode the loop
    reaches is damped by more than the marginal band.  (With the whole rate gain sampled,
    zeta 1 and no drive velocity loop, the same arm is unstable there by 1e-5, a mode above
    the Nyquist frequency aliased: docs/control.md; left out here for time.)"""
    from flexsim.analysis.loop import loop_analysis

    f = ROOT / "scenarios" / "control" / "exact_two_link.yaml"
    rep = loop_analysis(flexsim.load_scenario(f, ["model.segments=32"]), span=0.0)
    assert rep.verdict == "stable" and rep.spectral_radius < 1 - 5 * rep.band


def test_loop_designed_shaper_sits_on_the_loops_first_elastic_mode():
    """``shaper.joint: loop`` (no longer in the shipped two-link file, which freezes its ZV):
    on exact_two_link (8 segments) the design frequency is an oscillatory mode of the
    unshaped loop, below the plant's first locked-joint frequency (a joint held by a finite
    PD spring is softer than a locked one) and above 0.7 of it."""
    from dataclasses import replace

    from flexsim.drivers.loop_map import analyse
    from flexsim.system import _build_loop

    f = ROOT / "scenarios" / "control" / "exact_two_link.yaml"
    sh = "{kind: zv, joint: loop, modes: [1], damping: 0.05}"
    cl = _build_loop(flexsim.load_scenario(f, ["model.segments=8",
                                               f"reference.0.shaper={sh}"]))
    w = cl.references[0].omegas[0]
    bare = replace(cl, references=tuple(getattr(r, "base", r) for r in cl.references))
    w_loop, _ = analyse(bare).oscillatory()
    assert np.min(np.abs(w_loop / w - 1)) < 1e-9
    w_locked = float(cl.plant_frequencies("locked")[0])
    assert 0.7 * w_locked < w < w_locked


def test_along_span_out_of_range_names_the_option():
    from flexsim.analysis.loop import loop_analysis
    from flexsim.errors import ScenarioError

    sc = _single({"law": "pointwise-optimal", "feedback": "joint",
                  "weights": {"position": 1.0 / 0.002**2, "velocity": 1.0}},
                 {"modes": 0}, sensors=[{"kind": "encoder"}])
    for bad in (-0.1, 2.0, float("nan")):
        with pytest.raises(ScenarioError) as e:
            loop_analysis(sc, span=bad)
        assert e.value.key == "--along"
