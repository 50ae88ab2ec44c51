"""Compiled whole integration of the single link under a prescribed joint motion (issue 12).

The same equations as ``flexsim.drivers.prescribed`` (the augmented system of Eqs. 54-55 with
the constraint q̈ = q̈(t) on the encoder angle q = θ + φ'(0)·u, module docstring there):

    [[M(u), −b], [bᵀ, 0]] [ÿ; T] = [−G(u, θ̇, u̇); q̈(t)],   b = [1, φ'_a(0)],
    M = [[I_1 + uᵀS u, fᵀ], [f, m]],   G = [2 θ̇ u̇ᵀS u, k u − θ̇² S u],   Ẇ = T q̇

stepped by RK4 inside one compiled call: the law's q̈ at each stage (spin-up, or the rigid
rest-to-rest trajectory of a sine / versine / bang-bang profile; a table of angles stays on the
numpy path), the (N+2)² solve by Gaussian elimination with partial pivoting, the records, and
the checks of ``run_prescribed`` after every step (a non-finite state, or |tip deflection| >
runaway·L), the stopping state recorded as one more record.  The arithmetic follows the numpy
path term by term, but the solve is not LAPACK's: the two agree to round-off, not to the bit
(2e-13 to 1e-11 relative on the shipped spin-ups and rest-to-rest laws, the largest in a
diverging run; tested below 1e-10).  One case (a single run); batches keep the numpy path.
Importing this module needs numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from flexsim.model.rk4_numba import rk4_stage

SPIN_UP, SINE, BANG, VERSINE = 0, 1, 2, 3
PROFILE_KIND = {"sine": SINE, "bang-bang": BANG, "versine": VERSINE}


@njit(cache=True, error_model="numpy", inline="always")
def _qdd(kind, P0, P1, t):
    """q̈ of the law at (nudged) time t: ``SpinUp.__call__`` / ``RestToRest.__call__`` (the s''
    of ``flexsim.model.inputs.rest_to_rest_shape`` in scalar code, the same formulas)."""
    if kind == SPIN_UP:
        if t < P1:
            a = 2.0 * np.pi / P1
            return (P0 / P1) * (1.0 - math.cos(a * min(t, P1)))
        return 0.0
    if t >= P1:
        return 0.0
    s = min(max(t / P1, 0.0), 1.0)
    w = 2.0 * np.pi * s
    if kind == SINE:
        xdd = 2 * np.pi * math.sin(w)
    elif kind == VERSINE:
        xdd = (8.0 * np.pi / 3.0) * (math.sin(w) - 0.5 * math.sin(2 * w))
    else:
        xdd = 4.0 if s < 0.5 else -4.0
    return P0 * xdd / P1**2


@njit(cache=True, error_model="numpy")
def _run(N, link, law, x0, steps, runaway, X):
    """Integrate one case; X (n_rec + 1, 2N+3) receives the records.  Returns (steps done,
    reason: 0 none, 1 non-finite, 2 runaway, records written).  Packed: link = (I_1, m, f, k,
    S, φ'(0), φ(L), L), law = (kind, P0, P1), steps = (dt, n_steps, record_every, ca, cc, cb1,
    cb2)."""
    I1, mm, fv, kk, SS, d0, phiL, L = link
    kind, P0, P1 = law
    dt, n_steps, re, ca, cc, cb1, cb2 = steps
    n = N + 1
    ns = 2 * n + 1
    na = N + 2
    x = x0.copy()
    xs = np.empty(ns)
    acc = np.empty(ns)
    kb = np.empty(ns)
    Su = np.empty(N)
    A = np.empty((na, na))
    r = np.empty(na)
    half = 0.5 * dt
    for i in range(ns):
        X[0, i] = x[i]
    r_next = 1
    for s in range(1, n_steps + 1):
        t = (s - 1) * dt
        tm = t + half
        for i in range(ns):
            xs[i] = x[i]
        for stg in range(4):
            ts = t if stg == 0 else (tm if stg < 3 else t + dt)
            qdd = _qdd(kind, P0, P1, ts + 1e-9 * (tm - ts))
            th_d = xs[n]
            uSu = 0.0
            udSu = 0.0
            for i in range(N):
                acc_i = 0.0
                for j in range(N):
                    acc_i += SS[i, j] * xs[1 + j]
                Su[i] = acc_i
            for i in range(N):
                uSu += xs[1 + i] * Su[i]
                udSu += Su[i] * xs[n + 1 + i]
            # the augmented matrix and right-hand side
            A[0, 0] = I1 + uSu
            for i in range(N):
                A[0, 1 + i] = fv[i]
                A[1 + i, 0] = fv[i]
                for j in range(N):
                    A[1 + i, 1 + j] = mm[i, j]
            A[0, n] = -1.0
            A[n, 0] = 1.0
            for i in range(N):
                A[1 + i, n] = -d0[i]
                A[n, 1 + i] = d0[i]
            A[n, n] = 0.0
            r[0] = -(2.0 * th_d * udSu)
            for i in range(N):
                ku = 0.0
                for j in range(N):
                    ku += kk[i, j] * xs[1 + j]
                r[1 + i] = -(ku - (th_d * th_d) * Su[i])
            r[n] = qdd
            # Gaussian elimination with partial pivoting
            for c in range(na):
                p = c
                big = abs(A[c, c])
                for i in range(c + 1, na):
                    if abs(A[i, c]) > big:
                        big = abs(A[i, c])
                        p = i
                if p != c:
                    for j in range(na):
                        A[c, j], A[p, j] = A[p, j], A[c, j]
                    r[c], r[p] = r[p], r[c]
                for i in range(c + 1, na):
                    fac = A[i, c] / A[c, c]
                    if fac != 0.0:
                        for j in range(c, na):
                            A[i, j] -= fac * A[c, j]
                        r[i] -= fac * r[c]
            for c in range(na - 1, -1, -1):
                v = r[c]
                for j in range(c + 1, na):
                    v -= A[c, j] * r[j]
                r[c] = v / A[c, c]
            # ẋ: rates, θ̈, ü, Ẇ = T (θ̇ + φ'(0)·u̇)
            for i in range(n):
                kb[i] = xs[n + i]
            for i in range(n):
                kb[n + i] = r[i]
            qd = th_d
            for i in range(N):
                qd += d0[i] * xs[n + 1 + i]
            kb[2 * n] = r[n] * qd
            rk4_stage(stg, x, xs, acc, kb, ca, cc, cb1, cb2)
        if s % re == 0:
            for i in range(ns):
                X[s // re, i] = x[i]
            r_next = s // re + 1
        reason = 0
        for i in range(ns):
            if not np.isfinite(x[i]):
                reason = 1
        if reason == 0 and N:
            w = 0.0
            for i in range(N):
                w += phiL[i] * x[1 + i]
            if abs(w) / L > runaway:
                reason = 2
        if reason:
            if s % re:
                for i in range(ns):
                    X[r_next, i] = x[i]
                r_next += 1
            return s, reason, r_next
    return n_steps, 0, r_next


def integrate(model, law: tuple[int, float, float], x0: np.ndarray, dt: float,
              n_steps: int, record_every: int, runaway: float
              ) -> tuple[np.ndarray, int, str | None] | None:
    """(X (R, 1, 2N+3) records, steps done, reason or None), as ``run_prescribed``'s loop makes
    them, for one case x0 (1, 2N+3) of a link with shared constants under ``law`` = (kind, P0,
    P1): ``SPIN_UP`` (Ω_s, T_s) or ``SINE`` / ``BANG`` / ``VERSINE`` (θ_f, T) of the rigid
    rest-to-rest trajectory (``PROFILE_KIND``).  None for a batch or per-case constants."""
    from flexsim.model.tableau import compiled_factors

    if x0.shape[0] != 1 or model.I1.shape[0] != 1:
        return None
    kind, P0, P1 = law
    N = model.n_modes
    re = int(record_every)
    X = np.empty((n_steps // re + 2, 2 * N + 3))
    c = np.ascontiguousarray
    link = (float(model.I1[0]), c(model.m[0]), c(model.f[0]), c(model.k[0]), c(model.S[0]),
            c(model.dphi0[0]), c(model.phi_tip[0]), float(model.length[0]))
    steps = (float(dt), int(n_steps), re, *compiled_factors(dt))
    n_done, reason, n_rec = _run(N, link, (int(kind), float(P0), float(P1)),
                                 np.array(x0[0], dtype=float), steps, float(runaway), X)
    why = {0: None, 1: "non-finite state", 2: f"runaway: |tip deflection| > {runaway:g} L"}
    return X[:n_rec, None, :], int(n_done), why[int(reason)]
