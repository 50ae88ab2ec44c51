"""Lanes for the planar single link on the modal defaults (issue 26): ``LANES`` cases of a
batch integrated side by side, each case the bits of its run alone on
``flexsim.model.single_link_nl.run`` (tested).

Every array of the evaluation is (..., lane) with the lane innermost, so that the loops over
the lanes compile to SIMD instructions (their trip count read from the arrays: a
compile-time count let LLVM unroll every loop's scalar fallback, and ran slower); the
node-vectorised one-case kernel (``single_link_nl.terms``) runs the same IEEE operations in
the same order per case (neither is compiled with fastmath: a contraction or a reassociation
would depend on the shape of the code LLVM sees, and so would the bits).  Measured (this
2-core host, the seed link's 3 modes): one evaluation and solve 0.49 µs per case against
1.36 µs for the one-case kernel; the whole integration 2.4-2.8x the one-case loop's rate
per core (``benchmarks/bench_lanes.py``, ``docs/notes-issue26l.md``).

``run_lanes`` has ``single_link_nl.run``'s contract (the same arguments, the same records,
``done`` and log values): the cases lo <= b < hi in blocks of ``LANES``; the last block's
unused lanes repeat its first case and write nothing.  A case whose state is not finite at a
check (every max(record_every, 50) steps and at the last) ends there with its own ``done``,
as alone (``record_and_check``); the others go on.  ``chain_nl.integrate`` takes this path
for batches of at least ``MIN_CASES`` cases once this kernel is compiled, or once a process's
batches are big enough to pay for its compile (``use_lanes``); a single run never does, so
it compiles nothing of this module.  Each case brings its own link data (``per_case``: the
node weights, K, C, gravity, payload inertia, hub, friction, the shapes at the nodes; a
sweep over EI, mass, damping or payload is one batch, ``flexsim.sweep.plan.lanes_key``);
the cases of a batch share the panel rules (the link's length) and the structure
(``shared_key``).  Per-lane constants cost ~5 % against constants shared by all lanes
(measured side by side on the seed sweep: 1.86-2.03 against 1.79-1.88 µs per case-step on
one thread), and made the sweep over 200 EIs 1.7 s instead of 2.8 s (a batch per case).
Importing this module needs numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from flexsim.model.chain_numba import block_torques
from flexsim.model.kernel_policy import BORROWED, not_cached
from flexsim.model.rk4_numba import rk4_stage_lanes
from flexsim.model.single_link_nl import _C, _QUARTER_PI, _S, THETA_REDUCED, sincos_reduced

#: cases side by side.  Measured, the whole integration per core (``run_lanes``, 512 seed-link
#: cases x 1000 steps, side by side in one process): 16 lanes 3.05e5 case-steps/s, 32 lanes
#: 4.17-4.19e5, 64 lanes 4.71-4.97e5, the one-case ``run`` 1.70-1.79e5; a block's tangent
#: field and integrals (2 x 120 kB at 64) stay in the core's L2 (512 kB)
LANES = 64
#: batches from this size run in lanes (``use_lanes``): a half-full block still beats the
#: one-case loop (32 x 1/1.75e5 s against 64 x 1/4.8e5 s per step)
MIN_CASES = 32
#: case-steps of a flexible link after which batches run in lanes even where their kernel is
#: not in numba's disk cache yet: its first compile costs ~13-15 s more than the one-case
#: ``run``'s (a cold 64-case sweep compiling it: 14.5-16.4 s before, 25.5-28.7 s) and saves
#: ~4.4 µs per case-step of the link and ~1.6 µs of its rigid arm, so it pays from ~2e6 on
COMPILE_PAYS = 2_000_000
#: case-steps of this process's batches of a flexible link (at least ``MIN_CASES`` cases)
#: that ran on the one-case kernel because the lanes' was not compiled (``use_lanes``)
_cold_work = [0]


def use_lanes(B: int, n_steps: int, n: int) -> bool:
    """Whether ``chain_nl.integrate`` runs a batch of B cases of the planar link with n
    coordinates in lanes: B >= ``MIN_CASES``, and their kernel compiled already, or this
    process's batches of a flexible link (n > 1) that ran without it, this one included,
    worth ``COMPILE_PAYS`` case-steps (rent, then buy: a cold sweep too small to pay for the
    compile never compiles it, a bigger one waits at most about that compile; a rigid arm,
    cheap on either path, takes the lanes once they are compiled).  Either path gives the
    same bits."""
    if B < MIN_CASES:
        return False
    if _run_blocks.signatures or not not_cached(_run_blocks):
        return True
    if n < 2:
        return False
    _cold_work[0] += B * max(int(n_steps), 0)
    return _cold_work[0] >= COMPILE_PAYS


@njit(cache=True)
def lane_workspace(N, K):
    """Scratch of ``_terms_lanes`` for ``LANES`` cases: α and α̇ at the nodes (2, K, W), the
    tangent field F (L, K, W) and its integrals CI (L, K+1, W) (``single_link_nl.workspace``
    per lane), M (n, n, W), G (n, W), out (6, W), eight rows of per-lane scalars (cos θ,
    sin θ, ρ̇ (2), w a⁰ (2), the running integral, max |α|) and the moments (4, W): for a
    rigid arm whether made, Σ w ρ (2), Σ w |ρ|² (constant); for a flexible link Σ w ρ; then
    each lane's own constants (``per_case``): the node weights (K+1, W), K and C (N, N, W),
    (g, J_p, J_h, c_j) (4, W), φ' at the nodes (N, K, W), the encoder's and the end
    section's rows (n, W) and φ(x_B) (N, W)."""
    W = LANES
    L = 4 + 2 * N
    n = 1 + N
    return (np.zeros((2, K, W)), np.zeros((L, K, W)), np.zeros((L, K + 1, W)),
            np.zeros((n, n, W)), np.zeros((n, W)), np.zeros((6, W)), np.zeros((8, W)),
            np.zeros((4, W)), np.zeros((K + 1, W)), np.zeros((N, N, W)), np.zeros((N, N, W)),
            np.zeros((4, W)), np.zeros((N, K, W)), np.zeros((n, W)), np.zeros((n, W)),
            np.zeros((N, W)))


