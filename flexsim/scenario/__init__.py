"""Scenario files: YAML -> validated, frozen ``Scenario`` (SI units); ``--set`` overrides.

Validation happens here, once, at the boundary (DESIGN.md "Contracts"): any problem raises one
``ScenarioError`` naming the key, e.g. ``links[0].EI: must be > 0, got -3``.  Schema checks (types,
ranges, unknown keys) use pydantic in strict mode, so ``"3"`` is not silently read as 3 and NaN or
infinity are refused; checks that need the physics (the RK4 stability limit, which needs the
mode frequencies) are done by ``flexsim.build`` when the model is assembled.

Input rules (issues 13 and 14):

* YAML text -- scenario files, ``--set KEY=VALUE`` values, sweep values (``parse_scalar``) -- is
  read with ``Yaml12Loader``: the YAML 1.2 core schema.  ``1e-3``, ``1E3``, ``.5`` are numbers;
  ``010`` is the decimal 10 (``0o10`` is octal 8, ``0x1F`` hexadecimal); ``1:30`` and
  ``2020-01-02`` stay strings (no sexagesimal numbers, no dates); only ``true``/``false`` are
  booleans (``yes``, ``no``, ``on``, ``off`` are strings).  Only the core tags are constructed
  (``!!python/...``, ``!!binary``, ``!!timestamp`` are refused); aliases are allowed but a value
  whose expansion exceeds ``MAX_YAML_NODES`` nodes (an alias bomb) or refers to itself is refused.
* An unknown key is reported before anything else, with the closest valid key
  (``links[0].mass_per_lenght: unknown key; did you mean mass_per_length?``).
* Physical magnitudes have bounds (the keys page lists them) so that no product of them overflows;
  the number of steps is capped (``MAX_STEPS``) and the log must fit in memory.
* Table files (``input.file``, ``reference.file``) must lie under the scenario's folder (after
  ``..`` and symbolic links) unless ``allow_outside=True`` (``--allow-outside``); what a table may
  be (a regular file, its size) is checked by ``flexsim.scenario.tables`` when it is read.
"""

from __future__ import annotations

import difflib
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from flexsim.errors import ScenarioError, key_path, one_line
from flexsim.scenario.tables import inside_folder, read_regular_file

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
MAX_STEPS = 20_000_000                        # RK4 steps of one run
LOG_MEMORY_FRACTION = 0.5                     # of the available memory, for one run's log
MAX_SCENARIO_BYTES = 4 << 20                  # a scenario file: 4 MiB
MAX_YAML_NODES = 1_000_000                    # nodes of a YAML value with its aliases expanded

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
    shape: Literal["pinned-free", "clamped-free", "free-free", "clamped-loaded"] | None = Field(
        default=None, description="admissible functions; default clamped-loaded (joint-tangent "
                                  "frames) with model.orientation_constraints, else the "
                                  "paper's pinned-free (link 1), free-free (links 2, 3, ...)")
    modes_out: int = Field(default=0, ge=0, le=MAX_MODES,
                           description="out-of-plane elastic modes (z)")
    EI_out: float | None = Field(default=None, ge=MIN_EI, le=MAX_EI,
                                 description="out-of-plane bending stiffness [N m^2]")
    shape_out: Literal["pinned-free", "clamped-free", "free-free", "clamped-loaded"] | None = Field(
        default=None, description="out-of-plane admissible functions; default: shape")
    damping: float = Field(default=0.0, ge=0, lt=1, description="modal damping ratio ζ")
    GJ: float | None = Field(default=None, gt=0,
                             description="torsional stiffness [N m^2] (exact engine; default: "
                                         "rigid in torsion)")
    segments: int | None = Field(default=None, ge=1, le=400,
                                 description="rigid segments of the exact engine "
                                             "[default: model.segments]")


class PayloadSpec(_Strict):
    """Payload at the free end of the last link."""

    mass: float = Field(default=0.0, ge=0, le=MAX_PAYLOAD_MASS, description="point mass [kg]")
    inertia: float = Field(default=0.0, ge=0, le=MAX_PAYLOAD_INERTIA,
                           description="rotary inertia about the joint axis [kg m^2]")


class ModelSpec(_Strict):
    stiffening: bool = Field(default=True, description="centrifugal stiffening h_ab terms")
    softening: bool | None = Field(
        default=None, description="the m_ab θ̇² u u (softening) terms; default: same as stiffening")
    engine: Literal["modal", "exact"] = Field(
        default="modal", description="modal: the paper's reduced model; exact: geometrically "
                                     "exact links (rigid finite elements), the judge")
    segments: int | None = Field(default=None, ge=1, le=400,
                                 description="rigid segments per link of the exact engine "
                                             "[default: chosen for accuracy]")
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
    log_every: int = Field(default=1, ge=1, description="record every n-th step")


class InitialSpec(_Strict):
    theta: list[Angle] = Field(default_factory=lambda: [0.0], description="frame angles [rad]")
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


