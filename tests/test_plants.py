"""The Plant interface (issue 10): every engine's ``terms`` (M, G, B) against its own
``dynamics``, and the plants against each other where they overlap.

Two independent code paths meet in the first check: the single link's right-hand side solves
Eqs. 54-55 by their Schur complement (no mass matrix is formed) while ``terms`` writes M, G, B
out; the exact engine integrates by Pinocchio's ABA while ``terms`` takes its CRBA and bias
forces.  Solving M ÿ = B T − G must give the accelerations ``dynamics`` integrates.
"""

from __future__ import annotations

import numpy as np
import pytest

import flexsim
from flexsim.model.plant import ChainPlant, SingleLinkPlant
from flexsim.system import build_system
from tests.conftest import ROOT

SCEN = ROOT / "scenarios"
CASES = {
    "seed_open_loop": [],                                   # the closed form of Eqs. 54-55
    "planar_two_link": [],                                  # the paper's modal chain
    "two_link_large_motion": [],                            # the nonlinear chain (defaults)
    "fig2_arm": [],                                         # ψ, out-of-plane, gravity
    "planar_two_link_exact": ["model.engine=exact", "model.segments=4"],
}


def _plant(name: str, sets: list[str]):
    stem = name.removesuffix("_exact")
    sc = flexsim.load_scenario(SCEN / f"{stem}.yaml", sets)
    return build_system(sc).system.plant


def _state(plant, rng: np.random.Generator, B: int = 3) -> tuple[np.ndarray, np.ndarray]:
    n = (plant.n_state - 1) // 2
    return 0.3 * rng.standard_normal((B, n)), 0.5 * rng.standard_normal((B, n))


@pytest.mark.parametrize("name", sorted(CASES))
def test_terms_give_the_accelerations_dynamics_integrates(name):
    plant = _plant(name, CASES[name])
    rng = np.random.default_rng(7)
    y, yd = _state(plant, rng)
    # small modal amplitudes: the paper's truncated M stays positive definite
    y[:, len(plant.coordinates):] *= 0.01
    n, B = y.shape[1], y.shape[0]
    M, G, Bm = plant.terms(y, yd)
    p = Bm.shape[2]
    assert p == len(plant.coordinates)
    T = rng.standard_normal((B, p)) * 10.0
    acc = np.linalg.solve(M, (np.einsum("bij,bj->bi", Bm, T) - G)[..., None])[..., 0]
    x = np.concatenate([y, yd, np.zeros((B, 1))], axis=1).T.copy()
    f = plant.dynamics(lambda t, t_mid: T if p > 1 or name.endswith("exact") else T[:, 0])
    xd = f(0.0, x, 0.0)
    np.testing.assert_allclose(xd[:n].T, yd, rtol=0, atol=1e-14)
    np.testing.assert_allclose(xd[n:2 * n].T, acc, rtol=1e-9,
                               atol=1e-9 * np.abs(acc).max())
    # the work row is the joint power Tᵀ Bᵀ ẏ (Eq. 57 generalised)
    np.testing.assert_allclose(xd[2 * n], np.einsum("bp,bip,bi->b", T, Bm, yd), rtol=1e-12,
                               atol=1e-12 * np.abs(xd[2 * n]).max())


def test_single_link_terms_equal_the_modal_chain_on_the_paper_link():
    """The closed form of Eqs. 54-55 and the chain's Eqs. 18-22 on the same link (pinned-free,
    horizontal plane, the paper's model): M, G, B to 1e-11."""
    from flexsim.build_chain import build_chain

    sc = flexsim.load_scenario(SCEN / "seed_open_loop.yaml")
    single = build_system(sc).system.plant
    chain = build_chain(sc).plant
    assert isinstance(single, SingleLinkPlant) and isinstance(chain, ChainPlant)
    rng = np.random.default_rng(3)
    y, yd = _state(single, rng, 4)
    y[:, 1:] *= 0.05
    for a, b in zip(single.terms(y, yd), chain.terms(y, yd)):
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-11 * np.abs(b).max())