#: the constants of ``single_link_nl.constants`` each case of a batch may have its own
#: (``per_case``: what a sweep over EI, mass, damping, payload, hub, friction or gravity
#: changes); the panel rules (the link's length) and the structure (N, the field, the
#: panels, whether there is a payload mass, payload inertia, hub, friction) the batch
#: shares (``shared_key``)
PER_CASE = ("node weights", "K", "C", "g", "J_p", "J_h", "c_j", "φ' at the nodes",
            "encoder row", "end-section row", "φ(x_B)")


def per_case(consts: list[tuple]) -> tuple:
    """The lanes' per-case constants of each case's ``single_link_nl.constants`` (scal,
    arrs): wts (B, K+1), K, C (B, N, N), (g, J_p, J_h, c_j) (B, 4), φ' (B, N, K), the encoder
    and end-section rows (B, n), φ(x_B) (B, N)."""
    f = np.ascontiguousarray

    def st(i):
        return f(np.stack([a[i] for _, a in consts]))

    return (st(1), st(7), st(8), f(np.array([[s[2], s[6], s[7], s[8]] for s, _ in consts],
                                            float)), st(0), st(4), st(5), st(6))


def shared_key(scal: tuple, arrs: tuple) -> tuple:
    """What the cases of one lanes batch must share (``PER_CASE``: the rest): equal keys,
    one batch."""
    N, exact, g, P, G, mp, Jp, Jh, cj = scal
    return (N, exact, P, G, mp > 0.0, Jp > 0.0, Jh > 0.0, cj != 0.0, arrs[2].tobytes(),
            arrs[3].tobytes())


