"""Beam admissible functions against published roots, orthonormality and the beam equation."""

import numpy as np
import pytest

from flexsim.model.beam import SHAPES, beam_modes, gauss_legendre, roots

# Blevins, "Formulas for Natural Frequency and Mode Shape", Table 8-1 (λ = βL)
PUBLISHED = {
    "clamped-free": [1.87510407, 4.69409113, 7.85475744, 10.99554073, 14.13716839],
    "pinned-free": [3.92660231, 7.06858275, 10.21017612, 13.35176878, 16.49336143],
    "free-free": [4.73004074, 7.85320462, 10.9956078, 14.1371655, 17.2787597],
}
PUBLISHED["clamped-loaded"] = PUBLISHED["clamped-free"]   # without a load


@pytest.mark.parametrize("shape", SHAPES)
def test_roots_match_published_values(shape):
    # the published values have 7-8 digits
    np.testing.assert_allclose(roots(shape, 5), PUBLISHED[shape], rtol=0, atol=6e-8)


@pytest.mark.parametrize("shape", SHAPES)
def test_high_roots_follow_asymptote(shape):
    # λ_a → (a + 1/4)π pinned-free, (a - 1/2)π clamped-free, (a + 1/2)π free-free
    a = np.arange(1, 31)
    offset = {"pinned-free": 0.25, "clamped-free": -0.5, "free-free": 0.5,
              "clamped-loaded": -0.5}[shape]
    np.testing.assert_allclose(roots(shape, 30)[10:], ((a + offset) * np.pi)[10:], atol=1e-12)


@pytest.mark.parametrize("shape", SHAPES)
def test_orthonormal_to_mode_20(shape):
    m = 4.015
    modes = beam_modes(shape, 20, 3.657, m, 756.65)
    x, w = gauss_legendre(modes)
    P = modes.phi(x)
    M = m * (P * w) @ P.T
    assert np.abs(M - np.eye(20)).max() < 1e-9


@pytest.mark.parametrize("shape", SHAPES)
def test_modes_satisfy_beam_equation_and_boundary_conditions(shape):
    # EI φ'''' = m ω² φ inside; the boundary values of the shape family at the ends.
    m, EI, L = 2.0, 50.0, 1.5
    modes = beam_modes(shape, 20, L, m, EI)
    lo, hi = modes.x_range
    x = np.linspace(lo, hi, 41)
    lhs = EI * modes.phi(x, 4)
    rhs = m * modes.omega[:, None] ** 2 * modes.phi(x)
    scale = np.abs(rhs).max(axis=1, keepdims=True)
    assert np.abs(lhs - rhs).max() / scale.max() < 1e-10
    zero = {"pinned-free": ((0, 2), (2, 3)), "clamped-free": ((0, 1), (2, 3)),
            "free-free": ((2, 3), (2, 3)), "clamped-loaded": ((0, 1), (2, 3))}[shape]
    for end, derivs in zip((lo, hi), zero):
        for d in derivs:
            val = modes.phi([end], d)[:, 0] / modes.beta**d
            assert np.abs(val).max() < 1e-9, (end, d)


def test_pinned_free_mode_is_classic_form():
    # φ ∝ sin βx + (sin βL / sinh βL) sinh βx, normalised; checked where the classic form is
    # still accurate (mode 3).
    L, m = 2.0, 3.0
    modes = beam_modes("pinned-free", 3, L, m, 10.0)
    b = modes.beta[2]
    x = np.linspace(0, L, 20001)
    classic = np.sin(b * x) + np.sin(b * L) / np.sinh(b * L) * np.sinh(b * x)
    classic /= np.sqrt(m * np.trapezoid(classic**2, x) if hasattr(np, "trapezoid")
                       else m * np.trapz(classic**2, x))
    np.testing.assert_allclose(modes.phi(x)[2], classic, atol=1e-7)


@pytest.mark.parametrize("tip", [(0.7, 0.0, 0.0), (0.0, 0.0, 0.05), (1.46, 0.78, 0.46)])
def test_clamped_loaded_modes_satisfy_beam_equation_and_loaded_end(tip):
    """EI φ'''' = m ω² φ inside, φ = φ' = 0 at the root, and at the loaded end the rigid
    body's inertia forces: EI φ'' = ω² (S φ + J φ'), EI φ''' = −ω² (m_t φ + S φ')."""
    m, EI, L = 1.5, 400.0, 1.0
    mt, St, Jt = tip
    modes = beam_modes("clamped-loaded", 12, L, m, EI, tip=tip)
    x = np.linspace(0.0, L, 41)
    rhs = m * modes.omega[:, None] ** 2 * modes.phi(x)
    assert np.abs(EI * modes.phi(x, 4) - rhs).max() < 1e-10 * np.abs(rhs).max()
    for d in (0, 1):
        assert np.abs(modes.phi([0.0], d)[:, 0] / modes.beta**d).max() < 1e-9
    p0, p1, p2, p3 = (modes.phi([L], d)[:, 0] for d in range(4))
    w2 = modes.omega**2
    scale = EI * np.abs(modes.phi(x, 3)).max(axis=1)
    assert np.all(np.abs(EI * p2 - w2 * (St * p0 + Jt * p1)) < 1e-9 * scale)
    assert np.all(np.abs(EI * p3 + w2 * (mt * p0 + St * p1)) < 1e-9 * scale)
    # the roots increase and lie below the unloaded ones (a load lowers every frequency)
    free = roots("clamped-free", 12)
    assert np.all(np.diff(modes.lam) > 0) and np.all(modes.lam < free + 1e-12)


def test_every_reader_of_a_shape_takes_it_from_its_shape_def():
    """A family of admissible functions is one ``ShapeDef`` (issue 22: a new shape touches
    ``model/beam.py`` alone): the schema's accepted names, the log's tip-deflection frames and
    the first link's pin check read ``SHAPE_DEFS``; and the registry's roots are the
    textbook ones (Blevins, Table 8-1: λ₁ of pinned-free 3.9266, clamped-free 1.8751,
    free-free 4.7300)."""
    import typing
    from pathlib import Path

    from flexsim.errors import ScenarioError
    from flexsim.model.beam import SHAPE_DEFS, SHAPES, roots
    from flexsim.results.labels import FRAME_OF_SHAPE
    from flexsim.scenario import load_scenario
    from flexsim.scenario.schema import ShapeName

    assert typing.get_args(ShapeName) == SHAPES
    assert FRAME_OF_SHAPE == {k: d.frame for k, d in SHAPE_DEFS.items()}
    for name, lam1 in (("pinned-free", 3.9266), ("clamped-free", 1.8751),
                       ("free-free", 4.7300), ("clamped-loaded", 1.8751)):
        assert abs(roots(name, 1)[0] - lam1) < 1e-4
    free_root = [k for k, d in SHAPE_DEFS.items() if d.root == "free"]
    assert free_root == ["free-free"]
    with pytest.raises(ScenarioError, match=r"links\[0\]\.shape.*free-free"):
        load_scenario(Path(__file__).parents[1] / "scenarios" / "seed_open_loop.yaml",
                      ["links.0.shape=free-free"])
