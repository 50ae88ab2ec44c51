"""Scenario -> a chain run (issue #3): per-link modes and integrals, the ChainModel, the
nonlinear chain off the paper's model; the builder of the ``modal-chain`` and
``nonlinear-chain`` engines (``flexsim.build.ENGINES``).

``flexsim.build.build`` takes it whenever the scenario is more than the paper's single link in
a horizontal plane (several links, base rotation, vertical plane with gravity, out-of-plane
modes, payload or damping); the single horizontal link keeps its closed-form kernel of Eqs.
54-55, which the chain engine reproduces to round-off (tested).  The joint torques are
``flexsim.inputs.joint_inputs``'s (the rest-to-rest design on the rigid arm).
"""

from __future__ import annotations

from contextvars import ContextVar
from dataclasses import dataclass, replace

import numpy as np

from flexsim.controllers.profiles import JointInputs  # noqa: F401  (flexsim.sweep's import)
from flexsim.errors import ScenarioError, check_finite
from flexsim.inputs import joint_inputs, rigid_initial
from flexsim.model.beam import SHAPE_DEFS, BeamModes, beam_modes, link_shapes, remember
from flexsim.model.chain import (  # chain_frequencies: also the monitors' and the tests'
    ChainModel,
    LinkIntegrals,
    chain_frequencies,
    chain_model,
    link_integrals,
    mass_matrix,
)
from flexsim.model.plant import coordinate_names
from flexsim.model.tableau import RK4_IMAG_LIMIT
from flexsim.run_setup import RunSetup
from flexsim.scenario import (
    Scenario,
    ScenarioSpec,
    check_tip_deflection,
    steps_for,
)
from flexsim.scenario.checks import check_chain_model
from flexsim.scenario.kind import paper_model


def tip_load(spec: ScenarioSpec, j: int, out_of_plane: bool = False,
             ) -> tuple[float, float, float]:
    """The end load of link j's clamped-loaded functions: mass [kg], first moment [kg m] and
    rotary inertia [kg m²] about link j's tip of everything outboard of it (the next links
    held straight along link j, and the payload; its rotary inertia acts about the joint
    axis, so in plane only)."""
    pay = spec.payload
    mp = pay.mass if pay else 0.0
    Jp = pay.inertia if (pay and not out_of_plane) else 0.0
    mt = St = Jt = 0.0
    d = 0.0
    for link in spec.links[j + 1:]:
        m, L = link.mass_per_length, link.length
        mt += m * L
        St += m * ((d + L) ** 2 - d**2) / 2
        Jt += m * ((d + L) ** 3 - d**3) / 3
        d += L
    return mt + mp, St + mp * d, Jt + mp * d**2 + Jp


def link_modes(spec: ScenarioSpec, j: int, n_y: int, n_z: int,
               ) -> tuple[BeamModes, BeamModes | None]:
    """Link j's in-plane and out-of-plane functions (``link_shapes``), n_y and n_z of them."""
    link = spec.links[j]
    shape, shape_out = link_shapes(spec, j)
    my = beam_modes(shape, n_y, link.length, link.mass_per_length, link.EI,
                    tip=tip_load(spec, j) if SHAPE_DEFS[shape].loaded else (0.0, 0.0, 0.0))
    mz = (beam_modes(shape_out, n_z, link.length, link.mass_per_length, link.EI_out,
                     tip=(tip_load(spec, j, True) if SHAPE_DEFS[shape_out].loaded
                          else (0.0, 0.0, 0.0)))
          if n_z else None)
    return my, mz