@njit(cache=True, **BORROWED)
def _terms_lanes(scal, arrs, xs, lw):
    """``single_link_nl.terms`` of the lanes' states xs (S, W): M (symmetric), G and out into
    lw's (``lane_workspace``), per lane the one-case kernel's bits."""
    N, exact, g, P, G, mp, Jp, Jh, cj = scal      # (g and the values: each lane's, pc)
    Qm, Fw = arrs[2], arrs[3]                      # (the others: each lane's, ``per_case``)
    AL, F, CI, M, Gv, out, R, rig, wl, Kl, Cl, pc, dPl, sBl, sEl, phBl = lw
    W = xs.shape[1]
    n = 1 + N
    K = P * G
    L = 4 + 2 * N
    nn = K + 1 if mp > 0.0 else K
    for lane in range(W):           # (``terms``' choice per lane: libm beyond THETA_REDUCED)
        R[0, lane], R[1, lane] = sincos_reduced(xs[0, lane])
    for lane in range(W):
        if not abs(xs[0, lane]) <= THETA_REDUCED:
            R[0, lane] = np.cos(xs[0, lane])
            R[1, lane] = np.sin(xs[0, lane])
    if N > 0 or rig[0, 0] == 0.0:    # (a link without modes: its integrals are constant)
        # the tangent field at the nodes (``single_link_nl._integrals``' first half)
        for i in range(K):
            for lane in range(W):
                AL[0, i, lane] = 0.0
                AL[1, i, lane] = 0.0
            for c in range(N):
                for lane in range(W):
                    f = dPl[c, i, lane]
                    AL[0, i, lane] += f * xs[1 + c, lane]
                    AL[1, i, lane] += f * xs[n + 1 + c, lane]
        if exact:
            s1, s2, s3, s4, s5, s6 = _S
            c1, c2, c3, c4, c5, c6 = _C
            for lane in range(W):
                R[7, lane] = 0.0
            for i in range(K):
                for lane in range(W):
                    R[7, lane] = max(R[7, lane], abs(AL[0, i, lane]))
                    x = AL[0, i, lane]
                    z = x * x
                    F[1, i, lane] = x + x * z * (s1 + z * (s2 + z * (s3 + z * (s4 + z * (
                        s5 + z * s6)))))
                    r = c1 + z * (c2 + z * (c3 + z * (c4 + z * (c5 + z * c6))))
                    F[0, i, lane] = 1.0 - 0.5 * z + z * z * r
            for lane in range(W):
                if not R[7, lane] <= _QUARTER_PI:       # (``_sincos``' choice beyond 45°)
                    for i in range(K):
                        a = AL[0, i, lane]
                        F[0, i, lane], F[1, i, lane] = sincos_reduced(a)
                        if not abs(a) <= THETA_REDUCED:
                            F[0, i, lane], F[1, i, lane] = np.cos(a), np.sin(a)
            for i in range(K):
                for lane in range(W):
                    a2 = AL[1, i, lane] * AL[1, i, lane]
                    F[2, i, lane] = -F[0, i, lane] * a2
                    F[3, i, lane] = -F[1, i, lane] * a2
            for c in range(N):
                for i in range(K):
                    for lane in range(W):
                        f = dPl[c, i, lane]
                        F[4 + 2 * c, i, lane] = -F[1, i, lane] * f
                        F[5 + 2 * c, i, lane] = F[0, i, lane] * f
        else:
            for i in range(K):
                for lane in range(W):
                    al, ald = AL[0, i, lane], AL[1, i, lane]
                    F[0, i, lane] = 1.0 - 0.5 * al * al
                    F[1, i, lane] = al
                    F[2, i, lane] = -ald * ald
                    F[3, i, lane] = 0.0
            for c in range(N):
                for i in range(K):
                    for lane in range(W):
                        f = dPl[c, i, lane]
                        F[4 + 2 * c, i, lane] = -AL[0, i, lane] * f
                        F[5 + 2 * c, i, lane] = f
        # its integrals from the joint end, per quantity and panel (the end in column K)
        for col in range(L):
            for lane in range(W):
                R[6, lane] = 0.0
            for p_ in range(P):
                b0 = p_ * 6
                for gg_ in range(6):
                    q0, q1, q2 = Qm[gg_, 0], Qm[gg_, 1], Qm[gg_, 2]
                    q3, q4, q5 = Qm[gg_, 3], Qm[gg_, 4], Qm[gg_, 5]
                    for lane in range(W):
                        CI[col, b0 + gg_, lane] = R[6, lane] + (
                            q0 * F[col, b0, lane] + q1 * F[col, b0 + 1, lane]
                            + q2 * F[col, b0 + 2, lane] + q3 * F[col, b0 + 3, lane]
                            + q4 * F[col, b0 + 4, lane] + q5 * F[col, b0 + 5, lane])
                w0, w1, w2, w3, w4, w5 = Fw[0], Fw[1], Fw[2], Fw[3], Fw[4], Fw[5]
                for lane in range(W):
                    R[6, lane] += (w0 * F[col, b0, lane] + w1 * F[col, b0 + 1, lane]
                                   + w2 * F[col, b0 + 2, lane] + w3 * F[col, b0 + 3, lane]
                                   + w4 * F[col, b0 + 4, lane] + w5 * F[col, b0 + 5, lane])
            for lane in range(W):
                CI[col, K, lane] = R[6, lane]
    if N == 0:                       # the rigid arm: its moments once, G from gravity
        if rig[0, 0] == 0.0:
            for i in range(nn):
                for lane in range(W):
                    wi = wl[i, lane]
                    rig[1, lane] += wi * CI[0, i, lane]
                    rig[2, lane] += wi * CI[1, i, lane]
                    rig[3, lane] += wi * (CI[0, i, lane] * CI[0, i, lane]
                                          + CI[1, i, lane] * CI[1, i, lane])
            for lane in range(W):
                rig[0, lane] = 1.0
        for lane in range(W):
            M[0, 0, lane] = rig[3, lane]
            Gv[0, lane] = pc[0, lane] * (R[0, lane] * rig[1, lane] - R[1, lane] * rig[2, lane])
    else:
        # the moments over the nodes (``single_link_nl._moments``' sums in its order)
        for a in range(n):
            for c in range(n):
                for lane in range(W):
                    M[a, c, lane] = 0.0
            for lane in range(W):
                Gv[a, lane] = 0.0
        for lane in range(W):
            rig[1, lane] = 0.0
            rig[2, lane] = 0.0
        for i in range(nn):
            for lane in range(W):
                R[2, lane] = 0.0
                R[3, lane] = 0.0
            for c in range(N):                   # ρ̇ = Ξ q̇
                for lane in range(W):
                    R[2, lane] += CI[4 + 2 * c, i, lane] * xs[n + 1 + c, lane]
                    R[3, lane] += CI[5 + 2 * c, i, lane] * xs[n + 1 + c, lane]
            for lane in range(W):
                wi = wl[i, lane]
                thd = xs[n, lane]
                t2 = thd * thd
                ap0, ap1 = R[1, lane] * pc[0, lane], R[0, lane] * pc[0, lane]
                r0, r1 = CI[0, i, lane], CI[1, i, lane]
                f0 = wi * (ap0 + CI[2, i, lane] - t2 * r0 - 2.0 * thd * R[3, lane])
                f1 = wi * (ap1 + CI[3, i, lane] - t2 * r1 + 2.0 * thd * R[2, lane])
                R[4, lane] = f0
                R[5, lane] = f1
                rig[1, lane] += wi * r0
                rig[2, lane] += wi * r1
                M[0, 0, lane] += wi * (r0 * r0 + r1 * r1)
                Gv[0, lane] += r0 * f1 - r1 * f0
            for c in range(N):
                for lane in range(W):
                    x0, x1 = CI[4 + 2 * c, i, lane], CI[5 + 2 * c, i, lane]
                    M[0, 1 + c, lane] += wl[i, lane] * (CI[0, i, lane] * x1
                                                        - CI[1, i, lane] * x0)
                    Gv[1 + c, lane] += x0 * R[4, lane] + x1 * R[5, lane]
                for d in range(c, N):
                    for lane in range(W):
                        M[1 + c, 1 + d, lane] += wl[i, lane] * (
                            CI[4 + 2 * c, i, lane] * CI[4 + 2 * d, i, lane]
                            + CI[5 + 2 * c, i, lane] * CI[5 + 2 * d, i, lane])
        for c in range(N):
            for d in range(N):
                for lane in range(W):
                    Gv[1 + c, lane] += (Kl[c, d, lane] * xs[1 + d, lane]
                                        + Cl[c, d, lane] * xs[n + 1 + d, lane])
    # payload rotary inertia, hub, friction, M's lower triangle, the outputs (``terms``' end)
    if Jp > 0.0:
        for a in range(n):
            for b in range(a, n):
                for lane in range(W):
                    M[a, b, lane] += pc[1, lane] * sEl[a, lane] * sEl[b, lane]
    if Jh > 0.0:
        for a in range(n):
            for b in range(a, n):
                for lane in range(W):
                    M[a, b, lane] += pc[2, lane] * sBl[a, lane] * sBl[b, lane]
    if cj != 0.0:
        for lane in range(W):
            R[6, lane] = 0.0
        for a in range(n):
            for lane in range(W):
                R[6, lane] += sBl[a, lane] * xs[n + a, lane]
        for a in range(n):
            for lane in range(W):
                Gv[a, lane] += pc[3, lane] * R[6, lane] * sBl[a, lane]
    for a in range(n):
        for b in range(a + 1, n):
            for lane in range(W):
                M[b, a, lane] = M[a, b, lane]
    for lane in range(W):
        cth, sth = R[0, lane], R[1, lane]
        e0, e1 = CI[0, K, lane], CI[1, K, lane]
        out[0, lane] = pc[0, lane] * (sth * rig[1, lane] + cth * rig[2, lane])
        out[1, lane] = cth * e0 - sth * e1
        out[2, lane] = sth * e0 + cth * e1
        out[3, lane] = 0.0
        out[5, lane] = 0.0
        out[4, lane] = e1
    for c in range(N):
        for lane in range(W):
            out[4, lane] += phBl[c, lane] * xs[1 + c, lane]


