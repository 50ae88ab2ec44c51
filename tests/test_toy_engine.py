"""A new engine is its plant module and its ``ENGINES`` record (issue 22): a toy engine,
defined here and registered for the test, drives the one open-loop driver
(``simulate_plant``), ``flexsim modes`` (``analysis.modes.campbell``) and the one prescribed
driver (``build_prescribed`` / ``simulate_prescribed``) through that one record, and matches
closed forms.

The toy: a rigid rod of mass m L about its pin (I = m L³/3) on a torsional hub spring
k = EI/L, I θ̈ + k θ = T, state [θ, θ̇, W].  References: the free oscillation θ₀ cos ωt,
ω = √(k/I); the frequency √(k/I) at every speed (the spring does not stiffen); under a
prescribed joint angle q(t) the drive torque T = I q̈ + k q (the rod is rigid, so the joint
angle is the state) and the drive's work W = ½ I q̇² + ½ k q² (energy balance from rest).

Which engine a scenario selects is a scenario rule (``flexsim.scenario.kind.engine_name``,
from ``model.engine``): the test stands in for that rule by patching ``engine_name`` where the
three readers call it; no reader's code names the toy.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

import flexsim.analysis.modes as modes_mod
import flexsim.build as build_mod
import flexsim.drivers.prescribed as prescribed_mod
from flexsim.analysis.linear_modes import Campbell
from flexsim.build import ENGINES, Engine, build
from flexsim.drivers.prescribed import build_prescribed, plant_constrained, simulate_prescribed
from flexsim.drivers.prescribed_engines import PrescribedSystem, bare
from flexsim.drivers.simulate_chain import plant_log, simulate_plant
from flexsim.drivers.trajectory import Trajectory
from flexsim.inputs import build_input, build_motion, eval_time
from flexsim.rk4 import integrate
from flexsim.scenario import load_scenario, steps_for
from tests.conftest import ROOT

SCEN = ROOT / "scenarios"


# --- the toy engine's plant module ---------------------------------------------------------

@dataclass(frozen=True)
class ToyPlant:
    """I θ̈ + k θ = T on x = [θ, θ̇, W] (a Plant: ``flexsim.model.plant.Plant``)."""

    inertia: float
    spring: float
    engine: str = "toy"
    point_torquers = False
    coordinates = ("theta",)
    n_state = 3

    def terms(self, y, yd):
        B = y.shape[0]
        return (np.full((B, 1, 1), self.inertia), self.spring * y, np.ones((B, 1, 1)))

    def dynamics(self, torque, act=None):
        def f(t, x, t_mid):                                  # x (3, B), batch last
            T = np.broadcast_to(np.ravel(torque(t, t_mid)), x.shape[1:])
            out = np.empty_like(x)
            out[0] = x[1]
            out[1] = (T - self.spring * x[0]) / self.inertia
            out[2] = T * x[1]
            return out
        return f

    def outputs(self, X):
        return {"theta": X[:, :1], "theta_dot": X[:, 1:2], "q": X[:, :1],
                "energy/work": X[:, 2]}

    def units(self):
        return {"theta": "rad", "theta_dot": "rad/s", "q": "rad"}

    def log_attrs(self, system):
        return {"engine": self.engine, "coordinates": np.array(["theta"])}

    def frequencies(self, x0=None, joint="free"):
        return np.array([np.sqrt(self.spring / self.inertia)])

    def integrate(self, *args):
        return None                                          # no compiled integration


@dataclass(frozen=True)
class ToySystem:
    scenario: object
    torque: object
    x0: np.ndarray
    dt: float
    n_steps: int
    record_every: int
    theta_final: object
    maneuver_time: object
    warnings: tuple
    plant: ToyPlant
    rigid_plant: ToyPlant
    joint_names = ("theta",)

    def monitors(self, log, joint="free"):
        return None


def toy_build(scenario):
    spec = scenario.spec
    link = spec.links[0]
    inertia = link.mass_per_length * link.length ** 3 / 3.0
    torque, theta_f, T = build_input(scenario, inertia)
    x0 = np.array([[spec.initial.theta[0], spec.initial.theta_dot[0], 0.0]])
    return ToySystem(scenario, torque, x0, spec.simulation.dt,
                     steps_for(spec.simulation.duration, spec.simulation.dt),
                     spec.simulation.log_every, theta_f, T, (),
                     ToyPlant(inertia, link.EI / link.length), ToyPlant(inertia, 0.0))


def toy_campbell(scenario, speeds, joint, n_modes):
    plant = toy_build(scenario).plant
    speeds = np.linspace(0.0, 10.0, 5) if speeds is None else np.asarray(speeds, float)
    M, G, _ = plant.terms(np.ones((1, 1)), np.zeros((1, 1)))   # G linear in y: K = G(1)
    w = np.sqrt(G[0, 0] / M[0, 0, 0])
    return Campbell(scenario.name, speeds, np.full((speeds.size, 1), w),
                    np.zeros((speeds.size, 0)), 1.0, joint or "free", "toy")


def toy_prescribe(scenario, own_build):
    system = own_build(bare(scenario))
    motion = build_motion(scenario)
    q0, qd0, _ = (float(np.ravel(v)[0]) for v in motion(0.0))
    x0 = np.array([[q0, qd0, 0.0]])
    return PrescribedSystem(replace(system, scenario=scenario, x0=x0), motion, ())


def toy_run_prescribed(ps):
    s, motion = ps.system, ps.motion

    def f(t, x, t_mid):                                      # x (3, B)
        qdd = np.ravel(motion(eval_time(t, t_mid))[2])[:1]
        ydd, T = plant_constrained(s.plant, x[:1].T, x[1:2].T, None, qdd)
        return np.stack([x[1], ydd[:, 0], T * x[1]])

    t, X, n_done = integrate(f, s.x0.T.copy(), s.dt, s.n_steps, s.record_every)
    X = X.transpose(0, 2, 1)
    _, T = plant_constrained(s.plant, X[:, 0, :1], X[:, 0, 1:2], None,
                             np.ravel(motion(t + 1e-9 * s.dt)[2]) * np.ones(t.size))
    tau = T.reshape(-1, 1, 1)
    return plant_log(s, Trajectory(t, X, tau, n_done), Trajectory(t, X, tau, n_done))


TOY = Engine("toy", toy_build, toy_build, campbell=toy_campbell, prescribe=toy_prescribe,
             run_prescribed=toy_run_prescribed)


# --- the test: only the record is registered ------------------------------------------------

@pytest.fixture
def toy(monkeypatch):
    monkeypatch.setitem(ENGINES, "toy", TOY)
    for mod in (build_mod, modes_mod, prescribed_mod):
        monkeypatch.setattr(mod, "engine_name", lambda spec, **kw: "toy")
    return TOY


def test_a_toy_engine_runs_open_loop_through_its_record(toy):
    sc = load_scenario(SCEN / "seed_open_loop.yaml",
                       ["input=null", "initial.theta=[0.1]", "simulation.duration=2.0"])
    system = build(sc)
    assert isinstance(system, ToySystem) and build_mod.engine_of(system) is toy
    log = simulate_plant(system)                        # the one open-loop driver
    link = sc.spec.links[0]
    w = np.sqrt((link.EI / link.length) / (link.mass_per_length * link.length ** 3 / 3.0))
    t = np.asarray(log["time"])
    assert t[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(np.asarray(log["theta"])[:, 0], 0.1 * np.cos(w * t),
                               rtol=0, atol=1e-12)
    assert log.attrs["engine"] == "toy" and log.attrs["complete"]


def test_a_toy_engine_has_its_campbell_diagram_through_its_record(toy):
    sc = load_scenario(SCEN / "seed_open_loop.yaml")
    c = modes_mod.campbell(sc, np.array([0.0, 3.0, 6.0]))
    link = sc.spec.links[0]
    w = np.sqrt((link.EI / link.length) / (link.mass_per_length * link.length ** 3 / 3.0))
    np.testing.assert_allclose(c.in_plane[:, 0], w, rtol=1e-14)
    assert c.model == "toy" and c.speed.tolist() == [0.0, 3.0, 6.0]


def test_a_toy_engine_is_driven_by_the_one_prescribed_driver(toy):
    sc = load_scenario(SCEN / "spinup_4_stiffening.yaml", ["simulation.duration=20.0"])
    log = simulate_prescribed(build_prescribed(sc))
    link = sc.spec.links[0]
    I_, k = link.mass_per_length * link.length ** 3 / 3.0, link.EI / link.length
    t = np.asarray(log["time"])
    law = build_motion(sc)(t + 1e-9 * sc.spec.simulation.dt)
    q, qd, qdd = (np.ravel(v) * np.ones(t.size) for v in law)
    theta = np.asarray(log["theta"])[:, 0]
    np.testing.assert_allclose(theta, q, rtol=0, atol=1e-9 * np.abs(q).max())
    T = np.asarray(log["torque"])[:, 0]
    np.testing.assert_allclose(T, I_ * qdd + k * theta, rtol=1e-12, atol=1e-9)
    W = np.asarray(log["energy/work"])
    E = 0.5 * I_ * qd ** 2 + 0.5 * k * q ** 2
    assert np.abs(W - E).max() < 1e-10 * E.max()         # (RK4: 8e-13 of it)
    assert E.max() > 1e6                                # (the hub spring's 1.7e6 J at 20 s)
