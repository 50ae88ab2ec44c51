"""The paper chain's M(y), G(y, ẏ), B(y) (Eqs. 18-22) from the dense slot partials: the
reference method of ``flexsim.model.chain`` (its module docstring), kept as the oracle of the
invariant evaluation (``flexsim.model.chain_fast.dynamics_T``) and the compiled kernel
(``flexsim.model.chain_numba``), which production runs.  Moved here from
``flexsim.model.chain`` unchanged (issue 22)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsim.model.chain import QUAD, ChainModel
from flexsim.model.chain_fast import input_matrix, joint_matrices, payload_vector


@dataclass(frozen=True)
class Kinematics:
    """All slot coefficients of the arm at one state, components first, global slot axis
    last (Σ_j K_j): value c (B, 3, K), velocity cd, partials J (B, n, 3, K), acceleration
    with ÿ = 0, a (B, 3, K)."""

    c: np.ndarray
    cd: np.ndarray
    J: np.ndarray
    a: np.ndarray


def _rot(c: np.ndarray, s: np.ndarray, X: np.ndarray) -> np.ndarray:
    """R_z(θ) X for X (B, 3, ...) with c = cos θ, s = sin θ broadcast against X[:, 0]."""
    out = np.empty_like(X)
    out[:, 0] = c * X[:, 0] - s * X[:, 1]
    out[:, 1] = s * X[:, 0] + c * X[:, 1]
    out[:, 2] = X[:, 2]
    return out


def _zx(X: np.ndarray) -> np.ndarray:
    """e_z × X on axis 1."""
    out = np.empty_like(X)
    out[:, 0], out[:, 1], out[:, 2] = -X[:, 1], X[:, 0], 0.0
    return out


def _yx(X: np.ndarray) -> np.ndarray:
    """e_y × X on axis 1."""
    out = np.empty_like(X)
    out[:, 0], out[:, 1], out[:, 2] = X[:, 2], 0.0, -X[:, 0]
    return out


def _mv(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Σ_c A[..., c] v[b, c] for A (B|1, ..., N), v (B, N): BLAS when A is shared."""
    if A.shape[-1] == 0:
        return np.zeros((v.shape[0],) + A.shape[1:-1])
    if A.shape[0] == 1:
        return (v @ A[0].reshape(-1, A.shape[-1]).T).reshape((v.shape[0],) + A.shape[1:-1])
    return np.einsum("b...c,bc->b...", A, v)


def kinematics(model: ChainModel, y: np.ndarray, yd: np.ndarray) -> Kinematics:
    """Slot coefficients, their partials and accelerations (see the module docstring)."""
    B, n, Kt = y.shape[0], model.n, model.K_total
    th = y[:, model.theta_index]
    thd = yd[:, model.theta_index]
    cos, sin = np.cos(th), np.sin(th)
    C = np.zeros((B, 3, Kt))
    CD = np.zeros((B, 3, Kt))
    J = np.zeros((B, n, 3, Kt))
    Acc = np.zeros((B, 3, Kt))
    offs = model.slot_offsets
    for i, (L, tt) in enumerate(zip(model.links, model.terms)):
        q0, q1 = int(L.q_index[0]) if L.N else 0, int(L.q_index[-1]) + 1 if L.N else 0
        q, qd = y[:, q0:q1], yd[:, q0:q1]
        N = L.N
        V = tt.V0 + _mv(tt.DV1, q)                               # (B, 3, nt)
        VD = _mv(tt.DV1, qd)
        VDD = np.zeros_like(V)
        DV = np.array(np.broadcast_to(tt.DV1, (B,) + tt.DV1.shape[1:]))
        if N:
            Aq = _mv(tt.A, q)                                    # (B, 4, N)
            qAq = np.einsum("bkc,bc->bk", Aq, q)
            qdAq = np.einsum("bkc,bc->bk", Aq, qd)
            qdAqd = np.einsum("bkc,bc->bk", _mv(tt.A, qd), qd)
            V[:, 0, QUAD] += tt.coef * qAq
            VD[:, 0, QUAD] += 2.0 * tt.coef * qdAq
            VDD[:, 0, QUAD] = 2.0 * tt.coef * qdAqd
            DV[:, 0, QUAD, :] += 2.0 * tt.coef[:, None] * Aq
        ci, si = cos[:, i, None], sin[:, i, None]
        RV, RVD, RVDD = _rot(ci, si, V), _rot(ci, si, VD), _rot(ci, si, VDD)
        RDV = _rot(ci[..., None], si[..., None], DV)             # (B, 3, nt, N)
        w = thd[:, i, None, None]
        zRV = _zx(RV)
        cdt = w * zRV + RVD
        acc = -(w * w) * RV + 2.0 * w * _zx(RVD) + RVDD
        acc[:, 2] = RVDD[:, 2]
        Jq = RDV.transpose(0, 3, 1, 2)                           # (B, N, 3, nt)
        ti = model.theta_index[i]
        for (a, b), (lo, hi) in [((offs[i], offs[i] + 6 + N), (3, 9 + N))] + [
                ((offs[j], offs[j] + 3), (0, 3)) for j in range(i + 1, len(model.links))]:
            C[:, :, a:b] += RV[:, :, lo:hi]
            CD[:, :, a:b] += cdt[:, :, lo:hi]
            Acc[:, :, a:b] += acc[:, :, lo:hi]
            J[:, ti, :, a:b] += zRV[:, :, lo:hi]
            if N:
                J[:, q0:q1, :, a:b] += Jq[..., lo:hi]
    if model.base_rotation:
        pd = yd[:, model.psi_index][:, None, None]
        J[:, model.psi_index] = _yx(C)
        Acc += 2.0 * pd * _yx(CD) + pd * pd * _yx(_yx(C))
    return Kinematics(C, CD, J, Acc)


def _mass_from(model: ChainModel, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """M = Σ_kl W_kl J_k·J_l and J W (B, n, 3K), from the slot partials."""
    B, n = kin.J.shape[:2]
    Kt = model.K_total
    if model.W.shape[0] == 1:
        JW = (kin.J.reshape(-1, Kt) @ model.W[0]).reshape(B, n, -1)
    else:
        JW = np.matmul(kin.J, model.W[:, None]).reshape(B, n, -1)
    M = np.matmul(JW, kin.J.reshape(B, n, -1).transpose(0, 2, 1))
    Lp = model.links[-1]
    if np.any(Lp.J_payload):
        s = payload_vector(model)
        M += Lp.J_payload[:, None, None] * s[:, :, None] * s[:, None, :]
    hub, _ = joint_matrices(model)
    if hub is not None:
        M += hub
    return M, JW


def dynamics_reference(model: ChainModel, y: np.ndarray, yd: np.ndarray,
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``dynamics`` evaluated directly from the dense slot partials (the reference method)."""
    kin = kinematics(model, y, yd)
    B, n = y.shape
    M, JW = _mass_from(model, kin)
    G = np.matmul(JW, kin.a.reshape(B, -1, 1))[..., 0]
    if np.any(model.gravity):
        G += model.gravity[:, None] * np.matmul(kin.J[:, :, 1], model.gw[..., None])[..., 0]
    for L in model.links:
        q, qd = y[:, L.q_index], yd[:, L.q_index]
        G[:, L.q_index] += np.einsum("bcd,bd->bc", L.k, q) + np.einsum("bcd,bd->bc", L.c, qd)
    _, damp = joint_matrices(model)
    if damp is not None:
        G += np.einsum("bij,bj->bi", damp, yd)
    return M, G, input_matrix(model, y)
