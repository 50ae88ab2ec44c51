"""Geometrically exact plant ("exact engine"): rigid finite elements on Pinocchio.

Every link is an inextensible, shear-rigid Euler-Bernoulli beam with exact large-rotation
kinematics in 3-D, discretised by the rigid finite element method (RFEM; Wittbrodt,
Adamiec-Wójcik & Wojciech, *Dynamics of Flexible Multibody Systems*, 2006).  The equations of
motion of the resulting tree of rigid bodies are evaluated by Pinocchio's articulated-body
algorithm (``pin.aba``, O(n)); no recursion is written here.

Discretisation (per link, N = ``segments`` parts)
------------------------------------------------
Primary division of the link [0, L] into N parts of length Δ = L/N.  A spring-damper element
sits at the centre s_k = (k − ½) Δ of each part (k = 1..N); the N + 1 rigid elements between
them have lengths Δ/2, Δ, ..., Δ, Δ/2 (the first from the joint to s_1, the last from s_N to the
free end).  The spring at s_k is a sequence of revolute joints about the local axes

    z (in-plane bending, stiffness EI/Δ), then y (out-of-plane bending, EI_out/Δ, only if the
    link has ``EI_out``), then x (torsion, GJ/Δ, only if the link has ``GJ``),

joined by massless intermediate frames (Cardan angles z-y-x; the strain energy ½ Σ k α² uses
them directly; it differs from the rotation-vector energy only through products of
torsion and both curvatures, a term O(Δ) that vanishes with refinement and is zero in planar
motion).  The rest state of every spring is 0 (straight, untwisted link).  This placement of
the springs gives second-order convergence in N (measured: clamped-free frequencies, stepped
cantilever, rotating beam, responses, order 2.00; pinned-free frequencies even order 4), so
Richardson extrapolation from N and 2N (``richardson``) removes the leading error and
``richardson_error`` estimates it (tests/test_exact_engine.py, benchmarks/bench_exact.py).

Mass: each rigid element of length ℓ is a slender rod of mass m ℓ with centre at ℓ/2 and
inertia about its centre diag(m ℓ r_p², m ℓ³/12, m ℓ³/12) in (x, y, z) of the element; the
elements partition [0, L] exactly, so the mass, first and second moments of the line mass are
exact.  r_p is a *polar radius of gyration*: Euler-Bernoulli line mass has none, but without
it the articulated inertia about a torsion joint of the last element, or about the base axis ψ
of an arm pointing straight up, would be zero and ABA singular.  Default (``polar_radius=None``):
the value of a solid circular metal rod with the link's EI/m, r_p² = 2 (EI/m) / (E/ρ) with
E/ρ = 2.6e7 m²/s² (steel and aluminium alike); the seed link gets r_p = 3.8 mm, a polar
inertia 3e-6 of the transverse one (it has no effect at all in planar motion, where no body
turns about its own axis).  With ``GJ`` this r_p also sets the torsion frequencies
(sqrt(GJ / (m r_p²)) is the torsion wave speed), so give the real value when you give GJ.

Joints and chain
----------------
Inertial frame: the plane of motion is x-y at ψ = 0, joint axes along z, gravity along −y, the
base angle ψ about +y (right-hand: ψ turns x towards −z).  With ``base_rotation`` the first
coordinate is a revolute joint about inertial y at the origin; the frame F_ψ that turns with it
holds the plane of motion.  Joint j (revolute about the local z axis, actuated, coordinate
q_j) sits at the origin for j = 1 and at the free end of link j−1 otherwise; it transmits every
force and every moment except the one about its axis, so link j−1's out-of-plane tip slope and
tip twist are carried into link j.  A payload (``spec.payload``: point mass, rotary inertia J
about the joint axis = the local z axis of the last element) sits at the free end of the last
link.  Gravity acts (g along −y) when ``base_rotation`` or ``plane == "vertical"``, as in the
modal engine (``flexsim.build_chain.gravity_of``).

Generalised forces: the joint torque T_j is the generalised force of q_j (it acts on link j
and, oppositely, on link j−1), T_ψ that of ψ; springs −k α; damping −C α̇ (below); joint
friction (``links[j].joint_damping`` c) −c q̇_j.  A hub (``links[j].hub_inertia`` J_h, the
motor's rotor and gearbox reflected to joint j) is Pinocchio's armature of the joint:
½ J_h q̇_j² on the joint coordinate (for joint 1 the root's rotation; for j ≥ 2 the rotation of
link j relative to link j−1's end, the reflected inertia of a geared drive).

Damping (link key ``damping`` = ζ): per link, the RFEM model of the link alone (undeformed,
no payload, no gravity) with the root its modal-engine functions have — ``shape`` in plane,
``shape_out`` out of plane (defaults: pinned-free for link 1, free-free for links j ≥ 2): a
pin (free rotation), a free end (rotation and translation) or a clamp; torsion free at the root
for free-free links, clamped otherwise (``damping_modes="clamped"``: the link clamped at its
joint end).  Over [root coordinates, springs] it has M and K; with the
elastic modes K Φ = M Φ Ω², Φᵀ M Φ = I,

    C = M Φ diag(2 ζ ω) Φᵀ M.

C annihilates the rigid modes, so its root rows and columns vanish (checked) and only its
spring block C_s remains: damping torques between segments, −C_s α̇_s, internal (no net force
or moment) and zero in rigid motion.  Every elastic mode of the link alone (in-plane,
out-of-plane, torsion) so has damping ratio ζ, as the modal engine gives its modes 2 ζ ω
(ω without payload); in the assembled arm the modes get ratios close to, not equal to, ζ, in
either engine.

State and shapes
----------------
x (2 nv,) = [α, α̇] with α (nv,) the joint coordinates in Pinocchio's depth-first order:
[ψ?, q_1, springs of link 1 (part 1: z[, y][, x], part 2, ...), q_2, springs of link 2, ...]
(``ExactModel.links[j].v_slice`` is link j's block; ``ExactModel.actuated`` (p,) the indices of
[ψ?, q_1..q_l]).  Batches are batch-last: x (2 nv, B), tau (p, B).  Recorded trajectories are
time-first: X (N_time, 2 nv).

Output definitions (``outputs``), chosen equal to the modal engine's (flexsim.model.chain)
------------------------------------------------------------------------------------------
All positions in F_ψ (the frame that turns with ψ; = inertial frame without base rotation).
The frame conditions run over the link's *distributed* mass only: the modal engine's mode
shapes are orthogonal on the beam's own mass (``beam_modes`` ignore the payload; the payload
only enters its link integrals), so the payload does not move the frames.  s is the material
(arc-length) coordinate of the inextensible link from its root, r(s) the deformed position.
Integrals are exact for the RFEM mass (each rod: ∫ (s − s0) r m ds = m ℓ ((s_c − s0) g +
ℓ²/12 u), g the centre, u the axis, s_c the material coordinate of the centre).

``theta`` (N, p): ψ first (with base rotation), then the frame angle θ_j of each link about z
from F_ψ's x axis, the modal engine's frame: in the modal engine a point at x sits at
x e1 + W(x) e2 (+ foreshortening along e1) with W = Σ φ_c q_c, and the frame is fixed by the
shapes' orthogonality ∫ m x φ_c dx = 0 (pinned-free, link 1) and also ∫ m φ_c dx = 0
(free-free, links j ≥ 2), x the *material* coordinate.  Exactly, with W(s) = e2(θ)·(r(s) − o):

    link 1 (frame through the pin, o = pin):   ∫ m s W ds = 0
    links j ≥ 2 (mean axis, o = mass centre):  ∫ m W ds = 0 and ∫ m (s − L/2) W ds = 0,

i.e. θ_j = atan2(v_y, v_x) with v = ∫ m (s − s0) r ds in the plane (s0 = 0 for link 1, L/2
otherwise), unwrapped continuously along the material root angle.  (Equivalent for
small deflection, not for large, to the principal axis of the deformed link's second moment,
tan 2θ = 2 S_xy/(S_xx − S_yy), ∫ X W dm = 0 with X the deformed along-axis coordinate:
that variant is returned as ``theta_principal`` (N, l) and ``tip_deflection_principal``; on the
seed maneuver θ_f = 2 rad, T = 1 s it gives θ(T) = 2.3433 rad, max tip 0.8205 m, whereas the
material definition reproduces issue 11's geometrically exact 2.347 rad and 0.813 m.)
``theta_dot``: the analytic rate, θ̇ = (v_x v̇_y − v_y v̇_x)/(v_x² + v_y²), v̇ = ∫ m (s − s0) ṙ ds
with ṙ relative to F_ψ (ψ̇ first).
``q``, ``q_dot`` (N, p): encoders, the joint coordinates [ψ, q_1, ..., q_l] and their rates
(relative material rotation about the joint axis at each joint; link 1 relative to the base).
``tip_deflection`` (N, l): e2(θ_j) · (r_j(L_j) − o_j); ``tip_deflection_out`` (N, l):
e3 · (r_j(L_j) − o_j), e3 = F_ψ's z (the frame turns about z only: for link 1 this is the
deflection from the clamped root tangent out of plane, equal to the modal engine's with
clamped-free out-of-plane functions); ``tip_deflection_out_mean`` (N, l): the same about the
out-of-plane mean line (the frame also tilted about e2 by β = atan2(v·e3, v·e1), so that
∫ m (s − s0) W_z ds = 0), which is what the modal engine's pinned-free / free-free out-of-plane
functions measure.
``tip_position`` (N, 3): the inertial free end of the last link.
``energy/kinetic`` ½ α̇ᵀ M α̇ (segments with their polar inertia, payload), ``energy/strain``
½ Σ k α², ``energy/gravity`` g Σ m y (zero at the pin's height), ``energy/vibration`` strain +
the kinetic energy relative to the best-fit rigid arm (the actuated joints against the element
joints, ``flexsim.model.energy``), all (N,) [J]: the modal engines' definitions.  Work of the
inputs (``energy/work``) is integrated by the driver.

Frequencies (``frequencies``): linearisation about the undeformed rest configuration
(``ExactModel.q_rest``: the scenario's initial angles), without gravity unless asked, about a
steady rotation ``speed`` of the first actuated coordinate if given.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import scipy.linalg as sla

from flexsim.model.beam import SHAPE_DEFS, link_shapes
from flexsim.model.energy import energy_datasets, relative_kinetic

#: E/ρ of structural metals [m²/s²], for the default polar radius of gyration.
SPECIFIC_STIFFNESS = 2.6e7
#: default parts per link (see ``default_segments``).
DEFAULT_SEGMENTS = 16

_JOINT = {0: pin.JointModelRX, 1: pin.JointModelRY, 2: pin.JointModelRZ}
_PRISMATIC = {0: pin.JointModelPX, 1: pin.JointModelPY, 2: pin.JointModelPZ}
_OTHER = {0: (1, 2), 1: (2, 0), 2: (0, 1)}   # (b, c): R_a(q) e_b = cos e_b + sin e_c


# ------------------------------------------------------------------------------------------
# the model
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ExactLink:
    """One link of the exact model (all indices are velocity indices into α).

    Attributes
    ----------
    length, mass_per_length, EI : L [m], m [kg/m], in-plane bending stiffness [N m²]
    EI_out, GJ : out-of-plane bending and torsion stiffness [N m²]; None = rigid
    damping : modal damping ratio ζ of the link's clamped modes
    parts : N; delta : Δ = L/N [m]; polar_radius : r_p [m]
    joint : index of the link's actuated joint q_j
    v_slice : slice of the link's coordinates (joint, then springs)
    spring_index, spring_axis, spring_k : (n_s,) index, axis (0 = x torsion, 1 = y out of plane,
        2 = z in plane) and stiffness [N m/rad] of each spring coordinate
    element_joint, element_length : (N+1,) joint that carries each rigid element, its length
    damping_matrix : (n_s, n_s) C_s [N m s/rad] on the spring rates
    tip_frame : Pinocchio frame id of the free end
    """

    length: float
    mass_per_length: float
    EI: float
    EI_out: float | None
    GJ: float | None
    damping: float
    parts: int
    delta: float
    polar_radius: float
    joint: int
    v_slice: slice
    spring_index: np.ndarray
    spring_axis: np.ndarray
    spring_k: np.ndarray
    element_joint: np.ndarray
    element_length: np.ndarray
    damping_matrix: np.ndarray
    tip_frame: int

    @property
    def spring_slice(self) -> slice:
        return slice(self.v_slice.start + 1, self.v_slice.stop)


@dataclass
class ExactWork:
    """Per-run scratch of ``rhs``: Pinocchio ``Data`` and preallocated buffers (not shared
    between threads; make one per run with ``workspace``)."""

    data: object
    f: np.ndarray
    q: np.ndarray
    v: np.ndarray


@dataclass(frozen=True)
class ExactModel:
    """Immutable exact model: Pinocchio model, springs, damping, index maps, output data.

    Attributes
    ----------
    pin_model : pinocchio.Model (one 1-dof revolute joint per coordinate, nq = nv)
    links : per-link data (``ExactLink``)
    base_rotation : whether coordinate 0 is ψ; gravity : g [m/s²] along −y (0: none)
    payload_mass [kg], payload_inertia [kg m²] (about the last element's z axis)
    nv : coordinates; actuated : (p,) indices of [ψ?, q_1, ..., q_l]
    stiffness : (nv,) spring stiffness per coordinate (0 on joints) [N m/rad]
    q_rest : (nv,) undeformed configuration at the scenario's initial angles
    omega_max : highest frequency of the linearised model at rest [rad/s] (``max_frequency``)
    parent, offset, axis : (nv,) kinematic tables (parent coordinate or −1; distance of the
        joint from its parent along the parent's x [m]; joint axis 0/1/2)
    body_joint, body_mass, body_com, body_inertia : (n_b,), (n_b,), (n_b,), (n_b, 3): rigid
        elements then the payload: carrying coordinate, mass, centre along x, principal
        inertia about the centre (x, y, z) — the same numbers as in ``pin_model``
    element_link : (n_b,) link of each body (−1: payload)
    """

    pin_model: object
    links: tuple[ExactLink, ...]
    base_rotation: bool
    gravity: float
    payload_mass: float
    payload_inertia: float
    nv: int
    actuated: np.ndarray
    stiffness: np.ndarray
    q_rest: np.ndarray
    omega_max: float
    parent: np.ndarray
    offset: np.ndarray
    axis: np.ndarray
    body_joint: np.ndarray
    body_mass: np.ndarray
    body_com: np.ndarray
    body_inertia: np.ndarray
    element_link: np.ndarray
    _work: ExactWork = field(repr=False, compare=False)
    _neg_stiffness: np.ndarray = field(repr=False, compare=False, default=None)
    _damped: tuple = field(repr=False, compare=False, default=())
    _joint_friction: tuple = field(repr=False, compare=False, default=())
    _armature: tuple = field(repr=False, compare=False, default=())

    @property
    def n_state(self) -> int:
        return 2 * self.nv

    @property
    def psi_index(self) -> int | None:
        return 0 if self.base_rotation else None


def default_segments(spec) -> list[int]:
    """Default parts per link: ``DEFAULT_SEGMENTS`` (16) each.

    Measured at N = 16: first three clamped-free frequencies +0.09, +0.31, +0.51 %, pinned-free
    −2.5e-6, −2.6e-5, −1.2e-4 (relative); Fig. 2 arm, joints locked +0.02, +0.07, +0.13 %;
    seed maneuver θ_f = 1 rad, T = 2 s: θ(T) +2.8e-5 rad, max tip +1.6e-4 m; θ_f = 2 rad,
    T = 1 s: θ(T) +8.4e-3 rad, max tip +1.2e-3 m.  The highest frequency grows like N² (seed
    link: 2330 rad/s at N = 16, i.e. RK4 with dt ≤ 1.2 ms).  Run N and 2N and use
    ``richardson`` for 1e-5-level results and an error estimate.
    """
    return [DEFAULT_SEGMENTS] * len(spec.links)


def segments_of(spec) -> list[int]:
    """Segments per link of a scenario: ``links[j].segments``, else ``model.segments``, else
    the engine's default (``default_segments``)."""
    default = default_segments(spec)
    return [L.segments or spec.model.segments or default[j] for j, L in enumerate(spec.links)]


def _rod(mass_per_length: float, ell: float, r_p: float) -> tuple[float, float, np.ndarray]:
    mu = mass_per_length * ell
    return mu, 0.5 * ell, np.array([mu * r_p**2, mu * ell**2 / 12.0, mu * ell**2 / 12.0])


def _link_axes(EI_out, GJ) -> list[int]:
    axes = [2]
    if EI_out is not None:
        axes.append(1)
    if GJ is not None:
        axes.append(0)
    return axes


def _build(links_data, base_rotation: bool, gravity: float, payload_mass: float,
           payload_inertia: float, root_joints: list[tuple[str, int]] | None = None):
    """Pinocchio model + tables.  links_data: dicts with L, m, EI, EI_out, GJ, N, r_p.

    ``root_joints`` (one link alone, for its damping): joints ('R'|'P', axis) at the root
    instead of the actuated revolute joint; [] clamps the root."""
    pm = pin.Model()
    pm.gravity = pin.Motion(np.array([0.0, -gravity, 0.0]), np.zeros(3))
    parent_tab, offset_tab, axis_tab = [], [], []
    bodies = []   # (joint, mass, com, inertia(3), link)

    def add_joint(parent_jid: int, axis: int, dist: float, name: str, kind: str = "R") -> int:
        jid = pm.addJoint(parent_jid, (_JOINT if kind == "R" else _PRISMATIC)[axis](),
                          pin.SE3(np.eye(3), np.array([dist, 0.0, 0.0])), name)
        parent_tab.append(parent_jid - 1)
        offset_tab.append(dist)
        axis_tab.append(axis)
        return jid

    parent = 0
    actuated = []
    if base_rotation:
        parent = add_joint(0, 1, 0.0, "psi")
        actuated.append(parent - 1)
    infos = []
    dist = 0.0
    for j, ld in enumerate(links_data):
        N, L = ld["N"], ld["L"]
        delta = L / N
        axes = _link_axes(ld["EI_out"], ld["GJ"])
        if root_joints is None:
            jid = add_joint(parent, 2, dist, f"joint{j + 1}")
            actuated.append(jid - 1)
        else:
            jid = parent
            for kind, ax in root_joints:
                jid = add_joint(jid, ax, 0.0, f"root_{kind}{'xyz'[ax]}", kind)
        start = jid - 1
        elem_joint, elem_len = [jid - 1], [0.5 * delta]
        s_idx, s_ax, s_k = [], [], []
        cur = jid
        for k in range(N):
            d = 0.5 * delta if k == 0 else delta
            for a in axes:
                cur = add_joint(cur, a, d, f"link{j + 1}_s{k}_{'xyz'[a]}")
                d = 0.0
                s_idx.append(cur - 1)
                s_ax.append(a)
                s_k.append({2: ld["EI"], 1: ld["EI_out"], 0: ld["GJ"]}[a] / delta)
            elem_joint.append(cur - 1)
            elem_len.append(delta if k < N - 1 else 0.5 * delta)
        if root_joints is None and ld.get("J_hub", 0.0):
            pm.armature[jid - 1] = ld["J_hub"]   # the rotor, reflected to the joint
        for ej, el in zip(elem_joint, elem_len):
            mu, cx, Id = _rod(ld["m"], el, ld["r_p"])
            pm.appendBodyToJoint(ej + 1, pin.Inertia(mu, np.array([cx, 0.0, 0.0]), np.diag(Id)),
                                 pin.SE3.Identity())
            bodies.append((ej, mu, cx, Id, j))
        tip = pm.addFrame(pin.Frame(f"tip{j + 1}", cur, pin.SE3(np.eye(3), np.array(
            [0.5 * delta, 0.0, 0.0])), pin.FrameType.OP_FRAME))
        infos.append(dict(start=start, stop=cur, s_idx=np.array(s_idx, int),
                          s_ax=np.array(s_ax, int), s_k=np.array(s_k, float),
                          elem_joint=np.array(elem_joint, int),
                          elem_len=np.array(elem_len, float), tip=tip, delta=delta))
        parent = cur
        dist = 0.5 * delta
    if payload_mass > 0 or payload_inertia > 0:
        Id = np.array([0.0, 0.0, payload_inertia])
        pm.appendBodyToJoint(parent, pin.Inertia(payload_mass, np.array([dist, 0.0, 0.0]),
                                                 np.diag(Id)), pin.SE3.Identity())
        bodies.append((parent - 1, payload_mass, dist, Id, -1))
    tables = dict(parent=np.array(parent_tab, int), offset=np.array(offset_tab, float),
                  axis=np.array(axis_tab, int), actuated=np.array(actuated, int),
                  body_joint=np.array([b[0] for b in bodies], int),
                  body_mass=np.array([b[1] for b in bodies], float),
                  body_com=np.array([b[2] for b in bodies], float),
                  body_inertia=np.array([b[3] for b in bodies], float).reshape(-1, 3),
                  element_link=np.array([b[4] for b in bodies], int))
    return pm, infos, tables


def _root_for_damping(ld: dict) -> list[tuple[str, int]]:
    """Root joints of the link alone whose elastic modes get the damping ratio ζ: the
    boundary conditions of the modal engine's functions (``shape``, ``shape_out``)."""
    if ld["damping_modes"] == "clamped":
        return []
    trans, rot = [], []
    root, root_out = SHAPE_DEFS[ld["shape"]].root, SHAPE_DEFS[ld["shape_out"]].root
    if root != "clamped":
        rot.append(("R", 2))
        if root == "free":
            trans += [("P", 0), ("P", 1)]
    if ld["EI_out"] is not None and root_out != "clamped":
        rot.append(("R", 1))
        if root_out == "free":
            trans.append(("P", 2))
    if ld["GJ"] is not None and root == "free":
        rot.append(("R", 0))
    return trans + rot


def _link_damping(ld: dict) -> np.ndarray:
    """C_s on the spring rates of one link: the link alone (no payload, no gravity, at rest,
    straight) with the root of its modal functions (pinned, free or clamped) has mass M and
    stiffness K over [root coordinates, springs]; with elastic modes K Φ = M Φ Ω², Φᵀ M Φ = I,
    C = M Φ diag(2ζω) Φᵀ M annihilates the rigid modes, so its root rows and columns vanish
    and C_s is its spring block."""
    root = _root_for_damping(ld)
    pm, infos, _ = _build([ld], False, 0.0, 0.0, 0.0, root_joints=root)
    d = pm.createData()
    M = np.array(pin.crba(pm, d, np.zeros(pm.nq)))
    M = np.triu(M) + np.triu(M, 1).T
    s = infos[0]["s_idx"]
    K = np.zeros_like(M)
    K[s, s] = infos[0]["s_k"]
    w2, Phi = sla.eigh(K, M)
    order = np.argsort(w2)[len(root):]          # drop the rigid modes of the root joints
    omega = np.sqrt(np.clip(w2[order], 0.0, None))
    MPhi = M @ Phi[:, order]
    C = (MPhi * (2.0 * ld["zeta"] * omega)) @ MPhi.T
    b = np.setdiff1d(np.arange(M.shape[0]), s)
    if b.size:
        assert np.max(np.abs(C[b])) <= 1e-8 * np.max(np.abs(C)), "rigid modes damped"
    return C[np.ix_(s, s)]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    a.setflags(write=False)
    return a


def workspace(model: ExactModel) -> ExactWork:
    """Fresh per-run scratch for ``rhs`` (Pinocchio Data + buffers)."""
    nv = model.nv
    return ExactWork(data=model.pin_model.createData(), f=np.zeros(nv), q=np.zeros(nv),
                     v=np.zeros(nv))


def exact_model(spec, segments: int | Sequence[int] | None = None,
                polar_radius: float | Sequence[float] | None = None,
                damping_modes: str = "modal") -> ExactModel:
    """Build the exact model of a scenario.

    Parameters
    ----------
    spec : flexsim.scenario.ScenarioSpec (links, payload, base_rotation, plane, gravity,
        initial); the optional link key ``GJ`` [N m²] (torsion; None/absent = rigid) is read
        if present
    segments : parts N per link (int for all links, or one per link); default
        ``default_segments(spec)``
    polar_radius : polar radius of gyration r_p [m] per link (or one for all); default: the
        solid-metal-rod value r_p² = 2 (EI/m)/(E/ρ), E/ρ = 2.6e7 m²/s² (module docstring)
    damping_modes : "modal" (default: the modes of the link alone with the root of its modal
        functions get ζ) or "clamped" (those of the link clamped at its joint end)

    Returns
    -------
    ExactModel
    """
    n_links = len(spec.links)
    segs, rps = _per_link(spec, segments, polar_radius, damping_modes)
    links_data = _links_data(spec, segs, rps, damping_modes)
    g = float(spec.gravity) if (spec.base_rotation or spec.plane == "vertical") else 0.0
    pay = spec.payload
    pm_, pi_ = (float(pay.mass), float(pay.inertia)) if pay is not None else (0.0, 0.0)
    pm, infos, tab = _build(links_data, bool(spec.base_rotation), g, pm_, pi_)
    nv = pm.nv
    links, stiffness = _exact_links(links_data, infos, nv)
    q_rest = np.zeros(nv)
    ini = spec.initial
    th = list(ini.theta) + [0.0] * (n_links - len(ini.theta))
    if spec.base_rotation:
        q_rest[0] = ini.psi
    for j, lk in enumerate(links):
        q_rest[lk.joint] = th[j] - (th[j - 1] if j else 0.0)
    model = ExactModel(
        pin_model=pm, links=tuple(links), base_rotation=bool(spec.base_rotation), gravity=g,
        payload_mass=pm_, payload_inertia=pi_, nv=nv, actuated=_frozen(tab["actuated"]),
        stiffness=_frozen(stiffness), q_rest=_frozen(q_rest), omega_max=0.0,
        parent=_frozen(tab["parent"]), offset=_frozen(tab["offset"]),
        axis=_frozen(tab["axis"]), body_joint=_frozen(tab["body_joint"]),
        body_mass=_frozen(tab["body_mass"]), body_com=_frozen(tab["body_com"]),
        body_inertia=_frozen(tab["body_inertia"]), element_link=_frozen(tab["element_link"]),
        _work=ExactWork(data=pm.createData(), f=np.zeros(nv), q=np.zeros(nv), v=np.zeros(nv)))
    object.__setattr__(model, "_neg_stiffness", _frozen(-stiffness))
    object.__setattr__(model, "_damped", tuple((lk.spring_slice, lk.damping_matrix)
                                               for lk in links if lk.damping))
    object.__setattr__(model, "_armature", tuple(
        (lk.joint, ld["J_hub"]) for lk, ld in zip(links, links_data) if ld["J_hub"]))
    object.__setattr__(model, "_joint_friction", tuple(
        (lk.joint, ld["c_joint"]) for lk, ld in zip(links, links_data) if ld["c_joint"]))
    wmax = float(np.max(_frequencies_all(model, free=np.arange(nv), speed=0.0,
                                         gravity=False, drop=0)))
    object.__setattr__(model, "omega_max", wmax)
    return model


def _per_link(spec, segments, polar_radius, damping_modes: str,
              ) -> tuple[list[int], list[float | None]]:
    """``exact_model``'s segments and polar radii, one per link, checked."""
    n_links = len(spec.links)
    if segments is None:
        segs = default_segments(spec)
    elif np.ndim(segments) == 0:
        segs = [int(segments)] * n_links
    else:
        segs = [int(s) for s in segments]
    if len(segs) != n_links or min(segs) < 1:
        raise ValueError(f"segments: one integer >= 1 per link ({n_links}), got {segments!r}")
    if polar_radius is None:
        rps = [None] * n_links
    elif np.ndim(polar_radius) == 0:
        rps = [float(polar_radius)] * n_links
    else:
        rps = [float(r) for r in polar_radius]
    if damping_modes not in ("modal", "clamped"):
        raise ValueError(f"damping_modes: 'modal' or 'clamped', got {damping_modes!r}")
    if len(rps) != n_links or any(r is not None and not r > 0 for r in rps):
        raise ValueError(f"polar_radius: one value > 0 per link ({n_links}), got "
                         f"{polar_radius!r}")
    return segs, rps


def _links_data(spec, segs: list[int], rps: list[float | None], damping_modes: str,
                ) -> list[dict]:
    """Each link's data for ``_build``: length, mass, stiffnesses, parts, polar radius,
    damping and the boundary conditions of its damped modes, hub inertia, joint friction."""
    links_data = []
    for j, (lk, N, rp) in enumerate(zip(spec.links, segs, rps)):
        if rp is None:
            rp = float(np.sqrt(2.0 * lk.EI / lk.mass_per_length / SPECIFIC_STIFFNESS))
        GJ = getattr(lk, "GJ", None)
        # the damping's boundary conditions: the roots of the modal engine's functions
        # (``ShapeDef.root``; the damped modes are the link's own)
        shape, shape_out = link_shapes(spec, j)
        links_data.append(dict(L=float(lk.length), m=float(lk.mass_per_length),
                               EI=float(lk.EI),
                               EI_out=None if lk.EI_out is None else float(lk.EI_out),
                               GJ=None if GJ is None else float(GJ), N=N, r_p=rp,
                               zeta=float(lk.damping), shape=shape,
                               shape_out=shape_out, damping_modes=damping_modes,
                               J_hub=float(getattr(lk, "hub_inertia", 0.0)),
                               c_joint=float(getattr(lk, "joint_damping", 0.0))))
    return links_data


def _exact_links(links_data: list[dict], infos: list[dict], nv: int,
                 ) -> tuple[list[ExactLink], np.ndarray]:
    """The ``ExactLink`` records of the built links and the joint stiffness vector (nv,)."""
    stiffness = np.zeros(nv)
    links = []
    for ld, inf in zip(links_data, infos):
        stiffness[inf["s_idx"]] = inf["s_k"]
        C = _link_damping(ld) if ld["zeta"] > 0 else np.zeros((inf["s_idx"].size,) * 2)
        links.append(ExactLink(
            length=ld["L"], mass_per_length=ld["m"], EI=ld["EI"], EI_out=ld["EI_out"],
            GJ=ld["GJ"], damping=ld["zeta"], parts=ld["N"], delta=inf["delta"],
            polar_radius=ld["r_p"], joint=inf["start"], v_slice=slice(inf["start"], inf["stop"]),
            spring_index=_frozen(inf["s_idx"]), spring_axis=_frozen(inf["s_ax"]),
            spring_k=_frozen(inf["s_k"]), element_joint=_frozen(inf["elem_joint"]),
            element_length=_frozen(inf["elem_len"]), damping_matrix=_frozen(C),
            tip_frame=int(inf["tip"])))
    return links, stiffness


# ------------------------------------------------------------------------------------------
# dynamics
# ------------------------------------------------------------------------------------------

def n_joints(model: ExactModel) -> int:
    """Actuated coordinates p: ψ (with base rotation) and one joint per link."""
    return int(model.actuated.size)


def max_frequency(model: ExactModel) -> float:
    """Highest frequency ω_max [rad/s] of the model linearised at rest (joints free, no
    gravity, no rotation).  RK4 is stable for dt·ω_max ≤ 2√2; rotation stiffens the model
    slightly (centrifugal), so keep a margin (e.g. dt·ω_max ≤ 2.5) or sub-step."""
    return model.omega_max


def initial_state(model: ExactModel, spec) -> np.ndarray:
    """x0 (2 nv,): the undeformed arm at rest shape at the scenario's initial angles.

    ``spec.initial``: psi [rad], psi_dot [rad/s] (base rotation), theta, theta_dot (absolute
    frame angles [rad] and rates of the links; undeformed, so q_j = θ_j − θ_{j−1}).  Modal
    initial conditions (``initial.modal``) have no exact counterpart here: nonzero values raise.
    """
    ini = spec.initial
    for key in ("modal", "modal_dot"):
        val = getattr(ini, key)
        if val is not None and np.any(np.asarray(val) != 0.0):
            raise ValueError(f"initial.{key}: not supported by the exact engine (the arm "
                             "starts undeformed)")
    nl = len(model.links)
    th = list(ini.theta) + [0.0] * (nl - len(ini.theta))
    thd = list(ini.theta_dot) + [0.0] * (nl - len(ini.theta_dot))
    x = np.zeros(2 * model.nv)
    nv = model.nv
    if model.base_rotation:
        x[0], x[nv] = ini.psi, ini.psi_dot
    for j, lk in enumerate(model.links):
        x[lk.joint] = th[j] - (th[j - 1] if j else 0.0)
        x[nv + lk.joint] = thd[j] - (thd[j - 1] if j else 0.0)
    return x


def _forces(model: ExactModel, q: np.ndarray, v: np.ndarray, tau, f: np.ndarray) -> None:
    """f ← B tau − K α − C α̇ − c_j q̇_j (joint friction) (in place)."""
    np.multiply(model._neg_stiffness, q, out=f)
    for s, C in model._damped:
        f[s] -= C @ v[s]
    for a, c in model._joint_friction:
        f[a] -= c * v[a]
    for i, a in enumerate(model.actuated):
        f[a] += tau[i]


def rhs(model: ExactModel, t: float, x: np.ndarray, tau: np.ndarray,
        work: ExactWork | None = None) -> np.ndarray:
    """dx/dt of the exact model.

    Parameters
    ----------
    model : ExactModel
    t : time [s] (unused: the model is autonomous; inputs come in ``tau``)
    x : (2 nv,) or batch-last (2 nv, B) state [α, α̇] (float64)
    tau : (p,) or (p, B) joint torques [N m] ([T_ψ?, T_1, ..., T_l])
    work : scratch from ``workspace(model)``; default the model's own (not thread-safe)

    Returns
    -------
    dx/dt, same shape as ``x``
    """
    w = model._work if work is None else work
    nv = model.nv
    pm, d, f = model.pin_model, w.data, w.f
    if x.ndim == 1:
        if not x.flags.c_contiguous or x.dtype != np.float64:
            x = np.ascontiguousarray(x, dtype=np.float64)
        q, v = x[:nv], x[nv:]
        _forces(model, q, v, tau, f)
        out = np.empty_like(x)
        out[:nv] = v
        out[nv:] = pin.aba(pm, d, q, v, f, pin.Convention.WORLD)
        return out
    if x.ndim != 2 or x.shape[0] != 2 * nv:
        raise ValueError(f"x: expected (2 nv,) or (2 nv, B) with nv = {nv}, got {x.shape}")
    B = x.shape[1]
    tau = np.asarray(tau, float)
    if tau.ndim == 1:
        tau = np.broadcast_to(tau[:, None], (tau.size, B))
    out = np.empty_like(x)
    out[:nv] = x[nv:]
    qb, vb = w.q, w.v
    for b in range(B):
        qb[:] = x[:nv, b]
        vb[:] = x[nv:, b]
        _forces(model, qb, vb, tau[:, b], f)
        out[nv:, b] = pin.aba(pm, d, qb, vb, f, pin.Convention.WORLD)
    return out


def _stage_rhs(model: ExactModel, drive: int | None) -> Callable[..., None]:
    """The state derivative of ``integrate_stages`` at one stage, ``ev(y, T, k)`` writing
    [α̇, α̈, dW/dt] into k: one ``pin.aba`` with the joint torques T, or (``drive`` = j) the
    two passes of the prescribed acceleration T[0] = q̈_j and its constraint torque."""
    nv = model.nv
    act = np.asarray(model.actuated)
    pm, d = model.pin_model, model.pin_model.createData()
    world = pin.Convention.WORLD
    f = np.empty(nv)
    zero, unit = np.zeros(nv), np.zeros(nv)
    if drive is not None:
        unit[drive] = 1.0

    no_torque = np.zeros(act.size)

    def ev(y: np.ndarray, T: np.ndarray, k: np.ndarray) -> None:
        q, v = y[:nv], y[nv:2 * nv]
        k[:nv] = v
        if drive is None:
            _forces(model, q, v, T, f)
            k[nv:2 * nv] = pin.aba(pm, d, q, v, f, world)
            k[2 * nv] = T @ v[act]
            return
        _forces(model, q, v, no_torque, f)
        a0 = pin.aba(pm, d, q, v, f, world)
        c = pin.aba(pm, d, q, zero, unit, world)
        drive_T = (T[0] - a0[drive]) / c[drive]
        k[nv:2 * nv] = a0 + c * drive_T
        k[2 * nv] = drive_T * v[drive]

    return ev


def integrate_stages(model: ExactModel, tau: np.ndarray, x0: np.ndarray, h: float,
                     n_steps: int, record_every: int = 1, drive: int | None = None,
                     ) -> tuple[np.ndarray, int]:
    """Classical RK4 of the exact model with the input work, inputs given per stage.

    The open-loop fast path of ``flexsim.drivers.exact_run.ExactPlant.integrate``: the same
    scheme as ``flexsim.rk4.rk_step`` on the state x = [α, α̇, W] (dW/dt = Tᵀ α̇_act, the work
    of the joint torques, Eq. 57 generalised), with the torques sampled beforehand, so a stage
    is one ``pin.aba`` and a few in-place vector operations (no per-stage input call).

    Prescribed motion (``drive`` = j, the index of the driven coordinate; gravity must not
    act): ``tau`` holds the prescribed acceleration q̈_j instead, and the drive torque T is the
    constraint force.  With a₀ = ABA(α, α̇, f) (f the spring and damper forces) and c = ABA(α,
    0, e_j) = M⁻¹ e_j, α̈ = a₀ + c T with T = (q̈_j − a₀_j) / c_j: the solve M_oo α̈_o = f_o − h_o
    − M_oj q̈_j of ``flexsim.drivers.exact_run.ExactPrescribedPlant`` by two O(n) passes.

    Parameters
    ----------
    tau : (n_steps, 3, p) joint torques [N m] (with ``drive``: (n_steps, 3, 1) q̈_j [rad/s²])
        at t_k, t_k + h/2 and t_k + h of every step
    x0 : (2 nv + 1,) initial state; h : the RK4 step [s]; record_every : steps between records

    Returns
    -------
    X : (R, 2 nv + 1) recorded states (time first, R = n_steps // record_every + 1, cut after
    a non-finite state), n_done : steps completed (checked every 50 steps and at the end)
    """
    x = np.array(x0, dtype=np.float64)
    n = x.size
    X = np.empty((n_steps // record_every + 1, n))
    X[0] = x
    ks = [np.empty(n) for _ in range(4)]
    xs = np.empty(n)
    ev = _stage_rhs(model, drive)

    k1, k2, k3, k4 = ks
    for i in range(n_steps):
        Ti = tau[i]
        ev(x, Ti[0], k1)
        np.multiply(k1, 0.5 * h, out=xs)
        xs += x
        ev(xs, Ti[1], k2)
        np.multiply(k2, 0.5 * h, out=xs)
        xs += x
        ev(xs, Ti[1], k3)
        np.multiply(k3, h, out=xs)
        xs += x
        ev(xs, Ti[2], k4)
        k2 += k3
        k2 *= 2.0
        k2 += k1
        k2 += k4
        k2 *= h / 6.0
        x += k2
        s_ = i + 1
        if s_ % record_every == 0:
            X[s_ // record_every] = x
        if (s_ % 50 == 0 or s_ == n_steps) and not np.isfinite(x).all():
            return X[:s_ // record_every + 1], s_
    return X, n_steps


def richardson(f_N, f_2N, order: float = 2.0):
    """Richardson extrapolation from results at N and 2N parts: f_2N + (f_2N − f_N)/(2^p − 1).

    The error estimate of ``f_2N`` is ``richardson_error`` = |result − f_2N|.
    """
    f_N, f_2N = np.asarray(f_N, float), np.asarray(f_2N, float)
    return f_2N + (f_2N - f_N) / (2.0**order - 1.0)


def richardson_error(f_N, f_2N, order: float = 2.0):
    """Estimated discretisation error of the 2N result, |f_2N − f_N| / (2^p − 1)."""
    return np.abs(np.asarray(f_2N, float) - np.asarray(f_N, float)) / (2.0**order - 1.0)


def convergence_order(f_N, f_2N, f_4N):
    """Observed order log2(|f_N − f_2N| / |f_2N − f_4N|) from three refinements."""
    f_N, f_2N, f_4N = (np.asarray(a, float) for a in (f_N, f_2N, f_4N))
    return np.log2(np.abs(f_N - f_2N) / np.abs(f_2N - f_4N))


# ------------------------------------------------------------------------------------------
# linearisation and frequencies
# ------------------------------------------------------------------------------------------

def linearized(model: ExactModel, locked: bool = False, speed: float = 0.0,
               q: np.ndarray | None = None, gravity: bool = False,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """M δα̈ + G δα̇ + K δα = 0 about rest (or a steady rotation), on the free coordinates.

    Parameters
    ----------
    locked : remove the actuated coordinates (joints locked)
    speed : steady rate Ω [rad/s] of the first actuated coordinate (ψ, else q_1), which is
        then prescribed (removed); linearised about the undeformed configuration
    q : (nv,) configuration (default ``model.q_rest``)
    gravity : include the gravity stiffness (the configuration is then not an equilibrium in
        general: use with care)

    Returns
    -------
    M, G, K : (n_f, n_f) mass [kg m²], gyroscopic + velocity [N m s], stiffness [N m]
        (damping C excluded); free : (n_f,) indices of the free coordinates
    """
    nv = model.nv
    free = np.ones(nv, bool)
    if locked:
        free[model.actuated] = False
    if speed:
        free[model.actuated[0]] = False
    idx = np.flatnonzero(free)
    M, G, K = _lin_full(model, speed, q, gravity)
    return M[np.ix_(idx, idx)], G[np.ix_(idx, idx)], K[np.ix_(idx, idx)], idx


def _lin_full(model, speed, q, gravity):
    pm = model.pin_model
    d = pm.createData()
    nv = model.nv
    q0 = np.array(model.q_rest if q is None else q, float)
    v0 = np.zeros(nv)
    if speed:
        v0[model.actuated[0]] = speed
    dq, dv, M = pin.computeRNEADerivatives(pm, d, q0, v0, np.zeros(nv))
    dq, dv, M = np.array(dq), np.array(dv), np.array(M)
    M = np.triu(M) + np.triu(M, 1).T
    if not gravity and model.gravity:
        dq = dq - np.array(pin.computeGeneralizedGravityDerivatives(pm, d, q0))
    K = np.diag(model.stiffness) + dq
    return M, dv, K


def _frequencies_all(model, free, speed, gravity, drop, q=None):
    M, G, K = _lin_full(model, speed, q, gravity)
    ix = np.ix_(free, free)
    M, G, K = M[ix], G[ix], K[ix]
    if not speed or np.max(np.abs(G)) <= 1e-12 * max(np.max(np.abs(K)), 1.0):
        w2 = sla.eigh(0.5 * (K + K.T), M, eigvals_only=True)
        w = np.sqrt(np.clip(np.sort(w2), 0.0, None))
    else:
        n = M.shape[0]
        Minv = np.linalg.inv(M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ G]])
        lam = np.linalg.eigvals(A)
        w = np.sort(np.abs(lam.imag[lam.imag > 0]))
        # non-oscillatory (real) pairs, e.g. rigid modes: keep as zero frequencies
        n_real = n - w.size
        w = np.concatenate([np.zeros(max(n_real, 0)), w])
    return w[drop:]


def frequencies(model: ExactModel, locked: bool = False, speed: float = 0.0,
                part: str = "all", q: np.ndarray | None = None,
                gravity: bool = False) -> np.ndarray:
    """Natural frequencies [rad/s] of the model linearised at rest, ascending, rigid modes
    dropped.

    Parameters
    ----------
    locked : joints (all actuated coordinates) locked, else free
    speed : steady rotation Ω [rad/s] of the first actuated coordinate (ψ, else q_1), which is
        prescribed (removed from the free coordinates); centrifugal and Coriolis terms are
        linearised about the undeformed configuration
    part : "all", "in" (coordinates about z: in-plane bending and joints) or "out" (ψ,
        out-of-plane bending and torsion); the two must decouple at ``q`` (straight arm in its
        plane), else ValueError
    q : configuration (default ``model.q_rest``); gravity : include gravity stiffness

    Returns
    -------
    omega : (n,) [rad/s]; the lowest modes that continue the rigid ones (one per free actuated
        coordinate of the selected part) are dropped
    """
    nv = model.nv
    free = np.ones(nv, bool)
    if locked:
        free[model.actuated] = False
    if speed:
        free[model.actuated[0]] = False
    act_free = np.zeros(nv, bool)
    act_free[model.actuated] = True
    act_free &= free
    if part != "all":
        inplane = model.axis == 2
        sel = inplane if part == "in" else ~inplane
        if part not in ("in", "out"):
            raise ValueError(f"part: 'all', 'in' or 'out', got {part!r}")
        M, G, K = _lin_full(model, speed, q, gravity)
        a, b = np.flatnonzero(free & sel), np.flatnonzero(free & ~sel)
        scale = max(np.max(np.abs(K)), np.max(np.abs(M)), 1.0)
        for A in (M, G, K):
            if b.size and a.size and np.max(np.abs(A[np.ix_(a, b)])) > 1e-9 * scale:
                raise ValueError("in-plane and out-of-plane coordinates are coupled in this "
                                 "configuration; use part='all'")
        free = free & sel
        act_free &= sel
    n_rigid = int(np.count_nonzero(act_free))
    return _frequencies_all(model, np.flatnonzero(free), speed, gravity, n_rigid, q)


# ------------------------------------------------------------------------------------------
# outputs (vectorised over time)
# ------------------------------------------------------------------------------------------

def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def kinematics(model: ExactModel, Q: np.ndarray, V: np.ndarray | None = None):
    """Frames of every coordinate's body for a trajectory (vectorised over time).

    Parameters
    ----------
    Q, V : (T, nv) coordinates and rates

    Returns
    -------
    R : (T, nv, 3, 3) orientations, p : (T, nv, 3) origins [m], w : (T, nv, 3) angular
    velocities [rad/s], pd : (T, nv, 3) origin velocities [m/s] (all in the frame of the root;
    w, pd None without V).  Equal to Pinocchio's ``forwardKinematics`` (tested).
    """
    T, nv = Q.shape
    R = np.empty((T, nv, 3, 3))
    p = np.empty((T, nv, 3))
    vel = V is not None
    w = np.empty((T, nv, 3)) if vel else None
    pd = np.empty((T, nv, 3)) if vel else None
    eye = np.broadcast_to(np.eye(3), (T, 3, 3))
    zero = np.zeros((T, 3))
    for i in range(nv):
        par = model.parent[i]
        if par < 0:
            Rp, pp = eye, zero
            wp, pdp = zero, zero
        else:
            Rp, pp = R[:, par], p[:, par]
            if vel:
                wp, pdp = w[:, par], pd[:, par]
        off = model.offset[i]
        arm = Rp[:, :, 0] * off
        p[:, i] = pp + arm
        a = model.axis[i]
        b, c = _OTHER[a]
        cs, sn = np.cos(Q[:, i])[:, None], np.sin(Q[:, i])[:, None]
        Ri = R[:, i]
        Ri[:, :, a] = Rp[:, :, a]
        Ri[:, :, b] = cs * Rp[:, :, b] + sn * Rp[:, :, c]
        Ri[:, :, c] = -sn * Rp[:, :, b] + cs * Rp[:, :, c]
        if vel:
            w[:, i] = wp + Rp[:, :, a] * V[:, i, None]
            pd[:, i] = pdp + (_cross(wp, arm) if off else 0.0)
    return R, p, w, pd


def _elements(model, R, p, w, pd, link: int):
    """Centres g, axes u, lengths, masses and (with rates) ġ, u̇ of link's rigid elements."""
    lk = model.links[link]
    jj = lk.element_joint
    ell = lk.element_length
    u = R[:, jj][..., 0]                              # (T, E, 3)
    g = p[:, jj] + u * (0.5 * ell)[None, :, None]
    mu = lk.mass_per_length * ell
    if w is None:
        return g, u, ell, mu, None, None
    ud = _cross(w[:, jj], u)
    gd = pd[:, jj] + ud * (0.5 * ell)[None, :, None]
    return g, u, ell, mu, gd, ud


def _second_moment(g, u, ell, mu, gd, ud, about_cm: bool):
    """In-plane S (T, 2, 2) (and Ṡ), mass centre c (T, 3) (and ċ)."""
    M = mu.sum()
    c = np.einsum("e,tei->ti", mu, g) / M
    S = np.einsum("e,tei,tej->tij", mu, g[..., :2], g[..., :2])
    S += np.einsum("e,tei,tej->tij", mu * ell**2 / 12.0, u[..., :2], u[..., :2])
    Sd = cd = None
    if gd is not None:
        cd = np.einsum("e,tei->ti", mu, gd) / M
        A = np.einsum("e,tei,tej->tij", mu, gd[..., :2], g[..., :2])
        A += np.einsum("e,tei,tej->tij", mu * ell**2 / 12.0, ud[..., :2], u[..., :2])
        Sd = A + A.transpose(0, 2, 1)
    if about_cm:
        S = S - M * np.einsum("ti,tj->tij", c[:, :2], c[:, :2])
        if gd is not None:
            B = M * np.einsum("ti,tj->tij", cd[:, :2], c[:, :2])
            Sd = Sd - B - B.transpose(0, 2, 1)
    return S, Sd, c, cd


def _principal_angle(S, Sd, ref):
    """θ = ½ atan2(2 S_xy, S_xx − S_yy) on the branch nearest ``ref``, and θ̇."""
    Nn = 2.0 * S[:, 0, 1]
    D = S[:, 0, 0] - S[:, 1, 1]
    th = 0.5 * np.arctan2(Nn, D)
    th = th + np.pi * np.round((ref - th) / np.pi)
    thd = None
    if Sd is not None:
        Nd = 2.0 * Sd[:, 0, 1]
        Dd = Sd[:, 0, 0] - Sd[:, 1, 1]
        thd = 0.5 * (D * Nd - Nn * Dd) / (Nn**2 + D**2)
    return th, thd


def _zero_psi(model, Q, V):
    if not model.base_rotation:
        return Q, V
    Q = Q.copy()
    Q[:, 0] = 0.0
    if V is not None:
        V = V.copy()
        V[:, 0] = 0.0
    return Q, V


def _material_moment(lk, g, u, ell, mu, gd, ud, s0: float):
    """v = ∫ m (s − s0) r ds over the link (T, 3) and v̇ (T, 3); exact on the rods.

    s is the material (arc-length) coordinate from the link's root; for an element with
    centre g, axis u, length ℓ, centre coordinate s_c: ∫ (s_c − s0 + σ)(g + σ u) m dσ
    = m ℓ ((s_c − s0) g + ℓ²/12 u)."""
    sc = np.cumsum(ell) - 0.5 * ell - s0
    a, b = mu * sc, mu * ell**2 / 12.0
    v = np.einsum("e,tei->ti", a, g) + np.einsum("e,tei->ti", b, u)
    vd = None
    if gd is not None:
        vd = np.einsum("e,tei->ti", a, gd) + np.einsum("e,tei->ti", b, ud)
    return v, vd


def frame_angles(model: ExactModel, Q: np.ndarray, V: np.ndarray | None = None,
                 definition: str = "material", clamped: tuple[bool, ...] = ()):
    """Body-frame angles of the links in F_ψ (module docstring) for a trajectory.

    Parameters
    ----------
    Q, V : (T, nv) coordinates and rates (V may be None)
    definition : "material" (the modal engine's: ∫ m x W dx = 0 with x the material
        coordinate; the default) or "principal" (the principal axis of the deformed link's
        in-plane second moment: ∫ X W dm = 0 with X the deformed along-axis coordinate)
    clamped : per link, True where the modal engine's functions are clamped at the root
        (clamped-free, clamped-loaded): that link's frame is its root tangent (a joint-tangent
        frame) with the origin at the joint, whatever ``definition``

    Returns
    -------
    theta (T, l) [rad], theta_dot (T, l) [rad/s] (None without V), origins o (T, l, 3),
    link tips (T, l, 3) [m] and the material moments v = ∫ m (s − s0) r ds (T, l, 3)
    [kg m²] (``definition="material"``; zeros otherwise), all in F_ψ
    """
    if definition not in ("material", "principal"):
        raise ValueError(f"definition: 'material' or 'principal', got {definition!r}")
    Qf, Vf = _zero_psi(model, Q, V)
    R, p, w, pd = kinematics(model, Qf, Vf)
    T = Q.shape[0]
    nl = len(model.links)
    th = np.empty((T, nl))
    thd = np.empty((T, nl)) if V is not None else None
    org = np.empty((T, nl, 3))
    tips = np.empty((T, nl, 3))
    vmom = np.zeros((T, nl, 3))
    ref = np.zeros(T)   # material root angle in the plane, for the branch
    refd = np.zeros(T) if V is not None else None
    for j, lk in enumerate(model.links):
        g, u, ell, mu, gd, ud = _elements(model, R, p, w, pd, j)
        root = p[:, lk.joint]
        tip = g[:, -1] + 0.5 * ell[-1] * u[:, -1]
        c = np.einsum("e,tei->ti", mu, g) / mu.sum()
        ref = ref + Q[:, lk.joint]
        if refd is not None:
            refd = refd + V[:, lk.joint]
        zs = lk.spring_index[lk.spring_axis == 2]
        if j < len(clamped) and clamped[j]:
            th[:, j] = ref
            if thd is not None:
                thd[:, j] = refd
            org[:, j] = root
            tips[:, j] = tip
            ref = ref + Q[:, zs].sum(axis=1)
            if refd is not None:
                refd = refd + V[:, zs].sum(axis=1)
            continue
        if definition == "material":
            # link 1: s from the pin (r from the pin = the origin); j ≥ 2: s from the
            # material midpoint (then ∫ m (s − s0) = 0 and the origin drops out)
            v, vd = _material_moment(lk, g, u, ell, mu, gd, ud, 0.0 if j == 0 else
                                     0.5 * lk.length)
            vmom[:, j] = v
            t = np.arctan2(v[:, 1], v[:, 0])
            th[:, j] = t + 2.0 * np.pi * np.round((ref - t) / (2.0 * np.pi))
            if thd is not None:
                thd[:, j] = ((v[:, 0] * vd[:, 1] - v[:, 1] * vd[:, 0])
                             / (v[:, 0]**2 + v[:, 1]**2))
        else:
            S, Sd, _, _ = _second_moment(g, u, ell, mu, gd, ud, about_cm=j > 0)
            chord = tip - root
            alpha = np.arctan2(chord[:, 1], chord[:, 0])
            alpha = alpha + 2 * np.pi * np.round((ref - alpha) / (2 * np.pi))
            th[:, j], tdj = _principal_angle(S, Sd, alpha)
            if thd is not None:
                thd[:, j] = tdj
        org[:, j] = 0.0 if j == 0 else c
        tips[:, j] = tip
        # material angle of the link's tip, about z in the plane (for the next branch)
        ref = ref + Q[:, zs].sum(axis=1)
        if refd is not None:
            refd = refd + V[:, zs].sum(axis=1)
    return th, thd, org, tips, vmom


def energies(model: ExactModel, Q: np.ndarray, V: np.ndarray) -> dict[str, np.ndarray]:
    """Kinetic, strain and gravity energy [J], each (T,), of a trajectory Q, V (T, nv)."""
    R, p, w, pd = kinematics(model, Q, V)
    return _energies(model, Q, R, p, w, pd, V)


def _rotor(model, V) -> np.ndarray | float:
    """½ Σ_j J_h,j q̇_j²: the hubs' (armature) kinetic energy."""
    if V is None or not model._armature:
        return 0.0
    return 0.5 * sum(J * V[:, a] ** 2 for a, J in model._armature)


def _kinetic(model, R, p, w, pd):
    jj = model.body_joint
    Rb = R[:, jj]
    ex = Rb[:, :, :, 0]
    wb = w[:, jj]
    vc = pd[:, jj] + _cross(wb, ex * model.body_com[None, :, None])
    wl = np.einsum("tbji,tbj->tbi", Rb, wb)
    return 0.5 * (np.einsum("b,tbi,tbi->t", model.body_mass, vc, vc)
                  + np.einsum("bi,tbi,tbi->t", model.body_inertia, wl, wl))


def _energies(model, Q, R, p, w, pd, V=None):
    jj = model.body_joint
    yc = p[:, jj, 1] + R[:, jj, 1, 0] * model.body_com[None, :]
    kin = _kinetic(model, R, p, w, pd) + _rotor(model, V)
    grav = model.gravity * (yc @ model.body_mass)
    strain = 0.5 * np.einsum("i,ti,ti->t", model.stiffness, Q, Q)
    return {"kinetic": kin, "potential_elastic": strain, "potential_gravity": grav}


def _across(th: np.ndarray, rel: np.ndarray) -> np.ndarray:
    """e2(θ) · rel in the plane: (T, l)."""
    return -np.sin(th) * rel[..., 0] + np.cos(th) * rel[..., 1]


def outputs(model: ExactModel, X: np.ndarray, clamped: tuple[bool, ...] = (),
            ) -> dict[str, np.ndarray]:
    """The log quantities of a recorded trajectory, with the modal engine's definitions.

    Parameters
    ----------
    X : (N, 2 nv) states (or (2 nv,) for one)

    Returns
    -------
    dict of arrays, time first: ``theta``, ``theta_dot``, ``q``, ``q_dot`` (N, p) [rad, rad/s];
    ``tip_deflection``, ``tip_deflection_out`` (N, l) [m]; ``tip_position`` (N, 3) [m];
    ``energy/kinetic``, ``energy/strain``, ``energy/gravity``, ``energy/vibration`` (N,) [J].
    Definitions: module docstring.
    """
    X = np.atleast_2d(np.asarray(X, float))
    nv = model.nv
    Q, V = X[:, :nv], X[:, nv:2 * nv]
    th, thd, org, tips, vmom = frame_angles(model, Q, V, clamped=clamped)
    rel = tips - org
    tip_in = _across(th, rel)
    tip_out = rel[..., 2]
    if any(clamped):   # joint-tangent frames: the tip in the root section's own (tilted) axes
        Rf = kinematics(model, *_zero_psi(model, Q, V))[0]
        for j, lk in enumerate(model.links):
            if j < len(clamped) and clamped[j]:
                Rr = Rf[:, lk.joint]
                tip_in[:, j] = np.einsum("ti,ti->t", rel[:, j], Rr[:, :, 1])
                tip_out[:, j] = np.einsum("ti,ti->t", rel[:, j], Rr[:, :, 2])
    # out of plane about the tilted mean line (frame turned about e2 by β, ∫ m s̄ W_z = 0)
    c_, s_ = np.cos(th), np.sin(th)
    along = c_ * rel[..., 0] + s_ * rel[..., 1]
    beta = np.arctan2(vmom[..., 2], c_ * vmom[..., 0] + s_ * vmom[..., 1])
    tip_out_mean = -np.sin(beta) * along + np.cos(beta) * tip_out
    thp = frame_angles(model, Q, None, definition="principal")[0]
    R, p, w, pd = kinematics(model, Q, V)
    last = model.links[-1]
    jl = last.element_joint[-1]
    tip_pos = p[:, jl] + R[:, jl, :, 0] * last.element_length[-1]
    E = _energies(model, Q, R, p, w, pd, V)
    act = model.actuated
    k_rel = relative_kinetic(mass_matrices(model, Q), V, act)
    if model.base_rotation:
        theta = np.concatenate([Q[:, :1], th], axis=1)
        theta_dot = np.concatenate([V[:, :1], thd], axis=1)
    else:
        theta, theta_dot = th, thd
    return {
        "theta": theta, "theta_dot": theta_dot,
        "q": Q[:, act].copy(), "q_dot": V[:, act].copy(),
        "tip_deflection": tip_in, "tip_deflection_out": tip_out, "tip_position": tip_pos,
        "tip_deflection_out_mean": tip_out_mean,
        "theta_principal": thp, "tip_deflection_principal": _across(thp, rel),
        **{k: v for k, v in energy_datasets(E["kinetic"], E["potential_elastic"],
                                            E["potential_gravity"], np.zeros(len(Q)),
                                            k_rel).items() if k != "energy/work"},
    }


def mass_matrices(model: ExactModel, Q: np.ndarray) -> np.ndarray:
    """M(α) (N, nv, nv) by Pinocchio's CRBA at the configurations Q (N, nv)."""
    pm = model.pin_model
    data = pm.createData()
    out = np.empty((len(Q), model.nv, model.nv))
    for i, q in enumerate(np.asarray(Q, float)):
        Mb = np.array(pin.crba(pm, data, np.ascontiguousarray(q)))
        out[i] = np.triu(Mb) + np.triu(Mb, 1).T
    return out
