"""Links scaled from the dimensionless link (issue 26, item 5): ``beam.unit_shapes``,
``integrals.scaled_integrals``, ``model.link_arms``, ``chain._scaled_unit``, the nonlinear
chain's node data (``beam.unit_panel_data``) and the sweep that builds its arms at once.

References: the functions built at the link's own length and mass (SVD of the boundary rows
and unit modal mass by quadrature, as ``beam`` did before), the quadrature of the integrals'
definitions on those functions (``integrals._modal_integrals``, ``chain._unit``), closed-form
frequencies, and the per-case planning (``plan_cases(fast=False)``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from flexsim.errors import ScenarioError
from flexsim.model import beam, chain, chain_nl
from flexsim.model.integrals import _modal_integrals, modal_integrals, scaled_integrals
from flexsim.model.link_arms import link_arms
from flexsim.sweep import load_sweep, plan_batches, plan_cases

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]
LINKS = [(3.6, 4.0, 750.0), (0.7, 1.3, 20.0), (12.0, 0.2, 3e4)]
TIP = (0.5, 0.2, 0.1)


def direct_modes(shape: str, n: int, L: float, m: float, EI: float, tip=(0.0, 0.0, 0.0)):
    """The functions built at the link's own L and m (boundary rows' null vector, unit modal
    mass by quadrature at that length): writable arrays, so integrated by quadrature."""
    sd = beam.SHAPE_DEFS[shape]
    if sd.loaded and any(tip):
        out = beam._loaded_modes(n, L, m, EI, tip)
    else:
        lam = beam.roots(shape, n)
        beta = lam / L
        coef = np.empty((n, 4))
        for a in range(n):
            rows = [beam._basis(beta[a:a + 1], L, np.array([0.0]), d)[0, 0] / beta[a] ** d
                    for d in sd.boundary[0]]
            rows += [beam._basis(beta[a:a + 1], L, np.array([L]), d)[0, 0] / beta[a] ** d
                     for d in sd.boundary[1]]
            coef[a] = np.linalg.svd(np.array(rows))[2][-1]
        out = beam._normalised(shape, L, m, EI, lam, coef, -0.5 * L if sd.centred else 0.0)
    return beam.BeamModes(out.shape, L, m, EI, out.lam.copy(), out.coef.copy(), out.x0)


def scales(L: float, m: float, EI: float, lam: float) -> dict[str, float]:
    """The natural size of each integral (module docstring of ``integrals``; λ the highest
    root, which sets the size of the derivatives)."""
    r = np.sqrt(m * L)
    return dict(m=1.0, k=EI / (m * L**4) * lam**4, h=lam**2, e=lam**2 / L, f=L * r, t=r,
                phi_root=1 / r, dphi_root=lam / (r * L), phi_tip=1 / r, dphi_tip=lam / (r * L),
                G_root=lam**2 / (m * L * L), G_tip=lam**2 / (m * L * L), I_origin=m * L**3,
                mass=m * L)


@pytest.mark.parametrize("shape", beam.SHAPES)
@pytest.mark.parametrize("n", [1, 3, 8])
def test_scaled_integrals_equal_quadrature_of_direct_functions(shape, n):
    for L, m, EI in LINKS:
        tip = TIP if shape == "clamped-loaded" else (0.0, 0.0, 0.0)
        mo = beam.beam_modes(shape, n, L, m, EI, tip=tip)
        ref = direct_modes(shape, n, L, m, EI, tip)
        x = np.linspace(*mo.x_range, 41)
        for d in range(3):      # the same functions, to round-off of their size
            size = (mo.lam[-1] / L) ** d / np.sqrt(m * L)
            np.testing.assert_allclose(mo.phi(x, d), ref.phi(x, d), rtol=0, atol=1e-12 * size)
        got, want = modal_integrals(mo), _modal_integrals(ref)
        for name, s in scales(L, m, EI, float(mo.lam[-1])).items():
            np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=0,
                                       atol=1e-13 * s, err_msg=f"{shape} {n} {L} {name}")


def test_link_arms_rows_are_one_arm_builds_and_closed_form_frequencies():
    L = np.array([3.6, 0.7, 12.0, 3.6, 2.0])
    m = np.array([4.0, 1.3, 0.2, 4.1, 7.0])
    EI = np.array([750.0, 20.0, 3e4, 750.0, 1e3])
    for shape in ("pinned-free", "clamped-free", "free-free"):
        key = beam.beam_modes(shape, 4, 1.0, 1.0, 1.0).unit
        many = link_arms(key, L, m, EI, True, True)
        for b in range(L.size):     # one path: an arm's bits do not depend on the others
            one = link_arms(key, L[b:b + 1], m[b:b + 1], EI[b:b + 1], True, True)
            for f in dataclasses.fields(one.integrals):
                assert (np.asarray(getattr(one.integrals, f.name))[0].tobytes()
                        == np.asarray(getattr(many.integrals, f.name))[b].tobytes()), f.name
            for f in dataclasses.fields(one.model):
                a = getattr(one.model, f.name)
                if isinstance(a, np.ndarray):
                    assert a[0].tobytes() == getattr(many.model, f.name)[b].tobytes(), f.name
            assert one.omega_max[0] == many.omega_max[b]
        if shape == "pinned-free":   # f = 0: the pinned link's frequencies are the shapes'
            lam = beam.roots(shape, 4)[-1]
            np.testing.assert_allclose(many.omega_max, lam**2 * np.sqrt(EI / (m * L**4)),
                                       rtol=1e-12)
        else:                        # the eigenproblem of Eqs. 54-55 at rest, per arm
            from flexsim.build import linear_frequencies

            for b in range(L.size):
                mo = direct_modes(shape, 4, L[b], m[b], EI[b])
                np.testing.assert_allclose(many.omega_max[b],
                                           linear_frequencies(_modal_integrals(mo))[-1],
                                           rtol=1e-11)


def test_scaled_integrals_arrays_over_cases():
    key = beam.beam_modes("free-free", 3, 1.0, 1.0, 1.0).unit
    L, m, EI = np.array([1.0, 2.0]), np.array([1.0, 3.0]), np.array([1.0, 5.0])
    I = scaled_integrals(key, L, m, EI)
    assert I.m.shape == (2, 3, 3) and I.I_origin.shape == (2,)
    # free-free about the mass centre: ∫x² dm = m L³/12, ∫x dm = 0 (t, f: no rigid content)
    np.testing.assert_allclose(I.I_origin, m * L**3 / 12, rtol=1e-15)
    np.testing.assert_allclose(I.t, 0.0, atol=1e-13)


@pytest.mark.parametrize("shape, tip", [("clamped-loaded", (0.0, 0.0, 0.0)),
                                        ("clamped-loaded", TIP), ("pinned-free", None),
                                        ("free-free", None)])
@pytest.mark.parametrize("payload", [0.0, 0.7])
def test_chain_link_integrals_scaled_equal_quadrature(shape, tip, payload):
    L, m = 3.6, 4.0
    tip = tip or (0.0, 0.0, 0.0)
    my, mz = (beam.beam_modes(shape, n, L, m, EI, tip=tip) for n, EI in ((3, 750.0), (2, 500.0)))
    hy, hz = (direct_modes(shape, n, L, m, EI, tip) for n, EI in ((3, 750.0), (2, 500.0)))
    args = (500.0, 0.02, payload, 0.1, True, 0.0, 0.0)
    got, want = chain.link_integrals(my, mz, *args), chain.link_integrals(hy, hz, *args)
    r = np.sqrt(m * L)
    lam = float(my.lam[-1])
    size = dict(mass=m * L, S1=m * L * L, I0=m * L**3, t=r, f=L * r, m=1.0, e=lam**2 / L,
                h=lam**2, k=750.0 / (m * L**4) * lam**4, c=lam**2 * np.sqrt(750.0 / (m * L**4)),
                x_B=L, x_E=L, phi_B=1 / r, phi_E=1 / r, slope_B=lam / (r * L),
                slope_E=lam / (r * L), G_B=lam**2 / (m * L * L), G_E=lam**2 / (m * L * L))
    for name, s in size.items():
        np.testing.assert_allclose(np.asarray(getattr(got, name), float),
                                   np.asarray(getattr(want, name), float), rtol=0,
                                   atol=1e-13 * s, err_msg=name)


@pytest.mark.parametrize("shape, tip", [("clamped-loaded", (0.0, 0.0, 0.0)),
                                        ("clamped-loaded", TIP), ("pinned-free", None),
                                        ("free-free", None)])
def test_nonlinear_chain_node_data_scaled(shape, tip):
    L, m = 3.6, 4.0
    tip = tip or (0.0, 0.0, 0.0)
    pair = tuple(beam.beam_modes(shape, n, L, m, 700.0, tip=tip) for n in (3, 2))
    hand = tuple(direct_modes(shape, n, L, m, 700.0, tip) for n in (3, 2))
    k, c = [np.eye(5)], [np.zeros((5, 5))]
    got, want = (chain_nl.nl_chain([p], k, c, False, 0.0) for p in (pair, hand))
    amp = 1 / np.sqrt(m * L)
    lam = float(pair[0].lam[-1])
    for name, s in (("dPy", amp * lam / L), ("dPz", amp * lam / L), ("wts", m * L),
                    ("Qm", L), ("Fw", L), ("cAB", amp * lam / L), ("cAE", amp * lam / L),
                    ("cBB", amp * lam / L), ("cBE", amp * lam / L), ("phiBy", amp),
                    ("phiBz", amp)):
        np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=0,
                                   atol=1e-13 * s, err_msg=name)


def test_chain_model_dynamics_data_made_on_use():
    from flexsim.build import build
    from flexsim.model.chain_fast import precompute
    from flexsim.model.chain_numba import pack
    from flexsim.scenario import load_scenario

    system = build(load_scenario(SEED, overrides=DEFAULTS))
    model = system.model
    assert system.nl is not None and "packed" not in model.__dict__
    fresh = chain.chain_model([list(system.integrals)], False, 0.0)
    inv = precompute(fresh)
    want = pack(fresh, inv)
    got = model.packed                       # made now, from the same model data

    def equal(a, b) -> bool:
        if isinstance(a, dict):
            return a.keys() == b.keys() and all(equal(a[k], b[k]) for k in a)
        if isinstance(a, (tuple, list)):
            return len(a) == len(b) and all(equal(x, y) for x, y in zip(a, b))
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()

    assert equal(got, want)
    assert dataclasses.replace(model, packed=None).packed is None   # given: kept


def test_link_sweep_builds_arms_at_once_and_refuses_like_per_case():
    from flexsim.sweep.plan import _fast_plan, _input_arrays

    sw = load_sweep(SEED, ["links.0.EI=700:800:3", "links.0.length=3.5,3.7",
                           "links.0.mass_per_length=3.9,4.1"], ["simulation.duration=0.05"])
    order = list(range(len(sw.cases)))
    plan = _fast_plan(sw, order, False)
    ins = _input_arrays(plan, order, sw, False, at_once=True)
    assert ins is not None and ins.link is not None and ins.link.model.length.shape == (12,)
    # a later arm beyond the RK4 limit: the arms are built case by case, the same error
    bad = load_sweep(SEED, ["links.0.EI=700,1e7"], ["simulation.duration=0.05"])
    with pytest.raises(ScenarioError) as old:
        plan_cases(bad, [0, 1], fast=False)
    with pytest.raises(ScenarioError) as new:
        plan_batches(bad, [0, 1], 7)
    assert str(new.value) == str(old.value) and "sweep case 1" in str(new.value)


@pytest.mark.parametrize("extra", [
    [],
    ["payload.mass=0.5", "payload.inertia=0.01"],
    ["links.0.hub_inertia=0.1", "links.0.damping=0.01", "links.0.joint_damping=0.3"],
    ["initial.modal=[0.001, 0, 0]", "initial.theta=[0.3]"],
    ["links.0.modes=5", "links.0.shape=clamped-free"],
    ["plane=vertical"],
])
def test_scaled_arms_are_each_arms_own_build(extra):
    """``build_chain.scaled_arms`` (a sweep's one-link nonlinear arms at once) against each
    arm's own ``build_chain``: every field bit for bit (functions, integrals, models, the
    nonlinear chains and their rigid arms) and the start's frequencies the monitors read."""
    from test_sweep_plan import same

    from flexsim.build_chain import build_chain, scaled_arms
    from flexsim.scenario import load_scenario

    s0 = build_chain(load_scenario(SEED, DEFAULTS + extra))
    L0, m0 = s0.modes[0][0].length, s0.modes[0][0].mass_per_length
    rng = np.random.default_rng(3)
    L = np.r_[L0, rng.uniform(3.0, 4.0, 3), L0]
    m = np.r_[m0, rng.uniform(3.0, 5.0, 3), m0]
    EI = np.r_[rng.uniform(500.0, 900.0, 4), 800.0]
    L[3], m[3] = L[1], m[1]               # two arms share a rigid arm (EI differs)
    arms = scaled_arms(s0, L, m, EI)
    assert arms is not None and len(arms) == L.size
    assert arms[1].rigid_model is arms[3].rigid_model and arms[4].rigid_nl is s0.rigid_nl
    # arms of one length and mass share every array but the stiffness and damping (a batch
    # pickles each once), and keep their own k, c
    a, b = arms[1], arms[3]
    assert a.nl.wts is b.nl.wts and a.nl.dPy is b.nl.dPy and a.nl.K is not b.nl.K
    assert a.integrals[0].t is b.integrals[0].t and a.integrals[0].k is not b.integrals[0].k
    assert a.model.W is b.model.W and a.model.links[0].k is not b.model.links[0].k
    assert a.modes[0][0].coef is b.modes[0][0].coef
    for b, arm in enumerate(arms):
        ref = build_chain(load_scenario(SEED, DEFAULTS + extra + [
            f"links.0.length={float(L[b])!r}", f"links.0.mass_per_length={float(m[b])!r}",
            f"links.0.EI={float(EI[b])!r}"]))
        same(arm, ref.__class__(**{**vars(ref), "scenario": s0.scenario, "torque": s0.torque,
                                   "theta_final": s0.theta_final, "warnings": s0.warnings,
                                   "maneuver_time": s0.maneuver_time}), f"arm {b}")
        fa, fr = arm.nl.__dict__["_frequencies"], ref.nl.__dict__["_frequencies"]
        assert fa.keys() == fr.keys()
        assert all(fa[k].tobytes() == fr[k].tobytes() for k in fa)
        # the planar link's kernel constants, made once per length and mass
        same(arm.nl.__dict__["_planar_constants"], ref.nl.__dict__["_planar_constants"],
             f"arm {b} constants")


