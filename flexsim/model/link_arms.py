"""The paper's single link (Eqs. 54-55) for B arms at once: its modal integrals, the constant
data of its closed form and its highest frequency at rest, scaled from the dimensionless link
(issue 26).

A uniform link's functions are functions of ξ = x/L (``flexsim.model.beam.unit_shapes``), so
every quantity the closed form reads is a dimensionless number times a power of m, L and EI
(``flexsim.model.integrals.scaled_integrals``):

    m_ab = m̂_ab,  S = S_m m̂ − S_h ĥ,  m⁻¹ = m̂⁻¹                      (the same for every arm)
    g = m⁻¹ f = L √(mL) ĝ,  c = f·g = m L³ ĉ,  I_1 = m L³ Î
    ω_a = √(EI/(m L⁴)) ω̂_a    (K v = λ M v with M = D M̂ D, K = EI/(m L⁴) D K̂ D,
                               D = diag(L √(mL), 1, ..., 1): Eqs. 54-55 linearised at rest)

with the hats those of the unit link (``_unit_constants``, once per shape, mode count and
model flags).  ``flexsim.build.build_single_link`` builds a run through ``link_arms`` with B = 1
and a sweep builds all its distinct arms in one call (``flexsim.sweep.plan``): elementwise
products only, so each arm's numbers are the same bits either way.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from flexsim.model.integrals import ModalIntegrals, scaled_integrals, unit_integrals
from flexsim.model.linalg import eigvalsh_pair
from flexsim.model.single_link import SingleLinkModel


@dataclass(frozen=True)
class LinkArms:
    """B single links: ``integrals`` (every field with a leading axis B), ``model`` (the
    closed form's data, leading size B) and ``omega_max`` (B,) the highest elastic frequency
    of each link at rest [rad/s] (0 without modes; what the RK4 stability check reads)."""

    integrals: ModalIntegrals
    model: SingleLinkModel
    omega_max: np.ndarray


@functools.lru_cache(maxsize=256)
def _unit_constants(key: tuple, stiffening: bool, softening: bool,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float]:
    """(S, m⁻¹, ĝ, ĉ, ω̂_max) of the unit link of ``key``: the closed form's constants that do
    not scale, and those that scale by one factor per arm (module docstring)."""
    U = unit_integrals(key)
    N = U.m.shape[0]
    S = float(softening) * U.m - float(stiffening) * U.h
    m_inv = np.linalg.inv(U.m) if N else U.m.copy()
    g = m_inv @ U.f
    c = float(U.f @ g)
    w = 0.0
    if N:
        M = np.zeros((N + 1, N + 1))
        M[0, 0], M[0, 1:], M[1:, 0], M[1:, 1:] = U.I_origin, U.f, U.f, U.m
        K = np.zeros((N + 1, N + 1))
        K[1:, 1:] = U.k
        w = float(np.sqrt(max(float(eigvalsh_pair(K, M)[-1]), 0.0)))
    for a in (S, m_inv, g):
        a.setflags(write=False)
    return S, m_inv, g, c, w, float(N)


def link_arms(key: tuple, L: np.ndarray, m: np.ndarray, EI: np.ndarray,
              stiffening: bool = True, softening: bool | None = None) -> LinkArms:
    """The single links of the functions ``key`` (``BeamModes.unit``) with lengths L [m],
    masses per length m [kg/m] and stiffnesses EI [N m²], each (B,) (module docstring);
    ``stiffening`` / ``softening`` the model flags (``single_link_model``'s)."""
    softening = stiffening if softening is None else softening
    L, m, EI = (np.asarray(v, dtype=float).reshape(-1) for v in (L, m, EI))
    B = L.size
    I = scaled_integrals(key, L, m, EI)
    S, m_inv, g, c, w, N = _unit_constants(key, bool(stiffening), bool(softening))
    mL = m * L
    rep = lambda a: np.repeat(a[None], B, axis=0)  # noqa: E731
    model = SingleLinkModel(
        n_modes=int(N), length=L.copy(), I1=I.I_origin, m=I.m, k=I.k, h=I.h, f=I.f,
        dphi0=I.dphi_root, phi_tip=I.phi_tip, G_tip=I.G_tip, S=rep(S), m_inv=rep(m_inv),
        g=(L * np.sqrt(mL))[:, None] * g, c=(mL * L * L) * c, stiffening=bool(stiffening),
        softening=bool(softening))
    omega = np.sqrt(EI / (mL * L * L * L)) * w
    return LinkArms(I, model, omega)


def model_rows(model: SingleLinkModel, rows: np.ndarray) -> SingleLinkModel:
    """The arms ``rows`` of a batched model (their own B)."""
    from dataclasses import replace

    kw = {name: getattr(model, name)[rows] for name in (
        "length", "I1", "m", "k", "h", "f", "dphi0", "phi_tip", "G_tip", "S", "m_inv", "g",
        "c")}
    return replace(model, **kw)
