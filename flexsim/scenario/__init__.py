"""Scenario files: YAML -> validated, frozen ``Scenario`` (SI units); ``--set`` overrides.

Validation happens once, at the boundary (DESIGN.md "Contracts"): any problem raises one
``ScenarioError`` naming the key, e.g. ``links[0].EI: must be > 0, got -3``.  The package:

``yaml12``    YAML 1.2 core-schema reading and writing (``Yaml12Loader``, ``load_yaml_text``,
              ``parse_scalar``, ``dump_yaml``; the alias-expansion cap ``MAX_YAML_NODES``)
``schema``    bounds of the physical magnitudes and the pydantic models (strict mode), with the
              discriminated unions of ``input`` (by ``prescribe``, else ``profile``) and
              ``reference`` (by ``shape``)
``messages``  pydantic's errors -> one-line ``ScenarioError`` (unknown keys first, with "did you
              mean"; no pydantic member names in key paths)
``checks``    cross-checks that need several keys (one input per joint, the closed-loop keys, ...)
``loader``    ``Scenario``, ``validate``, ``load_scenario``, overrides (``--set``), ``steps_for``,
              the step and memory caps
``tables``    reading table files (regular files, bounded size, under the scenario's folder)

Input rules (issues 13 and 14): YAML 1.2 scalars (``1e-3`` is a number, ``010`` is ten, ``yes``
is a string), only the core tags, alias bombs refused; an unknown key is reported before anything
else, with the closest valid key; physical magnitudes have bounds (the keys page lists them);
the number of steps is capped and the log must fit in memory; tables lie under the scenario's
folder unless ``allow_outside=True`` (``--allow-outside``).

Importing this package imports pydantic, PyYAML and (through ``tables``) numpy; not scipy or
numba.
"""

from flexsim.scenario.checks import check_tip_deflection
from flexsim.scenario.loader import (
    LOG_MEMORY_FRACTION,
    MAX_SCENARIO_BYTES,
    Scenario,
    _read_yaml,
    apply_override,
    available_memory,
    load_scenario,
    log_row_bytes,
    normalize_key,
    parse_override,
    steps_for,
    validate,
    with_overrides,
)
from flexsim.scenario.messages import format_validation_error
from flexsim.scenario.schema import (
    INPUT_VARIANTS,
    MAX_ANGLE,
    MAX_EI,
    MAX_GRAVITY,
    MAX_LENGTH,
    MAX_MASS_PER_LENGTH,
    MAX_MODAL,
    MAX_MODAL_RATE,
    MAX_MODES,
    MAX_NAME,
    MAX_NOISE,
    MAX_PAYLOAD_INERTIA,
    MAX_PAYLOAD_MASS,
    MAX_RATE,
    MAX_RESOLUTION,
    MAX_STEPS,
    MAX_TIME,
    MAX_TORQUE,
    MAX_WEIGHT,
    MIN_EI,
    MIN_LENGTH,
    MIN_MASS_PER_LENGTH,
    MIN_RESOLUTION,
    MIN_TIME,
    PRESCRIBED_INPUTS,
    REFERENCE_VARIANTS,
    TORQUE_INPUTS,
    ActuatorSpec,
    ControllerSpec,
    GainsSpec,
    InitialSpec,
    InputSpec,
    LinkSpec,
    ModelSpec,
    PayloadSpec,
    PrescribedTableInput,
    ReferenceSpec,
    RestToRestInput,
    RestToRestReference,
    ScenarioSpec,
    SensorSpec,
    SimulationSpec,
    SpinUpInput,
    TableReference,
    TorqueProfileInput,
    TorqueTableInput,
    TriangularVelocityReference,
    WeightsSpec,
    n_joints,
    one_input,
)
from flexsim.scenario.yaml12 import (
    MAX_YAML_NODES,
    Yaml12Dumper,
    Yaml12Loader,
    dump_yaml,
    load_yaml_text,
    parse_scalar,
)

__all__ = [
    "INPUT_VARIANTS", "LOG_MEMORY_FRACTION", "MAX_ANGLE", "MAX_EI", "MAX_GRAVITY", "MAX_LENGTH",
    "MAX_MASS_PER_LENGTH", "MAX_MODAL", "MAX_MODAL_RATE", "MAX_MODES", "MAX_NAME", "MAX_NOISE",
    "MAX_PAYLOAD_INERTIA", "MAX_PAYLOAD_MASS", "MAX_RATE", "MAX_RESOLUTION",
    "MAX_SCENARIO_BYTES", "MAX_STEPS", "MAX_TIME", "MAX_TORQUE", "MAX_WEIGHT", "MAX_YAML_NODES",
    "MIN_EI", "MIN_LENGTH", "MIN_MASS_PER_LENGTH", "MIN_RESOLUTION", "MIN_TIME",
    "PRESCRIBED_INPUTS", "REFERENCE_VARIANTS", "TORQUE_INPUTS", "ActuatorSpec", "ControllerSpec",
    "GainsSpec", "InitialSpec", "InputSpec", "LinkSpec", "ModelSpec", "PayloadSpec",
    "PrescribedTableInput", "ReferenceSpec", "RestToRestInput", "RestToRestReference",
    "Scenario", "ScenarioSpec", "SensorSpec", "SimulationSpec", "SpinUpInput", "TableReference",
    "TorqueProfileInput", "TorqueTableInput", "TriangularVelocityReference", "WeightsSpec",
    "Yaml12Dumper", "Yaml12Loader", "_read_yaml", "apply_override", "available_memory",
    "check_tip_deflection", "dump_yaml", "format_validation_error", "load_scenario",
    "load_yaml_text", "log_row_bytes", "n_joints", "normalize_key", "one_input", "parse_override",
    "parse_scalar", "steps_for", "validate", "with_overrides",
]