@njit(cache=True, error_model="numpy", **BORROWED)
def _solve_lanes(M, r, out, s, bad):
    """out = M⁻¹ r per lane (M (n, n, W), r and out (n, W)): ``cholesky.solve_spd``'s
    operations in its order, NaN in the lanes whose M is not positive definite; s, bad (W,)
    scratch."""
    n, W = M.shape[0], M.shape[2]
    for lane in range(W):
        bad[lane] = 0.0
    for i in range(n):
        for k in range(i + 1):
            for lane in range(W):
                s[lane] = M[i, k, lane]
            for m_ in range(k):
                for lane in range(W):
                    s[lane] -= M[i, m_, lane] * M[k, m_, lane]
            if i == k:
                for lane in range(W):
                    b_ = bad[lane]
                    bad[lane] = 1.0 if s[lane] <= 0.0 else b_
                    M[i, i, lane] = np.sqrt(s[lane])
            else:
                for lane in range(W):
                    M[i, k, lane] = s[lane] / M[k, k, lane]
    for i in range(n):
        for lane in range(W):
            s[lane] = r[i, lane]
        for m_ in range(i):
            for lane in range(W):
                s[lane] -= M[i, m_, lane] * out[m_, lane]
        for lane in range(W):
            out[i, lane] = s[lane] / M[i, i, lane]
    for i in range(n - 1, -1, -1):
        for lane in range(W):
            s[lane] = out[i, lane]
        for m_ in range(i + 1, n):
            for lane in range(W):
                s[lane] -= M[m_, i, lane] * out[m_, lane]
        for lane in range(W):
            out[i, lane] = s[lane] / M[i, i, lane]
    for lane in range(W):
        if bad[lane] != 0.0:
            for a in range(n):
                out[a, lane] = np.nan


