"""Closed loop on the flexible planar two-link arm: why approach 2 fails, where it works.

Independent references: the sampled error map of Eq. 26 with a high-frequency gain mismatch k
(flexsim.controllers.laws docstring, the actual acceleration k times the commanded one), with k
from the plant's own M and B at rest; the continuous zero dynamics of the frame-angle outputs
(M_z = M_vv − B_v B_r⁻¹ M_rv, K_z likewise, from the plant's matrices); and the closed-form
rest-to-rest reference θ_f (s − sin 2πs / 2π).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from flexsim.api import load_scenario
from flexsim.drivers.closed_loop_chain import (
    build_chain_closed_loop,
    run_chain_closed_loop,
    simulate_chain_closed_loop,
)
from flexsim.model.chain import dynamics
from flexsim.scenario import validate

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
BEAM = {"length": 1.8, "mass_per_length": 4.015, "EI": 756.65, "modes": 1}
H = 0.002


def _arm(model: str, rel: float) -> dict:
    """The two-link arm at rest at θ = (0, rel), the reference holding it there (ρ = 1)."""
    hold = {"shape": "triangular-velocity", "peak_rate": 1e-12, "duration": 1.0}
    return {"links": [dict(BEAM, shape="pinned-free"), dict(BEAM, shape="free-free")],
            "plane": "horizontal",
            "simulation": {"duration": H, "dt": H / 4},
            "initial": {"theta": [0.0, rel]},
            "controller": {"law": "pointwise-optimal", "sample_time": H,
                           "weights": {"position": 1.0 / H**2, "velocity": 1.0},
                           "model": model, "feedback": "frame", "modes": 1},
            "reference": [dict(hold, start=0.0), dict(hold, start=rel)],
            "sensors": [{"kind": "slope", "link": 0, "at": 0.9},
                        {"kind": "slope", "link": 1, "at": 0.3}]}


def _sample_poles(d: dict, tmp_path: Path, eps: float = 1e-7):
    """Eigenvalues of the closed loop's one-sample map (finite-difference Jacobian)."""
    cl = build_chain_closed_loop(validate(copy.deepcopy(d), tmp_path, "j"))
    n = cl.chain.model.n
    X = np.repeat(cl.chain.x0, 2 * n + 1, axis=0)
    X[1:, :2 * n] += eps * np.eye(2 * n)
    Xe = run_chain_closed_loop(cl, X, cl.steps_per_sample).traj.X[-1]
    J = (Xe[1:, :2 * n] - Xe[0, :2 * n]).T / eps
    return cl, np.linalg.eigvals(J)


def _plant_matrices(cl, rel: float):
    pl = cl.chain.model
    y = np.zeros((1, pl.n))
    y[0, pl.theta_index] = [0.0, rel]
    M, G, B = dynamics(pl, y, np.zeros_like(y))
    r = np.asarray(pl.theta_index)
    v = np.concatenate([L.q_index for L in pl.links])
    return pl, y, M[0], G[0], B[0], r, v


def test_rigid_frame_model_pole_is_the_high_frequency_gain_mismatch(tmp_path):
    cl, lam = _sample_poles(_arm("rigid", 0.0), tmp_path)
    _, _, M, _, B, r, _ = _plant_matrices(cl, 0.0)
    # plant: θ̈ = (M⁻¹B)_r T at the instant T is applied; the rigid model: M_r⁻¹ B_r T
    Mr, _, Br = (a[0] for a in dynamics(cl.chain.rigid_model, np.zeros((1, 2)),
                                         np.zeros((1, 2))))
    ratio = np.linalg.eigvals((np.linalg.inv(M) @ B)[r] @ np.linalg.inv(np.linalg.solve(Mr, Br)))
    k = float(np.max(ratio.real))
    assert 10.5 < k < 11.5  # link 1's mode carries link 2: the rigid model is 11x too stiff
    # Eq. 26 at rest, R = 0: a = −C1 v − C2 q + C3 v; the arm accelerates k a
    g = cl.po_gains
    C1, C2 = float(g.C1[0, 0]), float(g.C2[0, 0])
    A = np.array([[1 - 0.5 * H**2 * k * C2, H - 0.5 * H**2 * k * (C1 + H * C2)],
                  [-H * k * C2, 1 - H * k * (C1 + H * C2)]])
    z_pred = np.linalg.eigvals(A)
    z_pred = z_pred[np.argmax(np.abs(z_pred))]
    z = lam[np.argmax(np.abs(lam))]
    assert abs(z_pred) > 10  # ≈ −14.2: a factor 14 per sample, diverged in ~10 samples
    np.testing.assert_allclose(z.real, z_pred.real, rtol=1e-2)
    assert abs(z.imag) < 1e-6


def test_top_row_model_has_the_rigid_models_first_sample(tmp_path):
    # Eq. 29 uses M' = M_rr, B' = B_r: the same 11x mismatch (v̈̂ = 0 at the first sample)
    _, lam_r = _sample_poles(_arm("rigid", 0.0), tmp_path)
    _, lam_t = _sample_poles(_arm("top-row", 0.0), tmp_path)
    np.testing.assert_allclose(np.max(np.abs(lam_t)), np.max(np.abs(lam_r)), rtol=1e-6)


@pytest.mark.parametrize("rel", [0.0, 0.6])
def test_reduced_model_follows_the_zero_dynamics_of_the_frame_angles(rel, tmp_path):
    cl, lam = _sample_poles(_arm("reduced", rel), tmp_path)
    pl, y, M, G, B, r, v = _plant_matrices(cl, rel)
    K = np.zeros((pl.n, v.size))
    for i, j in enumerate(v):
        yp = y.copy()
        yp[0, j] += 1e-6
        K[:, i] = (dynamics(pl, yp, np.zeros_like(y))[1][0] - G) / 1e-6
    P = B[v] @ np.linalg.inv(B[r])
    s2 = -np.linalg.eigvals(np.linalg.solve(M[np.ix_(v, v)] - P @ M[np.ix_(r, v)],
                                            K[v] - P @ K[r])).real
    zmax = np.max(np.abs(lam))
    if rel == 0.0:
        # elbow straight: zero dynamics at s² = −160, −10057 (12.7, 100 rad/s), undamped
        assert np.all(s2 < 0)
        assert zmax < 1 + 1e-3
    else:
        # elbow bent 0.6 rad: a real zero s = +√s² ≈ 250 rad/s, non-minimum phase
        assert s2.max() > 0
        np.testing.assert_allclose(zmax, np.exp(H * np.sqrt(s2.max())), rtol=3e-2)


def test_shipped_two_link_scenario_tracks_the_reference():
    sc = load_scenario(SCEN / "closed_loop_two_link.yaml", ["simulation.duration=1.7"])
    log = simulate_chain_closed_loop(build_chain_closed_loop(sc))
    assert log.attrs["complete"]
    t = log["time"]
    s = np.minimum(t / 1.5, 1.0)
    shape = s - np.sin(2 * np.pi * s) / (2 * np.pi)  # rigid-link trajectory of a sine torque
    ref = np.stack([1.0 * shape, 1.2 * shape], axis=1)
    err = np.abs(log["theta"] - ref)
    assert err.max() < 1e-5          # 3.4e-6 rad
    assert err[t >= 1.5].max() < 1e-6
    assert np.abs(log["tip_deflection"]).max() < 0.06 * 1.8  # 0.089 m: small motions
