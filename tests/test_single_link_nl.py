"""The planar single link's own kernel on the modal defaults (``flexsim.model.single_link_nl``,
issue 26), taken by ``chain_nl.evaluate`` / ``accelerations`` / ``integrate`` by themselves.

References: the general nonlinear-chain kernel (``chain_nl.general_kernel``: ``_case``), and
the straightforward form of ``tests/nl_reference.py``, for M, G, B and the outputs; the
general kernel's compiled integration, and ``NLChainPlant.dynamics`` stepped by
``flexsim.rk4.integrate``, for whole integrations.
"""

from __future__ import annotations

import numpy as np
import pytest
from nl_reference import evaluate_reference

from flexsim.build import build
from flexsim.controllers.profiles import JointInputs, NoInput, Profile, TableProfile
from flexsim.model import chain_nl as nl
from flexsim.rk4 import integrate as rk4_integrate
from flexsim.scenario import load_scenario

SEED = "scenarios/seed_open_loop.yaml"
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]
CASES = {
    "defaults": [],
    "second-order": ["model.kinematics=second-order"],
    "no-constraints": ["model.orientation_constraints=false"],
    "vertical-payload": ["plane=vertical", "gravity=9.81", "payload.mass=1.5",
                         "payload.inertia=0.3"],
    "hub-friction-damping": ["links.0.hub_inertia=2.0", "links.0.joint_damping=0.7",
                             "links.0.damping=0.02"],
    "clamped-6-modes": ["links.0.shape=clamped-free", "links.0.modes=6"],
    "one-mode-8-panels": ["links.0.modes=1", "model.quadrature_panels=8"],
}


def _system(*sets):
    return build(load_scenario(SEED, DEFAULTS + list(sets)))


def _states(m, B, seed, slope=0.4):
    """Random angles and rates; modal coordinates scaled to tip slopes of order ``slope``."""
    rng = np.random.default_rng(seed)
    y, yd = rng.normal(size=(B, m.n)), rng.normal(size=(B, m.n))
    scale = max(np.abs(m.dPy[0]).sum(axis=1).max(), 1e-300)
    y[:, 1:] *= slope / scale
    yd[:, 1:] *= 5 * slope / scale
    return y, yd


def _rel(a, r):
    return np.abs(a - r).max() / max(np.abs(r).max(), 1e-300)


@pytest.mark.parametrize("key", list(CASES))
def test_planar_kernel_equals_general_kernel_and_reference(key):
    """M, G, B, the gravity potential, the end point and the tip deflection of the planar
    kernel equal the general kernel's and the straightforward reference's to 1e-12 relative
    at tip slopes of ~0.4 rad (exact / second-order field, constraints on / off, gravity,
    payload mass and rotary inertia, hub, friction, damping, 1-6 modes, 4-8 panels)."""
    s = _system(*CASES[key])
    m = s.nl
    assert nl._planar(m) is not None, "the seed link takes the planar kernel"
    y, yd = _states(m, 6, 3)
    fast = nl.evaluate(m, y, yd)
    slow = nl.evaluate(nl.general_kernel(m), y, yd)
    ref = evaluate_reference(m, y[:2], yd[:2])
    for k in ("M", "G", "B", "gravity", "end", "tip_deflection", "tip_deflection_out"):
        assert _rel(fast[k], slow[k]) < 1e-12, k
    if "hub" not in key:            # the reference has no hub or joint friction
        for k in ("M", "G", "B"):
            assert _rel(fast[k][:2], ref[k]) < 1e-12, k
    if "gravity=9.81" in CASES[key]:
        assert np.abs(fast["gravity"]).max() > 1.0   # the gravity case does test gravity


