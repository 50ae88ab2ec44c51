"""Control models: what the controller believes about the arm, as M'(·) and G'(·) of Eq. 23.

``rigid``  I_1 θ̈ = T (Eq. 23 with M' = I_1 = m L³/3, G' = 0).  Fed either the encoder angle q
    (``feedback: joint``, elasticity ignored altogether — approach 1 of Sec. III, which the paper
    reports unstable) or the frame angle θ = q − u'(0) (``feedback: frame``, Eqs. 27 and 58).
``modal``  Eq. 54 restricted to N_c modes (Eq. 61 for N_c = 1), with the modal coordinates û
    estimated from the sensors (Eqs. 60, 62-63):

        [I_1 + û S û] θ̈ + 2 θ̇ û̇ S û = T,        S = m − h (softening − stiffening, Table 1).

    This is the top row of Eq. 20 treated as in Eq. 29 with M_θv = f = 0, which holds for the
    paper's pinned-free functions ("for this particular example M_θv is zero").  For functions
    with f ≠ 0 (clamped-free) the model used is the exact elimination of ü through the bottom
    row (Eq. 28): θ̈ = β T − γ with β, γ from the N_c-mode Eqs. 54-55 (``accelerations`` at
    T = 0 and T = 1), M' = 1/β, G' = γ/β — for f = 0 this reduces to the form above.

Both return per-case (B,) arrays: M' [kg m²], G' [N m].  ``top_row``: Eq. 29 instead,
M' = I_1 + ûSû, G' = 2θ̇ û̇·Sû + f·ü̂.  ``terms`` hands either to the closed-loop driver
(``flexsim.drivers.closed_loop_chain``: coordinates y = [θ, û], B' = 1) as its ``rigid``,
``reduced`` (= ``modal``: for f ≠ 0 the elimination of ü *is* Eq. 28, B' = 1 − f·m⁻¹φ'(0) included,
since
1/β = B'⁻¹M') and ``top-row`` models: the chain's models of those names, in closed form on the
link's own integrals and ``stiffening``/``softening`` flags (which the chain engine lacks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsim.model.integrals import ModalIntegrals
from flexsim.model.single_link import SingleLinkModel, accelerations, matvec, single_link_model


@dataclass(frozen=True)
class RigidControlModel:
    """I_1 θ̈ = T: M' = I_1 [kg m²], G' = 0."""

    I1: float
    n_modes: int = 0

    def inertia_bias(self, th_d: np.ndarray, u: np.ndarray, u_d: np.ndarray,
                     ) -> tuple[np.ndarray, np.ndarray]:
        B = th_d.shape[0]
        return np.full(B, self.I1), np.zeros(B)

    def terms(self, y: np.ndarray, y_d: np.ndarray, v_dd: np.ndarray,
              ) -> tuple[np.ndarray, np.ndarray]:
        """M'' (B, 1, 1), G'' (B, 1) on y = [θ, û] for the closed-loop driver."""
        M, G = self.inertia_bias(y_d[:, 0], y[:, 1:], y_d[:, 1:])
        return M[:, None, None], G[:, None]


@dataclass(frozen=True)
class ModalControlModel:
    """Eq. 54 (Eq. 28 when f ≠ 0) on N_c modes; ``model`` holds their integrals."""

    model: SingleLinkModel
    top_row: bool = False

    @property
    def n_modes(self) -> int:
        return self.model.n_modes

    def inertia_bias(self, th_d: np.ndarray, u: np.ndarray, u_d: np.ndarray,
                     ) -> tuple[np.ndarray, np.ndarray]:
        """M', G' at the estimated state; th_d (B,), u, u_d (B, N_c)."""
        B = th_d.shape[0]
        a0, _ = accelerations(self.model, u, th_d, u_d, np.zeros(B))
        a1, _ = accelerations(self.model, u, th_d, u_d, np.ones(B))
        beta = a1 - a0
        return 1.0 / beta, -a0 / beta

    def terms(self, y: np.ndarray, y_d: np.ndarray, v_dd: np.ndarray,
              ) -> tuple[np.ndarray, np.ndarray]:
        """M'' (B, 1, 1), G'' (B, 1) on y = [θ, û] (v_dd: ü̂ for ``top_row``)."""
        th_d, u, u_d = y_d[:, 0], y[:, 1:], y_d[:, 1:]
        if not self.top_row:
            M, G = self.inertia_bias(th_d, u, u_d)
        else:
            m = self.model
            Su = matvec(m.S, u)
            M = m.I1 + np.einsum("bi,bi->b", u, Su)
            G = 2.0 * th_d * np.einsum("bi,bi->b", u_d, Su) + v_dd @ m.f[0]
        return M[:, None, None], G[:, None]


def modal_control_model(integrals: ModalIntegrals, length: float, n_modes: int,
                        stiffening: bool = True, softening: bool | None = None,
                        top_row: bool = False) -> ModalControlModel:
    """The first ``n_modes`` modes of a link's integrals as a control model (Eqs. 54, 61)."""
    sl = slice(0, n_modes)
    sub = ModalIntegrals(
        m=integrals.m[sl, sl], k=integrals.k[sl, sl], h=integrals.h[sl, sl],
        e=integrals.e[sl, sl], f=integrals.f[sl], t=integrals.t[sl],
        phi_root=integrals.phi_root[sl], dphi_root=integrals.dphi_root[sl],
        phi_tip=integrals.phi_tip[sl], dphi_tip=integrals.dphi_tip[sl],
        G_root=integrals.G_root[sl, sl], G_tip=integrals.G_tip[sl, sl],
        I_origin=integrals.I_origin, mass=integrals.mass)
    return ModalControlModel(single_link_model([sub], [length], stiffening, softening),
                             top_row)


ControlModel = RigidControlModel | ModalControlModel
