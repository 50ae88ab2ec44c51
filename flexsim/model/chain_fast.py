"""Fast evaluation of the chain equations (flexsim.model.chain) from precomputed invariants.

Same equations as the dense slot partials (``tests/oracles/chain_dense.py``, tested equal to
round-off), organised for speed:

* The partial of a slot coefficient with respect to a modal coordinate q_i is R_z(θ_i) times a
  *constant* body vector (``chain.TermTable.DV1``), except on the order-2 terms, whose
  q-partials pair only with order-0 slots whose q-partials vanish.  So the modal block of the
  mass matrix is three precomputed matrices per pair of links (the "invariants" of
  floating-frame formulations):

      M_{q_i q_i'} = K^z + cos(θ_i' − θ_i) K^c + sin(θ_i' − θ_i) K^s.

  Everything else involves one of the p rigid columns (ψ, θ_j): M_rr' = J_r·W J_r',
  M_{q_i r} = Σ_t P_tᵀ R_iᵀ (W J_r)_{k(t)}, and G the same with W a (+ gravity).
* Arrays are batch-last, (..., B), so every elementwise operation runs over contiguous cases,
  and the products with the slot Gram matrix W and the constant partials P are BLAS calls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

E_Z = np.diag([0.0, 0.0, 1.0])
E_XY = np.diag([1.0, 1.0, 0.0])
S_Z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
QUAD = np.array([2, 5, -2, -1])  # order-2 term columns (as chain.QUAD)


def _last(a: np.ndarray) -> np.ndarray:
    """Move the leading batch axis (B or 1) of a model array to the end."""
    return np.ascontiguousarray(np.moveaxis(a, 0, -1))


@dataclass(frozen=True)
class LinkT:
    """One link's term table, batch-last: V0 (3, nt, Bc), DV1 (3, nt, N, Bc), A (4, N, N, Bc),
    P (N, 3 nt) shared or (N, 3 nt, Bc), k and c (N, N, Bc)."""

    V0: np.ndarray
    DV1: np.ndarray
    A: np.ndarray
    coef: np.ndarray
    P: np.ndarray
    k: np.ndarray
    c: np.ndarray
    kc: np.ndarray   # [k | c] (N, 2N, Bc): elastic and damping forces in one product


@dataclass(frozen=True)
class Invariants:
    links: tuple      # LinkT per link
    pairs: tuple      # (i, i', K) with K = [K^z, K^c, K^s] stacked on the last axis
    W: np.ndarray     # (K, K) shared or (K, K, Bc)
    gw: np.ndarray    # (K, Bc)
    payload: np.ndarray | None  # J (Bc,) and s (n, Bc) of the payload's rotary inertia
    payload_s: np.ndarray | None
    gravity: bool = False            # any case with gravity
    Kall: np.ndarray | None = None   # (nq², 1 + 2 P) all pairs at once (shared links)
    q_lo: int = 0                    # first modal coordinate
    nq: int = 0                      # number of modal coordinates
    hub: np.ndarray | None = None            # (n, n, Bc) the hubs' share of M
    joint_damping: np.ndarray | None = None  # (n, n, Bc) joint friction D (G += D ẏ)


def precompute(model) -> Invariants:
    """Build the invariants of a ``ChainModel`` (called once by ``chain.chain_model``)."""
    links, terms, offs = model.links, model.terms, model.slot_offsets
    l = len(links)
    blocks: dict[tuple[int, int], list] = {}
    for j in range(l):
        Kj = 6 + links[j].N
        W = model.W[:, offs[j]:offs[j] + Kj, offs[j]:offs[j] + Kj]
        D = {}
        for i in range(j + 1):
            Ni = links[i].N
            if not Ni:
                continue
            dv = terms[i].DV1
            Dji = np.zeros((dv.shape[0], 3, Kj, Ni))
            if i == j:
                Dji[:] = dv[:, :, 3:, :]
            else:
                Dji[:, :, 0:3, :] = dv[:, :, 0:3, :]
            D[i] = Dji
        for i, Da in D.items():
            for i2, Db in D.items():
                acc = blocks.setdefault((i, i2), [0.0, 0.0, 0.0])
                for r, E in enumerate((E_Z, E_XY, S_Z)):
                    acc[r] = acc[r] + np.einsum("bdkc,bkl,de,belf->bcf", Da, W, E, Db)
    pairs = []
    for (i, i2), (kz, kc, ks) in sorted(blocks.items()):
        K3 = np.stack([kz, kc, ks], axis=-1)       # (Bc, N_i, N_i', 3)
        if K3.shape[0] == 1:
            K3 = np.ascontiguousarray(K3[0].reshape(-1, 3))   # (N_i N_i', 3): BLAS
        else:
            K3 = _last(K3)                                    # (N_i, N_i', 3, Bc)
        pairs.append((i, i2, K3))
    pairs = tuple(pairs)
    # the whole modal block in one product: M_qq (flat) = Kall @ [1, cos d_p, sin d_p]_p
    qall = np.concatenate([L.q_index for L in links]) if links else np.zeros(0, int)
    q_lo = int(qall[0]) if qall.size else 0
    nq = int(qall.size)
    Kall = None
    if pairs and all(K3.ndim == 2 for _, _, K3 in pairs):
        Kall = np.zeros((nq, nq, 1 + 2 * len(pairs)))
        for k, (i, i2, K3) in enumerate(pairs):
            Na, Nb = links[i].N, links[i2].N
            a0, b0 = int(links[i].q_index[0]) - q_lo, int(links[i2].q_index[0]) - q_lo
            K = K3.reshape(Na, Nb, 3)
            Kall[a0:a0 + Na, b0:b0 + Nb, 0] += K[..., 0]
            Kall[a0:a0 + Na, b0:b0 + Nb, 1 + 2 * k] = K[..., 1]
            Kall[a0:a0 + Na, b0:b0 + Nb, 2 + 2 * k] = K[..., 2]
        Kall = np.ascontiguousarray(Kall.reshape(nq * nq, -1))
    lt = []
    for L, t in zip(links, terms):
        P = t.DV1.reshape(t.DV1.shape[0], 3 * t.DV1.shape[2], t.DV1.shape[3])  # (Bc, 3nt, N)
        P = np.ascontiguousarray(P[0].T) if P.shape[0] == 1 else _last(P.transpose(0, 2, 1))
        lt.append(LinkT(_last(t.V0), _last(t.DV1), _last(t.A), t.coef, P, _last(L.k),
                        _last(L.c), _last(np.concatenate([L.k, L.c], axis=2))))
    W = np.ascontiguousarray(model.W[0]) if model.W.shape[0] == 1 else _last(model.W)
    Lp = links[-1]
    pay, pay_s = None, None
    if np.any(Lp.J_payload):
        pay, pay_s = Lp.J_payload.copy(), _last(payload_vector(model))
    hub, damp = joint_matrices(model)
    return Invariants(tuple(lt), pairs, W, _last(model.gw), pay, pay_s,
                      bool(np.any(model.gravity)), Kall, q_lo, nq,
                      None if hub is None else _last(hub), None if damp is None else _last(damp))


def _mv(A: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Σ_c A[..., c, b] q[c, b]: A (..., N, Bc), q (N, B) -> (..., B); BLAS when shared."""
    N = A.shape[-2]
    if N == 0:
        return np.zeros(A.shape[:-2] + (q.shape[1],))
    if A.shape[-1] == 1:
        return (A[..., 0].reshape(-1, N) @ q).reshape(A.shape[:-2] + (q.shape[1],))
    return np.einsum("...cb,cb->...b", A, q)