@pytest.mark.parametrize("key", ["defaults", "vertical-payload", "hub-friction-damping"])
def test_planar_accelerations_equal_general(key):
    """ÿ and the input power with joint torques and further generalised forces equal the
    general kernel's; one state alone gives the same bits as inside a batch; a state that is
    not finite gives NaN accelerations without touching the others."""
    m = _system(*CASES[key]).nl
    B = 12
    y, yd = _states(m, B, 5)
    rng = np.random.default_rng(6)
    T, F = rng.normal(size=(B, 1)) * 50, rng.normal(size=(B, m.n))
    acc, pw = nl.accelerations(m, y, yd, T, F)
    a2, p2 = nl.accelerations(nl.general_kernel(m), y, yd, T, F)
    assert _rel(acc, a2) < 1e-11 and _rel(pw, p2) < 1e-12
    one, _ = nl.accelerations(m, y[7:8], yd[7:8], T[7:8], F[7:8])
    assert np.array_equal(one[0], acc[7])
    y[1, 0] = np.nan
    a3, _ = nl.accelerations(m, y[:2], yd[:2], T[:2], F[:2])
    assert np.all(np.isnan(a3[1])) and np.array_equal(a3[0], acc[0])


def _torques(kind, B):
    if kind == "sine":
        return JointInputs((Profile("sine", np.linspace(200.0, 400.0, B), np.full(B, 0.02)),))
    if kind == "versine":
        return JointInputs((Profile("versine", np.array([300.0]), np.array([0.015])),))
    if kind == "bang-bang":
        return JointInputs((Profile("bang-bang", np.array([250.0]), np.array([0.012])),))
    if kind == "table":
        return JointInputs((TableProfile(np.array([0.0, 0.004, 0.009, 0.009, 0.015]),
                                         np.array([0.0, 300.0, -100.0, 200.0, 0.0])),))
    return JointInputs((NoInput(),))


@pytest.mark.parametrize("kind", ["sine", "versine", "bang-bang", "table", "none"])
def test_planar_integration_equals_general_and_python_stepping(kind):
    """The planar kernel's compiled RK4 integration equals the general kernel's compiled one
    and the plant's dynamics stepped by rk4.integrate, to 1e-10 of each state's range over
    0.02 s, for every input kind (per-case amplitudes, records every 3rd step); serial and
    threaded batches give the same bits."""
    s = _system("links.0.damping=0.01")
    m = s.nl
    B = 3
    x0 = np.repeat(s.x0, B, axis=0)
    x0[:, 0] += [0.0, 0.3, -0.2]
    x0[:, 1 + m.n] += [0.0, 2.0, -1.0]          # a modal rate: free vibration for "none"
    torque = _torques(kind, B)
    fast = nl.integrate(m, torque, x0, 5e-4, 40, 3, parallel=False)
    thr = nl.integrate(m, torque, x0, 5e-4, 40, 3, parallel=True)
    slow = nl.integrate(nl.general_kernel(m), torque, x0, 5e-4, 40, 3, parallel=False)
    for a, b in zip(fast[:3], thr[:3]):
        assert np.array_equal(a, b)
    t, X, _, n = fast
    t0, X0, n0 = rk4_integrate(s.plant.dynamics(torque), np.ascontiguousarray(x0.T), 5e-4,
                               40, 3)
    assert n == n0 == slow[3] == 40 and np.array_equal(t, t0) and np.array_equal(t, slow[0])
    scale = np.maximum(np.abs(slow[1]).max(axis=(0, 1)), 1e-300)
    assert (np.abs(X - slow[1]).max(axis=(0, 1)) / scale).max() < 1e-10
    assert (np.abs(X - X0.transpose(0, 2, 1)).max(axis=(0, 1)) / scale).max() < 1e-10
    assert np.array_equal(fast[2], slow[2])            # the torque records


def test_planar_divergence_is_isolated_and_cut_as_rk4_cuts():
    """A case whose state is not finite stops at the same step as in the general kernel and
    rk4.integrate, and the other cases of the batch keep their bits."""
    s = _system()
    m = s.nl
    x0 = np.repeat(s.x0, 3, axis=0)
    x0[1, m.n + 1] = np.inf
    torque = _torques("sine", 3)
    res = nl.integrate(m, torque, x0, 5e-4, 120, 2, parallel=False)
    ref = nl.integrate(nl.general_kernel(m), torque, x0, 5e-4, 120, 2, parallel=False)
    first = JointInputs((Profile("sine", np.array([200.0]), np.array([0.02])),))   # case 0's
    alone = nl.integrate(m, first, x0[[0]], 5e-4, 120, 2, parallel=False)
    assert res[3] == ref[3] == 50 < 120
    assert np.array_equal(np.isfinite(res[1]), np.isfinite(ref[1]))
    assert np.array_equal(res[1][:, 0], alone[1][: res[1].shape[0], 0])


