"""One planar link on the modal defaults (exact kinematics, the full kinetic energy): its
own compiled kernel (issue 26), the planar special case of ``flexsim.model.chain_nl``.

y = [θ, q_1..q_N] (in-plane modes only, no turntable).  The cross-section at x is turned by
α(x) = φ'(x)·q from the link frame R_z(θ), whose origin is the pin, and the centre line is
its tangent integrated from the joint end B (``chain_nl``'s module docstring):

    ρ(x) = ∫_{x_B}^{x} d dξ,  d = (cos α, sin α)        ("exact")
    d = (1 − ½α², α)                                  ("second-order", Eqs. 35-37)
    Ξ_c = ∂ρ/∂q_c = ∫ ∂d/∂q_c,  ρ̇ = Ξ q̇,  ρ̈⁰ = ∫ d̈⁰     (d̈⁰ = −(cos α, sin α) α̇² exact)

and in the link frame a node's velocity is θ̇ e_z × ρ + Ξ q̇, so with the Jacobian
J = [e_z × ρ, Ξ] and the velocity-product acceleration a⁰ = R⁻¹a_P + ρ̈⁰ − θ̇² ρ + 2 θ̇ e_z × ρ̇
(a_P = g e_y, gravity as an upward acceleration of the base) Kane's equations (Eqs. 18-22) are

    M = Σ w Jᵀ J + J_p j_E j_Eᵀ + J_h s sᵀ,   G = Σ w Jᵀ a⁰ + k q + c q̇ + c_j s (s·ẏ),
    M ÿ + G = B T,   B = s = e_θ + φ'(x_B)                      (the encoder γ = θ + α_B)

over ``chain_nl``'s quadrature nodes (weights w = m dx; the payload's point mass the last node
at the end E, its rotary inertia J_p on the end section's rotation θ + α_E, j_E = e_θ + φ'(x_E);
hub J_h and joint friction c_j on the encoder rate).  With one link the orientation
constraints change nothing: the root section is the frame turned by α_B either way.

Everything is O(nodes × modes) plus a (1+N)² Cholesky: 0.9-1.0 µs per evaluation and solve
for N = 3 (``benchmarks/bench_defaults.py``, 2-core machine), against 3.5-4 µs for the general
chain kernel, whose answers it reproduces to round-off (``tests/test_single_link_nl.py``);
~0.2 µs of it went to counting references of the arrays ``terms`` takes until its loops ran
without (``kernel_policy.BORROWED``).
cos/sin of the tangent field are fdlibm's kernel polynomials where the link is bent less
than 45°, its reduced pair beyond (``_sincos``: they vectorise over the nodes, libm calls do
not).  The log's values that need the terms (energies, end point, tip: ``N_RECORD``) come
from each step's first stage, which evaluates the recorded state (``run``), so a run's log
costs no second pass; the terms of given states have their own small entry (``terms_batch``:
~1 s of compile on a cold cache where ``run`` takes ~7 s).  No fastmath (``terms`` had
contract and reassoc: 7-11 % faster, but then LLVM's choice of fused and reordered
operations depends on the shape of the code around them): the lanes of
``flexsim.model.single_link_lanes`` run the same IEEE operations in the same order per case,
and so give each case of a batch these bits.  ``chain_nl.evaluate``, ``accelerations`` and
``integrate`` take this path by themselves where it applies (``applies``); ``chain_nl``
stays the oracle.  Importing this module needs numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from flexsim.model.by_address import address_by, call_at
from flexsim.model.chain_numba import CHUNK, step_torques
from flexsim.model.cholesky import solve_spd
from flexsim.model.kernel_policy import BORROWED, thread_scratch
from flexsim.model.rk4_numba import record_and_check, rk4_stage

#: Gauss points per quadrature panel (``chain_nl.POINTS_PER_PANEL``): the cumulative
#: integral of ``terms`` is written out for six (its values in registers)
GAUSS = 6


def applies(n_links: int, base_rotation: bool, n_out_of_plane: int, points: int) -> bool:
    """Whether a nonlinear chain is one planar link (this kernel's case)."""
    return n_links == 1 and not base_rotation and n_out_of_plane == 0 and points == GAUSS


def constants(N: int, exact: bool, gravity: float, panels: int, points: int,
              payload_mass: float, payload_inertia: float, dP: np.ndarray, wts: np.ndarray,
              Qm: np.ndarray, Fw: np.ndarray, cAB: np.ndarray, cAE: np.ndarray,
              phiB: np.ndarray, K: np.ndarray, C: np.ndarray, hub: float,
              friction: float) -> tuple:
    """The kernel's argument pair (scalars, arrays) from ``chain_nl.NLChain``'s link-0
    data: dP (nodes, N) φ' at the nodes (kept transposed, (N, nodes)), wts (nodes,) [kg]
    (the payload mass appended), Qm (G, G) and Fw (G,) the panel rules [m], cAB/cAE (n,) the
    slopes at B and E on y, phiB (N,) φ(x_B), K, C (N, N), the hub inertia [kg m²] and
    joint friction [N m s/rad] at the joint.  The arrays carry s = e_θ + cAB (the encoder
    row, B) and e_θ + cAE (the end section's rotation)."""
    f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    sB, sE = np.array(cAB, float), np.array(cAE, float)
    sB[0] += 1.0                     # the encoder γ = θ + α_B and the end section θ + α_E
    sE[0] += 1.0
    w = np.append(np.asarray(wts, float), float(payload_mass))   # the payload: node K at E
    scal = (int(N), bool(exact), float(gravity), int(panels), int(points),
            float(payload_mass), float(payload_inertia), float(hub), float(friction))
    return scal, (f(np.asarray(dP, float).T), f(w), f(Qm), f(Fw), f(sB), f(sE), f(phiB), f(K), f(C))


def workspace(N: int, K: int) -> tuple:
    """Scratch of ``terms``: the tangent field F (4+2N, K) = [d, d̈⁰, ∂d/∂q] at the nodes,
    its integrals C (4+2N, K+1) = [ρ, ρ̈⁰, Ξ] (the end E in column K), and M, G, B, outputs,
    rhs of one case, and per node ρ̇ and the inertia forces w a⁰ (4, K+1); the last (4,), for
    a link without modes (a rigid arm: its integrals are constant): whether they are made,
    and its first moments Σ w ρ and its inertia Σ w |ρ|² about the pin.  numpy, made in
    Python (a compiled allocator was one more kernel to compile on a cold cache, ~0.5 s),
    one set per thread and sizes (``scratch``): ``terms`` writes every entry it reads."""
    L = 4 + 2 * N
    n = 1 + N
    return (np.zeros((L, K)), np.zeros((L, K + 1)), np.zeros((n, n)), np.zeros(n),
            np.zeros((n, 1)), np.zeros(6), np.zeros(n), np.zeros((4, K + 1)), np.zeros(4))


def scratch(scal: tuple) -> tuple:
    """This thread's ``workspace`` for the link of ``scal`` (``constants``), its rigid-link
    moments cleared (``ws[8]``): ``terms`` of a link without modes sums them once per call of
    a compiled entry (a run, a batch), for the link it is given."""
    ws = thread_scratch((scal[0], scal[3] * scal[4]), workspace)
    ws[8][:] = 0.0
    return ws


def _address(scal: tuple, arrs: tuple, ws: tuple) -> tuple[int, int]:
    """``terms``' address and type token (``by_address``) for the arguments its compiled
    callers pass (the workspace's own rows as the values of their types), once per link (by
    the identity of its constants, ``constants``)."""
    return address_by(terms, arrs, lambda: (scal, arrs, ws[3], ws[3], ws[2], ws[3], ws[4], ws[5],
                                            ws))


#: fdlibm's minimax coefficients of sin and cos on [-π/4, π/4] (``__kernel_sin``,
#: ``__kernel_cos``: relative error below 2⁻⁵⁸, the polynomials glibc and musl evaluate there)
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
_QUARTER_PI = 0.7853981633974483


#: fdlibm's π/2 in parts (``__ieee754_rem_pio2``'s second step: 33 + 33 + 53 bits) and 2/π
_INVPIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_2, _PIO2_2T = 6.07710050630396597660e-11, 2.02226624879595063154e-21
#: |θ| [rad] up to which ``sincos_reduced`` holds (two reduction steps suffice to ~1e6)
THETA_REDUCED = 1.0e5


@njit(inline="always")
def sincos_reduced(x):
    """(cos x, sin x) for |x| <= ``THETA_REDUCED`` without a libm call, so that a loop over
    lanes vectorises: x reduced by π/2 in two steps (fdlibm's medium case), fdlibm's kernel
    polynomials with the reduction's tail, the quadrant by selects.  Within 1 ulp of libm
    (tests/test_single_link_nl.py: 1.2e6 arguments, near multiples of π/2 included); ~2.5 ns
    a pair against ~26 ns for libm's.  The frame angle's cos/sin of ``terms`` and of the
    lanes (one call per case and evaluation: 8 libm calls a step; the rigid arm's lanes spent
    most of their time there); beyond ``THETA_REDUCED`` the callers take libm's, per case."""
    s1, s2, s3, s4, s5, s6 = _S
    c1, c2, c3, c4, c5, c6 = _C
    t = abs(x)
    fn = np.floor(t * _INVPIO2 + 0.5)
    r0 = t - fn * _PIO2_1           # exact: fn < 2^17, _PIO2_1 has 33 bits
    w = fn * _PIO2_2                 # the rest of π/2 (_PIO2_1T) as _PIO2_2 + _PIO2_2T
    r = r0 - w
    w = fn * _PIO2_2T - ((r0 - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    z = y0 * y0
    v = z * y0
    ks = y0 - ((z * (0.5 * y1 - v * (s2 + z * (s3 + z * (s4 + z * (s5 + z * s6)))))
                - y1) - v * s1)
    rc = z * (c1 + z * (c2 + z * (c3 + z * (c4 + z * (c5 + z * c6)))))
    hz = 0.5 * z
    wc = 1.0 - hz
    kc = wc + (((1.0 - wc) - hz) + (z * rc - y0 * y1))
    q = fn - 4.0 * np.floor(fn * 0.25)
    sn = ks if q == 0.0 else (kc if q == 1.0 else (-ks if q == 2.0 else -kc))
    cs = kc if q == 0.0 else (-ks if q == 1.0 else (-kc if q == 2.0 else ks))
    return cs, (-sn if x < 0.0 else sn)


@njit(inline="always")
def _sincos(a, ca, sa, K):
    """ca[i], sa[i] = cos a[i], sin a[i] for i < K.  Where every |a| <= π/4 (a link bent
    less than 45° everywhere) by fdlibm's kernel polynomials, which vectorise over the nodes
    (numba calls libm's sin and cos one value at a time; its SVML path needs an
    SVML-patched llvmlite, which the PyPI wheels are not), within an ulp of libm; beyond, by
    ``sincos_reduced`` (~2.5 ns a pair, also within an ulp; libm's ~26 ns), libm beyond
    ``THETA_REDUCED``.  Measured: 0.6 µs of the 1.7 µs of an evaluation went to 48 libm
    calls; the seed sweep's fast maneuvers bend the link past 45°."""
    amax = 0.0
    for i in range(K):
        amax = max(amax, abs(a[i]))
    if amax <= _QUARTER_PI:
        s1, s2, s3, s4, s5, s6 = _S
        c1, c2, c3, c4, c5, c6 = _C
        for i in range(K):
            x = a[i]
            z = x * x
            sa[i] = x + x * z * (s1 + z * (s2 + z * (s3 + z * (s4 + z * (s5 + z * s6)))))
            r = c1 + z * (c2 + z * (c3 + z * (c4 + z * (c5 + z * c6))))
            ca[i] = 1.0 - 0.5 * z + z * z * r
    else:
        for i in range(K):
            ca[i], sa[i] = sincos_reduced(a[i])
            if not abs(a[i]) <= THETA_REDUCED:
                ca[i], sa[i] = np.cos(a[i]), np.sin(a[i])


@njit(inline="always")
def _integrals(N, exact, P, dP, Qm, Fw, y, yd, F, CI, V, K, L):
    """The tangent field F (L, K) at the nodes of the state y, ẏ and its integrals from the
    joint end CI (L, K+1) (``workspace``; V's rows 0 and 1 as scratch)."""
    # the tangent field at the nodes, one row per quantity (nodes contiguous; every loop
    # innermost over the nodes, so that it vectorises): α, α̇ first (V's rows 0, 1 are free
    # until the moments), then d = (cos α, sin α) (``_sincos``), d̈⁰ and ∂d/∂q
    for i in range(K):
        V[0, i] = 0.0
        V[1, i] = 0.0
    for c in range(N):
        yc, ydc = y[1 + c], yd[1 + c]
        for i in range(K):
            V[0, i] += dP[c, i] * yc
            V[1, i] += dP[c, i] * ydc
    if exact:
        _sincos(V[0], F[0], F[1], K)
        for i in range(K):
            a2 = V[1, i] * V[1, i]
            F[2, i] = -F[0, i] * a2
            F[3, i] = -F[1, i] * a2
        for c in range(N):
            for i in range(K):
                f = dP[c, i]
                F[4 + 2 * c, i] = -F[1, i] * f
                F[5 + 2 * c, i] = F[0, i] * f
    else:
        for i in range(K):
            al, ald = V[0, i], V[1, i]
            F[0, i] = 1.0 - 0.5 * al * al
            F[1, i] = al
            F[2, i] = -ald * ald
            F[3, i] = 0.0
        for c in range(N):
            for i in range(K):
                f = dP[c, i]
                F[4 + 2 * c, i] = -V[0, i] * f
                F[5 + 2 * c, i] = f
    # cumulative integrals from the joint end, per quantity and panel (its GAUSS = 6 values
    # in registers; the end values in column K)
    for col in range(L):
        run_ = 0.0
        for p_ in range(P):
            b0 = p_ * 6
            f0 = F[col, b0]
            f1 = F[col, b0 + 1]
            f2 = F[col, b0 + 2]
            f3 = F[col, b0 + 3]
            f4 = F[col, b0 + 4]
            f5 = F[col, b0 + 5]
            for gg_ in range(6):
                CI[col, b0 + gg_] = run_ + (Qm[gg_, 0] * f0 + Qm[gg_, 1] * f1 + Qm[gg_, 2] * f2
                                            + Qm[gg_, 3] * f3 + Qm[gg_, 4] * f4 + Qm[gg_, 5] * f5)
            run_ += (Fw[0] * f0 + Fw[1] * f1 + Fw[2] * f2 + Fw[3] * f3 + Fw[4] * f4
                     + Fw[5] * f5)
        CI[col, K] = run_


@njit(inline="always")
def _moments(N, g, K, mp, wts, CI, V, y, yd, M, Gv, Kq, Cq, cth, sth):
    """The node accelerations a⁰ and the moments over the nodes (the payload's mass the node
    at E) into M (upper triangle) and G; returns the first moments Σ w ρ (``terms``)."""
    thd = yd[0]
    ap0, ap1 = sth * g, cth * g          # R⁻¹ (0, g)
    nn = K + 1 if mp > 0.0 else K
    for i in range(nn):
        V[0, i] = 0.0
        V[1, i] = 0.0
    for c in range(N):               # ρ̇ = Ξ q̇
        ydc = yd[1 + c]
        for i in range(nn):
            V[0, i] += CI[4 + 2 * c, i] * ydc
            V[1, i] += CI[5 + 2 * c, i] * ydc
    t2 = thd * thd
    S0 = 0.0
    S1 = 0.0
    M00 = 0.0
    G0 = 0.0
    for i in range(nn):
        wi = wts[i]
        r0, r1 = CI[0, i], CI[1, i]
        f0 = wi * (ap0 + CI[2, i] - t2 * r0 - 2.0 * thd * V[1, i])
        f1 = wi * (ap1 + CI[3, i] - t2 * r1 + 2.0 * thd * V[0, i])
        V[2, i] = f0
        V[3, i] = f1
        S0 += wi * r0
        S1 += wi * r1
        M00 += wi * (r0 * r0 + r1 * r1)
        G0 += r0 * f1 - r1 * f0
    M[0, 0] = M00
    Gv[0] = G0
    for c in range(N):           # M's row 1 + c and G: two columns d per pass over the nodes
        oc = 4 + 2 * c           # (independent sums; each in the nodes' order)
        m0 = 0.0
        gc = 0.0
        ma = 0.0
        mb = 0.0
        od = oc
        oe = od + 2 if c + 1 < N else od
        for i in range(nn):
            x0, x1 = CI[oc, i], CI[oc + 1, i]
            wi = wts[i]
            m0 += wi * (CI[0, i] * x1 - CI[1, i] * x0)
            gc += x0 * V[2, i] + x1 * V[3, i]
            ma += wi * (x0 * CI[od, i] + x1 * CI[od + 1, i])
            mb += wi * (x0 * CI[oe, i] + x1 * CI[oe + 1, i])
        M[0, 1 + c] = m0
        M[1 + c, 1 + c] = ma
        if c + 1 < N:
            M[1 + c, 2 + c] = mb
        for d in range(c + 2, N, 2):
            od = 4 + 2 * d
            oe = od + 2 if d + 1 < N else od
            ma = 0.0
            mb = 0.0
            for i in range(nn):
                x0, x1 = CI[oc, i], CI[oc + 1, i]
                wi = wts[i]
                ma += wi * (x0 * CI[od, i] + x1 * CI[od + 1, i])
                mb += wi * (x0 * CI[oe, i] + x1 * CI[oe + 1, i])
            M[1 + c, 1 + d] = ma
            if d + 1 < N:
                M[1 + c, 2 + d] = mb
        s = gc
        for d in range(N):
            s += Kq[c, d] * y[1 + d] + Cq[c, d] * yd[1 + d]
        Gv[1 + c] = s
    return S0, S1


@njit(cache=True, **BORROWED)
def terms(scal, arrs, y, yd, M, Gv, Bm, out, ws):
    """M (n, n), G (n,), B (n, 1) of one state into the given arrays; out (6,): gravity
    potential [J], the end point (3) [m] inertial, the tip deflection in the frame in and out
    of plane [m] (``chain_nl._case``'s outputs for one link).  Called, not inlined, by
    ``run``: inlined (numba's ``inline="always"``) the evaluation was ~0.3 µs faster (1.9e5
    against 1.6e5 RK4 steps/s on the seed link) but the cold compile of ``run`` took 14.7 s
    instead of 6.2 s, and of ``terms_batch`` 6.3 s instead of 1.3 s.  That 0.3 µs was the
    reference counts of the call's 18 arrays and their rows (numba counts each array a
    function takes or views, an atomic add and subtract): compiled without them
    (``kernel_policy.BORROWED``) a call in a tight loop costs 0.58-0.62 µs, not 0.82-0.84."""
    N, exact, g, P, G, mp, Jp, Jh, cj = scal
    dP, wts, Qm, Fw, sB, sE, phiB, Kq, Cq = arrs
    F, CI, V = ws[0], ws[1], ws[7]
    K = P * G
    n = 1 + N
    L = 4 + 2 * N
    th = y[0]
    cth, sth = sincos_reduced(th)
    if not abs(th) <= THETA_REDUCED:
        cth, sth = np.cos(th), np.sin(th)
    rig = ws[8]
    if N > 0 or rig[0] == 0.0:      # (a link without modes: its integrals are constant)
        _integrals(N, exact, P, dP, Qm, Fw, y, yd, F, CI, V, K, L)
    if N == 0:              # a rigid link (a rigid arm): α ≡ 0, ρ constant, G from gravity
        if rig[0] == 0.0:   # its first and second moments, once
            nn = K + 1 if mp > 0.0 else K
            for i in range(nn):
                wi = wts[i]
                rig[1] += wi * CI[0, i]
                rig[2] += wi * CI[1, i]
                rig[3] += wi * (CI[0, i] * CI[0, i] + CI[1, i] * CI[1, i])
            rig[0] = 1.0
        S0, S1 = rig[1], rig[2]
        M[0, 0] = rig[3]
        Gv[0] = g * (cth * S0 - sth * S1)   # Σ w ρ × a⁰: the centrifugal parts cancel
    else:
        S0, S1 = _moments(N, g, K, mp, wts, CI, V, y, yd, M, Gv, Kq, Cq, cth, sth)
    # payload rotary inertia on the end section's rotation, hub and friction on the encoder
    if Jp > 0.0:
        for a in range(n):
            for b in range(a, n):
                M[a, b] += Jp * sE[a] * sE[b]
    if Jh > 0.0:
        for a in range(n):
            for b in range(a, n):
                M[a, b] += Jh * sB[a] * sB[b]
    if cj != 0.0:
        s = 0.0
        for a in range(n):
            s += sB[a] * yd[a]
        for a in range(n):
            Gv[a] += cj * s * sB[a]
    for a in range(n):
        for b in range(a + 1, n):
            M[b, a] = M[a, b]
        Bm[a, 0] = sB[a]
    e0, e1 = CI[0, K], CI[1, K]
    out[0] = g * (sth * S0 + cth * S1)
    out[1] = cth * e0 - sth * e1
    out[2] = sth * e0 + cth * e1
    out[3] = 0.0
    tip = e1
    for c in range(N):
        tip += phiB[c] * y[1 + c]
    out[4] = tip
    out[5] = 0.0


@njit(cache=True, **BORROWED)
def terms_batch(addr, tok, scal, arrs, x0, X, O, ws):
    """``terms`` of the states x0 (B, 2n+1) into X (B, n²+2n+6) = [M, G, B, out] and, unless
    O is empty, their log values into O (1, B, ``N_RECORD``) (``_record``, as ``run`` makes
    them: the same bits).  Its own small entry: the first ``flexsim run`` of a build that
    only needs a mass matrix (the start's check, a closed loop, an estimate's variant)
    compiles ~1 s more than ``terms``, not ``run``'s 12 s; ``terms`` called at addr, tok
    (``by_address``: not linked in), ws ``scratch``."""
    B = x0.shape[0]
    n = (x0.shape[1] - 1) // 2
    M, Gv, Bm, out = ws[2], ws[3], ws[4], ws[5]
    want = O.shape[0] == 1 and O.shape[1] == B
    for b in range(B):
        call_at(addr, tok, scal, arrs, x0[b, :n], x0[b, n:2 * n], M, Gv, Bm, out, ws)
        k = 0
        for a in range(n):
            for c in range(n):
                X[b, k] = M[a, c]
                k += 1
        for a in range(n):
            X[b, k + a] = Gv[a]
            X[b, k + n + a] = Bm[a, 0]
        for a in range(6):
            X[b, k + 2 * n + a] = out[a]
        if want:
            _record(M, out, x0[b, n:2 * n], O, 0, b)


def batch(scal, arrs, Y, YD, Ms, Gs, Bs, outs, recs=None):
    """``terms`` of every state (B, n) into Ms (B, n, n), Gs (B, n), Bs (B, n, 1), outs (B, 6),
    and where given the log's records (B, ``N_RECORD``) (``_record``): ``terms_batch``."""
    B, n = Y.shape
    x0 = np.zeros((B, 2 * n + 1))
    x0[:, :n] = Y
    x0[:, n:2 * n] = YD
    X = np.empty((B, n * n + 2 * n + 6))
    O = np.empty((1, B, N_RECORD)) if recs is not None else np.empty((0, 0, N_RECORD))
    ws = scratch(scal)
    terms_batch(*_address(scal, arrs, ws), scal, arrs, x0, X, O, ws)
    Ms[:] = X[:, :n * n].reshape(B, n, n)
    Gs[:] = X[:, n * n:n * n + n]
    Bs[:] = X[:, n * n + n:n * n + 2 * n].reshape(B, n, 1)
    outs[:] = X[:, n * n + 2 * n:]
    if recs is not None:
        recs[:] = O[0]


#: the log's values of a state that need the terms (``_record``): the kinetic energy ½ ẏᵀMẏ,
#: the gravity potential, the kinetic energy relative to the best-fit rigid arm
#: (``flexsim.model.energy.relative_kinetic``) [J], the end point (3) inertial and the tip
#: deflection in and out of plane [m]
N_RECORD = 8


@njit(inline="always")
def _record(M, out, yd, O, r, b):
    """O[r, b] = the log's values of the state whose terms M (upper triangle) and out
    ``terms`` has just made (``N_RECORD``)."""
    n = yd.shape[0]
    kin = 0.0
    for a in range(n):
        s = M[a, a] * yd[a]
        for c in range(a + 1, n):
            s += 2.0 * M[a, c] * yd[c]
        kin += yd[a] * s
    krel = 0.0
    if n > 1:                # δ = (−M₀₀⁻¹ M₀ₑ ẏₑ, ẏₑ): the rate relative to the rigid fit
        d0 = 0.0
        for c in range(1, n):
            d0 += M[0, c] * yd[c]
        d0 = -d0 / M[0, 0]
        krel = M[0, 0] * d0 * d0
        for c in range(1, n):
            krel += 2.0 * M[0, c] * d0 * yd[c]
            s = M[c, c] * yd[c]
            for e in range(c + 1, n):
                s += 2.0 * M[c, e] * yd[e]
            krel += yd[c] * s
        krel = max(0.5 * krel, 0.0)
    O[r, b, 0] = 0.5 * kin
    O[r, b, 1] = out[0]
    O[r, b, 2] = krel
    for a in range(5):
        O[r, b, 3 + a] = out[1 + a]


@njit(inline="always")
def _accel(addr, tok, scal, arrs, y, yd, T0, Fx, acc, ws, O, r, b):
    """ÿ = M⁻¹ (B T + F_x − G) into acc for one state; returns the power (B T + F_x)ᵀ ẏ.
    With r >= 0 the state's log values into O[r, b] (``_record``).  ``terms`` called at
    addr, tok."""
    M, Gv, Bm, out, rhs = ws[2], ws[3], ws[4], ws[5], ws[6]
    call_at(addr, tok, scal, arrs, y, yd, M, Gv, Bm, out, ws)
    if r >= 0:
        _record(M, out, yd, O, r, b)
    pw = 0.0
    for a in range(M.shape[0]):
        s = Fx[a] + Bm[a, 0] * T0
        pw += s * yd[a]
        rhs[a] = s - Gv[a]
    solve_spd(M, rhs, acc)
    return pw


def accel_batch(scal, arrs, Y, YD, T, Fx, Acc, Pw):
    """ÿ (B, n) and the input power (B,) of every state (serial; ``_accel_rows``)."""
    ws = scratch(scal)
    _accel_rows(*_address(scal, arrs, ws), scal, arrs, Y, YD, T, Fx, Acc, Pw, ws, _NO_RECORDS)


_NO_RECORDS = np.empty((0, 0, N_RECORD))


@njit(cache=True, **BORROWED)
def _accel_rows(addr, tok, scal, arrs, Y, YD, T, Fx, Acc, Pw, ws, O):
    """``accel_batch``'s loop (``terms`` called at addr, tok: not linked in)."""
    for b in range(Y.shape[0]):
        Pw[b] = _accel(addr, tok, scal, arrs, Y[b], YD[b], T[b, 0], Fx[b], Acc[b], ws, O, -1,
                       b)


def run(lo: int, hi: int, x0: np.ndarray, steps: tuple, profiles: tuple, scal: tuple,
        arrs: tuple, O: np.ndarray, X: np.ndarray, done: np.ndarray) -> None:
    """rk4.integrate of the link's dynamics for the cases lo <= b < hi (``chain_nl._run``'s
    contract, packed: ``chain_numba.run_compiled(..., packed=True)``'s steps = (dt, n_steps,
    re, chk, ca, cc, cb1, cb2) and the six arrays of the profiles; evaluated inside, records
    into X[:, b], done[b] the steps).
    O (R, B, ``N_RECORD``), unless empty: each record's log values (``_record``), from the
    terms of the next step's first stage (which evaluates exactly the recorded state), the
    last record's from one more evaluation: the log costs no second pass over the states.
    This wrapper (Python: one call per chunk of cases, on its thread) allocates the scratch;
    the compiled loops (``_run_cases``) count no references (``kernel_policy.BORROWED``):
    2.1-2.3e5 RK4 steps/s on the seed link, 1.9-2.2e5 for the same loops compiled with the
    counts, 1.6-1.7e5 before either (side by side).  Tried: ``run`` a compiled kernel
    allocating the scratch and calling ``_run_cases``, 2.5-3.0e5 (LLVM inlines the loops
    into it, where the scratch's allocations tell it what does not alias), but the cold
    first ``flexsim run`` of the seed link 9.4-12.3 s instead of 7.0-8.9 (each compiled
    kernel re-optimises the code it links): not taken."""
    S = x0.shape[1]
    n = (S - 1) // 2
    ws = scratch(scal)
    _run_cases(*_address(scal, arrs, ws), lo, hi, x0, steps, profiles, scal, arrs, O, X, done,
               ws, np.empty((4, S)), np.empty(n), np.empty((1, CHUNK, 4)), np.zeros(n))


@njit(cache=True, nogil=True, **BORROWED)
def _run_cases(addr, tok, lo, hi, x0, steps, profiles, scal, arrs, O, X, done, ws, buf, ydd,
               TB, Fx):
    """``run``'s loops over the cases and steps, in its scratch: buf (4, S) the state, the
    stage state, the RK4 sum and the stage derivative; ydd (n,), TB (1, ``CHUNK``, 4) the
    stage torques, Fx (n,) zero; ``terms`` called at addr, tok (``by_address``: not linked
    in)."""
    dt, n_steps, re, chk, ca, cc, cb1, cb2 = steps
    kinds, PA, PT, tab_ptr, tab_t, tab_v = profiles
    S = x0.shape[1]
    n = (S - 1) // 2
    want = O.shape[0] == X.shape[0] and O.shape[1] == X.shape[1]
    x, xs, acc, kb = buf[0], buf[1], buf[2], buf[3]
    for b in range(lo, hi):
        ci = b if PA.shape[1] > 1 else 0
        for i in range(S):
            x[i] = x0[b, i]
            X[0, b, i] = x[i]
        done[b] = n_steps
        for s in range(1, n_steps + 1):
            if (s - 1) % CHUNK == 0:
                step_torques(ci, s, min(CHUNK, n_steps - s + 1), dt, kinds, PA, PT, tab_ptr,
                             tab_t, tab_v, TB)
            for i in range(S):
                xs[i] = x[i]
            for stg in range(4):
                r = (s - 1) // re if want and stg == 0 and (s - 1) % re == 0 else -1
                pw = _accel(addr, tok, scal, arrs, xs[:n], xs[n:2 * n], TB[0, (s - 1) % CHUNK, stg],
                            Fx, ydd, ws, O, r, b)
                for i in range(n):
                    kb[i] = xs[n + i]
                    kb[n + i] = ydd[i]
                kb[2 * n] = pw
                rk4_stage(stg, x, xs, acc, kb, ca, cc, cb1, cb2)
            if not record_and_check(s, re, chk, n_steps, x, X, b, done):
                break
        if want and done[b] % re == 0:   # the last record: no step after it
            M, Gv, Bm, out = ws[2], ws[3], ws[4], ws[5]
            call_at(addr, tok, scal, arrs, x[:n], x[n:2 * n], M, Gv, Bm, out, ws)
            _record(M, out, x[n:2 * n], O, done[b] // re, b)