@njit(cache=True, **BORROWED)
def _row_lanes(M, xs, a, sv):
    """sv[lane] = M_aa ẏ_a + Σ_{c>a} 2 M_ac ẏ_c per lane (M's upper triangle; ẏ = xs[n:2n]):
    ``single_link_nl._record``'s row sums in its order."""
    n, W = M.shape[0], M.shape[2]
    for lane in range(W):
        sv[lane] = M[a, a, lane] * xs[n + a, lane]
    for c in range(a + 1, n):
        for lane in range(W):
            sv[lane] += 2.0 * M[a, c, lane] * xs[n + c, lane]


@njit(cache=True, **BORROWED)
def _record_lanes(M, out, xs, O, rows, b0, sv, acc):
    """``single_link_nl._record`` of the lanes (their M, out and state in M (n, n, W), out
    (6, W), xs (S, W)) into O[rows[lane], b0 + lane] where rows[lane] >= 0: its operations
    in its order per lane, the lanes innermost (one call per record: a call per lane, with
    its views, cost ~0.1 µs a lane); sv (W,) and acc (3, W) scratch."""
    n, W = M.shape[0], M.shape[2]
    kin, krel, d0 = acc[0], acc[1], acc[2]
    for lane in range(W):
        kin[lane] = 0.0
        krel[lane] = 0.0
        d0[lane] = 0.0
    for a in range(n):
        _row_lanes(M, xs, a, sv)
        for lane in range(W):
            kin[lane] += xs[n + a, lane] * sv[lane]
    if n > 1:                # δ = (−M₀₀⁻¹ M₀ₑ ẏₑ, ẏₑ): the rate relative to the rigid fit
        for c in range(1, n):
            for lane in range(W):
                d0[lane] += M[0, c, lane] * xs[n + c, lane]
        for lane in range(W):
            d0[lane] = -d0[lane] / M[0, 0, lane]
            krel[lane] = M[0, 0, lane] * d0[lane] * d0[lane]
        for c in range(1, n):
            for lane in range(W):
                krel[lane] += 2.0 * M[0, c, lane] * d0[lane] * xs[n + c, lane]
            _row_lanes(M, xs, c, sv)
            for lane in range(W):
                krel[lane] += xs[n + c, lane] * sv[lane]
        for lane in range(W):
            krel[lane] = max(0.5 * krel[lane], 0.0)
    for lane in range(W):
        r = rows[lane]
        if r < 0:
            continue
        b = b0 + lane
        O[r, b, 0] = 0.5 * kin[lane]
        O[r, b, 1] = out[0, lane]
        O[r, b, 2] = krel[lane]
        for a in range(5):
            O[r, b, 3 + a] = out[1 + a, lane]