def _rot(c, s, X):
    """R_z X for X (3, ..., B); c, s (B,)."""
    out = np.empty_like(X)
    out[0] = c * X[0] - s * X[1]
    out[1] = s * X[0] + c * X[1]
    out[2] = X[2]
    return out


def _zx(X):
    out = np.empty_like(X)
    out[0], out[1], out[2] = -X[1], X[0], 0.0
    return out


def _yx(X):
    out = np.empty_like(X)
    out[0], out[1], out[2] = X[2], 0.0, -X[0]
    return out


def dynamics_T(model, y: np.ndarray, yd: np.ndarray, with_G: bool = True,
               elastic: bool = True):
    """Batch-last core: y, yd (n, B) -> M (n, n, B), G (n, B) or None, slot values C (3, K, B).

    G holds the velocity terms and gravity, and (``elastic``) the elastic and damping terms.
    """
    inv: Invariants = model.invariants
    n, B = y.shape
    p = model.n_joints
    rig = np.array(([model.psi_index] if model.base_rotation else []) + list(model.theta_index))
    th = y[model.theta_index]
    cos, sin = np.cos(th), np.sin(th)
    stack, C, Aqs = _slot_partials(model, y, yd, cos, sin, with_G)
    Jr = stack[:p]
    # products with the slot Gram matrix (symmetric): XW[m, d, k] = Σ_l W_kl stack[m, d, l]
    if inv.W.ndim == 2:
        XW = np.matmul(inv.W, stack)
    else:
        XW = np.einsum("klb,mdlb->mdkb", inv.W, stack)
    if with_G and inv.gravity:
        XW[p, 1] += model.gravity * inv.gw
    M = np.zeros((n, n, B))
    M[rig[:, None], rig[None, :]] = np.einsum("rdkb,sdkb->rsb", Jr, XW[:p])
    G = None
    if with_G:
        G = np.zeros((n, B))
        G[rig] = np.einsum("rdkb,dkb->rb", Jr, XW[p])
    _add_elastic_rows(model, M, G, XW, Aqs, cos, sin, y, yd, rig, elastic)
    _add_couplings(model, M, th)
    if with_G and elastic and inv.joint_damping is not None:
        G += _mv(inv.joint_damping, yd)
    return M, G, C