def check_tip_deflection(spec: ScenarioSpec) -> list[float] | None:
    """``initial.tip_deflection`` against the arm: one value per link, not with
    ``initial.modal``, zero on a link without in-plane modes.  Returns the values (None: the
    key is not given); raises ``ScenarioError("initial.tip_deflection", ...)``.  Called by the
    builders (``flexsim.build``, ``flexsim.build_chain.initial_state``)."""
    ini = spec.initial
    w = ini.tip_deflection
    if w is None:
        return None
    key = "initial.tip_deflection"
    if ini.modal is not None:
        raise ScenarioError(key, "give either initial.modal or initial.tip_deflection, not both")
    if len(w) != len(spec.links):
        raise ScenarioError(key, f"needs {len(spec.links)} value(s), one per link [m], got "
                                 f"{len(w)}")
    for j, (v, link) in enumerate(zip(w, spec.links)):
        if v != 0.0 and link.modes == 0:
            raise ScenarioError(key, f"link {j + 1} has no in-plane modes (links[{j}].modes = "
                                     "0): its tip deflection can only be 0")
    return list(w)


class InputSpec(_Strict):
    """A torque profile for a joint, or (``prescribe``) a law its angle follows (issue #6)."""

    profile: Literal["sine", "bang-bang", "versine", "table"] | None = Field(
        default=None, description="torque profile; with prescribe: rest-to-rest, the rigid "
                                  "trajectory of this profile")
    prescribe: Literal["spin-up", "rest-to-rest", "table"] | None = Field(
        default=None, description="kinematic driving: the joint angle follows this law and the "
                                  "log's torque is the drive torque (flexsim.drivers.prescribed)")
    omega_s: float | None = Field(default=None, gt=0, le=MAX_RATE,
                                   description="spin-up: final rate [rad/s]")
    t_s: float | None = Field(default=None, ge=MIN_TIME, le=MAX_TIME,
                               description="spin-up: duration T_s [s]")
    theta_final: float | None = Field(default=None, ge=-MAX_ANGLE, le=MAX_ANGLE,
                                       description="rest-to-rest target [rad]")
    maneuver_time: float | None = Field(default=None, ge=MIN_TIME, le=MAX_TIME,
                                         description="T [s]")
    amplitude: float | None = Field(default=None, ge=-MAX_TORQUE, le=MAX_TORQUE,
                                     description="A [N m], instead of theta_final")
    file: str | None = Field(default=None, description="table: CSV time [s], torque [N m]; "
                                                       "prescribe: time [s], angle [rad]; "
                                                       "under the scenario's folder")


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


class ControllerSpec(_Strict):
    law: Literal["pointwise-optimal", "computed-torque"]
    sample_time: float = Field(ge=MIN_TIME, le=MAX_TIME,
                               description="h [s], a multiple of simulation.dt")
    weights: WeightsSpec | None = None
    gains: GainsSpec | None = None
    model: Literal["rigid", "modal", "reduced", "top-row", "full"] = Field(
        default="rigid", description="control model: rigid (Eq. 23), modal (Eqs. 54, 61), "
                                     "reduced (Eq. 28), top-row (Eq. 29), full (Eq. 30)")
    feedback: Literal["joint", "frame"] = Field(
        default="frame", description="angle fed back: encoder q, or frame θ = q − u'(0) (Eq. 58)")
    modes: int | None = Field(default=None, ge=1, le=MAX_MODES,
                              description="modes extracted / in the modal model")
    delay_steps: int = Field(default=0, ge=0, le=100, description="samples of delay")
    predict: bool = Field(default=False, description="predict the state over the delay (Eq. 25)")
    noise_seed: int = Field(default=0, ge=0, description="seed of the sensor noise")


class ReferenceSpec(_Strict):
    shape: Literal["triangular-velocity", "rest-to-rest", "table"]
    start: float = Field(default=0.0, ge=-MAX_ANGLE, le=MAX_ANGLE, description="θ_a(0) [rad]")
    peak_rate: float | None = Field(default=None, gt=0, le=MAX_RATE,
                                    description="[rad/s], default 1.5")
    duration: float | None = Field(default=None, ge=MIN_TIME, le=MAX_TIME,
                                   description="[s], default 0.6")
    profile: Literal["sine", "bang-bang", "versine"] | None = None
    theta_final: float | None = Field(default=None, ge=-MAX_ANGLE, le=MAX_ANGLE,
                                       description="rest-to-rest angle [rad]")
    maneuver_time: float | None = Field(default=None, ge=MIN_TIME, le=MAX_TIME,
                                         description="T [s]")
    file: str | None = Field(default=None, description="table: CSV time, theta, theta_dot; "
                                                       "under the scenario's folder")


class SensorSpec(_Strict):
    kind: Literal["encoder", "slope", "deflection", "curvature"]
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


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the schema object, its YAML text after overrides, where it lives.

    ``allow_outside``: whether its tables may lie outside ``base_dir`` (as validated).
    """

    spec: ScenarioSpec
    text: str
    base_dir: Path
    name: str
    allow_outside: bool = False


# ---- YAML 1.2 (core schema) -------------------------------------------------------------------

_INT12 = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
_FLOAT12 = re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
                      r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$")
_BOOL12 = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
_NULL12 = re.compile(r"^(?:~|null|Null|NULL|)$")
_MERGE = re.compile(r"^(?:<<)$")

_TAG = "tag:yaml.org,2002:"
_CORE_TAGS = {_TAG + t for t in ("null", "bool", "int", "float", "str", "seq", "map", "merge")}


class Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader with the YAML 1.2 core schema's implicit scalars.

    ``1e-3``, ``1E3``, ``-2.5e-4``, ``.5`` are floats; ``010`` is 10 (decimal), ``0o10`` is 8,
    ``0x1F`` is 31; ``1:30``, ``1_000``, ``0b101``, ``2020-01-02`` and ``=`` are strings; only
    ``true``/``false`` (any of the three spellings) are booleans, ``yes``/``no``/``on``/``off`` are
    strings; ``~``, ``null`` and the empty value are null.  Merge keys (``<<``) are kept.  Only the
    core tags construct anything: ``!!python/...``, ``!!binary``, ``!!timestamp``, ``!!set`` ... are
    refused (a ``yaml.constructor.ConstructorError``), never executed.
    """


