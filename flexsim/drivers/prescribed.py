"""Kinematic driving: the joint angle follows a prescribed law; the drive torque is computed.

Laws (``input: {prescribe: ...}``), each q(t), q̇(t), q̈(t) of the joint angle q [rad]:

``spin-up``  Kane, Ryan & Banerjee (1987):  for t < T_s
    q̇ = (Ω_s/T_s) [t − (T_s/2π) sin(2πt/T_s)],   q̈ = (Ω_s/T_s) [1 − cos(2πt/T_s)],
    q  = (Ω_s/T_s) [t²/2 + (T_s/2π)² (cos(2πt/T_s) − 1)],
    and q̇ = Ω_s, q = Ω_s T_s/2 + Ω_s (t − T_s) after; q̈ is continuous (zero at 0 and T_s).
``rest-to-rest``  the rigid-link trajectory of an open-loop torque profile (sine, versine,
    bang-bang) for θ_f in T: ``flexsim.controllers.references.RestToRest``.
``table``  a CSV of time [s] and angle [rad] (``input.file``), interpolated by a not-a-knot cubic
    spline (q̇, q̈ its derivatives); after the last row the final rate is held.

All laws start from ``initial.theta[0]``.

Equations.  With y = [θ, u] the equations of motion of the link (Eqs. 54-55) are

    M(u) ÿ + G(u, θ̇, u̇) = b T,     M = [[I_1 + uSu, fᵀ], [f, m]],
    G = [2 θ̇ uSu̇,  (k − S θ̇²) u],  b = [1, φ'(0)],

with S = m − h (or m, or 0: the model flags of ``flexsim.model.single_link``).  The joint angle
the motor drives is q = θ + φ'_a(0) u_a (Eq. 58), so the prescribed motion is the constraint
cᵀy = q(t) with c = b (a moment at the pin does work T δq).  At each RK4 stage the accelerations
and the drive torque solve the augmented system

    [[M, −b], [cᵀ, 0]] [ÿ; T] = [−G; q̈(t)],

T being the constraint force.  For clamped-free functions φ'(0) = 0, so q = θ and Eq. 55 reads
m ü + [k − S θ̇²] u = −f q̈ (the f coupling drives the elastic motion); for pinned-free
functions f = 0 and the joint locks the link's root slope.  The formulation is written for
constraint matrices b, c so that a chain (several joints, some prescribed) is the same solve with
more columns.

The state integrated is [θ, u, θ̇, u̇, W] as in ``flexsim.drivers.simulate`` (W = ∫ T q̇ dt, the
drive's work, Eq. 57), so the log has the same datasets; ``torque`` is the drive torque and
``rigid/theta``, ``rigid/theta_dot`` are the prescribed q, q̇ (a rigid link follows it exactly).

The one driver (``build_prescribed``, ``simulate_prescribed``) asks the engine's record
(``flexsim.build.ENGINES``: ``prescribe``, ``run_prescribed``, whose functions are in
``flexsim.drivers.prescribed_engines``): the closed form and the nonlinear chain have them; an
engine without them (the paper's modal chain) is refused naming ``input.prescribe``; the exact
engine's prescribed joint is its own kind (``flexsim.drivers.exact_run``).

The run stops when the state stops being finite or runs away (|tip deflection| > RUNAWAY_LIMIT·L,
``flexsim.results.monitors``): the conventional model (``stiffening: false, softening: true``,
S = m)
does so once Ω exceeds the first clamped bending frequency.
"""

from __future__ import annotations

from flexsim.build import ENGINES, engine_of
from flexsim.drivers.prescribed_engines import (  # noqa: F401  (re-exported)
    PrescribedSystem,
    bare,
    constrained_accelerations,
    constrained_solve,
    nonlinear_constrained,
    plant_constrained,
    prescribed_rhs,
    run_link,
    run_nonlinear,
    run_prescribed,
    start_link,
    start_nonlinear,
)
from flexsim.errors import ScenarioError
from flexsim.inputs import (  # noqa: F401  (the laws: re-exported)
    AngleTable,
    Motion,
    SpinUp,
    build_motion,
    eval_time,
    motion_breaks,
)
from flexsim.results.log import Log
from flexsim.scenario import Scenario
from flexsim.scenario.kind import engine_name, prescribes_motion


def build_prescribed(scenario: Scenario) -> PrescribedSystem:
    """The scenario's plant without a torque (its engine's builder) plus the prescribed law of
    its joint, started on the law: the ``prescribe`` of its engine's record."""
    if not prescribes_motion(scenario.spec):
        raise ValueError("scenario has no prescribed input")
    engine = ENGINES[engine_name(scenario.spec)]
    if engine.prescribe is None:
        engine.build(bare(scenario))          # (a plant that cannot be built says so first)
        raise ScenarioError("input.prescribe", "prescribed motion is implemented for a single "
                                               "link in the horizontal plane")
    return engine.prescribe(scenario, engine.build)


def simulate_prescribed(ps: PrescribedSystem) -> Log:
    """Run one prescribed-motion scenario (the ``run_prescribed`` of its plant's engine);
    raises ``DivergenceError`` with the partial log."""
    return engine_of(ps.system).run_prescribed(ps)