@dataclass(frozen=True)
class ChainSystem(RunSetup):
    """A built chain run (``flexsim.run_setup.RunSetup``'s fields and these).  x0 : (1, 2n+1)
    initial state [y, ẏ, W]; ``torque`` a ``JointInputs``; ``theta_final`` one per joint."""

    modes: tuple[tuple[BeamModes, BeamModes | None], ...]
    integrals: tuple[LinkIntegrals, ...]
    model: ChainModel
    rigid_model: ChainModel
    joint_names: tuple[str, ...]
    nl: object = None   # flexsim.model.chain_nl.NLChain unless the paper's model
    rigid_nl: object = None   # the same nonlinear chain without modes (its rigid arm)
    #: whether its run integrates the rigid arm beside it (the log's ``rigid/``): not for an
    #: estimate's variant, whose log is read for its q, tip position and tip deflection only
    #: (``flexsim.results.estimates``; ``flexsim.system._variant``, the sweep's variants)
    rigid_arm: bool = True

    @property
    def plant(self):
        """The modal chain as a ``flexsim.model.plant.Plant``: the paper's model
        (``ChainPlant``) or the nonlinear chain (``NLChainPlant``, ``paper_model``)."""
        from flexsim.model.plant import ChainPlant, NLChainPlant

        return NLChainPlant(self.nl) if self.nl is not None else ChainPlant(self.model)

    @property
    def rigid_plant(self):
        """The rigid arm (all modes removed) as a ``Plant``."""
        from flexsim.model.plant import ChainPlant, NLChainPlant

        if self.rigid_nl is not None:      # the flexible run's own compiled kernel, no other
            return NLChainPlant(self.rigid_nl, records=False)   # (logged by its angles alone)
        return ChainPlant(self.rigid_model)

    @property
    def plane_modes(self) -> list[BeamModes]:
        """The in-plane functions per link."""
        return [m[0] for m in self.modes]

    @property
    def sensor_index(self) -> tuple[np.ndarray, ...]:
        """The in-plane modal coordinates of y per link that distributed sensors read."""
        return tuple(L.q_index[:L.N_y] for L in self.model.links)

    def monitors(self, log, joint: str = "free"):
        """The validity monitors of a chain run (``flexsim.results.monitors.check_chain``;
        the joint is the chain's own either way)."""
        from flexsim.results.monitors import check_chain

        return check_chain(log, self)


def link_data(spec: ScenarioSpec, rigid: bool = False,
           ) -> tuple[list[tuple[BeamModes, BeamModes | None]], list[LinkIntegrals]]:
    modes, ints = [], []
    pay = spec.payload
    for j, link in enumerate(spec.links):
        n_y, n_z = (0, 0) if rigid else (link.modes, link.modes_out)
        my, mz = link_modes(spec, j, n_y, n_z)
        last = j == len(spec.links) - 1
        ints.append(link_integrals(
            my, mz, link.EI_out, link.damping,
            payload_mass=pay.mass if (pay and last) else 0.0,
            payload_inertia=pay.inertia if (pay and last) else 0.0,
            stiffening=spec.model.stiffening, hub_inertia=link.hub_inertia,
            joint_damping=link.joint_damping))
        if not _all_finite(ints[-1]):
            check_finite(ints[-1], f"links[{j}]")
        modes.append((my, mz))
    return modes, ints


def _all_finite(I: LinkIntegrals) -> bool:
    """Whether every number of a link's integrals is finite (one pass over them all; where
    not, ``check_finite`` names the first and raises)."""
    parts = [np.ravel(v) for v in vars(I).values() if isinstance(v, (np.ndarray, float))]
    return bool(np.isfinite(np.concatenate(parts)).all())


#: the rigid arms' mass matrices at their initial states (``rigid_mass``; ``beam.remember``)
_RIGID_M: dict[tuple, tuple] = {}


def rigid_mass(spec: ScenarioSpec, rigid: ChainModel) -> np.ndarray:
    """The rigid arm's M (Eq. 18) at the scenario's initial state, what ``joint_inputs``
    designs with: made once per rigid arm (``rigid_arm``'s, shared) and initial state, so that
    the cases of a sweep that share an arm, and the sweep's own design, do not make it again;
    read-only."""
    y0r, _ = rigid_initial(spec, rigid)

    def make() -> np.ndarray:
        Mr = mass_matrix(rigid, y0r[None])[0]
        Mr.setflags(write=False)
        return Mr

    return remember(_RIGID_M, (rigid,), (y0r.tobytes(),), make)


def gravity_of(spec: ScenarioSpec) -> float:
    return spec.gravity if (spec.base_rotation or spec.plane == "vertical") else 0.0


def initial_state(spec: ScenarioSpec, model: ChainModel) -> np.ndarray:
    n = model.n
    x0 = np.zeros((1, 2 * n + 1))
    ini = spec.initial
    if spec.base_rotation:
        x0[0, 0], x0[0, n] = ini.psi, ini.psi_dot
    x0[0, model.theta_index] = ini.theta
    x0[0, n + model.theta_index] = ini.theta_dot
    qi = np.concatenate([L.q_index for L in model.links]) if model.links else np.zeros(0, int)
    if ini.modal is not None:
        x0[0, qi] = ini.modal
    tip = check_tip_deflection(spec)
    if tip is not None:   # the static shape of a tip force per link
        from flexsim.model.beam import tip_deflection_coordinates

        for j, L in enumerate(model.links):
            if L.N_y:
                my = link_modes(spec, j, L.N_y, 0)[0]
                x0[0, L.q_index[:L.N_y]] = tip_deflection_coordinates(my, tip[j])
    if ini.modal_dot is not None:
        x0[0, n + qi] = ini.modal_dot
    return x0


