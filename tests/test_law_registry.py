"""The control-law registry (``flexsim.controllers.laws.LAWS``, issue 22): one record per law
that the schema's ``controller.law``, ``flexsim.scenario.checks`` and the closed-loop driver
read.

References: the schema's choices against the records; a law planted in the registry alone
(no driver edit) drives a built loop, checked on the rigid comparison arm against the closed
form of a rigid link under a constant torque, θ(t) = θ₀ + T t² / (2 I₁); the messages of the
chosen law's and the other laws' keys, as the scenario rules state them.
"""

from __future__ import annotations

import typing
from dataclasses import replace

import numpy as np
import pytest

from flexsim.controllers import laws
from flexsim.controllers.laws import LAWS, Law
from flexsim.errors import ScenarioError
from flexsim.scenario import load_scenario
from flexsim.scenario.schema import ControllerSpec
from tests.conftest import ROOT

FIG11 = ROOT / "scenarios" / "closed_loop_fig11_modal3.yaml"


def test_the_schema_lists_the_registry():
    assert typing.get_args(ControllerSpec.model_fields["law"].annotation) == tuple(LAWS)
    assert all(name == law.name for name, law in LAWS.items())


def test_a_law_in_the_registry_alone_drives_the_loop(monkeypatch):
    from flexsim.drivers.closed_loop_chain import (
        build_chain_closed_loop,
        simulate_chain_closed_loop,
    )

    T0 = 3.0
    const = Law("constant", lambda spec: None, lambda ctx: {},
                lambda cl, M, G, th, thd, t, ref, offset: np.full((th.shape[0], 1), T0))
    monkeypatch.setitem(LAWS, "constant", const)
    cl = build_chain_closed_loop(load_scenario(FIG11, ["simulation.duration=0.2"]))
    log = simulate_chain_closed_loop(replace(cl, law="constant"))
    t, tau = np.asarray(log["time"]), np.asarray(log["torque"])[:, 0]
    t_on = cl.delay * cl.h                 # the law's torque arrives ``delay_steps`` late
    assert np.all(tau[t < t_on - 1e-12] == 0.0) and np.all(tau[t >= t_on - 1e-12] == T0)
    I1 = float(cl.rigid_plant.model.I1[0])
    th0 = float(cl.scenario.spec.initial.theta[0])
    ref = th0 + T0 * np.clip(t - t_on, 0.0, None)**2 / (2 * I1)
    got = np.asarray(log["rigid/theta"])[:, 0]
    assert np.max(np.abs(got - ref)) < 1e-10 * max(1.0, np.max(np.abs(ref)))


@pytest.mark.parametrize("overrides, key, message", [
    # the chosen law's own keys (Law.check)
    (["controller.weights=null"], "controller.weights", "required for law 'pointwise-optimal'"),
    (["controller.law=pd"], "controller.weights", "not used by law 'pd'"),
    # another law's keys (Law.owned), then feedforward, omega, zeta
    (["controller.kp=10"], "controller.kp", "only for law 'pd'"),
    (["controller.lqg={position: 1, effort: 1}", "controller.kp=10"], "controller.lqg",
     "only for law 'lqg'"),
    (["controller.feedforward=flexible"], "controller.feedforward",
     "'flexible' is for laws 'pd' and 'lqg', not 'pointwise-optimal'"),
    (["controller.feedforward=none"], "controller.feedforward",
     "'none' is for law 'pd', not 'pointwise-optimal'"),
    (["controller.omega=5"], "controller.omega", "not used by law 'pointwise-optimal'"),
])
def test_the_law_rules_name_the_key(overrides, key, message):
    with pytest.raises(ScenarioError) as e:
        load_scenario(FIG11, overrides)
    assert e.value.key == key and message in str(e.value)


def test_every_law_check_is_the_records():
    # each record's check runs for its own law only (the registry's dispatch)
    seen = []
    sc = load_scenario(FIG11)
    for name in LAWS:
        spec = sc.spec.model_copy(update={"controller": sc.spec.controller.model_copy(
            update={"law": name})})
        law = replace(LAWS[name], check=lambda s, n=name: seen.append(n))
        with pytest.MonkeyPatch.context() as mp:
            mp.setitem(LAWS, name, law)
            try:
                laws.check_law_keys(spec)
            except ScenarioError:
                pass
    assert seen == list(LAWS)
