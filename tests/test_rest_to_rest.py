"""The one rest-to-rest shape s(σ) (``flexsim.model.inputs.rest_to_rest_shape``, issue 22):
its s'' is the torque profile's shape (``Profile``) scaled to s(1) = 1, its s' and s are
that s'' integrated (checked by quadrature, an independent second method), it holds after
σ = 1, and every user evaluates this copy: the rest-to-rest reference / prescribed law
(``RestToRest``), the designed torques (``build_chain``) and, in scalar compiled code, the
prescribed motion's q̈ (``prescribed_numba._qdd``, to round-off)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from flexsim.controllers.references import RestToRest
from flexsim.model.inputs import Profile, rest_to_rest_shape

KINDS = ("sine", "versine", "bang-bang")


@pytest.mark.parametrize("kind", KINDS)
def test_shape_is_the_profile_integrated_twice(kind):
    sigma = np.linspace(0.0, 1.0, 200_001)
    s, d1, d2 = rest_to_rest_shape(kind, sigma)
    # s'' ∝ the torque profile on a rigid body (Profile at A = 1, T = 1, branch at σ)
    p = Profile(kind, np.ones(1), np.ones(1))(sigma[:-1], sigma[:-1])
    kappa = d2[:-1][np.abs(p) > 0.5] / p[np.abs(p) > 0.5]
    np.testing.assert_allclose(kappa, kappa[0], rtol=1e-9)
    # s' = ∫ s'', s = ∫ s' (trapezoid, step 5e-6: error ~1e-10; bang-bang's jump ~1e-5 σ)
    tol = 2e-5 if kind == "bang-bang" else 1e-9
    np.testing.assert_allclose(cumulative_trapezoid(d2, sigma, initial=0.0), d1, atol=tol)
    np.testing.assert_allclose(cumulative_trapezoid(d1, sigma, initial=0.0), s, atol=tol)
    assert s[-1] == 1.0 and d1[0] == 0.0 and abs(d1[-2]) < 1e-4
    # held after σ = 1, at rest before 0
    s, d1, d2 = rest_to_rest_shape(kind, np.array([-0.5, 1.0, 1.7]))
    np.testing.assert_array_equal(s, [0.0, 1.0, 1.0])
    np.testing.assert_array_equal(d1, 0.0)
    np.testing.assert_array_equal(d2, 0.0)


@pytest.mark.parametrize("kind", KINDS)
def test_every_user_evaluates_the_one_shape(kind):
    from flexsim.model.prescribed_numba import PROFILE_KIND, _qdd

    thf, T, start = 1.3, 0.8, 0.2
    t = np.linspace(0.0, 1.2, 1201)
    s, d1, d2 = rest_to_rest_shape(kind, t / T)
    th, thd, thdd = RestToRest(kind, np.array([thf]), np.array([T]), np.array([start]))(t)
    np.testing.assert_array_equal(th, start + thf * s)
    np.testing.assert_array_equal(thd, thf * d1 / T)
    np.testing.assert_array_equal(thdd, thf * d2 / T**2)
    # the compiled scalar twin (q̈ of the prescribed motion), libm's sine: to round-off
    q = np.array([_qdd(PROFILE_KIND[kind], thf, T, x) for x in t])
    np.testing.assert_allclose(q, thf * d2 / T**2, rtol=0, atol=1e-13 * thf / T**2)