def arm_warnings(spec: ScenarioSpec) -> list[str]:
    """The warnings of a chain run that concern the arm, not its input."""
    warnings: list[str] = []
    for j, lk in enumerate(spec.links):
        if (lk.hub_inertia > 0 and lk.modes and spec.model.engine == "modal"
                and not SHAPE_DEFS[link_shapes(spec, j)[0]].curvature_at_root):
            warnings.append(f"links[{j}].hub_inertia: the {link_shapes(spec, j)[0]} functions "
                            "have no curvature at the joint, where the hub puts a bending "
                            "moment: the frequencies converge slowly with modes (2.4 % high at "
                            "8 modes on the seed link with a 10 % hub); shape: clamped-free "
                            "converges fast")
    if spec.gravity and gravity_of(spec) == 0.0:
        warnings.append("gravity: the arm moves in a horizontal plane; gravity does not act "
                        "(plane: vertical or base_rotation: true to include it)")
    return warnings


def chain_with_input(system: ChainSystem, scenario: Scenario) -> ChainSystem:
    """``build_chain(scenario)`` for a scenario that differs from ``system.scenario`` in its
    ``input`` (and name, description, source) only: the arm, modes and initial state are
    reused, the joint torques, targets and their warnings are this scenario's (a sweep plans
    its cases so: ``flexsim.sweep.plan``)."""
    Mr = rigid_mass(system.scenario.spec, system.rigid_model)   # the same for every input
    torque, theta_f, T_max, w = joint_inputs(scenario, system.rigid_model, system.x0, Mr)
    return replace(system, scenario=scenario, torque=torque, theta_final=theta_f,
                   maneuver_time=T_max, warnings=tuple(arm_warnings(scenario.spec) + w))


#: whether ``build_chain`` checks the start (M positive definite, dt within RK4's limit):
#: always, but in the cold run's warm-up child (``flexsim.system._compile_model_variant``),
#: which builds the model variant only to compile its integration while the parent, its
#: build (``_prebuild_model_variant``): the check's kernels (the nonlinear chain's terms at
#: the start) are the parent's share
START_CHECK: ContextVar[bool] = ContextVar("start_check", default=True)


def build_chain(scenario: Scenario) -> ChainSystem:
    """Assemble a chain run; raises ``ScenarioError`` for inputs that validate but cannot run."""
    spec = scenario.spec
    check_chain_model(spec)
    modes, ints = link_data(spec)
    g = gravity_of(spec)
    model = chain_model([ints], spec.base_rotation, g)
    rigid, rigid_nl = rigid_arm(spec)
    x0 = initial_state(spec, model)
    dt = spec.simulation.dt
    nl = None if paper_model(spec) else nonlinear_chain(spec, modes, ints)
    warnings = arm_warnings(spec)
    if START_CHECK.get():
        _check_start(spec, model, nl, x0, dt)
    torque, theta_f, T_max, w = joint_inputs(scenario, rigid, x0, rigid_mass(spec, rigid))
    return ChainSystem(scenario=scenario, torque=torque, x0=x0, dt=dt,
                       n_steps=steps_for(spec.simulation.duration, dt),
                       record_every=spec.simulation.log_every, theta_final=theta_f,
                       maneuver_time=T_max, warnings=tuple(warnings + w), modes=tuple(modes),
                       integrals=tuple(ints), model=model, rigid_model=rigid,
                       joint_names=joint_names(spec), nl=nl, rigid_nl=rigid_nl)