def _construct_int(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> int:
    text = loader.construct_scalar(node)
    if not isinstance(text, str) or not _INT12.match(text):
        raise yaml.constructor.ConstructorError(None, None, "not a YAML 1.2 integer",
                                                node.start_mark)
    if text.startswith("0o"):
        return int(text[2:], 8)
    if text.startswith("0x"):
        return int(text[2:], 16)
    return int(text, 10)  # (beyond 4300 digits: ValueError, reported by the callers)


def _construct_float(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> float:
    text = loader.construct_scalar(node)
    if not isinstance(text, str) or not (_FLOAT12.match(text) or _INT12.match(text)):
        raise yaml.constructor.ConstructorError(None, None, "not a YAML 1.2 number",
                                                node.start_mark)
    low = text.lower()
    if low.endswith(".inf"):
        return -math.inf if low.startswith("-") else math.inf
    if low == ".nan":
        return math.nan
    if _INT12.match(text) and text.startswith(("0o", "0x")):
        return float(_construct_int(loader, node))
    return float(text)


def _construct_bool(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> bool:
    text = loader.construct_scalar(node)
    if not isinstance(text, str) or not _BOOL12.match(text):
        raise yaml.constructor.ConstructorError(None, None, "not a YAML 1.2 boolean",
                                                node.start_mark)
    return text.lower() == "true"


Yaml12Loader.yaml_implicit_resolvers = {}
for _tag, _rx, _first in (("bool", _BOOL12, "tTfF"), ("int", _INT12, "-+0123456789"),
                          ("float", _FLOAT12, "-+0123456789."),
                          ("null", _NULL12, ["~", "n", "N", ""]), ("merge", _MERGE, "<")):
    Yaml12Loader.add_implicit_resolver(_TAG + _tag, _rx, list(_first))
Yaml12Loader.yaml_constructors = {k: v for k, v in yaml.SafeLoader.yaml_constructors.items()
                                  if k in _CORE_TAGS or k is None}
Yaml12Loader.add_constructor(_TAG + "int", _construct_int)
Yaml12Loader.add_constructor(_TAG + "float", _construct_float)
Yaml12Loader.add_constructor(_TAG + "bool", _construct_bool)


class Yaml12Dumper(yaml.SafeDumper):
    """Safe dumper that quotes every string a YAML 1.1 *or* a YAML 1.2 reader would take for
    something else (``'yes'``, ``'1:30'``, ``'0o10'``, ``'1e-3'``), so the text reads back the same
    with ``Yaml12Loader`` and with ``yaml.safe_load``."""


Yaml12Dumper.yaml_implicit_resolvers = {
    ch: list(rs) for ch, rs in yaml.SafeDumper.yaml_implicit_resolvers.items()}
for _ch, _rs in Yaml12Loader.yaml_implicit_resolvers.items():
    Yaml12Dumper.yaml_implicit_resolvers.setdefault(_ch, []).extend(_rs)


def dump_yaml(data: Any) -> str:
    """YAML text of plain data (block style, key order kept) that ``load_yaml_text`` reads back."""
    return yaml.dump(data, Dumper=Yaml12Dumper, sort_keys=False, allow_unicode=True)


def _expanded_size(obj: Any, limit: int) -> int:
    """Nodes of ``obj`` with every alias expanded (shared lists and mappings counted each time
    they are referred to), in time linear in the distinct nodes; stops past ``limit``.  A value
    that contains itself raises ``ValueError``."""
    size: dict[int, int] = {}
    active: set[int] = set()
    stack: list[tuple[Any, bool]] = [(obj, False)]
    while stack:
        node, done = stack.pop()
        if not isinstance(node, (list, dict)):
            continue
        i = id(node)
        children = list(node.keys()) + list(node.values()) if isinstance(node, dict) else node
        if done:
            active.discard(i)
            total = 1 + sum(size.get(id(c), 1) if isinstance(c, (list, dict)) else 1
                            for c in children)
            size[i] = min(total, limit + 1)
            continue
        if i in size:
            continue
        if i in active:
            raise ValueError("a value refers to itself")
        active.add(i)
        stack.append((node, True))
        for c in children:
            if isinstance(c, (list, dict)):
                if id(c) in active:
                    raise ValueError("a value refers to itself")
                if id(c) not in size:
                    stack.append((c, False))
    return size.get(id(obj), 1)


def load_yaml_text(text: str) -> Any:
    """Parse YAML text with ``Yaml12Loader``; refuse values too large once aliases are expanded.

    Raises ``yaml.YAMLError`` (malformed, or a refused tag), ``RecursionError`` (nesting too
    deep), ``ValueError`` (an integer beyond Python's 4300-digit limit, an alias bomb, a value
    that contains itself); callers turn these into ``ScenarioError``.
    """
    data = yaml.load(text, Loader=Yaml12Loader)  # noqa: S506 - a safe loader (core tags only)
    if _expanded_size(data, MAX_YAML_NODES) > MAX_YAML_NODES:
        raise ValueError(f"more than {MAX_YAML_NODES} values once its aliases are expanded")
    return data


def parse_scalar(text: str, key: str = "--vary") -> Any:
    """One value as written on the command line (``--set KEY=VALUE``, ``--vary a,b,c`` items):
    a YAML 1.2 scalar (``1e-3`` -> 0.001, ``010`` -> 10, ``1:30`` -> '1:30', ``yes`` -> 'yes') or a
    flow collection (``[1e-3, 2]``, ``{profile: sine}``); blank text is None.

    Every problem raises ``ScenarioError(key, ...)`` on one line.
    """
    if not text.strip():
        return None
    try:
        return load_yaml_text(text)
    except RecursionError:
        raise ScenarioError(key, "value nested too deeply") from None
    except ValueError as exc:
        raise ScenarioError(key, f"value is not usable ({str(exc).splitlines()[0][:80]})") \
            from None
    except yaml.YAMLError as exc:
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise ScenarioError(key, f"value {shown!r} is not valid YAML "
                                 f"({exc.__class__.__name__})") from None


# ---- errors -----------------------------------------------------------------------------------

_MESSAGES = {
    "extra_forbidden": "unknown key",
    "missing": "required key missing",
}


_MODEL_NAMES = {c.__name__ for c in list(globals().values())
                if isinstance(c, type) and issubclass(c, BaseModel)}


def _clean_loc(loc: tuple, keep_last: bool = False) -> tuple:
    """Drop pydantic's union-member tags ("InputSpec", "list[nullable[InputSpec]]") from a path
    (the last part, an unknown key as the user wrote it, is kept with ``keep_last``)."""
    def tag(p: Any) -> bool:
        return isinstance(p, str) and (p.startswith("function-") or "[" in p or p in _MODEL_NAMES)
    body = loc[:-1] if keep_last and loc else loc
    out = tuple(p for p in body if not tag(p))
    return out + (loc[-1],) if keep_last and loc else out


def _nested_model(annotation: Any) -> type[BaseModel] | None:
    import types
    import typing

    todo = [annotation]
    while todo:
        a = todo.pop(0)
        if isinstance(a, type) and issubclass(a, BaseModel):
            return a
        if typing.get_origin(a) in (typing.Union, types.UnionType, list, Annotated):
            todo.extend(typing.get_args(a))
    return None


def _model_at(loc: tuple) -> type[BaseModel] | None:
    """The schema model of the mapping at a (cleaned) location; None where there is none."""
    model: type[BaseModel] | None = ScenarioSpec
    for part in loc:
        if isinstance(part, int):
            continue
        if model is None or part not in model.model_fields:
            return None
        model = _nested_model(model.model_fields[part].annotation)
    return model


def _node_at(data: Any, loc: tuple) -> Any:
    node = data
    for part in loc:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def _suggest(name: Any, parent: tuple, errors: list, data: Any) -> str | None:
    """The valid key closest to an unknown ``name`` at ``parent`` (difflib), preferring keys the
    same mapping misses (the typo's real key) and keys it does not already hold."""
    model = _model_at(parent)
    if model is None or not isinstance(name, str):
        return None
    fields = list(model.model_fields)
    missing = [e["loc"][-1] for e in errors if e["type"] == "missing"
               and _clean_loc(e["loc"][:-1]) == parent and e["loc"][-1] in fields]
    held = _node_at(data, parent)
    free = [f for f in fields if not (isinstance(held, dict) and f in held)]
    for pool in (missing, free, fields):
        lower = {f.lower(): f for f in pool}
        hit = difflib.get_close_matches(name.lower(), list(lower), n=1)
        if hit:
            return lower[hit[0]]
    return None


def _format_pydantic(err: ValidationError, data: Any = None) -> ScenarioError:
    errors = err.errors()
    unknown = [e for e in errors if e["type"] == "extra_forbidden"]
    if unknown:  # an unknown key first: it is often the cause of the other errors (a typo)
        e = max(unknown, key=lambda x: len(x["loc"]))
        loc = _clean_loc(e["loc"], keep_last=True)
        hint = _suggest(loc[-1], loc[:-1], errors, data) if loc else None
        msg = _MESSAGES["extra_forbidden"] + (f"; did you mean {hint}?" if hint else "")
        return ScenarioError(key_path(loc), msg)
    # within a union, pydantic reports one error per member: the deepest names the real key
    e = max(errors, key=lambda x: len(x["loc"]))
    loc = _clean_loc(e["loc"])
    msg = _MESSAGES.get(e["type"], e["msg"][0].lower() + e["msg"][1:])
    if e["type"] not in _MESSAGES and "input" in e:
        inp = e["input"]
        shown = repr(inp) if not isinstance(inp, (dict, list)) else type(inp).__name__
        if len(shown) > 60:
            shown = shown[:57] + "..."
        msg += f", got {shown}"
    return ScenarioError(key_path(loc), msg)


def parse_override(item: str) -> tuple[str, Any]:
    """'links.0.EI=800' -> ('links.0.EI', 800.0); the value is read as a YAML 1.2 value
    (``parse_scalar``)."""
    if "=" not in item:
        raise ScenarioError("--set", f"expected KEY=VALUE, got {item!r}")
    key, _, value = item.partition("=")
    key = key.strip()
    if not key:
        raise ScenarioError("--set", f"empty key in {item!r}")
    return key, parse_scalar(value, key)


def apply_override(data: dict, key: str, value: Any) -> None:
    """Set ``data[key]`` for a dotted key (list items by index); missing mappings are created."""
    parts = key.split(".")
    node: Any = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        here = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            if not part.lstrip("-").isdigit():
                raise ScenarioError(here, f"{part!r} is not a list index")
            idx = int(part)
            if not 0 <= idx < len(node):
                raise ScenarioError(here, f"index {idx} out of range (the list has {len(node)})")
            if last:
                node[idx] = value
            else:
                node = node[idx]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                if node.get(part) is None:
                    node[part] = {}
                node = node[part]
        else:
            raise ScenarioError(here, "cannot set a key inside a scalar value")


def _read_yaml(path: Path) -> dict:
    """The mapping of a scenario file: a regular file of at most ``MAX_SCENARIO_BYTES`` (FIFOs,
    devices and folders are refused before reading), UTF-8, YAML 1.2 (``load_yaml_text``)."""
    raw = read_regular_file(Path(path), "scenario", MAX_SCENARIO_BYTES)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError("scenario", f"{one_line(path)} is not UTF-8 text") from None
    try:
        data = load_yaml_text(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or exc.__class__.__name__
        raise ScenarioError("scenario", f"malformed YAML{where}: {problem}") from None
    except RecursionError:
        raise ScenarioError("scenario", "nesting too deep to be a scenario") from None
    except ValueError as exc:  # an integer beyond Python's 4300-digit limit, an alias bomb
        raise ScenarioError("scenario", f"unreadable value: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise ScenarioError("scenario", f"top level must be a mapping of keys, got "
                                        f"{type(data).__name__}")
    return data


def _check_input(spec: ScenarioSpec) -> None:
    inp = spec.input
    if inp is None:
        return
    if inp.prescribe is not None:
        _check_prescribe(inp)
        return
    if inp.profile is None:
        raise ScenarioError("input.profile", "required (a torque profile), unless the input "
                                             "is a prescribed motion (prescribe: ...)")
    for k in ("omega_s", "t_s"):
        if getattr(inp, k) is not None:
            raise ScenarioError(f"input.{k}", "only used by prescribe: spin-up")
    if inp.profile == "table":
        if inp.file is None:
            raise ScenarioError("input.file", "required for profile 'table'")
        for k in ("theta_final", "amplitude", "maneuver_time"):
            if getattr(inp, k) is not None:
                raise ScenarioError(f"input.{k}", "not used by profile 'table' (the file gives "
                                                  "the torque)")
        return
    if inp.file is not None:
        raise ScenarioError("input.file", f"only used by profile 'table', not {inp.profile!r}")
    if inp.maneuver_time is None:
        raise ScenarioError("input.maneuver_time", f"required for profile {inp.profile!r}")
    if (inp.theta_final is None) == (inp.amplitude is None):
        raise ScenarioError("input.theta_final", "give exactly one of theta_final or amplitude")


_PRESCRIBE_KEYS = {
    "spin-up": ("omega_s", "t_s"),
    "rest-to-rest": ("profile", "theta_final", "maneuver_time"),
    "table": ("file",),
}


def _check_prescribe(inp: InputSpec) -> None:
    """Keys of a prescribed joint motion (issue #6): each law's required keys, nothing else."""
    law = inp.prescribe
    need = _PRESCRIBE_KEYS[law]
    for k in need:
        if getattr(inp, k) is None:
            raise ScenarioError(f"input.{k}", f"required for prescribe {law!r}")
    for k in ("profile", "omega_s", "t_s", "theta_final", "maneuver_time", "amplitude", "file"):
        if k not in need and getattr(inp, k) is not None:
            raise ScenarioError(f"input.{k}", f"not used by prescribe {law!r}")
    if law == "rest-to-rest" and inp.profile == "table":
        raise ScenarioError("input.profile", "rest-to-rest follows the rigid trajectory of sine, "
                                             "versine or bang-bang; for a table of angles use "
                                             "prescribe: table")


def _default_initial(spec: ScenarioSpec) -> ScenarioSpec:
    """Unset initial frame angles and rates default to zero for every link."""
    ini = spec.initial
    fill = {k: [0.0] * len(spec.links) for k in ("theta", "theta_dot")
            if k not in ini.model_fields_set}
    if not fill:
        return spec
    return spec.model_copy(update={"initial": ini.model_copy(update=fill)})


def one_input(spec: ScenarioSpec):
    """The scenario's ``input`` as one mapping where it drives one coordinate: a one-element
    ``input`` list on an arm with one actuated coordinate is its element (None: no input;
    a list stays a list on arms with several coordinates)."""
    inp = spec.input
    if isinstance(inp, list) and len(inp) == 1 and n_joints(spec) == 1:
        return inp[0]
    return inp


def n_joints(spec: ScenarioSpec) -> int:
    """Actuated coordinates: ψ (with base rotation) and one frame angle per link."""
    return len(spec.links) + (1 if spec.base_rotation else 0)


def _check_chain(spec: ScenarioSpec) -> None:
    """Cross-checks of the chain keys (issue #3)."""
    for j, link in enumerate(spec.links):
        if j == 0 and link.shape == "free-free":
            raise ScenarioError("links[0].shape", "free-free functions do not vanish at the pin "
                                                  "of link 1; use pinned-free or clamped-free")
        if j == 0 and link.shape_out == "free-free" and link.modes_out:
            raise ScenarioError("links[0].shape_out", "free-free functions do not vanish at the "
                                                      "pin of link 1")
        if link.modes_out and link.EI_out is None:
            raise ScenarioError(f"links[{j}].EI_out", "required when modes_out > 0")
    p = n_joints(spec)
    if isinstance(spec.input, list) and len(spec.input) != p:
        raise ScenarioError("input", f"the arm has {p} actuated coordinate(s)"
                                     f"{' (ψ first)' if spec.base_rotation else ''}; give one "
                                     f"profile (or null) per coordinate, got {len(spec.input)}")
    if isinstance(spec.input, InputSpec) and p > 1:
        raise ScenarioError("input", f"the arm has {p} actuated coordinates"
                                     f"{' (ψ first)' if spec.base_rotation else ''}; give a list "
                                     "of profiles, one per coordinate (null for none)")
    if spec.base_rotation and spec.plane == "horizontal" and "plane" in spec.model_fields_set:
        raise ScenarioError("plane", "with base_rotation the links move in a vertical plane; "
                                     "leave plane out or set it to vertical")


def _check_initial(spec: ScenarioSpec) -> None:
    n_joints = len(spec.links)
    n_modes = sum(link.modes + link.modes_out for link in spec.links)
    ini = spec.initial
    for key in ("theta", "theta_dot"):
        if len(getattr(ini, key)) != n_joints:
            raise ScenarioError(f"initial.{key}", f"needs {n_joints} value(s), one per frame "
                                                  f"angle, got {len(getattr(ini, key))}")
    for key in ("modal", "modal_dot"):
        v = getattr(ini, key)
        if v is not None and len(v) != n_modes:
            raise ScenarioError(f"initial.{key}", f"needs {n_modes} value(s), one per elastic "
                                                  f"mode, got {len(v)}")


def _check_control(spec: ScenarioSpec) -> None:
    """Cross-checks of the closed-loop keys (issue #4)."""
    c, ref = spec.controller, spec.reference
    for i, sen in enumerate(spec.sensors):
        if sen.link >= len(spec.links):
            raise ScenarioError(f"sensors[{i}].link", f"no link {sen.link}; there are "
                                                     f"{len(spec.links)} (0-based)")
        L = spec.links[sen.link].length
        if sen.kind == "encoder":
            if sen.at is not None:
                raise ScenarioError(f"sensors[{i}].at", "an encoder sits at the joint; "
                                                        "'at' is for distributed sensors")
            if any(s.kind == "encoder" and s.link == sen.link for s in spec.sensors[:i]):
                raise ScenarioError(f"sensors[{i}]", f"a second encoder on joint {sen.link}")
        else:
            if sen.at is None:
                raise ScenarioError(f"sensors[{i}].at", f"required for a {sen.kind} sensor")
            if not 0.0 <= sen.at <= L:
                raise ScenarioError(f"sensors[{i}].at", f"must lie on the link, 0 <= at <= "
                                                        f"{L:g} m, got {sen.at:g}")
            if sen.resolution is not None:
                raise ScenarioError(f"sensors[{i}].resolution", "only for an encoder")
    if c is None:
        if ref is not None:
            raise ScenarioError("reference", "only used with a controller")
        if spec.sensors:
            raise ScenarioError("sensors", "only used with a controller (closed-loop runs)")
        if spec.actuators:
            raise ScenarioError("actuators", "only used with a controller (model: full)")
        return
    if ref is None:
        raise ScenarioError("reference", "required when a controller is given")
    if spec.input is not None:
        raise ScenarioError("input", "a closed-loop run takes its torque from the controller; "
                                     "remove input or controller")
    dt = spec.simulation.dt
    if c.sample_time > spec.simulation.duration:
        raise ScenarioError("controller.sample_time", f"must not exceed simulation.duration "
                                                      f"({spec.simulation.duration:g} s), got "
                                                      f"{c.sample_time:g}")
    ratio = c.sample_time / dt
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * max(ratio, 1.0):
        raise ScenarioError("controller.sample_time", f"must be a whole multiple of "
                                                      f"simulation.dt ({dt:g} s), got "
                                                      f"{c.sample_time:g}")
    if c.law == "pointwise-optimal":
        if c.weights is None:
            raise ScenarioError("controller.weights", "required for law 'pointwise-optimal'")
        if c.gains is not None:
            raise ScenarioError("controller.gains", "only for law 'computed-torque' (the "
                                                    "pointwise-optimal gains follow from weights)")
        w = c.weights
        if w.position == 0 and w.velocity == 0:
            raise ScenarioError("controller.weights", "position or velocity must be > 0")
    else:
        if c.gains is None:
            raise ScenarioError("controller.gains", "required for law 'computed-torque'")
        if c.weights is not None:
            raise ScenarioError("controller.weights", "only for law 'pointwise-optimal'")
    for i, act in enumerate(spec.actuators):
        if act.link >= len(spec.links):
            raise ScenarioError(f"actuators[{i}].link", f"no link {act.link}; there are "
                                                       f"{len(spec.links)} (0-based)")
        L = spec.links[act.link].length
        if not 0.0 <= act.at <= L:
            raise ScenarioError(f"actuators[{i}].at", f"must lie on the link, 0 <= at <= "
                                                      f"{L:g} m, got {act.at:g}")
    if spec.actuators and c.model != "full":
        raise ScenarioError("actuators", "point torquers along the links are driven by the "
                                         "full model only (controller.model: full, Eq. 30)")
    n_dist = sum(s.kind != "encoder" for s in spec.sensors)
    if c.model == "modal" and c.modes is None:
        raise ScenarioError("controller.modes", "required for model 'modal'")
    if c.model == "rigid" and c.feedback == "joint" and c.modes is not None:
        raise ScenarioError("controller.modes", "not used by a rigid model with joint feedback")
    needs = c.model != "rigid" or c.feedback == "frame"
    if needs and n_dist == 0:
        what = (f"model {c.model!r}" if c.model != "rigid"
                else "feedback 'frame' (θ = q − u'(0))")
        raise ScenarioError("sensors", f"{what} needs distributed sensors (slope, deflection "
                                       "or curvature) to estimate the elastic motion")
    p = n_joints(spec)
    if isinstance(ref, list):
        if len(ref) != p:
            raise ScenarioError("reference", f"the arm has {p} actuated coordinate(s)"
                                             f"{' (ψ first)' if spec.base_rotation else ''}; "
                                             f"give one reference (or null) per coordinate, "
                                             f"got {len(ref)}")
        for i, item in enumerate(ref):
            if item is not None:
                _check_reference(item, f"reference[{i}]")
    else:
        if p > 1:
            raise ScenarioError("reference", f"the arm has {p} actuated coordinates"
                                             f"{' (ψ first)' if spec.base_rotation else ''}; "
                                             "give a list of references, one per coordinate "
                                             "(null holds the initial angle)")
        _check_reference(ref, "reference")


def _check_reference(ref: ReferenceSpec, key: str) -> None:
    """The keys each reference shape uses, and only those."""
    if ref.shape == "triangular-velocity":
        allowed = {"peak_rate", "duration"}
    elif ref.shape == "rest-to-rest":
        allowed = {"profile", "theta_final", "maneuver_time"}
        for k in ("profile", "theta_final", "maneuver_time"):
            if getattr(ref, k) is None:
                raise ScenarioError(f"{key}.{k}", "required for shape 'rest-to-rest'")
    else:
        allowed = {"file"}
        if ref.file is None:
            raise ScenarioError(f"{key}.file", "required for shape 'table'")
    for k in ("peak_rate", "duration", "profile", "theta_final", "maneuver_time", "file"):
        if k not in allowed and getattr(ref, k) is not None:
            raise ScenarioError(f"{key}.{k}", f"not used by shape {ref.shape!r}")


def _table_files(spec: ScenarioSpec) -> list[tuple[str, str]]:
    """(key, file) of every table the scenario reads: input.file, input[j].file, reference..."""
    out = []
    for top in ("input", "reference"):
        value = getattr(spec, top)
        items = list(enumerate(value)) if isinstance(value, list) else [(None, value)]
        for i, item in items:
            if item is not None and item.file is not None:
                out.append((f"{top}[{i}].file" if i is not None else f"{top}.file", item.file))
    return out


def _check_files(spec: ScenarioSpec, base_dir: Path, allow_outside: bool) -> None:
    """Tables lie under the scenario's folder (``..`` and symbolic links resolved), unless
    ``allow_outside``.  (That they are regular files of bounded size is checked on reading.)"""
    for key, file in _table_files(spec):
        if not file.strip() or "\x00" in file:
            raise ScenarioError(key, "must be a file name (relative to the scenario's folder)")
        if not allow_outside and not inside_folder(file, base_dir):
            raise ScenarioError(key, f"{one_line(file)} lies outside the scenario's folder "
                                     f"({one_line(base_dir)}); "
                                     "tables are read only from under it unless you pass "
                                     "--allow-outside (allow_outside=True)")


_MEMORY_CACHE: list[float] = []  # [monotonic time, bytes] of the last reading


def available_memory() -> int:
    """Bytes of memory this process may still use: MemAvailable, or the cgroup's limit if
    smaller; 4 GiB where neither can be read.  Read at most once a second (a sweep validates
    every case)."""
    import time

    now = time.monotonic()
    if _MEMORY_CACHE and now - _MEMORY_CACHE[0] < 1.0:
        return int(_MEMORY_CACHE[1])
    avail = _read_available_memory()
    _MEMORY_CACHE[:] = [now, avail]
    return avail


def _read_available_memory() -> int:
    avail = None
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError):
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, AttributeError):
            avail = 4 << 30
    try:
        cg = Path("/sys/fs/cgroup")
        limit = (cg / "memory.max").read_text().strip()
        if limit.isdigit():
            used = int((cg / "memory.current").read_text().strip())
            avail = min(avail, max(int(limit) - used, 0))
    except (OSError, ValueError):
        pass
    return int(avail)


def log_row_bytes(spec: ScenarioSpec) -> int:
    """A generous estimate of the memory one logged record takes while a run is made and
    written: the state (2n + 3 numbers, n coordinates), its rates and derived arrays, per link
    tip data, sensor readings, the rigid reference run."""
    n = (len(spec.links) + sum(link.modes + link.modes_out for link in spec.links)
         + (1 if spec.base_rotation else 0))
    floats = 4 * (2 * n + 3) + 16 * len(spec.links) + 4 * len(spec.sensors) + 32
    return 8 * floats


def _check_steps(spec: ScenarioSpec) -> None:
    """At most ``MAX_STEPS`` steps, and a log that fits in half the available memory: refused
    before any work, naming simulation.duration."""
    sim = spec.simulation
    if sim.dt > sim.duration:
        raise ScenarioError("simulation.dt", f"must not exceed simulation.duration "
                                             f"({sim.duration:g} s), got {sim.dt:g}")
    ratio = sim.duration / sim.dt
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        raise ScenarioError("simulation.duration", f"{sim.duration:g} s at dt = {sim.dt:g} s "
                                                   f"is {ratio:.3g} steps, more than the "
                                                   f"{MAX_STEPS:.3g} of one run; shorten the "
                                                   "duration or raise simulation.dt")
    rows = steps_for(sim.duration, sim.dt) // sim.log_every + 1
    need = rows * log_row_bytes(spec)
    avail = available_memory()
    if need > LOG_MEMORY_FRACTION * avail:
        raise ScenarioError("simulation.duration", f"the log would hold {rows:.3g} records, about "
                                                   f"{need / 2**20:.3g} MiB, more than "
                                                   f"{LOG_MEMORY_FRACTION:.0%} of the available "
                                                   f"memory ({avail / 2**20:.3g} MiB); shorten "
                                                   "the duration or raise simulation.log_every")


def _single_reference(spec: ScenarioSpec) -> ScenarioSpec:
    """On an arm with one actuated coordinate, a list of one reference is that reference (the
    single-link closed loop takes one).  (A list of one ``input`` stays a list: the builders
    unwrap it.)"""
    ref = spec.reference
    if n_joints(spec) == 1 and isinstance(ref, list) and len(ref) == 1:
        return spec.model_copy(update={"reference": ref[0]})
    return spec


def validate(data: dict, base_dir: Path, default_name: str, keep_text: bool = True,
             allow_outside: bool = False) -> Scenario:
    """Validate a scenario mapping (after overrides) into a ``Scenario``.

    ``keep_text=False`` skips the YAML dump of ``data`` (``Scenario.text`` is then ``""``): for
    callers that validate many variants and write no log of them (``flexsim sweep``).
    ``allow_outside=True`` lets tables (``input.file``, ``reference.file``) lie outside
    ``base_dir``; by default a path that resolves outside it is refused (``--allow-outside``).
    """
    try:
        spec = ScenarioSpec.model_validate(data)
    except ValidationError as exc:
        raise _format_pydantic(exc, data) from None
    spec = _default_initial(spec)
    _check_chain(spec)
    if isinstance(spec.input, list):
        for i, item in enumerate(spec.input):
            if item is None:
                continue
            try:
                _check_input(spec.model_copy(update={"input": item}))
            except ScenarioError as exc:
                raise ScenarioError(exc.key.replace("input", f"input[{i}]", 1),
                                    exc.message) from None
    else:
        _check_input(spec)
    _check_initial(spec)
    _check_control(spec)
    _check_steps(spec)
    _check_files(spec, Path(base_dir), allow_outside)
    spec = _single_reference(spec)
    text = dump_yaml(data) if keep_text else ""
    name = spec.name or default_name[:MAX_NAME]
    return Scenario(spec=spec, text=text, base_dir=base_dir, name=name,
                    allow_outside=allow_outside)


def load_scenario(path: str | Path, overrides: list[str] | tuple[str, ...] = (),
                  allow_outside: bool = False) -> Scenario:
    """Read, override and validate a scenario file.

    Parameters
    ----------
    path : YAML file (a regular file; YAML 1.2 scalars)
    overrides : ``KEY=VALUE`` strings, as ``flexsim run --set`` takes them
    allow_outside : let tables lie outside the scenario's folder (``--allow-outside``)
    """
    path = Path(path)
    data = _read_yaml(path)
    for item in overrides:
        apply_override(data, *parse_override(item))
    return validate(data, path.resolve().parent, path.stem, allow_outside=allow_outside)


def steps_for(duration: float, dt: float) -> int:
    """Number of RK4 steps: the simulated time is rounded up to a whole number of steps."""
    return max(1, math.ceil(duration / dt - 1e-9))
