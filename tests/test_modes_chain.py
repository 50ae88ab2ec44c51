"""`flexsim modes` through the chain engine (issue 6, item 2): chains, base rotation and
out-of-plane modes, linearised about steady rotation (``flexsim.analysis.modes.chain_campbell``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_MODEL
from typer.testing import CliRunner

import flexsim
from flexsim.analysis.modes import (
    campbell,
    chain_campbell,
    chain_for_modes,
    chain_linearisation,
    in_plane_frequencies,
    out_of_plane_frequencies,
    steady_rates,
)
from flexsim.build_chain import build_chain, chain_frequencies
from flexsim.cli import app
from flexsim.model.beam import beam_modes
from flexsim.model.chain import dynamics
from flexsim.model.integrals import modal_integrals
from flexsim.scenario import Scenario, validate
from tests.conftest import ROOT

SCEN = ROOT / "scenarios"
SPEEDS = [0.0, 2.0, 6.0, 12.0]
# Hamza-Cherif & Houmat (2004), Table 2: rotating cantilever, out-of-plane λ_1 at μ = 2..10
MU = [2.0, 4.0, 6.0, 8.0, 10.0]
HAMZA_CHERIF = [4.1373, 5.5850, 7.3603, 9.2568, 11.2023]


def _unit_link(n: int, **extra: object) -> Scenario:
    """One unit cantilever (m = L = EI = EI_out = 1: λ = ω, μ = Ω), n modes per direction."""
    link = {"length": 1.0, "mass_per_length": 1.0, "EI": 1.0, "modes": n,
            "shape": "clamped-free", "modes_out": n, "EI_out": 1.0,
            "shape_out": "clamped-free"}
    data = {"name": "unit-cantilever", "links": [link], "model": PAPER_MODEL,
            "simulation": {"duration": 1.0, "dt": 1e-4}, **extra}
    return validate(data, Path("."), "unit-cantilever")


@pytest.mark.parametrize("name", ["seed_open_loop", "spinup_6_stiffening",
                                  "spinup_6_conventional"])
@pytest.mark.parametrize("joint", ["locked", "free"])
def test_single_link_through_the_chain_equals_the_single_link_table(name, joint):
    """Pinned-free (seed: φ'(0) ≠ 0, the locked joint constrains θ = −φ'(0)·u) and clamped-free
    (spin-up) links, stiffening and conventional: eig(k + (h − m)Ω², reduced mass)."""
    sc = flexsim.load_scenario(SCEN / f"{name}.yaml")
    link, flags = sc.spec.links[0], sc.spec.model
    ints = modal_integrals(beam_modes(link.shape, link.modes, link.length,
                                      link.mass_per_length, link.EI))
    S = ints.m - ints.h if flags.stiffening else ints.m
    ref = in_plane_frequencies(ints, SPEEDS, S, joint)
    c = chain_campbell(sc, SPEEDS, joint)
    assert np.isfinite(ref).all() == np.isfinite(c.in_plane).all()
    np.testing.assert_allclose(c.in_plane, ref, rtol=1e-9)
    assert c.out_of_plane.shape == (len(SPEEDS), 0)  # the link has no modes_out
    assert c.notes == ()                               # nothing that matters was left out


def test_one_link_has_no_gyroscopic_terms_and_is_an_equilibrium():
    model, y = chain_for_modes(flexsim.load_scenario(SCEN / "seed_open_loop.yaml").spec)
    lin = chain_linearisation(model, y[0], 6.0, "locked")
    assert np.abs(lin.C).max() < 1e-12 * np.abs(lin.K).max()
    assert np.abs(lin.residual).max() < 1e-12 * np.abs(lin.K).max()


def test_hamza_cherif_out_of_plane_through_the_chain():
    lam = {n: chain_campbell(_unit_link(n), MU, "locked").out_of_plane[:, 0] for n in (4, 8, 12)}
    assert np.all(np.abs(lam[8] / lam[12] - 1) < 1e-3)   # converged in the mode count
    assert np.all(lam[4] >= lam[8] - 1e-12) and np.all(lam[8] >= lam[12] - 1e-12)  # Ritz
    np.testing.assert_allclose(lam[12], HAMZA_CHERIF, rtol=1e-4)


def test_in_plane_and_out_of_plane_of_one_link_through_the_chain():
    """Rotation about the joint (z): in-plane k + (h − m)Ω², out-of-plane k + hΩ²; the base
    turning about the vertical (ψ̇ = Ω): the roles swap — the link's y modes (vertical) are
    out of the plane of rotation.  Hence λ_in² = λ_out² − μ² (joint) and the reverse (base)."""
    ints = modal_integrals(beam_modes("clamped-free", 6, 1.0, 1.0, 1.0))
    soft = in_plane_frequencies(ints, MU, joint="locked")
    stiff = out_of_plane_frequencies(ints, MU)
    c = chain_campbell(_unit_link(6), MU, "locked")
    np.testing.assert_allclose(c.in_plane, soft, rtol=1e-9)
    np.testing.assert_allclose(c.out_of_plane, stiff, rtol=1e-9)
    np.testing.assert_allclose(c.in_plane**2, c.out_of_plane**2 - np.square(MU)[:, None],
                               rtol=1e-9)
    b = chain_campbell(_unit_link(6, base_rotation=True), MU, "locked")
    np.testing.assert_allclose(b.in_plane, stiff, rtol=1e-9)
    np.testing.assert_allclose(b.out_of_plane, soft, rtol=1e-9)
    assert c.notes == () and b.notes == ()


def test_nonlinear_chain_linearises_to_the_stiffened_frequencies():
    """Exact kinematics with the full energy (flexsim's defaults), linearised about steady
    rotation: the same k + (h − m)Ω² in plane and k + hΩ² out of plane as the paper's
    second-order model (they differ at third order only), to the kernel's quadrature."""
    ints = modal_integrals(beam_modes("clamped-free", 6, 1.0, 1.0, 1.0))
    full = {"model": {"kinematics": "exact", "kinetic_energy": "full",
                      "orientation_constraints": True}}
    c = chain_campbell(_unit_link(6, **full), MU, "locked")
    np.testing.assert_allclose(c.in_plane, in_plane_frequencies(ints, MU, joint="locked"),
                               rtol=1e-6)
    np.testing.assert_allclose(c.out_of_plane, out_of_plane_frequencies(ints, MU), rtol=1e-6)


def test_two_link_at_rest_equals_chain_frequencies():
    sc = flexsim.load_scenario(SCEN / "planar_two_link.yaml")
    system = build_chain(sc)                       # the simulator's own build
    ref = chain_frequencies(system.model, system.x0[:, :system.model.n])
    c = campbell(sc, [0.0])                        # torque-driven: joint free by default
    assert c.joint == "free"
    np.testing.assert_allclose(c.in_plane[0], ref, rtol=1e-9)
    assert c.out_of_plane.shape == (1, 0)


def test_locked_collinear_two_link_bounds_the_long_cantilever():
    """Both joints locked, the straight two-link arm (2 × 1.8 m) is one clamped-free beam of
    3.6 m: Rayleigh-Ritz bounds from above, decreasing with the mode count, at rest and in
    rotation (its k + (h − m)Ω² frequencies as reference)."""
    sc = flexsim.load_scenario(SCEN / "planar_two_link.yaml")
    speeds = [0.0, 5.0]
    ref = in_plane_frequencies(modal_integrals(beam_modes("clamped-free", 12, 3.6, 4.015,
                                                          756.65)), speeds, joint="locked")
    w = {n: chain_campbell(sc, speeds, "locked", n).in_plane[:, :3] for n in (3, 6, 10)}
    for n in (3, 6, 10):
        assert np.all(w[n] >= ref[:, :3] * (1 - 1e-9))
    assert np.all(w[10] <= w[6] * (1 + 1e-12)) and np.all(w[6] <= w[3] * (1 + 1e-12))
    np.testing.assert_allclose(w[10][:, 0], ref[:, 0], rtol=0.04)


def test_G_is_quadratic_in_modal_coordinates_and_rates():
    """What makes the unit-step central differences exact: along any modal or rate direction
    the third differences of G vanish, and the unit step agrees with a small one."""
    sc = flexsim.load_scenario(SCEN / "planar_two_link.yaml",
                               ["links.0.modes_out=2", "links.0.EI_out=500.0",
                                "links.0.shape_out=clamped-free", "links.1.modes_out=2",
                                "links.1.EI_out=500.0"])
    model, y = chain_for_modes(sc.spec)
    rng = np.random.default_rng(7)
    n, r = model.n, model.n - model.n_modes
    y = y[0] + np.concatenate([[0.3, -0.5], 0.05 * rng.standard_normal(n - r)])
    yd = steady_rates(model, 3.0) + np.concatenate([[0.2, -0.4],
                                                    0.1 * rng.standard_normal(n - r)])
    G = lambda Y, YD: dynamics(model, Y, YD)[1]  # noqa: E731
    scale = np.abs(G(y[None], yd[None])).max()
    E = np.eye(n)
    for which in ("q", "rate"):
        D = E[r:] if which == "q" else E
        vals = {a: (G(y + a * D, np.broadcast_to(yd, D.shape)) if which == "q"
                    else G(np.broadcast_to(y, D.shape), yd + a * D)) for a in (-2, -1, 1, 2)}
        third = vals[2] - 2 * vals[1] + 2 * vals[-1] - vals[-2]
        assert np.abs(third).max() < 1e-10 * scale
        h = 1e-4
        small = ((G(y + h * D, np.broadcast_to(yd, D.shape)) - G(y - h * D, np.broadcast_to(
            yd, D.shape))) if which == "q" else (G(np.broadcast_to(y, D.shape), yd + h * D)
                                                 - G(np.broadcast_to(y, D.shape), yd - h * D)))
        np.testing.assert_allclose(0.5 * (vals[1] - vals[-1]), small / (2 * h),
                                   atol=1e-7 * scale)


def test_cli_json_for_a_chain(tmp_path):
    sc = SCEN / "planar_two_link.yaml"
    r = CliRunner().invoke(app, ["modes", str(sc), "--speed", "0:4:3", "--json", "--joint",
                                 "locked", "--out", str(tmp_path / "c")])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert list(d) == ["speed", "in_plane", "out_of_plane", "warnings"]
    assert d["speed"] == [0.0, 2.0, 4.0]
    ref = chain_campbell(flexsim.load_scenario(sc), [0.0, 2.0, 4.0], "locked")
    np.testing.assert_allclose(d["in_plane"], ref.in_plane, rtol=1e-12)
    assert d["out_of_plane"] == [[], [], []]
    assert (tmp_path / "c_campbell.png").stat().st_size > 1000
    r = CliRunner().invoke(app, ["modes", str(sc), "--speed", "3", "--no-plots",
                                 "--set", "initial.theta=[0.0, 1.0]", "--joint", "locked"])
    assert r.exit_code == 0, r.output
    assert "not an equilibrium" in r.stdout   # a bent arm in rotation is reported


def test_coupled_families_are_split_by_mass_fraction():
    """Where in-plane and out-of-plane coordinates couple, the eigenproblem is solved whole and
    each frequency goes to the family holding most of its mode's mass: a 2 × 2 case by hand."""
    from flexsim.analysis.modes import ChainLinearisation, _split_eig

    K = np.array([[4.0, 0.5], [0.5, 9.0]])
    lin = ChainLinearisation(K, np.eye(2), np.zeros((2, 2)), np.zeros(2), np.array([1]),
                             np.array([0]))           # coordinate 1 in-plane, 0 out-of-plane
    w_in, w_out, cross = _split_eig(lin)
    lam = 6.5 + np.array([-1.0, 1.0]) * np.sqrt(2.5**2 + 0.25)   # eig of [[4, .5], [.5, 9]]
    np.testing.assert_allclose(w_in, [np.sqrt(lam[1])], rtol=1e-12)
    np.testing.assert_allclose(w_out, [np.sqrt(lam[0])], rtol=1e-12)
    assert cross == pytest.approx(0.5 / 9.0)
