"""One flexible link pinned at the base, rotating in a horizontal plane (Eqs. 38, 40, 54-57).

Symbols
-------
θ        frame ("shadow") angle from the inertial x axis [rad]
u_a      in-plane modal coordinates, a = 1..N [sqrt(kg) m]
T        joint torque on the link [N m]
I_1      m L³ / 3, inertia of the undeformed link about the pin [kg m²]
m, k, h, f, φ'(0), φ(L), G(L)   modal integrals (flexsim.model.integrals)

Kinetic and potential energy (Eq. 38 and 40 with ψ = 0, out-of-plane modes and gravity absent):

    2K = I_1 θ̇² + 2 f_a u̇_a θ̇ + m_ab u̇_a u̇_b + S_ab u_a u_b θ̇²,     V = ½ k_ab u_a u_b,

with S = m − h (softening minus stiffening).  Lagrange's equations give

    [I_1 + S_ab u_a u_b] θ̈ + f_a ü_a + 2 S_ab u_a u̇_b θ̇ = T                      (Eq. 54)
    m_ab ü_b + f_a θ̈ + [k_ab − S_ab θ̇²] u_b = T φ'_a(0)                            (Eq. 55)

— the paper's Eq. 54 omits f_a ü_a (zero for pinned-free modes) and misprints the Coriolis term,
which is 2 (m_ij − h_ij) u_i u̇_j θ̇.  The torque's generalised forces follow from the virtual
work of a moment at the pin, δW = T (δθ + φ'_a(0) δu_a) (Eqs. 11, 53).

``model.stiffening: false`` gives the *linear elastic model*: the quadratic terms S_ab are
dropped (both the h stiffening and the m softening, as the contract's comment says), so the
equations are linear.  ``model.softening: true`` with ``stiffening: false`` keeps S = m alone:
the "conventional" model of Kane, Ryan & Banerjee (1987), which loses stability once θ̇ exceeds
the first bending frequency.

All functions take a leading batch axis B; model arrays have leading size B or 1 (shared).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from flexsim.model.integrals import ModalIntegrals


@dataclass(frozen=True)
class SingleLinkModel:
    """Constant data of Eqs. 54-55 for a batch of links of one structure (N modes each).

    Arrays: scalars (B,), vectors (B, N), matrices (B, N, N); B may be 1 (shared by all cases).
    ``Sm, Sh`` are the flags (1.0 or 0.0) for the softening and stiffening terms.
    """

    n_modes: int
    length: np.ndarray
    I1: np.ndarray
    m: np.ndarray
    k: np.ndarray
    h: np.ndarray
    f: np.ndarray
    dphi0: np.ndarray
    phi_tip: np.ndarray
    G_tip: np.ndarray
    S: np.ndarray        # Sm m − Sh h
    m_inv: np.ndarray
    g: np.ndarray        # m⁻¹ f
    c: np.ndarray        # f · m⁻¹ f
    stiffening: bool
    softening: bool

    @property
    def n_dof(self) -> int:
        return self.n_modes + 1


def single_link_model(integrals: list[ModalIntegrals], length: list[float] | np.ndarray,
                      stiffening: bool = True, softening: bool | None = None,
                      ) -> SingleLinkModel:
    """Stack the modal integrals of B links (same mode count) into one batch model."""
    softening = stiffening if softening is None else softening
    st = lambda name: np.stack([getattr(i, name) for i in integrals])  # noqa: E731
    m, h, f = st("m"), st("h"), st("f")
    m_inv = np.linalg.inv(m) if m.shape[-1] else m.copy()
    g = np.einsum("bij,bj->bi", m_inv, f)
    return SingleLinkModel(
        n_modes=m.shape[-1], length=np.asarray(length, float), I1=st("I_origin"),
        m=m, k=st("k"), h=h, f=f, dphi0=st("dphi_root"), phi_tip=st("phi_tip"),
        G_tip=st("G_tip"), S=float(softening) * m - float(stiffening) * h, m_inv=m_inv, g=g,
        c=np.einsum("bi,bi->b", f, g), stiffening=stiffening, softening=softening)


def matvec(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """A v for A (B|1, N, N), v (B, N) -> (B, N)."""
    if A.shape[0] == 1:
        return v @ A[0].T
    return np.einsum("bij,bj->bi", A, v)


def _mv_T(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """A v in the batch-last layout: A (B|1, N, N), v (N, B) -> (N, B)."""
    if A.shape[0] == 1:
        return A[0] @ v
    return np.einsum("bij,jb->ib", A, v)


def mass_matrix(model: SingleLinkModel, u: np.ndarray) -> np.ndarray:
    """M(y) of Eq. 18 for y = [θ, u]: (B, N+1, N+1).  u : (B, N)."""
    B, N = u.shape
    M = np.zeros((B, N + 1, N + 1))
    M[:, 0, 0] = model.I1 + np.einsum("bi,bi->b", u, matvec(model.S, u))
    M[:, 0, 1:] = model.f
    M[:, 1:, 0] = model.f
    M[:, 1:, 1:] = model.m
    return M


def _accelerations_T(model: SingleLinkModel, u: np.ndarray, th_d: np.ndarray, u_d: np.ndarray,
                     T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kernel of ``accelerations`` in the batch-last layout: u, u_d (N, B); th_d, T (B,).

    The integration loop keeps the state as (n_state, B) so that every coordinate is one
    contiguous row and the products below run over the batch at full speed.
    """
    Su = _mv_T(model.S, u)
    Ft = T - 2.0 * th_d * np.sum(u_d * Su, axis=0)
    Fu = T * model.dphi0.T - _mv_T(model.k, u) + (th_d * th_d) * Su
    Mtt = model.I1 + np.sum(u * Su, axis=0)
    th_dd = (Ft - np.sum(model.g.T * Fu, axis=0)) / (Mtt - model.c)
    u_dd = _mv_T(model.m_inv, Fu) - model.g.T * th_dd
    return th_dd, u_dd