def run_lanes(lo: int, hi: int, x0: np.ndarray, steps: tuple, profiles: tuple, scal: tuple,
              arrs: tuple, per: tuple, O: np.ndarray, X: np.ndarray, done: np.ndarray) -> None:
    """``single_link_nl.run`` for the cases lo <= b < hi, ``LANES`` at a time (its contract:
    the same arguments, records, ``done`` and log values O, per case the same bits): per
    block of cases ``run``'s steps and stages per lane, each stage's derivative ``_accel``'s
    (``_terms_lanes``, the log values of the live lanes, the input power, ``_solve_lanes``);
    after each step ``record_and_check`` per live lane (a lane whose state is not finite
    stops: its state kept for the last record, zeroed in the block).  This wrapper (Python,
    one call per chunk of cases on its thread) allocates the scratch; the compiled loops
    (``_run_blocks``, one body: numba's inlining of helpers cost seconds of every cold
    compile) count no references (``kernel_policy.BORROWED``, as ``single_link_nl.run``)."""
    S = x0.shape[1]
    n = (S - 1) // 2
    W = LANES
    _run_blocks(lo, hi, x0, steps, profiles, scal, arrs, per, O, X, done,
                lane_workspace(scal[0], scal[3] * scal[4]), np.empty((2, n, W)),
                np.empty((2, W)), np.empty((5, S, W)), np.empty((2, W), np.int64),
                np.empty((3, W)), np.empty(W, np.bool_), np.empty((1, W)), np.zeros(n))


