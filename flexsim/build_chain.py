"""Scenario -> a chain run (issue #3): per-link modes and integrals, the ChainModel, inputs.

Used by ``flexsim.build.build`` whenever the scenario is more than the paper's single link in a
horizontal plane (several links, base rotation, vertical plane with gravity, out-of-plane
modes, payload or damping); the single horizontal link keeps its closed-form kernel of Eqs.
54-55, which the chain engine reproduces to round-off (tested).

Rest-to-rest design for a chain (``theta_final`` of a joint's profile): the rigid arm reaches
θ_f at T exactly, through the rigid inverse dynamics along the profile's rest-to-rest
trajectory (a feed-forward torque table; ``joint_inputs``).  Give ``amplitude`` for the bare
profile instead.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from flexsim.controllers.profiles import (
    JointInputs,
    NoInput,
    Profile,
    TableProfile,
    design_amplitude,
    read_torque_table,
    torque_table_warning,
)
from flexsim.errors import ScenarioError, check_finite
from flexsim.model.beam import SHAPE_DEFS, BeamModes, beam_modes, link_shapes
from flexsim.model.chain import ChainModel, LinkIntegrals, chain_model, link_integrals, mass_matrix
from flexsim.model.inputs import rest_to_rest_shape
from flexsim.model.linalg import eigvalsh_pair
from flexsim.model.plant import NLChainPlant, coordinate_names
from flexsim.model.tableau import RK4_IMAG_LIMIT
from flexsim.run_setup import RunSetup
from flexsim.scenario import (
    Scenario,
    ScenarioSpec,
    check_tip_deflection,
    n_joints,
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
            return NLChainPlant(self.rigid_nl)
        return ChainPlant(self.rigid_model)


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
        check_finite(ints[-1], f"links[{j}]")
        modes.append((my, mz))
    return modes, ints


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


def chain_frequencies(model: ChainModel, y: np.ndarray) -> np.ndarray:
    """Elastic frequencies [rad/s] of the chain linearised at configuration y (1, n), at rest."""
    M = mass_matrix(model, y)[0]
    K = np.zeros_like(M)
    for L in model.links:
        K[np.ix_(L.q_index, L.q_index)] = L.k[0]
    lam = eigvalsh_pair(K, M)
    n_rigid = model.n - model.n_modes
    return np.sqrt(np.clip(lam[n_rigid:], 0.0, None))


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
    Mr = system.__dict__.get("_rigid_mass")
    if Mr is None:      # the rigid arm's M at the start: the same for every input
        y0r, _ = _rigid_initial(system.scenario.spec, system.rigid_model)
        Mr = mass_matrix(system.rigid_model, y0r[None])[0]
        object.__setattr__(system, "_rigid_mass", Mr)   # frozen: a cache, not a field
    torque, theta_f, T_max, w = joint_inputs(scenario, system.rigid_model, system.x0, Mr)
    return replace(system, scenario=scenario, torque=torque, theta_final=theta_f,
                   maneuver_time=T_max, warnings=tuple(arm_warnings(scenario.spec) + w))


def build_chain(scenario: Scenario) -> ChainSystem:
    """Assemble a chain run; raises ``ScenarioError`` for inputs that validate but cannot run."""
    spec = scenario.spec
    check_chain_model(spec)
    modes, ints = link_data(spec)
    g = gravity_of(spec)
    model = chain_model([ints], spec.base_rotation, g)
    rigid_modes, rigid_ints = link_data(spec, rigid=True)
    rigid = chain_model([rigid_ints], spec.base_rotation, g)
    x0 = initial_state(spec, model)
    dt = spec.simulation.dt
    nl = None if paper_model(spec) else nonlinear_chain(spec, modes, ints)
    rigid_nl = None if nl is None else nonlinear_chain(spec, rigid_modes, rigid_ints)
    warnings = arm_warnings(spec)
    M0 = (mass_matrix(model, x0[:, :model.n]) if nl is None else
          NLChainPlant(nl).mass_matrix(x0[:, :model.n]))[0]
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
        w = (chain_frequencies(model, x0[:, :model.n]) if nl is None
             else _nl_frequencies(nl, x0[0, :model.n]))
        if dt * w[-1] > RK4_IMAG_LIMIT:
            raise ScenarioError("simulation.dt", f"{dt:g} s is beyond the RK4 stability limit "
                                f"of the highest mode (ω = {w[-1]:.1f} rad/s in the initial "
                                f"configuration): need dt ≤ {RK4_IMAG_LIMIT / w[-1]:.3g} s")
    torque, theta_f, T_max, w = joint_inputs(scenario, rigid, x0)
    return ChainSystem(scenario=scenario, torque=torque, x0=x0, dt=dt,
                       n_steps=steps_for(spec.simulation.duration, dt),
                       record_every=spec.simulation.log_every, theta_final=theta_f,
                       maneuver_time=T_max, warnings=tuple(warnings + w), modes=tuple(modes),
                       integrals=tuple(ints), model=model, rigid_model=rigid,
                       joint_names=joint_names(spec), nl=nl, rigid_nl=rigid_nl)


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


def joint_inputs(scenario: Scenario, rigid: ChainModel, x0: np.ndarray,
                 rigid_mass: np.ndarray | None = None,
                 ) -> tuple[JointInputs, tuple[float | None, ...], float | None, list[str]]:
    """The open-loop joint torques of a scenario's ``input`` (one profile per actuated
    coordinate), their targets θ_f, the longest maneuver time and warnings (``rigid_mass``:
    the rigid arm's M at its initial state, when the caller has it).  Shared by every
    plant (modal chain, exact engine); ``rigid`` is the rigid arm (all modes removed).

    Rest-to-rest design (``theta_final`` of a sine, versine or bang-bang profile): the *rigid*
    arm reaches θ_f at T exactly.  Each designed coordinate i (ψ, θ_1, ... in the rigid arm's
    order: frame angles, absolute) follows the rest-to-rest trajectory of its own profile,

        θ_i(t) = θ_i(0) + θ̇_i(0) t + θ_f,i s(t/T_i),     s(1) = 1, s'(0) = s'(1) = 0,

    s the normalised displacement the profile produces on a rigid body (its shape integrated
    twice, ``flexsim.model.inputs.rest_to_rest_shape``; s = 1 after T_i), and the torques are
    the rigid arm's inverse dynamics along it, T = B_r⁻¹ (M_r(θ) θ̈ + G_r(θ, θ̇))
    (``flexsim.model.chain.dynamics`` of ``rigid``; B_r maps the joint torques onto the frame
    angles, as for ``reference/torque_rigid`` in ``flexsim.drivers.closed_loop_chain``).  After
    T_i the torque holds the arm there (zero without gravity, the static gravity torque with
    it).  Coordinates without ``theta_final`` keep their own torque (``amplitude`` profile,
    table, or none):
    where some coordinates are designed and others are not, the inverse dynamics is solved
    for the designed coordinates' torques and the other coordinates' accelerations together,
    M_r[:, F] θ̈_F − B_r[:, D] T_D = B_r[:, F] T_F − G_r − M_r[:, D] θ̈_D, integrating θ_F
    with RK4 at dt (the rigid arm then moves the free coordinates as the given torques make it).

    The designed torque is a ``TableProfile`` sampled at every half step dt/2 (every RK4 stage
    time, so linear interpolation is exact at the stages), with the mean of the two one-sided
    values at a switching time (bang-bang at T/2 and T: RK4 then integrates the jump as the
    analytic ``Profile`` does) and the one-sided values a hair on either side.

    One coordinate without gravity (the single link, also on the exact engine) keeps the
    closed-form amplitude of ``flexsim.controllers.profiles.design_amplitude`` with the rigid
    inertia I = M_r (A = 2π I θ_f / T² for sine, ...): the inverse dynamics there is that
    scalar design, exactly.
    """
    spec = scenario.spec
    dt = spec.simulation.dt
    warnings: list[str] = []
    p = n_joints(spec)
    items = spec.input if isinstance(spec.input, list) else [spec.input] * (p if spec.input
                                                                             else 0)
    items = list(items) + [None] * (p - len(items))
    y0r, yd0r = _rigid_initial(spec, rigid)
    Mr = mass_matrix(rigid, y0r[None])[0] if rigid_mass is None else rigid_mass
    scalar = rigid.n == 1 and not np.any(rigid.gravity)
    profiles: list = []
    theta_f: list[float | None] = []
    designed: dict[int, tuple[str, float, float]] = {}   # i -> (profile, θ_f, T)
    T_max = None
    user_table = False
    for i, inp in enumerate(items):
        key = f"input[{i}]" if isinstance(spec.input, list) else "input"
        if inp is None:
            profiles.append(NoInput())
            theta_f.append(None)
            continue
        profile, th_f, T, design, w = _joint_profile(scenario, key, inp, scalar, Mr[i, i])
        profiles.append(profile)           # None where designed: filled by the inverse dynamics
        theta_f.append(th_f)
        if design is not None:
            designed[i] = design
        user_table |= isinstance(profile, TableProfile)
        warnings += [w] if w else []
        T_max = T if T_max is None else max(T_max, T)
    analytic_bp = _analytic_breakpoints(profiles, designed)
    if designed:
        _fill_designed(profiles, rigid, designed, y0r, yd0r, spec, analytic_bp)
    if not user_table:
        warnings += _off_grid(analytic_bp, dt)
    return JointInputs(tuple(profiles)), tuple(theta_f), T_max, warnings


def _analytic_breakpoints(profiles: list, designed: dict[int, tuple[str, float, float]],
                          ) -> list[float]:
    """The switching times of the analytic profiles and of the designed ones (T/2 and T of a
    bang-bang design, T of the others)."""
    bp = [float(b) for pr in profiles if isinstance(pr, Profile)
          for b in pr.breakpoints.ravel()]
    return bp + [b for kind, _, T in designed.values()
                 for b in ((0.5 * T, T) if kind == "bang-bang" else (T,))]


def _fill_designed(profiles: list, rigid: ChainModel,
                   designed: dict[int, tuple[str, float, float]], y0r: np.ndarray,
                   yd0r: np.ndarray, spec: ScenarioSpec, analytic_bp: list[float]) -> None:
    """Put the rigid arm's inverse-dynamics torques of the designed coordinates into
    ``profiles`` (``TableProfile`` on the half-step grid up to the run's end, see
    ``joint_inputs``); a non-finite design is refused."""
    dt = spec.simulation.dt
    t_end = steps_for(spec.simulation.duration, dt) * dt
    time, tau = _designed_torques(rigid, designed, profiles, y0r, yd0r, dt, t_end, analytic_bp)
    if not np.all(np.isfinite(tau)):
        raise ScenarioError("input", "the designed joint torques are not finite; check the "
                                     "magnitudes of the link data and theta_final")
    for c, i in enumerate(sorted(designed)):
        profiles[i] = TableProfile(time, np.ascontiguousarray(tau[:, c]))


def _off_grid(breakpoints: list[float], dt: float) -> list[str]:
    """The warning for the first switching time off the step grid (none if all are on it)."""
    bp = np.array(breakpoints)
    off = bp[np.abs(bp / dt - np.round(bp / dt)) > 1e-6]
    return ([f"input: switching time {off[0]:g} s is not a multiple of dt; RK4 loses accuracy "
             "in that step"] if off.size else [])


def _joint_profile(scenario: Scenario, key: str, inp, scalar: bool, inertia: float):
    """One coordinate's open-loop input of ``joint_inputs``: (profile, or None where the inverse
    dynamics designs it; θ_f or None; its maneuver time T; (profile kind, θ_f, T) where designed,
    else None; a torque table's warning or None)."""
    if getattr(inp, "prescribe", None) is not None:
        raise ScenarioError(f"{key}.prescribe", "prescribed motion drives the single link "
                                                "only so far; a chain's joints take torque "
                                                "profiles (theta_final designs them)")
    if inp.profile == "table":
        t, tau = read_torque_table(scenario.base_dir / inp.file, f"{key}.file")
        return (TableProfile(t, tau), None, float(t[-1]), None,
                torque_table_warning(t, tau, f"{key}.file"))
    T = float(inp.maneuver_time)
    th_f = None if inp.theta_final is None else float(inp.theta_final)
    if inp.amplitude is None and not scalar:
        return None, th_f, T, (inp.profile, float(inp.theta_final), T), None
    A = (inp.amplitude if inp.amplitude is not None
         else float(design_amplitude(inp.profile, inertia, inp.theta_final, T)))
    return Profile(inp.profile, np.array([A]), np.array([T])), th_f, T, None, None


def _rigid_initial(spec: ScenarioSpec, rigid: ChainModel) -> tuple[np.ndarray, np.ndarray]:
    """The rigid arm's initial coordinates and rates (n_r,) from ``spec.initial``."""
    y, yd = np.zeros(rigid.n), np.zeros(rigid.n)
    ini = spec.initial
    if rigid.base_rotation:
        y[rigid.psi_index], yd[rigid.psi_index] = ini.psi, ini.psi_dot
    y[rigid.theta_index] = ini.theta
    yd[rigid.theta_index] = ini.theta_dot
    return y, yd


def _designed_motion(designed: dict, y0: np.ndarray, yd0: np.ndarray, t: np.ndarray,
                     tb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """θ_D, θ̇_D, θ̈_D (K, |D|) of the designed coordinates at times t (branch times tb)."""
    cols = [[], [], []]
    for i in sorted(designed):
        kind, th_f, T = designed[i]
        s, d1, d2 = rest_to_rest_shape(kind, t / T, tb / T)
        cols[0].append(y0[i] + yd0[i] * t + th_f * s)
        cols[1].append(yd0[i] + th_f * d1 / T)
        cols[2].append(th_f * d2 / T**2)
    return tuple(np.stack(c, axis=-1) for c in cols)


def _designed_torques(rigid: ChainModel, designed: dict, profiles: list, y0: np.ndarray,
                      yd0: np.ndarray, dt: float, t_end: float, breakpoints: list[float],
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The table (time (K,), torques (K, |D|)) of the designed coordinates (``joint_inputs``)."""
    from flexsim.model.chain import dynamics

    D = sorted(designed)
    F = [i for i in range(rigid.n) if i not in designed]
    eps = 1e-9 * dt                     # one-sided branches at a node
    hair = 1e-4 * dt                    # the extra nodes beside a switching time
    bps = sorted({b for b in breakpoints if 0.0 < b < t_end + dt})
    if F:
        return _designed_torques_mixed(rigid, designed, profiles, D, F, y0, yd0, dt, t_end,
                                       bps, hair)
    resting = not np.any(yd0)
    t_stop = min(t_end + dt, max(T for _, _, T in designed.values())) if resting else t_end + dt
    k = int(np.ceil(t_stop / (0.5 * dt) - 1e-9))
    extra = [b + h for b in bps if b <= t_stop for h in (-hair, hair)]
    t = np.unique(np.concatenate([0.5 * dt * np.arange(k + 1), extra]))

    def tau_at(tb: np.ndarray) -> np.ndarray:
        out = np.empty((t.size, len(D)))
        for a in range(0, t.size, 50_000):              # bounded intermediates
            sl = slice(a, a + 50_000)
            y = np.broadcast_to(y0, (t[sl].size, rigid.n)).copy()
            yd = np.broadcast_to(yd0, y.shape).copy()
            yD, ydD, yddD = _designed_motion(designed, y0, yd0, t[sl], tb[sl])
            y[:, D], yd[:, D] = yD, ydD
            M, G, Bm = dynamics(rigid, y, yd)
            out[sl] = np.linalg.solve(Bm, (np.einsum("bij,bj->bi", M, yddD) + G)[..., None]
                                      )[..., 0]
        return out

    right = tau_at(t + eps)
    tau = 0.5 * (tau_at(t - eps) + right)   # the mean of both sides at a switching time
    tau[0] = right[0]                   # t = 0: the maneuver starts (nothing before it)
    if resting and t[-1] < t_end + dt:  # at rest after the maneuvers: hold the last torque
        t = np.append(t, t_end + dt)
        tau = np.vstack([tau, tau[-1:]])
    return t, tau


def _profile_values(pr, t: np.ndarray, tb: np.ndarray) -> np.ndarray:
    """A one-case profile (``Profile``, ``TableProfile``, ``NoInput``) at times t (branch tb)."""
    if isinstance(pr, TableProfile):
        return np.interp(t, pr.time, pr.torque, left=0.0, right=0.0)
    if isinstance(pr, Profile):
        return np.broadcast_to(pr(t, tb), t.shape).astype(float)
    return np.zeros(t.shape)


def _designed_torques_mixed(rigid: ChainModel, designed: dict, profiles: list, D: list,
                            F: list, y0: np.ndarray, yd0: np.ndarray, dt: float, t_end: float,
                            bps: list[float], hair: float) -> tuple[np.ndarray, np.ndarray]:
    """``_designed_torques`` with free coordinates F (given torques): RK4 on θ_F at dt, the
    stages at the times and branches ``flexsim.rk4.rk_step`` uses.

    The rigid arm's ÿ is affine in the joint torques, ÿ = a₀ + C T (one call of the
    accelerations for T_D = 0 and one per unit T_D), so T_D = C_DD⁻¹ (θ̈_D − a₀_D) and
    θ̈_F = a₀_F + C_FD T_D."""
    from flexsim.model.chain import input_matrix

    n, nD = rigid.n, len(D)
    Bm = input_matrix(rigid, y0[None])[0]          # constant on the rigid arm
    n_steps = int(round(t_end / dt))
    k = np.arange(n_steps + 1)
    tb = k * dt + 0.5 * dt
    stages = {1: k * dt, 2: k * dt + 0.5 * dt, 4: (k + 1) * dt}
    motion = {c: _designed_motion(designed, y0, yd0, ts, tb) for c, ts in stages.items()}
    force = {c: np.stack([_profile_values(profiles[i], ts, tb) for i in F], axis=-1) @ Bm[:, F].T
             for c, ts in stages.items()}
    Y = np.broadcast_to(y0, (nD + 1, n)).copy()
    Yd = np.broadcast_to(yd0, (nD + 1, n)).copy()
    unit = np.vstack([np.zeros(n), Bm[:, D].T])    # rows: T_D = 0, then each unit T_D
    if rigid.packed is not None:
        from flexsim.model.chain_numba import accelerations_numba

        def acc(Fg: np.ndarray) -> np.ndarray:
            return accelerations_numba(rigid.packed, Y, Yd, Fg)
    else:
        from flexsim.model.chain_fast import dynamics_T

        def acc(Fg: np.ndarray) -> np.ndarray:
            M, G, _ = dynamics_T(rigid, np.ascontiguousarray(Y.T), np.ascontiguousarray(Yd.T))
            return np.linalg.solve(M.transpose(2, 0, 1), (Fg - G.T)[..., None])[..., 0]

    def stage(c: int, j: int, yF: np.ndarray, ydF: np.ndarray):
        yD, ydD, yddD = (v[j] for v in motion[c])
        Y[:, D], Yd[:, D], Y[:, F], Yd[:, F] = yD, ydD, yF, ydF
        a = acc(force[c][j] + unit)
        C = (a[1:] - a[0]).T                       # (n, |D|)
        TD = np.linalg.solve(C[D], yddD - a[0, D])
        return a[0, F] + C[F] @ TD, TD

    K = 2 * n_steps + 1
    left = np.full((K, nD), np.nan)
    right = np.full((K, nD), np.nan)
    mid = np.zeros((K, nD))
    zF, zFd = y0[F].copy(), yd0[F].copy()
    h = 0.5 * dt
    try:
        for j in range(n_steps + 1):
            a1, right[2 * j] = stage(1, j, zF, zFd)
            if j == n_steps:
                break
            v2 = zFd + h * a1
            a2, T2 = stage(2, j, zF + h * zFd, v2)
            v3 = zFd + h * a2
            a3, T3 = stage(2, j, zF + h * v2, v3)
            v4 = zFd + dt * a3
            a4, left[2 * j + 2] = stage(4, j, zF + dt * v3, v4)
            mid[2 * j + 1] = 0.5 * (T2 + T3)
            zF = zF + dt / 6.0 * (zFd + 2 * v2 + 2 * v3 + v4)
            zFd = zFd + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
    except np.linalg.LinAlgError:
        raise ScenarioError("input", "theta_final cannot be met with the other joints' given "
                                     "torques here (the designed coordinates do not respond "
                                     "independently to their torques); give theta_final or "
                                     "amplitude on every joint") from None
    return _stage_table(left, right, mid, bps, dt, t_end, hair)


def _stage_table(left: np.ndarray, right: np.ndarray, mid: np.ndarray, bps: list[float],
                 dt: float, t_end: float, hair: float) -> tuple[np.ndarray, np.ndarray]:
    """The designed torque table of ``_designed_torques_mixed`` from its stage values
    (K = 2 n_steps + 1 half-step nodes): the mid-step stages' mean at the odd nodes, the mean
    of the two one-sided values at the even ones (the one side where only one exists), the
    one-sided values a ``hair`` beside each switching time, the last value held to t_end + dt."""
    K = mid.shape[0]
    h = 0.5 * dt
    t = h * np.arange(K)
    tau = mid
    even = slice(0, K, 2)
    tau[even] = np.where(np.isnan(left[even]), right[even], 0.5 * (left[even] + right[even]))
    extra_t, extra_v = [], []
    for b in bps:                                  # one-sided values beside a switching time
        i = int(round(b / h))
        if i % 2 == 0 and 0 < i < K and abs(i * h - b) < 1e-6 * dt:
            extra_t += [b - hair, b + hair]
            extra_v += [left[i], right[i]]
    if extra_t:
        t = np.concatenate([t, extra_t])
        tau = np.vstack([tau, np.array(extra_v)])
        order = np.argsort(t, kind="stable")
        t, tau = t[order], tau[order]
    return np.append(t, t_end + dt), np.vstack([tau, tau[-1:]])


def _nl_frequencies(nl, y: np.ndarray) -> np.ndarray:
    """``flexsim.model.chain_nl.frequencies`` (imported on use: numba's start is paid only by
    the runs that take the nonlinear chain)."""
    from flexsim.model.chain_nl import frequencies

    return frequencies(nl, y)