def accelerations(model: SingleLinkModel, u: np.ndarray, th_d: np.ndarray, u_d: np.ndarray,
                  T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """θ̈ (B,) and ü (B, N) from Eqs. 54-55; u, u_d (B, N), th_d, T (B,).

    The mass matrix [[I_1 + uSu, fᵀ], [f, m]] is solved by its Schur complement with m⁻¹
    precomputed (m is constant), so no linear solve happens per step:
    θ̈ = (F_θ − g·F_u) / (I_1 + uSu − f·g),  ü = m⁻¹ F_u − g θ̈,  g = m⁻¹ f.
    """
    th_dd, u_dd = _accelerations_T(model, u.T, th_d, u_d.T, T)
    return th_dd, u_dd.T


def rhs_constants(model: SingleLinkModel) -> tuple[np.ndarray, ...]:
    """The constant arrays of ``rhs`` (batch-last, B' = 1 for a shared link or B):

    Q (3N+2, N, B') rows [S; m⁻¹k; m⁻¹S; kᵀg; Sᵀg], a = 1 − g·φ'₀ (B'), m⁻¹φ'₀ (N, B'),
    g (N, B'), φ'₀ (N, B'), I₁ − f·g (B').  Shared by the numpy right-hand side and the compiled
    kernel (``flexsim.model.single_link_numba``), so both start from the same numbers; computed
    once per model (a closed loop builds a right-hand side per sample) and read-only.
    """
    cached = model.__dict__.get("_rhs_constants")
    if cached is not None:
        return cached
    S, k, mi, g, d0 = model.S, model.k, model.m_inv, model.g, model.dphi0
    Q = np.concatenate([S, mi @ k, mi @ S, np.einsum("bji,bj->bi", k, g)[:, None],
                        np.einsum("bji,bj->bi", S, g)[:, None]], axis=1)
    Q = np.ascontiguousarray(np.moveaxis(Q, 0, -1))
    a = 1.0 - np.einsum("bi,bi->b", g, d0)
    bvec = np.ascontiguousarray(np.einsum("bij,bj->ib", mi, d0))
    gcol = np.ascontiguousarray(g.T)
    d0c = np.ascontiguousarray(d0.T)
    den0 = model.I1 - model.c
    out = (Q, a, bvec, gcol, d0c, den0)
    for arr in out:
        arr.setflags(write=False)
    object.__setattr__(model, "_rhs_constants", out)   # frozen model: a cache, not state
    return out


def rhs(model: SingleLinkModel, torque) -> Callable:
    """Right-hand side of Eqs. 54-55 in the batch-last layout: x (2N+3, B) -> ẋ (2N+3, B);
    ``torque(t, t_mid)`` (B|1,) or (B|1, 1) [N m].

    State rows x = [θ, u (N), θ̇, u̇ (N), W]; W is the work of Eq. 57, Ẇ = T (θ̇ + φ'_a(0) u̇_a),
    integrated with the state so that work and energy change agree to the integrator's accuracy.
    The loop keeps the state batch-last so every coordinate is one contiguous row.

    The Schur-complement solve of ``single_link.accelerations`` is expanded with the constant
    matrices folded in (m⁻¹k, m⁻¹S, kᵀg, Sᵀg), so each stage is a handful of (·, B) products:

        θ̈ = [T (1 − g·φ'₀) + (kᵀg)·u − θ̇² (Sᵀg)·u − 2 θ̇ u̇·Su] / (I₁ − f·g + u·Su)
        ü  = T m⁻¹φ'₀ − m⁻¹k u + θ̇² m⁻¹S u − g θ̈,      Ẇ = T (θ̇ + φ'₀·u̇)
    """
    N = model.n_modes
    n = N + 1
    Q, a, bvec, gcol, d0c, den0 = rhs_constants(model)
    if N == 0:
        return _rigid_rhs(torque, a, den0)
    K = 3 * N + 2
    Q2 = np.ascontiguousarray(Q[:, :, 0]) if Q.shape[-1] == 1 and N else None  # shared link
    buffers: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    cache: dict[tuple[float, float], np.ndarray] = {}

    def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
        B = x.shape[1]
        if B not in buffers:
            buffers.clear()
            buffers[B] = (np.empty((K, B)), np.empty((K, B)))
        U, tmp = buffers[B]
        T = cache.get((t, t_mid))
        if T is None:
            cache.clear()
            T = cache[(t, t_mid)] = _one_column(torque(t, t_mid))
        u, th_d, u_d = x[1:n], x[n], x[n + 1:2 * n]
        out = np.empty_like(x)
        if Q2 is not None:
            np.matmul(Q2, u, out=U)
        else:
            U[:] = 0.0
            for j in range(N):
                np.multiply(Q[:, j], u[j], out=tmp)
                np.add(U, tmp, out=U)
        Su = U[:N]     # (N >= 1 here) the sums start at their first term: 0 + a = a
        uSu = u[0] * Su[0]
        udSu = u_d[0] * Su[0]
        for i in range(1, N):
            uSu += u[i] * Su[i]
            udSu += u_d[i] * Su[i]
        th2 = th_d * th_d
        num = out[n]
        np.multiply(T, a, out=num)
        if N:
            num += U[3 * N]
            num -= th2 * U[3 * N + 1]
            udSu *= th_d
            num -= 2.0 * udSu
        uSu += den0
        num /= uSu
        od = out[n + 1:2 * n]
        np.multiply(bvec, T, out=od)
        od -= U[N:2 * N]
        od += th2 * U[2 * N:3 * N]
        od -= gcol * num
        out[:n] = x[n:2 * n]
        w = th_d + d0c[0] * u_d[0]
        for i in range(1, N):
            w += d0c[i] * u_d[i]
        np.multiply(T, w, out=out[2 * n])
        return out

    return f


def _one_column(T):
    """The torque (B,) of a torque given as (B, 1) (a closed loop's held torque), else T."""
    return T[:, 0] if getattr(T, "ndim", 0) == 2 else T


def _rigid_rhs(torque, a: np.ndarray, den0: np.ndarray) -> Callable:
    """``rhs`` of a link without modes (the rigid comparison link I_1 θ̈ = T): θ̈ = T a / den0
    and Ẇ = T θ̇ by the same operations as the general right-hand side with N = 0 (the same
    bits), without its per-stage bookkeeping (a closed loop steps it beside the plant).  θ̈ is
    made once per torque array (a closed loop's held torque is one array for a sample; an
    open-loop profile returns a new one per call)."""
    memo: list = [None, None, None]

    def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
        T = torque(t, t_mid)
        if T is not memo[0]:
            col = _one_column(T)
            acc = np.multiply(col, a)
            acc /= den0
            memo[:] = T, col, acc
        out = np.empty_like(x)
        out[0] = x[1]
        out[1] = memo[2]
        np.multiply(memo[1], x[1], out=out[2])
        return out

    return f


@dataclass(frozen=True)
class Energy:
    """Energy [J] (``flexsim.model.energy``'s vocabulary); each (…,) over the leading axes of
    the state."""

    kinetic: np.ndarray    # K = ½ I_1 θ̇² + f u̇ θ̇ + ½ m u̇u̇ + ½ S uu θ̇² (Eq. 38)
    strain: np.ndarray     # ½ k u u (Eq. 40)
    vibration: np.ndarray  # strain + K_rel, K_rel = ½ u̇ᵀ(m − f fᵀ/(I_1 + uSu))u̇ ≥ 0

    @property
    def total(self) -> np.ndarray:
        return self.kinetic + self.strain


def _quad(A: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """aᵀ A b over leading axes; A (B|1, N, N), a, b (..., B, N)."""
    return np.einsum("...bi,bij,...bj->...b", a, np.broadcast_to(A, (a.shape[-2],) + A.shape[1:]),
                     b)


def energy(model: SingleLinkModel, u: np.ndarray, th_d: np.ndarray, u_d: np.ndarray) -> Energy:
    """Kinetic, strain and vibration energy (Eqs. 38, 40; ``flexsim.model.energy``).
    u, u_d : (..., B, N); th_d (..., B).

    The vibration energy's kinetic part is the Schur complement of M = [[I_1 + uSu, fᵀ],
    [f, m]] on the modal rates: the kinetic energy of the motion relative to the rigid link
    with the same angular momentum about the pin (for pinned-free functions f = 0 and it is
    ½ u̇ᵀ m u̇)."""
    I1 = model.I1 if model.I1.shape[0] != 1 else model.I1[0]
    f = np.broadcast_to(model.f, u.shape)
    fu = np.sum(f * u_d, -1)
    J = I1 + _quad(model.S, u, u)
    mu = _quad(model.m, u_d, u_d)
    strain = 0.5 * _quad(model.k, u, u)
    return Energy(
        kinetic=0.5 * J * th_d**2 + th_d * fu + 0.5 * mu,
        strain=strain,
        vibration=strain + np.maximum(0.5 * (mu - fu * fu / J), 0.0),
    )


def without_modes(model: SingleLinkModel) -> SingleLinkModel:
    """``rigid_single_link`` of the links of ``model`` made from the model itself (no modal
    integrals rebuilt): the same I_1 and lengths, no modes, the same flags and numbers."""
    from dataclasses import replace

    B = model.I1.shape[0]
    z2, z3 = np.zeros((B, 0)), np.zeros((B, 0, 0))
    return replace(model, n_modes=0, m=z3, k=z3, h=z3.copy(), f=z2, dphi0=z2.copy(),
                   phi_tip=z2.copy(), G_tip=z3.copy(), S=z3.copy(), m_inv=z3.copy(),
                   g=z2.copy(), c=np.zeros(B), stiffening=True, softening=True)


def rigid_single_link(integrals: ModalIntegrals | Sequence[ModalIntegrals],
                      length: float | Sequence[float]) -> SingleLinkModel:
    """The link without its modes (I_1 θ̈ = T): the rigid comparison link of a run (Figs. 6-7);
    of a batch of links where given sequences (one case each)."""
    from dataclasses import replace

    many = isinstance(integrals, (list, tuple))
    ints = list(integrals) if many else [integrals]
    lengths = [float(v) for v in length] if many else [float(length)]
    empty = [replace(i, m=np.zeros((0, 0)), k=np.zeros((0, 0)), h=np.zeros((0, 0)),
                     e=np.zeros((0, 0)), f=np.zeros(0), t=np.zeros(0), phi_root=np.zeros(0),
                     dphi_root=np.zeros(0), phi_tip=np.zeros(0), dphi_tip=np.zeros(0),
                     G_root=np.zeros((0, 0)), G_tip=np.zeros((0, 0))) for i in ints]
    return single_link_model(empty, lengths)