@njit(cache=True, nogil=True, **BORROWED)
def _run_blocks(lo, hi, x0, steps, profiles, scal, arrs, per, O, X, done, lw, R2, V2, S5, I2,
                racc, live, TQ, Fx):
    """``run_lanes``' loops in its scratch: lw ``lane_workspace``, R2 (2, n, W) the rhs and
    ÿ, V2 (2, W) the solve's scratch, S5 (5, S, W) the states x, xs, the RK4 sum, the stage
    derivative and the final states, I2 (2, W) the lanes' profile columns and record rows,
    racc (3, W), live (W,), TQ (1, W) the stage torques, Fx (n,) zero."""
    dt, n_steps, re, chk, ca, cc, cb1, cb2 = steps
    kinds, PA, PT, tab_ptr, tab_t, tab_v = profiles
    S = x0.shape[1]
    n = (S - 1) // 2
    M, Gv, out, rig = lw[3], lw[4], lw[5], lw[7]
    wl, Kl, Cl, pc, dPl, sBl, sEl, phBl = lw[8:]
    pw_, pK, pC, pp, pdP, psB, psE, pphB = per
    N, K = dPl.shape[0], dPl.shape[1]
    W = M.shape[2]
    rhs, ydd = R2[0], R2[1]
    sv, bad = V2[0], V2[1]
    want = O.shape[0] == X.shape[0] and O.shape[1] == X.shape[1]
    x, xs, acc, kb, xf = S5[0], S5[1], S5[2], S5[3], S5[4]
    ci, rows = I2[0], I2[1]
    tq = TQ[0]
    half = 0.5 * dt
    for b0 in range(lo, hi, W):      # a block: the unused lanes repeat case b0, write nothing
        n_live = 0
        for lane in range(W):
            b = b0 + lane
            live[lane] = b < hi
            bb = b if live[lane] else b0
            ci[lane] = bb if PA.shape[1] > 1 else 0
            cb = bb if pw_.shape[0] > 1 else 0     # the case's own constants (``per_case``)
            for i in range(wl.shape[0]):
                wl[i, lane] = pw_[cb, i]
            for c in range(N):
                for d in range(N):
                    Kl[c, d, lane] = pK[cb, c, d]
                    Cl[c, d, lane] = pC[cb, c, d]
            for k in range(4):
                pc[k, lane] = pp[cb, k]
            for c in range(N):
                phBl[c, lane] = pphB[cb, c]
                for i in range(K):
                    dPl[c, i, lane] = pdP[cb, c, i]
            for a in range(n):
                sBl[a, lane] = psB[cb, a]
                sEl[a, lane] = psE[cb, a]
            rig[0, lane] = 0.0                     # (a rigid arm's moments: this block's)
            rig[1, lane] = 0.0
            rig[2, lane] = 0.0
            rig[3, lane] = 0.0
            for i in range(S):
                x[i, lane] = x0[bb, i]
            if live[lane]:
                n_live += 1
                for i in range(S):
                    X[0, b, i] = x0[b, i]
                done[b] = n_steps
        for s in range(1, n_steps + 1):
            t = (s - 1) * dt
            tm = t + half
            for i in range(S):
                for lane in range(W):
                    xs[i, lane] = x[i, lane]
            for stg in range(4):
                ts = t if stg == 0 else (t + half if stg < 3 else t + dt)
                block_torques(ci, ts, tm, kinds, PA, PT, tab_ptr, tab_t, tab_v, TQ)
                _terms_lanes(scal, arrs, xs, lw)
                if want and stg == 0 and (s - 1) % re == 0:
                    for lane in range(W):
                        rows[lane] = (s - 1) // re if live[lane] else -1
                    _record_lanes(M, out, xs, O, rows, b0, sv, racc)
                for lane in range(W):
                    kb[2 * n, lane] = 0.0
                for a in range(n):           # ``_accel``: B T + F_x, its power, the rhs
                    for lane in range(W):
                        v = Fx[a] + sBl[a, lane] * tq[lane]
                        kb[2 * n, lane] += v * xs[n + a, lane]
                        rhs[a, lane] = v - Gv[a, lane]
                _solve_lanes(M, rhs, ydd, sv, bad)
                for a in range(n):
                    for lane in range(W):
                        kb[a, lane] = xs[n + a, lane]
                        kb[n + a, lane] = ydd[a, lane]
                rk4_stage_lanes(stg, x, xs, acc, kb, ca, cc, cb1, cb2)
            if s % re == 0:                  # ``record_and_check`` per live lane
                for lane in range(W):
                    if live[lane]:
                        for i in range(S):
                            X[s // re, b0 + lane, i] = x[i, lane]
            if s % chk == 0 or s == n_steps:
                for lane in range(W):
                    ok = True
                    for i in range(S):
                        if not np.isfinite(x[i, lane]):
                            ok = False
                    if live[lane] and not ok:
                        done[b0 + lane] = s
                        live[lane] = False
                        n_live -= 1
                        for i in range(S):
                            xf[i, lane] = x[i, lane]
                            x[i, lane] = 0.0
            if n_live == 0:
                break
        for lane in range(W):            # the final states (a stopped case's where it stopped)
            if live[lane] or b0 + lane >= hi:
                for i in range(S):
                    xf[i, lane] = x[i, lane]
        if want:                         # the last record: no step after it
            _terms_lanes(scal, arrs, xf, lw)
            for lane in range(W):
                b = b0 + lane
                rows[lane] = done[b] // re if b < hi and done[b] % re == 0 else -1
            _record_lanes(M, out, xf, O, rows, b0, sv, racc)