def _slot_partials(model, y: np.ndarray, yd: np.ndarray, cos: np.ndarray, sin: np.ndarray,
                   with_G: bool) -> tuple[np.ndarray, np.ndarray, list]:
    """The slot values C (3, K, B), the stack of rigid partials J_r (p rows) and (``with_G``)
    the slot accelerations at zero θ̈, q̈ (row p), and each link's A q (None without modes)."""
    inv: Invariants = model.invariants
    B = y.shape[1]
    Kt = model.K_total
    links, offs = model.links, model.slot_offsets
    l = len(links)
    p = model.n_joints
    r0 = 1 if model.base_rotation else 0
    thd = yd[model.theta_index]
    C = np.zeros((3, Kt, B))
    CD = np.zeros((3, Kt, B))
    Acc = np.zeros((3, Kt, B))
    m = p + 1 if with_G else p
    stack = np.zeros((m, 3, Kt, B))  # rigid partials J_r, then the accelerations
    Jr = stack[:p]
    Aqs = []
    for i, (L, lt) in enumerate(zip(links, inv.links)):
        N = L.N
        q0 = int(L.q_index[0]) if N else 0
        q, qd = y[q0:q0 + N], yd[q0:q0 + N]
        V = lt.V0 + _mv(lt.DV1, q)                    # (3, nt, B)
        Aq = None
        if with_G:
            VD = _mv(lt.DV1, qd)
            VDD = np.zeros_like(V)
        if N:
            Aq = _mv(lt.A, q)                          # (4, N, B)
            V[0, QUAD] += lt.coef[:, None] * np.einsum("kcb,cb->kb", Aq, q)
            if with_G:
                VD[0, QUAD] += 2.0 * lt.coef[:, None] * np.einsum("kcb,cb->kb", Aq, qd)
                VDD[0, QUAD] = 2.0 * lt.coef[:, None] * np.einsum("kcb,cb->kb", _mv(lt.A, qd),
                                                                  qd)
        Aqs.append(Aq)
        ci, si = cos[i], sin[i]
        if with_G:
            RV, RVD, RVDD = _rot(ci, si, np.stack([V, VD, VDD], axis=1)).transpose(1, 0, 2, 3)
        else:
            RV = _rot(ci, si, V)
        zRV = _zx(RV)
        if with_G:
            w = thd[i]
            cdt = w * zRV + RVD
            acc = -(w * w) * RV + 2.0 * w * _zx(RVD) + RVDD
            acc[2] = RVDD[2]
        for (a, b), (lo, hi) in [((offs[i], offs[i] + 6 + N), (3, 9 + N))] + [
                ((offs[j], offs[j] + 3), (0, 3)) for j in range(i + 1, l)]:
            C[:, a:b] += RV[:, lo:hi]
            Jr[r0 + i, :, a:b] += zRV[:, lo:hi]
            if with_G:
                CD[:, a:b] += cdt[:, lo:hi]
                Acc[:, a:b] += acc[:, lo:hi]
    if model.base_rotation:
        Jr[0] = _yx(C)
        if with_G:
            pd = yd[model.psi_index]
            pd2 = pd * pd        # 2ω×ċ + ω×(ω×c) with ω = ψ̇ e_y
            Acc[0] += 2.0 * pd * CD[2] - pd2 * C[0]
            Acc[2] -= 2.0 * pd * CD[0] + pd2 * C[2]
    if with_G:
        stack[p] = Acc
    return stack, C, Aqs