def scaled_arms(system: ChainSystem, length: np.ndarray, mass_per_length: np.ndarray,
                EI: np.ndarray) -> list[ChainSystem] | None:
    """``build_chain`` of ``system``'s scenario with ``links[0]``'s length, mass per length and
    EI replaced by each entry of the (B,) arrays, in one evaluation (issue 26: a sweep's arms
    over link data, ~0.3 ms a case built one by one): the functions, integrals, models and
    nonlinear chains of every arm scaled from the dimensionless link at once
    (``beam.scaled_modes``, ``chain.scaled_link_integrals``, ``chain.model_rows``,
    ``chain_nl.one_link_rows``), the same bits as each arm's own build (tested), and the
    start checks of all arms at once (``chain_nl.masses_and_frequencies``: their frequencies
    kept for the monitors, as a build keeps them).  The systems keep ``system``'s scenario and
    input (the caller puts each case's in).  None where it does not apply (not one planar
    link of the nonlinear chain with ``beam_modes`` functions and no end load or initial tip
    deflection) or where an arm fails a check of its build (then build the arms one by one:
    the first error is raised)."""
    from flexsim.model.beam import pair_index, scaled_modes
    from flexsim.model.chain import model_rows, scaled_link_integrals
    from flexsim.model.chain_nl import masses_and_frequencies, one_link_rows

    spec = system.scenario.spec
    if (system.nl is None or system.rigid_nl is None or len(spec.links) != 1
            or len(system.modes) != 1 or system.modes[0][1] is not None
            or check_tip_deflection(spec) is not None):
        return None
    my = system.modes[0][0]
    link, pay = spec.links[0], spec.payload
    if my.unit is None or my.unit[2] != (0.0, 0.0, 0.0) or (
            SHAPE_DEFS[my.shape].loaded and any(tip_load(spec, 0))):
        return None
    L, m, EI = (np.asarray(v, float).reshape(-1) for v in (length, mass_per_length, EI))
    g = gravity_of(spec)
    args = dict(payload_mass=pay.mass if pay else 0.0,
                payload_inertia=pay.inertia if pay else 0.0,
                stiffening=spec.model.stiffening, hub_inertia=link.hub_inertia,
                joint_damping=link.joint_damping)
    modes = scaled_modes(my.shape, my.n, L, m, EI)
    ints = scaled_link_integrals(modes, link.damping, **args)
    if ints is None:            # (not finite: the first arm's error, alone)
        return None
    # (arms of one length and mass share every array but k and c: ``beam.pair_index``)
    _, _, index, reps = pair_index(L, m)
    k, c = np.stack([I.k for I in ints]), np.stack([I.c for I in ints])
    models = model_rows(chain_model([[ints[r]] for r in reps], spec.base_rotation, g), index,
                        k, c)
    nls = one_link_rows(system.nl, modes, k, c)
    # the rigid arms, one per distinct length and mass (``rigid_arm``'s key: not EI)
    pairs = list(zip(L.tolist(), m.tolist()))
    own = (my.length, my.mass_per_length)
    distinct = list(dict.fromkeys(p for p in pairs if p != own))
    rigid = {own: (system.rigid_model, system.rigid_nl)}
    if distinct:
        Lr, mr = (np.array(v) for v in zip(*distinct))
        r_modes = scaled_modes(my.shape, 0, Lr, mr, np.full(Lr.size, float(link.EI)))
        r_ints = scaled_link_integrals(r_modes, link.damping, **args)
        r_models = model_rows(chain_model([[I] for I in r_ints], spec.base_rotation, g))
        empty = np.zeros((Lr.size, 0, 0))
        r_nls = one_link_rows(system.rigid_nl, r_modes, empty, empty)
        rigid.update(zip(distinct, zip(r_models, r_nls)))
    # ``_check_start`` of every arm at once: M finite and positive definite, dt within RK4's
    # limit of the highest mode (where one fails: the arms built one by one raise its error)
    try:
        M0, w = masses_and_frequencies(nls, system.x0[:1, :system.model.n])
    except np.linalg.LinAlgError:
        return None
    if not (np.isfinite(M0).all() and np.all(np.linalg.eigvalsh(M0)[:, 0] > 0.0)
            and (not my.n or not np.any(spec.simulation.dt * w[:, -1] > RK4_IMAG_LIMIT))):
        return None
    out = []
    for b, pair in enumerate(pairs):
        rm, rnl = rigid[pair]
        out.append(replace(system, modes=((modes[b], None),), integrals=(ints[b],),
                           model=models[b], rigid_model=rm, nl=nls[b], rigid_nl=rnl))
    return out


#: the rigid arms of the latest builds (``rigid_arm``; ``beam.remember``)
_RIGID: dict[tuple, tuple] = {}