def test_chains_and_out_of_plane_links_keep_the_general_kernel():
    """The planar kernel is taken only for one link in the plane without a turntable."""
    assert nl._planar(_system("links.0.modes_out=2", "links.0.EI_out=900").nl) is None
    two = build(load_scenario("scenarios/planar_two_link.yaml", DEFAULTS))
    assert nl._planar(two.nl) is None


def test_sincos_polynomials_within_an_ulp_of_libm():
    """The node-vectorised cos/sin (fdlibm's kernel polynomials on |α| <= π/4, the reduced
    pair ``sincos_reduced`` beyond, libm beyond ``THETA_REDUCED``) against numpy's libm on
    20,001 angles in [-π/4, π/4]: within 1.5 ulp of 1 (cos) and of |α| (sin); a set with
    one beyond π/4 (every node then by the reduced pair: within an ulp of libm), and one
    beyond ``THETA_REDUCED`` (libm's own values, bit for bit)."""
    from flexsim.model.single_link_nl import THETA_REDUCED, _sincos, sincos_reduced

    a = np.linspace(-np.pi / 4, np.pi / 4, 20001)
    ca, sa = np.empty_like(a), np.empty_like(a)
    _sincos(a, ca, sa, a.size)
    ulp = np.finfo(float).eps
    assert np.abs(ca - np.cos(a)).max() <= 1.5 * ulp
    assert (np.abs(sa - np.sin(a)) <= 1.5 * ulp * np.maximum(np.abs(a), 1e-300)).all()
    b = np.array([0.1, -0.3, 2.5, 0.7])
    cb, sb = np.empty_like(b), np.empty_like(b)
    _sincos(b, cb, sb, b.size)
    red = np.array([sincos_reduced(v) for v in b])
    assert np.array_equal(cb, red[:, 0]) and np.array_equal(sb, red[:, 1])
    assert np.abs(cb - np.cos(b)).max() <= ulp and np.abs(sb - np.sin(b)).max() <= ulp
    c = np.array([0.1, 3.0 * THETA_REDUCED, -0.7])
    cc, sc = np.empty_like(c), np.empty_like(c)
    _sincos(c, cc, sc, c.size)
    assert cc[1] == np.cos(c[1]) and sc[1] == np.sin(c[1])
    assert np.array_equal(cc[[0, 2]], red[[0, 3], 0])
    assert np.array_equal(sc[[0, 2]], [red[0, 1], -red[3, 1]])


@pytest.mark.parametrize("slope", [1.3, 0.0])
def test_planar_kernel_beyond_45_degrees_and_rigid(slope):
    """Tip slopes of ~1.3 rad (the libm branch of the tangent field) and a link without
    modes (the rigid arm: its integrals made once per call) equal the general kernel to
    1e-12."""
    s = _system(*(["links.0.modes=0"] if slope == 0.0 else []))
    m = s.nl
    assert nl._planar(m) is not None
    y, yd = _states(m, 5, 7, slope=slope or 0.4)
    if slope:
        assert (np.abs(y[:, 1:] @ m.dPy[0, :, :m.n - 1].T).max(axis=1) > np.pi / 4).any()
    fast = nl.evaluate(m, y, yd)
    slow = nl.evaluate(nl.general_kernel(m), y, yd)
    for k in ("M", "G", "B", "gravity", "end", "tip_deflection"):
        assert _rel(fast[k], slow[k]) < 1e-12, k
    T = np.linspace(-50, 50, 5)[:, None]
    a, p = nl.accelerations(m, y, yd, T)
    a2, p2 = nl.accelerations(nl.general_kernel(m), y, yd, T)
    assert _rel(a, a2) < 1e-12 and _rel(p, p2) < 1e-12