def _add_elastic_rows(model, M: np.ndarray, G: np.ndarray | None, XW: np.ndarray, Aqs: list,
                      cos: np.ndarray, sin: np.ndarray, y: np.ndarray, yd: np.ndarray,
                      rig: np.ndarray, elastic: bool) -> None:
    """Add each link's modal rows of M (coupled to the rigid coordinates) and of G (velocity
    terms, gravity and, ``elastic``, its spring and damper forces) from the Gram products XW."""
    inv: Invariants = model.invariants
    links, offs = model.links, model.slot_offsets
    l = len(links)
    p = model.n_joints
    with_G = G is not None
    m, B = XW.shape[0], y.shape[1]
    for i, (L, lt) in enumerate(zip(links, inv.links)):
        N = L.N
        if not N:
            continue
        nt = 9 + N
        Y = np.zeros((m, 3, nt, B))
        Y[:, :, 3:] = XW[:, :, offs[i]:offs[i] + 6 + N]
        for j in range(i + 1, l):
            Y[:, :, 0:3] += XW[:, :, offs[j]:offs[j] + 3]
        ci, si = cos[i], sin[i]
        Yb = np.empty_like(Y)                          # R_iᵀ Y
        Yb[:, 0] = ci * Y[:, 0] + si * Y[:, 1]
        Yb[:, 1] = -si * Y[:, 0] + ci * Y[:, 1]
        Yb[:, 2] = Y[:, 2]
        Yf = Yb.reshape(m, 3 * nt, B)
        Q = np.matmul(lt.P, Yf) if lt.P.ndim == 2 else np.einsum("cjb,mjb->mcb", lt.P, Yf)
        Q += np.einsum("mrb,rcb->mcb", Yb[:, 0, QUAD] * (2.0 * lt.coef)[:, None], Aqs[i])
        q0 = int(L.q_index[0])
        M[q0:q0 + N, rig] = Q[:p].transpose(1, 0, 2)
        M[rig[:, None], np.arange(q0, q0 + N)[None, :]] = Q[:p]
        if with_G:
            G[q0:q0 + N] += Q[p]
            if elastic:
                G[q0:q0 + N] += _mv(lt.kc, np.concatenate([y[q0:q0 + N], yd[q0:q0 + N]]))


def _add_couplings(model, M: np.ndarray, th: np.ndarray) -> None:
    """Add the modal couplings between links (their trigonometric tables), the payload's and
    the hubs' inertia to M."""
    inv: Invariants = model.invariants
    links = model.links
    B = th.shape[1]
    if inv.Kall is not None:
        trig = np.empty((inv.Kall.shape[1], B))
        trig[0] = 1.0
        for k, (i, i2, _) in enumerate(inv.pairs):
            d = th[i2] - th[i]
            trig[1 + 2 * k], trig[2 + 2 * k] = np.cos(d), np.sin(d)
        q0, nq = inv.q_lo, inv.nq
        M[q0:q0 + nq, q0:q0 + nq] += (inv.Kall @ trig).reshape(nq, nq, B)
    for i, i2, K3 in (() if inv.Kall is not None else inv.pairs):
        d = th[i2] - th[i]
        trig = np.stack([np.ones(B), np.cos(d), np.sin(d)])   # (3, B)
        Na, Nb = links[i].N, links[i2].N
        qa, qb = int(links[i].q_index[0]), int(links[i2].q_index[0])
        if K3.ndim == 2:
            M[qa:qa + Na, qb:qb + Nb] += (K3 @ trig).reshape(Na, Nb, B)
        else:
            M[qa:qa + Na, qb:qb + Nb] += np.einsum("cdrb,rb->cdb", K3, trig)
    if inv.payload is not None:
        s = inv.payload_s
        M += inv.payload * s[:, None] * s[None, :]
    if inv.hub is not None:
        M += inv.hub


