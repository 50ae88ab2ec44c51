"""An independent Euler-Bernoulli finite-element model of a straight chain of links: the
frequency reference of tests/test_exact_engine.py and tests/test_chain_nl.py (and of
benchmarks/model_convergence.py)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla


def fe_chain(links, clamped_base, hinge_elbow, tip_mass=0.0, tip_inertia=0.0, n_el=40):
    """Hermite-cubic FE of a straight chain of uniform links [(L, m, EI), ...] bending in one
    plane; (w, slope) per node; a hinge gives the next link its own root slope.  Returns all
    ω [rad/s] ascending (zero modes included)."""
    n = 2
    elems = []
    w_dof, t_dof = 0, 1
    for j, (L, m, EI) in enumerate(links):
        if j and hinge_elbow:
            t_dof, n = n, n + 1
        h = L / n_el
        for _ in range(n_el):
            elems.append(((w_dof, t_dof, n, n + 1), h, m, EI))
            w_dof, t_dof, n = n, n + 1, n + 2
    K, M = np.zeros((n, n)), np.zeros((n, n))
    for idx, h, m, EI in elems:
        hh = h * h
        k = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * hh, -6 * h, 2 * hh],
                                  [-12, -6 * h, 12, -6 * h], [6 * h, 2 * hh, -6 * h, 4 * hh]])
        me = m * h / 420 * np.array([[156, 22 * h, 54, -13 * h],
                                     [22 * h, 4 * hh, 13 * h, -3 * hh],
                                     [54, 13 * h, 156, -22 * h],
                                     [-13 * h, -3 * hh, -22 * h, 4 * hh]])
        K[np.ix_(idx, idx)] += k
        M[np.ix_(idx, idx)] += me
    M[w_dof, w_dof] += tip_mass
    M[t_dof, t_dof] += tip_inertia
    keep = np.arange(2 if clamped_base else 1, n)
    w2 = sla.eigh(K[np.ix_(keep, keep)], M[np.ix_(keep, keep)], eigvals_only=True)
    return np.sqrt(np.clip(np.sort(w2), 0.0, None))