def rigid_arm(spec: ScenarioSpec) -> tuple[ChainModel, object]:
    """The rigid arm of a chain run (its links' modes removed): the ``ChainModel`` and, off
    the paper's model, its nonlinear chain (None on the paper's model).  It reads the links'
    shapes (their frames), lengths, masses, hubs and joint friction, the payload and the
    ``model`` options, never EI, damping or the mode counts: made once per those values
    (frozen, shared), so that a sweep over EI or the modes builds its rigid arm once (half of
    a chain case's build: ``benchmarks/bench_plan.py``)."""
    pay = spec.payload
    key = (tuple((link_shapes(spec, j)[0], lk.length, lk.mass_per_length, lk.hub_inertia,
                  lk.joint_damping) for j, lk in enumerate(spec.links)),
           (pay.mass, pay.inertia) if pay else None, spec.model.stiffening,
           bool(spec.base_rotation), gravity_of(spec), spec.model.kinematics,
           spec.model.orientation_constraints, spec.model.quadrature_panels, paper_model(spec))

    def make() -> tuple[ChainModel, object]:
        rigid_modes, rigid_ints = link_data(spec, rigid=True)
        rigid = chain_model([rigid_ints], spec.base_rotation, gravity_of(spec))
        nl = None if paper_model(spec) else nonlinear_chain(spec, rigid_modes, rigid_ints)
        return rigid, nl

    return remember(_RIGID, (), key, make)


def nonlinear_chain(spec: ScenarioSpec, modes: list, ints: list[LinkIntegrals]):
    """The ``flexsim.model.chain_nl.NLChain`` of a scenario: its modes, the links' stiffness
    and damping matrices (Eq. 41 and the modal damping of ``link_integrals``) and the
    ``model`` options."""
    from flexsim.model.chain_nl import nl_chain

    pay = spec.payload
    return nl_chain(modes, [I.k for I in ints], [I.c for I in ints], spec.base_rotation,
                    gravity_of(spec), pay.mass if pay else 0.0, pay.inertia if pay else 0.0,
                    hub_inertia=[lk.hub_inertia for lk in spec.links],
                    joint_damping=[lk.joint_damping for lk in spec.links],
                    exact=spec.model.kinematics == "exact",
                    constrained=spec.model.orientation_constraints,
                    panels=spec.model.quadrature_panels)


def joint_names(spec: ScenarioSpec) -> tuple[str, ...]:
    """The actuated coordinates of a scenario (``flexsim.model.plant.coordinate_names``)."""
    return coordinate_names(bool(spec.base_rotation), len(spec.links))


def _check_start(spec: ScenarioSpec, model, nl, x0: np.ndarray, dt: float) -> None:
    """``build_chain``'s check of the start: the mass matrix finite and positive definite,
    and dt within RK4's stability limit of the highest mode there (``ScenarioError``; a
    sweep's scaled arms take the same two tests at once: ``scaled_arms``)."""
    w = None
    if nl is None:
        M0 = mass_matrix(model, x0[:, :model.n])[0]
    else:       # (one evaluation for both: ``chain_nl.mass_and_frequencies``)
        from flexsim.model.chain_nl import mass_and_frequencies

        M0, w = mass_and_frequencies(nl, x0[:1, :model.n])
    if not np.all(np.isfinite(M0)) or np.linalg.eigvalsh(M0)[0] <= 0.0:
        if spec.initial.tip_deflection is not None and any(spec.initial.tip_deflection):
            raise ScenarioError("initial.tip_deflection", "the initial deformation is outside "
                                                          "the range of the small-motions "
                                                          "model: the mass matrix is not "
                                                          "positive definite there")
        if spec.initial.modal is not None and np.any(np.asarray(spec.initial.modal) != 0.0):
            raise ScenarioError("initial.modal", "the initial deformation is outside the range "
                                                 "of the small-motions model: the mass matrix "
                                                 "is not positive definite there")
        raise ScenarioError("links", "the link and payload data give a mass matrix that is not "
                                     "finite and positive definite; check the magnitudes of "
                                     "length, mass_per_length, EI and payload")
    if model.n_modes:
        if w is None:
            w = chain_frequencies(model, x0[:, :model.n])
        if dt * w[-1] > RK4_IMAG_LIMIT:
            raise ScenarioError("simulation.dt", f"{dt:g} s is beyond the RK4 stability limit "
                                f"of the highest mode (ω = {w[-1]:.1f} rad/s in the initial "
                                f"configuration): need dt ≤ {RK4_IMAG_LIMIT / w[-1]:.3g} s")