@pytest.mark.parametrize("extra, why", [
    ([], "the paper's model: no nonlinear chain"),
    ([*DEFAULTS, "links.0.shape=clamped-loaded", "payload.mass=0.5"], "an end load"),
    ([*DEFAULTS, "initial.tip_deflection=[0.01]"], "an initial tip deflection"),
    ([*DEFAULTS, "links.0.modes_out=1", "links.0.EI_out=900"], "out-of-plane functions"),
])
def test_scaled_arms_refuse(extra, why):
    from flexsim.build_chain import build_chain, scaled_arms
    from flexsim.scenario import load_scenario

    s0 = build_chain(load_scenario(SEED, extra))      # (the paper's model: its chain engine)
    assert scaled_arms(s0, np.array([3.0]), np.array([4.0]), np.array([700.0])) is None, why


def test_scaled_arms_refuse_an_arm_beyond_the_rk4_limit():
    """An arm that fails its start check: None (the sweep builds its arms one by one and
    raises that arm's own error: ``test_sweep_plan``)."""
    from flexsim.build_chain import build_chain, scaled_arms
    from flexsim.scenario import load_scenario

    s0 = build_chain(load_scenario(SEED, DEFAULTS))
    assert scaled_arms(s0, np.array([3.6, 3.6]), np.array([4.0, 4.0]),
                       np.array([700.0, 800.0])) is not None
    assert scaled_arms(s0, np.array([3.6, 3.6]), np.array([4.0, 4.0]),
                       np.array([700.0, 1e9])) is None


def test_defaults_link_sweep_scales_its_arms():
    """A sweep over link data on the defaults plans its arms at once: the first case built,
    the other arms scaled (``plan._chain_arms``); their batches are those of per-case planning
    bit for bit (``test_sweep_plan.test_plan_equals_per_case_validation``)."""
    from flexsim.sweep.plan import _fast_plan, _input_arrays

    sw = load_sweep(SEED, ["links.0.EI=700:800:3", "links.0.length=3.5,3.7"],
                    [*DEFAULTS, "simulation.duration=0.05"])
    order = list(range(len(sw.cases)))
    plan = _fast_plan(sw, order, False)
    ins = _input_arrays(plan, order, sw, False, at_once=True)
    assert ins is not None and ins.kind == "chain" and len(ins.arms) == 6
    assert ins.builds.tolist() == [True] + [False] * 5
    assert len({id(a.rigid_model) for a in ins.arms}) == 2      # one per length
