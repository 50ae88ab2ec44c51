"""The one energy vocabulary of every engine's log (issue 24): numpy only.

Every plant writes the same five datasets with the same meaning [J], each (R,) over the records:

``energy/kinetic``    K = ½ ẏᵀ M(y) ẏ, the arm's whole kinetic energy (Eq. 38; the exact
                      engine's ½ α̇ᵀ M α̇)
``energy/strain``     the elastic strain energy ½ qᵀ k q (Eq. 40; the exact engine's joint
                      springs ½ Σ k α²)
``energy/gravity``    the gravity potential Σ ∫ g y dm, zero datum at the base pivot's height
                      (0 in a horizontal plane)
``energy/work``       W = ∫ Tᵀ q̇ dt, the joint torques' work (Eq. 57 generalised)
``energy/vibration``  strain + K_rel: the energy of the motion relative to the rigid arm that
                      best fits it

so that K + strain + gravity − W is constant (the energy balance every engine is tested on).

The best-fit rigid arm.  Split the coordinates into the joint (rigid) ones r (ψ, θ_1, ...) and
the elastic ones e (modal coordinates; the exact engine's element joints).  The rigid arms
that can be compared with the present one are the arm locked in its present shape and moved
through its joints alone: velocity fields V_r ṙ*.  The one that fits the actual field
v = V_r ṙ + V_e ė best in the kinetic-energy (mass-weighted least-squares) norm minimises
½ ∫ |v − V_r ṙ*|² dm over ṙ*, i.e. M_rr ṙ* = M_rr ṙ + M_re ė = p_r: it is also **the rigid
arm with the same joint momenta** p_r = ∂K/∂ṙ (both readings of issue 24 are one).  Then

    K = ½ p_rᵀ M_rr⁻¹ p_r + K_rel,     K_rel = ½ ėᵀ (M_ee − M_er M_rr⁻¹ M_re) ė ≥ 0

(Pythagoras in the mass metric; the Schur complement of a positive-definite M is positive
definite).  K_rel is computed as ½ δᵀ M δ with δ = [−M_rr⁻¹ M_re ė; ė], the relative velocity,
so that round-off never makes it negative beyond ~1e-16 K (clipped at 0).

Why it is frame-independent: p_r is the momentum conjugate to turning the joints with the
shape held, i.e. the angular momentum of what is outboard of each joint, a physical quantity;
a change of shape functions or link frames (pinned-free's mean axis against clamped-loaded's
root tangent, θ' = θ + c·e, e' = A e) leaves p_r and the family of locked-shape rigid motions
unchanged, hence K_rel and the strain energy.  So the same number comes out of every shape
set and engine, to their discretisation (tested).  At a static deflection (a raised arm under
gravity at equilibrium) the vibration energy is the stored strain energy, not zero: it is the
energy an undeformed rigid arm in the same joint state would not hold.
"""

from __future__ import annotations

import numpy as np

DATASETS = ("kinetic", "strain", "gravity", "work", "vibration")
"""The energy datasets every log carries (``energy/<name>``), in this order."""


def relative_kinetic(M: np.ndarray, yd: np.ndarray, rigid: np.ndarray) -> np.ndarray:
    """K_rel [J] (B,): the kinetic energy of the motion relative to the best-fit rigid arm
    (module docstring) for mass matrices M (B, n, n), rates ẏ (B, n) and the joint
    coordinates' indices ``rigid`` (the rest are elastic).  No joints: K_rel = K."""
    M = np.asarray(M, float)
    yd = np.asarray(yd, float)
    n = yd.shape[1]
    rigid = np.asarray(rigid, int)
    el = np.setdiff1d(np.arange(n), rigid)
    delta = np.zeros_like(yd)
    delta[:, el] = yd[:, el]
    if rigid.size and el.size:
        Mrr = M[:, rigid[:, None], rigid[None, :]]
        Mre = M[:, rigid[:, None], el[None, :]]
        rhs = np.einsum("bre,be->br", Mre, yd[:, el])
        delta[:, rigid] = -np.linalg.solve(Mrr, rhs[..., None])[..., 0]
    elif not el.size:
        return np.zeros(yd.shape[0])
    return np.maximum(0.5 * np.einsum("ba,bac,bc->b", delta, M, delta), 0.0)


def energy_datasets(kinetic: np.ndarray, strain: np.ndarray, gravity: np.ndarray | float,
                    work: np.ndarray, k_rel: np.ndarray) -> dict[str, np.ndarray]:
    """The five ``energy/`` datasets of a log (module docstring) from their parts (R,)."""
    kinetic = np.asarray(kinetic, float)
    return {"energy/kinetic": kinetic, "energy/strain": np.asarray(strain, float),
            "energy/gravity": np.broadcast_to(np.asarray(gravity, float), kinetic.shape).copy(),
            "energy/work": np.asarray(work, float),
            "energy/vibration": np.asarray(strain, float) + k_rel}
