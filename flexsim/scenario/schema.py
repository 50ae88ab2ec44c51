"""The scenario schema: bounds of the physical magnitudes and the pydantic models (strict mode).

Every mapping of a scenario file is a frozen pydantic model with ``extra="forbid"``: unknown keys
are refused, ``"3"`` is not read as 3, NaN and infinity are refused.  Two keys hold one of
several kinds of mapping, each with its own keys -- pydantic discriminated unions
(``VariantUnion``, a callable ``Discriminator`` over the raw mapping with ``Tag``s):

* ``input`` (``InputSpec``): ``prescribe`` (when given) picks a prescribed joint motion --
  ``SpinUpInput``, ``RestToRestInput``, ``PrescribedTableInput`` --, else ``profile`` a torque
  profile -- ``TorqueProfileInput`` (sine, bang-bang, versine: ``maneuver_time`` and exactly one
  of ``theta_final`` or ``amplitude``), ``TorqueTableInput``;
* ``reference`` (``ReferenceSpec``): ``shape`` picks ``TriangularVelocityReference``,
  ``RestToRestReference`` or ``TableReference``.

A member carries only its own keys: readers dispatch on the discriminator (``ref.shape``,
``inp.profile == "table"``) or ask ``getattr(inp, "prescribe", None)`` (a torque profile has no
``prescribe``); no member pretends to hold the keys of another.  A key of another member is
refused naming it (``input.omega_s: only used by prescribe: spin-up``);
``flexsim.scenario.messages`` turns pydantic's errors into one-line ``ScenarioError``s without
pydantic's member tags.  Checks that need several mappings (one input per joint, sensors on the
links, ...) are in ``flexsim.scenario.checks``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from flexsim.controllers.laws import LAWS
from flexsim.model.beam import SHAPES
from flexsim.model.sensor_kinds import SENSOR_KINDS

#: the admissible-function families (``flexsim.model.beam.SHAPE_DEFS``: one entry each)
ShapeName = Literal[SHAPES]

MAX_MODES = 50  # the shapes stay exact beyond, but RK4 would need dt < 2.8/ω_50 ≈ 4 µs

# Bounds of the physical magnitudes: wide enough for any arm, narrow enough that no product of
# them (inertias m L³, frequencies √(EI/m)/L², designed amplitudes θ I/T²) overflows a float.
MIN_LENGTH, MAX_LENGTH = 1e-6, 1e4            # [m]
MIN_MASS_PER_LENGTH, MAX_MASS_PER_LENGTH = 1e-9, 1e6  # [kg/m]
MIN_EI, MAX_EI = 1e-9, 1e15                   # [N m^2]
MAX_PAYLOAD_MASS, MAX_PAYLOAD_INERTIA = 1e9, 1e12  # [kg], [kg m^2]
MAX_GRAVITY = 1e3                             # [m/s^2]
MIN_TIME, MAX_TIME = 1e-9, 1e9                # [s]: dt, durations, maneuver and sample times
MAX_ANGLE = 1e6                               # [rad]
MAX_RATE = 1e4                                # [rad/s]
MAX_TORQUE = 1e15                             # [N m]
MAX_MODAL, MAX_MODAL_RATE = 1e6, 1e8          # [sqrt(kg) m], [sqrt(kg) m/s]
MAX_NOISE = 1e6                               # sensor noise std [rad, m or 1/m (per s)]
MIN_RESOLUTION, MAX_RESOLUTION = 1e-12, 1e3   # encoder step [rad]
MAX_WEIGHT = 1e15                             # controller weights and gains
MAX_NAME = 100                                # characters of ``name`` (it names output files)
MAX_STEPS = 20_000_000                        # RK4 steps of one run (exact engine: substeps)
MAX_LINKS = 50                                # links of one arm
MAX_COORDINATES = 400                         # generalized coordinates: angles and all modes

Angle = Annotated[float, Field(ge=-MAX_ANGLE, le=MAX_ANGLE)]
Rate = Annotated[float, Field(ge=-MAX_RATE, le=MAX_RATE)]
Modal = Annotated[float, Field(ge=-MAX_MODAL, le=MAX_MODAL)]
ModalRate = Annotated[float, Field(ge=-MAX_MODAL_RATE, le=MAX_MODAL_RATE)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


class LinkSpec(_Strict):
    """One link: a uniform Euler-Bernoulli beam."""

    length: float = Field(ge=MIN_LENGTH, le=MAX_LENGTH, description="L [m]")
    mass_per_length: float = Field(ge=MIN_MASS_PER_LENGTH, le=MAX_MASS_PER_LENGTH,
                                   description="m [kg/m]")
    EI: float = Field(ge=MIN_EI, le=MAX_EI, description="in-plane bending stiffness [N m^2]")
    modes: int = Field(default=3, ge=0, le=MAX_MODES, description="in-plane elastic modes")
    shape: ShapeName | None = Field(
        default=None, description="admissible functions; default clamped-loaded (joint-tangent "
                                  "frames) with model.orientation_constraints, else the "
                                  "paper's pinned-free (link 1), free-free (links 2, 3, ...)")
    modes_out: int = Field(default=0, ge=0, le=MAX_MODES,
                           description="out-of-plane elastic modes (z)")
    EI_out: float | None = Field(default=None, ge=MIN_EI, le=MAX_EI,
                                 description="out-of-plane bending stiffness [N m^2]")
    shape_out: ShapeName | None = Field(
        default=None, description="out-of-plane admissible functions; default: shape")
    damping: float = Field(default=0.0, ge=0, lt=1, description="modal damping ratio ζ")
    GJ: float | None = Field(default=None, ge=MIN_EI, le=MAX_EI,
                             description="torsional stiffness [N m^2] (exact engine; default: "
                                         "rigid in torsion)")
    segments: int | None = Field(default=None, ge=1, le=400,
                                 description="rigid segments of the exact engine "
                                             "[default: model.segments]")
    hub_inertia: float = Field(default=0.0, ge=0, le=MAX_PAYLOAD_INERTIA,
                               description="motor and gearbox inertia reflected to this "
                                           "link's joint: ½ J q_dot² on the joint's encoder "
                                           "angle [kg m^2]")
    joint_damping: float = Field(default=0.0, ge=0, le=MAX_WEIGHT,
                                 description="viscous friction of this link's joint, torque "
                                             "-c q_dot on the encoder rate [N m s/rad]")


class PayloadSpec(_Strict):
    """Payload at the free end of the last link."""

    mass: float = Field(default=0.0, ge=0, le=MAX_PAYLOAD_MASS, description="point mass [kg]")
    inertia: float = Field(default=0.0, ge=0, le=MAX_PAYLOAD_INERTIA,
                           description="rotary inertia about the payload's own axis parallel "
                                       "to the joint axes (z, normal to the plane of motion; "
                                       "it sits at the last link's free end) [kg m^2]")


class ToleranceSpec(_Strict):
    """The error flexsim accepts in an answer of the exact engine, the judge (issue 23)."""

    angle: float = Field(default=1e-3, gt=0, le=1.0,
                         description="joint (encoder) and frame angles [rad]")
    tip: float = Field(default=0.01, gt=0, le=1.0,
                       description="tip deflection and position, as a fraction of the peak tip "
                                   "deflection (at least 1e-4 of the arm length) [1]")


#: the values of ``model.engine``: ``modal`` (the modal engines, chosen from the model keys by
#: ``flexsim.scenario.kind.engine_name``), then each engine a scenario selects by its name
#: (``flexsim.build.ENGINES``)
MODEL_ENGINES = ("modal", "exact")


class ModelSpec(_Strict):
    stiffening: bool = Field(default=True, description="centrifugal stiffening h_ab terms")
    softening: bool | None = Field(
        default=None, description="the m_ab θ̇² u u (softening) terms; default: same as stiffening")
    engine: Literal[MODEL_ENGINES] = Field(
        default="modal", description="modal: substructure synthesis on admissible functions "
                                     "(the model keys below; defaults exact kinematics, full "
                                     "energy, orientation constraints; the paper's reduced "
                                     "model with second-order / quadratic / false); exact: "
                                     "geometrically exact links (rigid finite elements), the "
                                     "judge")
    segments: int | None = Field(default=None, ge=1, le=400,
                                 description="rigid segments per link of the exact engine "
                                             "[default: refined until model.tolerance is met]")
    max_segments: int = Field(default=64, ge=1, le=400,
                              description="exact engine: the finest segments per link the "
                                          "refinement may reach [count]")
    extrapolate: bool = Field(default=True,
                              description="exact engine: output the Richardson extrapolation "
                                          "of the finest two levels (false: the finest run)")
    tolerance: ToleranceSpec = Field(default_factory=ToleranceSpec,
                                     description="exact engine: the discretisation error it "
                                                 "must reach (model.tolerance.angle, .tip)")
    kinematics: Literal["exact", "second-order"] = Field(
        default="exact", description="modal engine's displacement field: exact (the modes "
                                     "rotate the cross-sections, the centre line integrated "
                                     "exactly) or second-order (the paper's Eq. 35)")
    kinetic_energy: Literal["full", "quadratic"] = Field(
        default="full", description="modal engine: the full kinetic energy, or the paper's "
                                    "truncation to quadratic order (Eq. 38)")
    orientation_constraints: bool = Field(
        default=True, description="modal engine: the joints pass every rotation of the "
                                  "previous link's end but the one about their axis (Eq. 13); "
                                  "false: the paper's simplification (below Eq. 49)")
    quadrature_panels: int | None = Field(
        default=None, ge=1, le=200, description="modal engine with exact kinematics or the "
                                                "full energy: Gauss panels (6 points) per link "
                                                "[default: modes + 1, at least 4]")


class SimulationSpec(_Strict):
    duration: float = Field(ge=MIN_TIME, le=MAX_TIME, description="simulated time [s]")
    dt: float = Field(ge=MIN_TIME, le=MAX_TIME, description="RK4 step [s]")
    log_every: int = Field(default=1, ge=1, le=MAX_STEPS, description="record every n-th step "
                                                                      "(a divisor of the steps)")
    estimates: bool = Field(default=True,
                            description="estimate the run's own errors from the modes and the "
                                        "time step (the run repeated with one mode fewer, a "
                                        "closed loop with one more, and at twice the step, "
                                        "half of it near RK4's limit; about 1.5-4x the run's "
                                        "time)")


class InitialSpec(_Strict):
    theta: list[Angle] = Field(default_factory=lambda: [0.0],
                               description="absolute frame angles of the links, each from the "
                                           "inertial x axis, counter-clockwise about z (not "
                                           "relative to the previous link) [rad]")
    theta_dot: list[Rate] = Field(default_factory=lambda: [0.0], description="[rad/s]")
    modal: list[Modal] | None = Field(default=None,
                                      description="modal coordinates u_a [sqrt(kg) m]")
    modal_dot: list[ModalRate] | None = Field(default=None,
                                              description="modal rates [sqrt(kg) m/s]")
    tip_deflection: list[Annotated[float, Field(ge=-MAX_LENGTH, le=MAX_LENGTH)]] | None = Field(
        default=None, description="in-plane tip deflection of each link [m], instead of modal: "
                                  "the link starts in the static shape of a tip force on it "
                                  "clamped at its root, w(x) ∝ 3x²L − x³, projected onto its "
                                  "modes and scaled to this tip deflection in its frame")
    psi: float = Field(default=0.0, ge=-MAX_ANGLE, le=MAX_ANGLE,
                       description="base angle ψ [rad] (base_rotation)")
    psi_dot: float = Field(default=0.0, ge=-MAX_RATE, le=MAX_RATE, description="[rad/s]")
    equilibrium: Literal["none", "static"] = Field(
        default="none", description="static: start in the static shape under gravity at the "
                                    "initial angles (K q = -gravity load), the holding torques "
                                    "reported; none: undeformed (or initial.modal)")


# ---- closed-loop control (issue #4): controller, reference, sensors ----------------------------


class WeightsSpec(_Strict):
    """One-step index of the pointwise-optimal law (Eq. 26): ½Q1 e_q² + ½Q2 e_v² + ½R a²."""

    position: float = Field(ge=0, le=MAX_WEIGHT, description="Q1 [1/rad^2]")
    velocity: float = Field(ge=0, le=MAX_WEIGHT, description="Q2 [s^2/rad^2]")
    effort: float = Field(default=0.0, ge=0, le=MAX_WEIGHT,
                          description="R [s^4/rad^2], on a = T/M'")


class GainsSpec(_Strict):
    """Computed-torque gains (Eq. 24)."""

    C1: float = Field(ge=0, le=MAX_WEIGHT, description="rate gain [1/s]")
    C2: float = Field(ge=0, le=MAX_WEIGHT, description="position gain [1/s^2]")


class DampingSpec(_Strict):
    """A damping layer added to the law's torque (issue 21): positive position feedback (PPF)
    of one distributed sensor, its static part under the applied torque removed."""

    kind: Literal["ppf"] = Field(description="positive position feedback")
    sensor: int = Field(ge=0, description="index into sensors (a slope, curvature or "
                                          "deflection sensor)")
    gain: float = Field(gt=0, lt=1, description="g [-]: the torque is g ξ / G_s, G_s the "
                                                "sensor's static reading per unit torque; "
                                                "g < 1 keeps the static stiffness positive")
    omega: float | None = Field(default=None, gt=0, le=1e6,
                                description="filter frequency ω_f [rad/s] (default: the "
                                            "plant's first free-joint frequency)")
    zeta: float = Field(default=0.5, gt=0, le=10, description="filter damping ratio ζ_f")
    static: bool = Field(default=True, description="remove the static part G_s T of the "
                                                   "reading")
    compensate: bool = Field(default=True, description="move the law's reference with the "
                                                       "rigid motion the PPF torque causes, so "
                                                       "that the law does not cancel it")
    washout: float | None = Field(default=None, gt=0, le=1e6,
                                  description="ω_w [rad/s] of that compensation's return to "
                                              "zero [default 0.1 omega]")


class LQGSpec(_Strict):
    """Weights of the discrete LQR and noise levels of the Kalman estimator of law ``lqg``
    (issue 21, ``flexsim.controllers.lqg``), on the linearised modal model at the start."""

    position: float = Field(gt=0, le=MAX_WEIGHT, description="Q on each frame angle error "
                                                             "[1/rad^2]")
    rate: float = Field(default=0.0, ge=0, le=MAX_WEIGHT,
                        description="Q on each frame rate error [s^2/rad^2]")
    modal: float = Field(default=0.0, ge=0, le=MAX_WEIGHT,
                         description="Q on each modal coordinate [1/(kg m^2)]")
    modal_rate: float = Field(default=0.0, ge=0, le=MAX_WEIGHT,
                              description="Q on each modal rate [s^2/(kg m^2)]")
    effort: float = Field(gt=0, le=MAX_WEIGHT, description="R on each joint torque "
                                                           "[1/(N m)^2]")
    process_noise: float = Field(default=1.0, gt=0, le=MAX_WEIGHT,
                                 description="std of a torque disturbance at each joint "
                                             "[N m], held over a sample")
    encoder_noise: float = Field(default=1e-4, gt=0, le=MAX_WEIGHT,
                                 description="std the estimator assumes for the encoders [rad]")
    sensor_noise: float = Field(default=1e-4, gt=0, le=MAX_WEIGHT,
                                description="std it assumes for the distributed readings "
                                            "[rad, m or 1/m]")


class ControllerSpec(_Strict):
    law: Literal[tuple(LAWS)]   # type: ignore[valid-type]  (flexsim.controllers.laws.LAWS)
    sample_time: float = Field(ge=MIN_TIME, le=MAX_TIME,
                               description="h [s], a multiple of simulation.dt")
    weights: WeightsSpec | None = None
    gains: GainsSpec | None = None
    model: Literal["rigid", "modal", "reduced", "top-row", "full"] = Field(
        default="rigid", description="control model: rigid (Eq. 23), modal (Eqs. 54, 61), "
                                     "reduced (Eq. 28), top-row (Eq. 29), full (Eq. 30)")
    feedback: Literal["joint", "encoder", "frame"] = Field(
        default="frame", description="angle fed back: encoder q (joint, encoder: the same), or "
                                     "frame θ = q − u'(0) (Eq. 58)")
    omega: float | None = Field(default=None, gt=0, le=1e6,
                                description="bandwidth ω [rad/s] of computed-torque (C1 = 2ζω, "
                                            "C2 = ω²) or pd (kp = J ω², kd = 2ζω J, J the rigid "
                                            "arm's joint inertia at the start)")
    zeta: float | None = Field(default=None, gt=0, le=100,
                               description="damping ratio ζ with omega [default 1]")
    kp: float | list[Annotated[float, Field(ge=0, le=MAX_WEIGHT)]] | None = Field(
        default=None, description="pd: position gain per joint [N m/rad]")
    kd: float | list[Annotated[float, Field(ge=0, le=MAX_WEIGHT)]] | None = Field(
        default=None, description="pd: rate gain per joint [N m s/rad]")
    feedforward: Literal["none", "rigid", "flexible"] = Field(
        default="rigid", description="pd: none, the rigid arm's inverse dynamics along the "
                                     "reference, or those plus the quasi-static lead that "
                                     "keeps each link's chord on its reference (issue 21); "
                                     "lqg: flexible puts the modal reference on the "
                                     "quasi-static shape of the move")
    damping: DampingSpec | None = Field(default=None, description="a damping layer added to "
                                                                  "the law (PPF)")
    lqg: LQGSpec | None = Field(default=None, description="law lqg: LQR weights and the "
                                                          "Kalman estimator's noise levels")

    @property
    def feedback_kind(self) -> str:
        """``joint`` or ``frame`` (``encoder`` is ``joint``)."""
        return "joint" if self.feedback == "encoder" else self.feedback
    modes: int | None = Field(default=None, ge=1, le=MAX_MODES,
                              description="modes extracted / in the modal model")
    delay_steps: int = Field(default=0, ge=0, le=100, description="samples of delay")
    predict: bool = Field(default=False, description="predict the state over the delay (Eq. 25)")
    noise_seed: int = Field(default=0, ge=0, description="seed of the sensor noise")


class SensorSpec(_Strict):
    kind: Literal[("encoder", *SENSOR_KINDS)]   # type: ignore[valid-type]  (the registry's)
    link: int = Field(default=0, ge=0, description="index into links (0-based)")
    at: float | None = Field(default=None, description="position from the link root [m]")
    noise: float = Field(default=0.0, ge=0, le=MAX_NOISE,
                         description="std of the reading [rad, m or 1/m]")
    rate_noise: float = Field(default=0.0, ge=0, le=MAX_NOISE,
                              description="std of its rate [.../s]")
    resolution: float | None = Field(default=None, ge=MIN_RESOLUTION, le=MAX_RESOLUTION,
                                     description="encoder step [rad]")


class ActuatorSpec(_Strict):
    """A point torquer on a link (the paper's third approach, Eq. 30): a moment about z."""

    link: int = Field(default=0, ge=0, description="index into links (0-based)")
    at: float = Field(description="position from the link root [m]")


# ---- discriminated unions: ``input`` and ``reference`` -----------------------------------------

_TAGS: set[str] = set()  # pydantic's names of the union members: never shown in a key path


def shown(value: Any) -> str:
    """A value as an error message shows it: its repr (60 characters at most), or the type of
    a mapping or list."""
    s = repr(value) if not isinstance(value, (dict, list)) else type(value).__name__
    return s if len(s) <= 60 else s[:57] + "..."


def _key_error(key: str, message: str) -> PydanticCustomError:
    """A schema error that names a key of the mapping being validated (``messages`` appends
    ``key`` to the error's location)."""
    return PydanticCustomError("scenario_key", "{message}", {"key": key, "message": message})


def _choice(key: str, allowed: tuple[str, ...], got: Any) -> PydanticCustomError:
    listed = ", ".join(repr(v) for v in allowed[:-1]) + f" or {allowed[-1]!r}"
    return _key_error(key, f"input should be {listed}, got {shown(got)}")


class Variant(_Strict):
    """A member of a discriminated union of scenario mappings (``VariantUnion``).

    ``variant`` names it on the keys page; ``label``, ``required`` and ``foreign`` word the
    errors of a mapping of this member: a key it needs that is missing (or null), a key of another
    member that it does not take.
    """

    variant: ClassVar[str] = ""
    foreign_first: ClassVar[tuple[str, ...]] = ()  # named before a missing key; others after

    @classmethod
    def label(cls, raw: dict) -> str:
        """``profile 'sine'``: the member as the messages name it (from the raw mapping)."""
        raise NotImplementedError

    @classmethod
    def required(cls, key: str, raw: dict) -> str:
        return f"required for {cls.label(raw)}"

    @classmethod
    def foreign(cls, key: str, raw: dict) -> str:
        return f"not used by {cls.label(raw)}"


class VariantUnion:
    """One discriminated union of scenario mappings: its members (pydantic ``Tag`` -> model), the
    callable that picks one from a raw mapping (a pydantic ``Discriminator``), and the key rules
    checked before the member validates the mapping.

    ``annotated`` is the type to use in a schema.  Before the member is validated, ``check``
    (a ``BeforeValidator``) refuses, naming the key: an invalid or missing discriminator
    (``pick(raw, strict=True)`` raises), a key the member needs that is missing or null
    (``required``), a key that only another member takes (``foreign``; those in the member's
    ``foreign_first`` before a missing one); a null key the member does not take is dropped (null
    is "not given").  A mapping with a key no member knows is passed on untouched:
    pydantic reports that key first, with the closest valid key.
    """

    def __init__(self, name: str, doc: str, keys: tuple[str, ...],
                 members: dict[str, type[Variant]],
                 pick: Callable[[dict, bool], str]) -> None:
        self.name, self.doc, self.keys, self.members, self._pick = name, doc, keys, members, pick
        fields = {k for m in members.values() for k in m.model_fields}
        assert fields == set(keys), (name, fields ^ set(keys))
        # per member, once: the keys it takes and those it requires (``check`` runs per case)
        self._key_set = frozenset(keys)
        self._fields = {m: frozenset(m.model_fields) for m in members.values()}
        self._required = {m: tuple(k for k, f in m.model_fields.items() if f.is_required())
                          for m in members.values()}
        _TAGS.update(members)
        tagged = tuple(Annotated[m, Tag(t)] for t, m in members.items())
        self.annotated = Annotated[Union[tagged], Discriminator(self.tag),  # noqa: UP007
                                   BeforeValidator(self.check), self]

    def tag(self, raw: Any) -> str:
        """The member of a raw mapping, or of a validated member (pydantic's serializer asks);
        any other value: the first member, which then reports it."""
        if isinstance(raw, dict):
            return self._pick(raw, False)
        tags = [t for t, m in self.members.items() if type(raw) is m]
        return tags[0] if tags else next(iter(self.members))

    def check(self, raw: Any) -> Any:
        if not isinstance(raw, dict) or not self._key_set.issuperset(raw):
            return raw
        model = self.members[self._pick(raw, True)]
        fields = self._fields[model]
        foreign = [k for k in self.keys if k not in fields and raw.get(k) is not None]
        for k in [k for k in foreign if k in model.foreign_first]:
            raise _key_error(k, model.foreign(k, raw))
        for k in self._required[model]:
            if raw.get(k) is None:
                raise _key_error(k, model.required(k, raw))
        for k in foreign:
            raise _key_error(k, model.foreign(k, raw))
        return {k: v for k, v in raw.items() if k in fields}

    def using(self, key: str) -> list[type[Variant]]:
        """The members that take ``key``."""
        return [m for m in self.members.values() if key in m.model_fields]


# ``input``: a torque profile (by ``profile``) or a prescribed motion (by ``prescribe``)

TORQUE_PROFILES = ("sine", "bang-bang", "versine", "table")
PRESCRIBE_LAWS = ("spin-up", "rest-to-rest", "table")
_RIGID_PROFILES = Literal["sine", "bang-bang", "versine"]
_FILE = "under the scenario's folder"


class _TorqueInput(Variant):
    @classmethod
    def label(cls, raw: dict) -> str:
        return f"profile {raw.get('profile')!r}"

    @classmethod
    def foreign(cls, key: str, raw: dict) -> str:
        if key in ("omega_s", "t_s"):
            return "only used by prescribe: spin-up"
        return super().foreign(key, raw)


class TorqueProfileInput(_TorqueInput):
    """A designed torque profile over ``maneuver_time``: of amplitude ``amplitude``, or of the
    amplitude that brings the rigid arm from rest to rest at ``theta_final``."""

    variant: ClassVar[str] = "profile: sine, bang-bang, versine"
    foreign_first: ClassVar[tuple[str, ...]] = ("omega_s", "t_s", "file")

    profile: _RIGID_PROFILES = Field(description="torque profile")
    theta_final: float | None = Field(default=None, ge=-MAX_ANGLE, le=MAX_ANGLE,
                                      description="rest-to-rest target: the absolute frame "
                                                  "angle at T, from the inertial x axis [rad]")
    maneuver_time: float = Field(ge=MIN_TIME, le=MAX_TIME, description="T [s]")
    amplitude: float | None = Field(default=None, ge=-MAX_TORQUE, le=MAX_TORQUE,
                                    description="A [N m], instead of theta_final")

    @classmethod
    def foreign(cls, key: str, raw: dict) -> str:
        if key == "file":
            return f"only used by profile 'table', not {raw.get('profile')!r}"
        return super().foreign(key, raw)

    @model_validator(mode="after")
    def _one_target(self) -> TorqueProfileInput:
        if (self.theta_final is None) == (self.amplitude is None):
            raise _key_error("theta_final", "give exactly one of theta_final or amplitude")
        return self


class TorqueTableInput(_TorqueInput):
    """A torque table: the torque interpolated linearly in time, zero after the last row."""

    variant: ClassVar[str] = "profile: table"
    foreign_first: ClassVar[tuple[str, ...]] = ("omega_s", "t_s")

    profile: Literal["table"] = Field(description="torque profile")
    file: str = Field(description="table: CSV time [s], torque [N m]")

    @classmethod
    def foreign(cls, key: str, raw: dict) -> str:
        if key in ("theta_final", "amplitude", "maneuver_time"):
            return "not used by profile 'table' (the file gives the torque)"
        return super().foreign(key, raw)


class _PrescribedInput(Variant):
    @classmethod
    def label(cls, raw: dict) -> str:
        return f"prescribe {raw.get('prescribe')!r}"


_PRESCRIBE_DOC = ("kinematic driving: the joint angle follows this law and the log's torque is "
                  "the drive torque (flexsim.drivers.prescribed)")


class SpinUpInput(_PrescribedInput):
    """Prescribed spin-up (Kane, Ryan & Banerjee 1987): the rate rises smoothly to ``omega_s``
    in ``t_s`` and is held after."""

    variant: ClassVar[str] = "prescribe: spin-up"

    prescribe: Literal["spin-up"] = Field(description=_PRESCRIBE_DOC)
    omega_s: float = Field(gt=0, le=MAX_RATE, description="spin-up: final rate [rad/s]")
    t_s: float = Field(ge=MIN_TIME, le=MAX_TIME, description="spin-up: duration T_s [s]")


class RestToRestInput(_PrescribedInput):
    """Prescribed rest-to-rest motion: the rigid trajectory of a designed torque profile."""

    variant: ClassVar[str] = "prescribe: rest-to-rest"

    prescribe: Literal["rest-to-rest"] = Field(description=_PRESCRIBE_DOC)
    profile: _RIGID_PROFILES = Field(description="with prescribe: rest-to-rest, the rigid "
                                                 "trajectory of this profile")
    theta_final: float = Field(ge=-MAX_ANGLE, le=MAX_ANGLE,
                               description="rest-to-rest target: the absolute frame angle at "
                                           "T, from the inertial x axis [rad]")
    maneuver_time: float = Field(ge=MIN_TIME, le=MAX_TIME, description="T [s]")

    @field_validator("profile", mode="before")
    @classmethod
    def _no_table(cls, v: Any) -> Any:
        if v == "table":
            raise PydanticCustomError(
                "scenario_rule", "rest-to-rest follows the rigid trajectory of sine, versine or "
                                 "bang-bang; for a table of angles use prescribe: table")
        return v


class PrescribedTableInput(_PrescribedInput):
    """A prescribed table of angles, interpolated by a not-a-knot cubic spline."""

    variant: ClassVar[str] = "prescribe: table"

    prescribe: Literal["table"] = Field(description=_PRESCRIBE_DOC)
    file: str = Field(description="prescribe: CSV time [s], angle [rad]")


def _input_member(raw: dict, strict: bool) -> str:
    """``prescribe`` (when given, not null) picks a prescribed law, else ``profile`` a torque
    profile.  ``strict``: raise for a missing or invalid one (else pick the first member of
    its kind, which reports the problem)."""
    law = raw.get("prescribe")
    if law is not None:
        if law in PRESCRIBE_LAWS:
            return f"prescribed {law}"
        if strict:
            raise _choice("prescribe", PRESCRIBE_LAWS, law)
        return f"prescribed {PRESCRIBE_LAWS[0]}"
    profile = raw.get("profile")
    if strict and profile is None:
        raise _key_error("profile", "required (a torque profile), unless the input is a "
                                    "prescribed motion (prescribe: ...)")
    if strict and profile not in TORQUE_PROFILES:
        raise _choice("profile", TORQUE_PROFILES, profile)
    return "torque table" if profile == "table" else "torque profile"


INPUT = VariantUnion(
    "input", "A torque profile for a joint, or (``prescribe``) a law its angle follows "
             "(issue #6). ``prescribe``, when given, picks the law; otherwise ``profile`` picks "
             "the torque profile. Tables (``file``) lie under the scenario's folder.",
    ("profile", "prescribe", "omega_s", "t_s", "theta_final", "maneuver_time", "amplitude",
     "file"),
    {"torque profile": TorqueProfileInput, "torque table": TorqueTableInput,
     "prescribed spin-up": SpinUpInput, "prescribed rest-to-rest": RestToRestInput,
     "prescribed table": PrescribedTableInput},
    _input_member)
InputSpec = INPUT.annotated
INPUT_VARIANTS = tuple(INPUT.members.values())
TORQUE_INPUTS = (TorqueProfileInput, TorqueTableInput)
PRESCRIBED_INPUTS = (SpinUpInput, RestToRestInput, PrescribedTableInput)


# ``reference``: the desired frame angle of a closed loop, by ``shape``

REFERENCE_SHAPES = ("triangular-velocity", "rest-to-rest", "table")


class ShaperSpec(_Strict):
    """Input shaping of a reference (issue 21, ``flexsim.controllers.shapers``)."""

    kind: Literal["zv", "zvd", "ei"] = Field(description="zero vibration, ZV-derivative or "
                                                         "extra insensitive (V = 5 %)")
    modes: list[Annotated[int, Field(ge=1, le=MAX_MODES)]] = Field(
        default_factory=lambda: [1], min_length=1,
        description="elastic modes of the plant to cancel (1 = lowest), one shaper each, "
                    "convolved")
    damping: float = Field(default=0.0, ge=0, lt=1, description="damping ratio ζ of the modes")
    joint: Literal["free", "locked", "loop"] = Field(
        default="free", description="design on the plant's frequencies with the joints free "
                                    "(torque driven) or locked, linearised at the start, or on "
                                    "the closed loop's own modes (frequency and damping of the "
                                    "linearised sampled loop, flexsim loop)")
    frequencies: list[Annotated[float, Field(gt=0, le=1e7)]] | None = Field(
        default=None, description="design frequencies [rad/s] instead of the plant's")


class _Reference(Variant):
    start: float = Field(default=0.0, ge=-MAX_ANGLE, le=MAX_ANGLE, description="θ_a(0) [rad]")
    shaper: ShaperSpec | None = Field(default=None, description="input shaper of this "
                                                                "reference")

    @classmethod
    def label(cls, raw: dict) -> str:
        return f"shape {raw.get('shape')!r}"


class TriangularVelocityReference(_Reference):
    """θ̇_a triangular: up to ``peak_rate`` at half of ``duration``, zero after it."""

    variant: ClassVar[str] = "shape: triangular-velocity"

    shape: Literal["triangular-velocity"]
    peak_rate: float | None = Field(default=None, gt=0, le=MAX_RATE,
                                    description="[rad/s], default 1.5")
    duration: float | None = Field(default=None, ge=MIN_TIME, le=MAX_TIME,
                                   description="[s], default 0.6")


class RestToRestReference(_Reference):
    """The rigid rest-to-rest trajectory of a designed torque profile."""

    variant: ClassVar[str] = "shape: rest-to-rest"

    shape: Literal["rest-to-rest"]
    profile: _RIGID_PROFILES
    theta_final: float = Field(ge=-MAX_ANGLE, le=MAX_ANGLE, description="rest-to-rest angle [rad]")
    maneuver_time: float = Field(ge=MIN_TIME, le=MAX_TIME, description="T [s]")


class TableReference(_Reference):
    """A table of time, θ_a, θ̇_a."""

    variant: ClassVar[str] = "shape: table"

    shape: Literal["table"]
    file: str = Field(description=f"table: CSV time, theta, theta_dot; {_FILE}")


def _reference_member(raw: dict, strict: bool) -> str:
    shape = raw.get("shape")
    if shape in REFERENCE_SHAPES:
        return f"reference {shape}"
    if strict:
        raise (_key_error("shape", "required key missing") if shape is None
               else _choice("shape", REFERENCE_SHAPES, shape))
    return f"reference {REFERENCE_SHAPES[0]}"


REFERENCE = VariantUnion(
    "reference", "The desired frame angle θ_a(t) of a closed-loop run; ``shape`` picks it.",
    ("shape", "start", "peak_rate", "duration", "profile", "theta_final", "maneuver_time",
     "file", "shaper"),
    {"reference triangular-velocity": TriangularVelocityReference,
     "reference rest-to-rest": RestToRestReference, "reference table": TableReference},
    _reference_member)
ReferenceSpec = REFERENCE.annotated
REFERENCE_VARIANTS = tuple(REFERENCE.members.values())


class ScenarioSpec(_Strict):
    name: str | None = Field(default=None, max_length=MAX_NAME)
    description: str | None = None
    source: str | None = Field(default=None, description="figure or table reproduced")
    links: list[LinkSpec] = Field(min_length=1)
    model: ModelSpec = Field(default_factory=ModelSpec)
    gravity: float = Field(default=0.0, ge=0, le=MAX_GRAVITY, description="[m/s^2]")
    base_rotation: bool = Field(default=False, description="base angle ψ about the vertical")
    plane: Literal["horizontal", "vertical"] = Field(
        default="horizontal", description="plane of the links when there is no base rotation")
    payload: PayloadSpec | None = None
    simulation: SimulationSpec
    initial: InitialSpec = Field(default_factory=InitialSpec)
    input: InputSpec | list[InputSpec | None] | None = None
    controller: ControllerSpec | None = None
    reference: ReferenceSpec | list[ReferenceSpec | None] | None = Field(
        default=None, description="desired frame angle; a list: one per actuated coordinate "
                                  "(ψ first), null holds the initial angle")
    sensors: list[SensorSpec] = Field(default_factory=list)
    actuators: list[ActuatorSpec] = Field(
        default_factory=list, description="point torquers along the links (Eq. 30)")


def n_joints(spec: ScenarioSpec) -> int:
    """Actuated coordinates: ψ (with base rotation) and one frame angle per link."""
    return len(spec.links) + (1 if spec.base_rotation else 0)


def one_input(spec: ScenarioSpec) -> Any:
    """The scenario's ``input`` as one mapping where it drives one coordinate: a one-element
    ``input`` list on an arm with one actuated coordinate is its element (None: no input;
    a list stays a list on arms with several coordinates)."""
    inp = spec.input
    if isinstance(inp, list) and len(inp) == 1 and n_joints(spec) == 1:
        return inp[0]
    return inp


MODEL_NAMES = frozenset(c.__name__ for c in list(globals().values())
                        if isinstance(c, type) and issubclass(c, BaseModel))
TAGS = frozenset(_TAGS)
