"""One energy vocabulary for every engine and shape set (issue 24, ``flexsim.model.energy``).

``energy/vibration`` = strain + the kinetic energy relative to the best-fit rigid arm: checked
against an independent least-squares fit of the rigid motion, for invariance under a change of
frame coordinates, against the single link's closed form, and across shape sets and engines on
the same arm (they agree to their own convergence).  That it is non-negative and below K +
strain on every shipped scenario is asserted in ``tests/test_entry_points.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

import flexsim
from flexsim.model import single_link as sl
from flexsim.model.beam import beam_modes
from flexsim.model.chain import chain_model, energy, link_integrals
from flexsim.model.energy import DATASETS, relative_kinetic
from flexsim.model.integrals import modal_integrals
from tests.conftest import SEED


def _spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def test_relative_kinetic_is_the_least_squares_rigid_fit():
    """K_rel = min over the rigid rates r* of ½ (ẏ − E r*)ᵀ M (ẏ − E r*), solved here as a
    least-squares problem on the Cholesky factor (another method than the Schur complement),
    and K = ½ p_rᵀ M_rr⁻¹ p_r + K_rel with p_r the joint momenta."""
    rng = np.random.default_rng(3)
    n, rig = 7, np.array([0, 2])
    M = np.stack([_spd(rng, n) for _ in range(4)])
    yd = rng.normal(size=(4, n))
    got = relative_kinetic(M, yd, rig)
    E = np.eye(n)[:, rig]
    for b in range(4):
        L = np.linalg.cholesky(M[b])
        r, *_ = np.linalg.lstsq(L.T @ E, L.T @ yd[b], rcond=None)
        d = yd[b] - E @ r
        assert got[b] == pytest.approx(0.5 * d @ M[b] @ d, rel=1e-12)
        p = (M[b] @ yd[b])[rig]
        K = 0.5 * yd[b] @ M[b] @ yd[b]
        assert K == pytest.approx(0.5 * p @ np.linalg.solve(M[b][np.ix_(rig, rig)], p)
                                  + got[b], rel=1e-12)
        assert 0 < got[b] < K


def test_relative_kinetic_is_independent_of_the_frame_coordinates():
    """Another choice of frames (r' = B r + C e, e' = A e: e.g. root tangent against mean
    axis, relative against absolute angles) gives the same K_rel: y' = J y, M' = J⁻ᵀ M J⁻¹."""
    rng = np.random.default_rng(4)
    n, rig, el = 6, np.array([0, 1]), np.array([2, 3, 4, 5])
    M, yd = _spd(rng, n)[None], rng.normal(size=(1, n))
    J = np.zeros((n, n))
    J[np.ix_(rig, rig)] = [[1.0, 0.0], [1.0, 1.0]]        # absolute -> relative angles
    J[np.ix_(rig, el)] = rng.normal(size=(2, 4))          # frame shifted by the deflection
    J[np.ix_(el, el)] = rng.normal(size=(4, 4)) + 3 * np.eye(4)
    Ji = np.linalg.inv(J)
    M2, yd2 = Ji.T @ M[0] @ Ji, J @ yd[0]
    assert relative_kinetic(M2[None], yd2[None], rig)[0] == pytest.approx(
        relative_kinetic(M, yd, rig)[0], rel=1e-10)
    # without joints everything is relative; without elastic coordinates nothing is
    assert relative_kinetic(M, yd, np.array([], int))[0] == pytest.approx(
        0.5 * yd[0] @ M[0] @ yd[0])
    assert relative_kinetic(M[:, :2, :2], yd[:, :2], rig)[0] == 0.0


@pytest.mark.parametrize("shape", ["pinned-free", "clamped-free"])
def test_single_link_closed_form_is_the_schur_complement(shape):
    """``single_link.energy``'s ½ u̇ᵀ(m − f fᵀ/(I_1 + uSu))u̇ against the general
    ``relative_kinetic`` on its mass matrix M = [[I_1 + uSu, fᵀ], [f, m]]."""
    rng = np.random.default_rng(5)
    my = beam_modes(shape, 3, 3.657, 4.015, 756.65)
    model = sl.single_link_model([modal_integrals(my)], [3.657], True)
    u, ud, thd = 0.1 * rng.normal(size=(5, 3)), rng.normal(size=(5, 3)), rng.normal(size=5)
    E = sl.energy(model, u, thd, ud)
    yd = np.concatenate([thd[:, None], ud], axis=1)
    ref = relative_kinetic(sl.mass_matrix(model, u), yd, np.array([0]))
    np.testing.assert_allclose(E.vibration - E.strain, ref, rtol=1e-12)
    if shape == "clamped-free":      # f ≠ 0: the rigid-fit term matters
        assert np.all(ref < 0.5 * np.einsum("bi,bi->b", ud, ud) - 1e-9)


def test_chain_energy_agrees_with_the_single_link():
    """One pinned-free link through the chain engine: kinetic, strain and vibration energy of
    the single link of Eqs. 54-55; pinned-free functions are orthogonal to the rigid rotation
    (f = 0), so the vibration energy is strain + ½ u̇ᵀu̇ (mass-orthonormal) exactly."""
    rng = np.random.default_rng(5)
    my = beam_modes("pinned-free", 3, 3.657, 4.015, 756.65)
    chain = chain_model([[link_integrals(my, None, None)]], False, 0.0)
    oracle = sl.single_link_model([modal_integrals(my)], [3.657], True)
    y, yd = 0.2 * rng.normal(size=(6, 4)), rng.normal(size=(6, 4))
    E = energy(chain, y, yd)
    S = sl.energy(oracle, y[:, 1:], yd[:, 0], yd[:, 1:])
    tol = dict(rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(E["kinetic"], S.kinetic, **tol)
    np.testing.assert_allclose(E["strain"], S.strain, **tol)
    np.testing.assert_allclose(E["vibration"], S.vibration, **tol)
    np.testing.assert_allclose(E["vibration"] - E["strain"],
                               0.5 * np.sum(yd[:, 1:] ** 2, axis=1), **tol)


DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true", "simulation.duration=1.2"]


@pytest.fixture(scope="module")
def seed_runs():
    """The seed maneuver (θ_f = 2 rad in T = 1 s) on the modal defaults with clamped-loaded
    and pinned-free functions, 3 and 6 modes each, and on the exact engine."""
    out = {}
    short = ["simulation.duration=1.3"]      # the comparisons are at t <= 1.2 s
    for shape in ("clamped-loaded", "pinned-free"):
        for n in (3, 6):
            out[shape, n] = flexsim.simulate(SEED, DEFAULTS + short + [
                f"links.0.shape={shape}", f"links.0.modes={n}"])
    out["exact"] = flexsim.simulate(SEED, DEFAULTS + short + ["model.engine=exact"])
    return out


def _at(log, t):
    return float(np.interp(t, log["time"], log["energy/vibration"]))


def test_every_engine_writes_the_same_energy_datasets(seed_runs):
    for log in seed_runs.values():
        assert {k for k in log.data if k.startswith("energy/")} == {
            f"energy/{k}" for k in DATASETS}
        # the energy balance K + strain + gravity − W = const closes the vocabulary
        E = log["energy/kinetic"] + log["energy/strain"] + log["energy/gravity"]
        W = log["energy/work"]
        assert np.max(np.abs(E - E[0] - W)) < 1e-3 * np.max(np.abs(W))


@pytest.mark.slow
def test_shapes_and_engines_agree_to_their_convergence(seed_runs):
    """Measured (vibration energy at t = 1.2 s, after the maneuver): clamped-loaded 392.08 /
    388.06 J, pinned-free 377.66 / 386.58 J with 3 / 6 modes, exact engine 387.71 J.  The
    frames differ (root tangent against mean axis) but the number does not, once converged."""
    t = 1.2
    cl3, cl6 = _at(seed_runs["clamped-loaded", 3], t), _at(seed_runs["clamped-loaded", 6], t)
    pf3, pf6 = _at(seed_runs["pinned-free", 3], t), _at(seed_runs["pinned-free", 6], t)
    ex = _at(seed_runs["exact"], t)
    assert abs(pf6 - cl6) < 0.005 * ex                 # 0.4 %
    assert abs(pf6 - cl6) < 0.2 * abs(pf3 - cl3)       # and closing with the modes (3.7 %)
    assert abs(cl6 - ex) < 0.003 * ex                  # 0.09 %
    assert abs(pf6 - ex) < abs(pf3 - ex)
    # after the maneuver the vibration energy is nearly conserved (no torque, no damping)
    log = seed_runs["exact"]
    assert abs(_at(log, 1.2) - _at(log, 1.05)) < 1e-3 * ex