@pytest.mark.parametrize("modes", [3, 0])
def test_the_scratch_serves_any_link_of_its_sizes(modes):
    """A thread's scratch (``single_link_nl.scratch``) is reused across calls and links of its
    sizes: a workspace filled with NaN gives the bits of a fresh one, and a link without
    modes (whose moments ``terms`` sums once per call) gives its own terms after another
    rigid link of other mass (the moments are cleared per call)."""
    from flexsim.model import single_link_nl as one

    light, heavy = (_system(f"links.0.modes={modes}", "plane=vertical", "gravity=9.81",
                            f"links.0.mass_per_length={mass}").nl for mass in (2.0, 6.0))
    y, yd = _states(light, 4, 9)
    fresh = [nl.evaluate(m, y, yd) for m in (light, heavy)]
    for a in one.scratch(nl._planar(light)[0]):
        a.fill(np.nan)
    for m, ref in zip((light, heavy, light), fresh + fresh[:1]):
        again = nl.evaluate(m, y, yd)
        for k in ("M", "G", "B", "gravity", "end", "tip_deflection"):
            assert np.array_equal(again[k], ref[k]), k
    assert not np.array_equal(fresh[0]["M"], fresh[1]["M"])


@pytest.mark.parametrize("sets, steps, every", [((), 40, 3), (("plane=vertical", "gravity=9.81",
                                                               "payload.mass=1.5"), 41, 1)])
def test_records_made_by_the_integration_equal_those_of_the_states(sets, steps, every):
    """The log values the integration records itself (kinetic, gravity, relative kinetic
    energy, end point, tip: the terms of each step's first stage, the last record's by one
    more evaluation) equal those ``outputs`` makes from the recorded states, bit for bit, and
    the general kernel's (``np.einsum`` and ``relative_kinetic`` on its M) to 1e-12 of each
    dataset's range; a diverging case's records stop where its states do."""
    from flexsim.model.plant import NLChainPlant

    s = _system("links.0.damping=0.01", *sets)
    m = s.nl
    x0 = np.repeat(s.x0, 3, axis=0)
    x0[1, m.n + 1] = 3.0
    x0[2, m.n + 1] = np.inf
    t, X, _, n_done, rec = nl.integrate(m, _torques("sine", 3), x0, 5e-4, steps, every,
                                        parallel=False, records=True)
    assert rec.shape == (t.size, 3, 8)
    plant, general = NLChainPlant(m), NLChainPlant(nl.general_kernel(m))
    for b in (0, 1):
        own = plant.outputs(X[:, b], rec[:, b])
        again = plant.outputs(X[:, b])
        ref = general.outputs(X[:, b])
        for k, v in own.items():
            assert np.array_equal(v, again[k]), k
            scale = max(np.abs(ref[k]).max(), 1e-300)
            assert np.abs(v - ref[k]).max() <= 1e-12 * scale, k
        assert own["energy/vibration"].max() > 0.0
    assert not np.isfinite(rec[-1, 2]).all()


def test_the_frame_angles_sin_cos_are_within_an_ulp_of_libm():
    """``sincos_reduced`` (the frame angle's cos/sin of the planar kernels, no libm call) against
    numpy's libm over 1.2e6 arguments up to ``THETA_REDUCED``: small, large, and next to
    multiples of π/2 (where the reduction cancels): within one ulp, and exact at 0."""
    from numba import njit

    from flexsim.model.single_link_nl import THETA_REDUCED, sincos_reduced

    @njit
    def both(x, c, s):
        for i in range(x.size):
            c[i], s[i] = sincos_reduced(x[i])

    rng = np.random.default_rng(7)
    k = np.arange(-60_000, 60_000)
    x = np.concatenate([rng.uniform(-7.0, 7.0, 300_000),
                        rng.uniform(-THETA_REDUCED, THETA_REDUCED, 300_000),
                        rng.normal(0.0, 1e-3, 200_000), [0.0, -0.0, THETA_REDUCED],
                        k * (np.pi / 2) + rng.normal(0.0, 1e-9, k.size),
                        np.nextafter(k * (np.pi / 2), np.inf)])
    c, s = np.empty_like(x), np.empty_like(x)
    both(x, c, s)
    for got, ref in ((c, np.cos(x)), (s, np.sin(x))):
        ulps = np.abs(got - ref) / np.spacing(np.maximum(np.abs(ref), 1e-300))
        assert ulps.max() <= 1.0
    assert c[800_000] == 1.0 and s[800_000] == 0.0