def joint_rows(model) -> tuple[np.ndarray, np.ndarray]:
    """Root rows s_j (θ_j + φ'_y(B_j)·q_y, the root's material rotation) and encoder rows g_j
    (B, l, n) of the links' joints: q̇_j = g_j·ẏ is joint j's encoder rate (Eq. 27,
    ``flexsim.model.chain.outputs``); ½ J_h,j (g_j·ẏ)² the kinetic energy of its hub (the
    rotor reflected to the joint coordinate; for joint 1 g_1 = s_1)."""
    links = model.links
    B = links[0].J_payload.shape[0]
    S = np.zeros((B, len(links), model.n))
    Gr = np.zeros((B, len(links), model.n))
    for j, L in enumerate(links):
        qy = L.q_index[:L.N_y]
        S[:, j, model.theta_index[j]] = 1.0
        S[:, j, qy] = L.slope_B[:, :L.N_y]
        Gr[:, j] = S[:, j]
        if j > 0:
            P = links[j - 1]
            Gr[:, j, model.theta_index[j - 1]] -= 1.0
            Gr[:, j, P.q_index[:P.N_y]] -= P.slope_E[:, :P.N_y]
    return S, Gr


def joint_matrices(model) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Σ_j J_h,j s_j s_jᵀ (the hubs' share of M) and Σ_j c_j g_j g_jᵀ (joint friction in
    G = … + D ẏ), each (B, n, n), or None where every hub / friction is zero."""
    links = model.links
    J = [L.J_hub for L in links if L.J_hub is not None]
    c = [L.c_joint for L in links if L.c_joint is not None]
    any_J = bool(J) and any(np.any(x) for x in J)
    any_c = bool(c) and any(np.any(x) for x in c)
    if not (any_J or any_c):
        return None, None
    S, Gr = joint_rows(model)
    B = S.shape[0]
    zero = np.zeros(B)
    Jm = np.stack([zero if L.J_hub is None else L.J_hub for L in links], axis=1)
    cm = np.stack([zero if L.c_joint is None else L.c_joint for L in links], axis=1)
    hub = np.einsum("bj,bji,bjk->bik", Jm, Gr, Gr) if any_J else None
    damp = np.einsum("bj,bji,bjk->bik", cm, Gr, Gr) if any_c else None
    return hub, damp


def payload_vector(model) -> np.ndarray:
    """s with ½ J (s·ẏ)² the payload's rotary kinetic energy: (B, n)."""
    L = model.links[-1]
    s = np.zeros((L.J_payload.shape[0], model.n))
    s[:, model.theta_index[-1]] = 1.0
    s[:, L.q_index[:L.N_y]] = L.slope_E[:, :L.N_y]
    return s


def input_matrix(model, y: np.ndarray) -> np.ndarray:
    """B(y) (B, n, p) of Eq. 22: generalised forces of the joint torques [ψ?, θ_1..θ_l].

    Only the base rotation's column depends on y (cos θ_1 on link 1's out-of-plane slopes);
    the rest is computed once per model (``_constant_inputs``) and copied."""
    Bn = y.shape[0]
    B0 = _constant_inputs(model)
    if B0.shape[0] not in (1, Bn):
        B0 = _constant_inputs(model, Bn)
    if B0.shape[0] == Bn:
        Bm = B0.copy()
    else:
        Bm = np.empty((Bn,) + B0.shape[1:])
        Bm[...] = B0
    if model.base_rotation:
        L = model.links[0]
        Bm[:, 0, 0] = 1.0
        Bm[:, L.q_index[L.N_y:], 0] -= (np.cos(y[:, model.theta_index[0]])[:, None]
                                        * L.slope_B[:, L.N_y:])
    return Bm


def _constant_inputs(model, Bn: int | None = None) -> np.ndarray:
    """The y-independent part of B(y) (Bc, n, p), Bc the links' batch (1 for shared links);
    kept on the model after the first call (``Bn``: for that many rows, not kept)."""
    if Bn is None:
        cached = getattr(model, "_constant_inputs", None)
        if cached is not None:
            return cached
        Bn = max([1] + [a.shape[0] for L in model.links for a in (L.slope_B, L.slope_E)])
    Bm = np.zeros((Bn, model.n, model.n_joints))
    p0 = 1 if model.base_rotation else 0
    for j, L in enumerate(model.links):
        col = p0 + j
        Bm[:, model.theta_index[j], col] += 1.0
        Bm[:, L.q_index[:L.N_y], col] += L.slope_B[:, :L.N_y]
        if j > 0:
            P = model.links[j - 1]
            Bm[:, model.theta_index[j - 1], col] -= 1.0
            Bm[:, P.q_index[:P.N_y], col] -= P.slope_E[:, :P.N_y]
    if getattr(model, "_constant_inputs", None) is None:
        Bm.setflags(write=False)
        object.__setattr__(model, "_constant_inputs", Bm)   # frozen: a cache, not state
    return Bm
