"""Scenario files: YAML -> validated, frozen ``Scenario`` (SI units); ``--set`` overrides.

Validation happens here, once, at the boundary (DESIGN.md "Contracts"): any problem raises one
``ScenarioError`` naming the key, e.g. ``links[0].EI: must be > 0, got -3``.  ``validate`` runs
the schema (``flexsim.scenario.schema``, pydantic in strict mode; its errors worded by
``flexsim.scenario.messages``), then the cross-checks (``flexsim.scenario.checks``), then the
size of the run: at most ``MAX_STEPS`` steps, and a log that fits in memory.  Checks that need the
physics (the RK4 stability limit, which needs the mode frequencies) are done by ``flexsim.build``
when the model is assembled.

A scenario file is a regular file of at most ``MAX_SCENARIO_BYTES``, UTF-8, YAML 1.2
(``flexsim.scenario.yaml12``).  Table files (``input.file``, ``reference.file``) must lie under
the scenario's folder (after ``..`` and symbolic links) unless ``allow_outside=True``
(``--allow-outside``); what a table may be (a regular file, its size) is checked by
``flexsim.scenario.tables`` when it is read.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from flexsim.errors import ScenarioError, one_line
from flexsim.scenario.checks import check_chain, check_control, check_files, check_initial
from flexsim.scenario.messages import format_validation_error
from flexsim.scenario.schema import MAX_LINKS, MAX_NAME, MAX_STEPS, ScenarioSpec, n_joints
from flexsim.scenario.tables import read_regular_file
from flexsim.scenario.yaml12 import dump_yaml, load_yaml_text, parse_scalar

LOG_MEMORY_FRACTION = 0.5                     # of the available memory, for one run's log
MAX_SCENARIO_BYTES = 4 << 20                  # a scenario file: 4 MiB


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the schema object, its YAML text after overrides, where it lives.

    ``allow_outside``: whether its tables may lie outside ``base_dir`` (as validated).
    ``path``: the YAML file it was read from (``load_scenario``), None for one built in memory;
    the output policy refuses to write over it.
    """

    spec: ScenarioSpec
    text: str
    base_dir: Path
    name: str
    allow_outside: bool = False
    path: Path | None = None


_INDEX = re.compile(r"\[\s*(-?\d+)\s*\]")


def normalize_key(key: str, option: str = "--set") -> str:
    """A scenario path in either form the messages and docs use, as the dotted form:
    ``links[0].EI`` and ``links.0.EI`` -> ``links.0.EI``, ``input[1].amplitude`` ->
    ``input.1.amplitude``; a bracket that is not ``[<integer>]`` is an error naming it."""
    key = key.strip()
    dotted = _INDEX.sub(lambda m: "." + m.group(1), key)
    if "[" in dotted or "]" in dotted:
        raise ScenarioError(option, f"bad key {key!r}: a list index is written [0] or .0")
    return dotted[1:] if dotted.startswith(".") and key.startswith("[") else dotted


def parse_override(item: str) -> tuple[str, Any]:
    """'links.0.EI=800' (or 'links[0].EI=800') -> ('links.0.EI', 800.0); the value is read
    as a YAML 1.2 value (``parse_scalar``)."""
    if not isinstance(item, str):
        raise ScenarioError("--set", f"expected a KEY=VALUE string, got {type(item).__name__} "
                                     f"{item!r}"[:200])
    if "=" not in item:
        raise ScenarioError("--set", f"expected KEY=VALUE, got {item!r}")
    key, _, value = item.partition("=")
    key = normalize_key(key)
    if not key:
        raise ScenarioError("--set", f"empty key in {item!r}")
    return key, parse_scalar(value, key)


def is_index(part: str) -> bool:
    """Whether a key part is a list index: ASCII digits (``²``, ``①``, ``٣`` are not), an
    optional leading minus (refused as out of range)."""
    body = part[1:] if part.startswith("-") else part
    return body.isascii() and body.isdigit() and len(body) <= 18


def apply_override(data: dict, key: str, value: Any) -> None:
    """Set ``data[key]`` for a dotted key (list items by index); missing mappings are created."""
    parts = key.split(".")
    node: Any = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        here = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            if not is_index(part):
                raise ScenarioError(here, f"{part!r} is not a list index (ASCII digits)")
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


def _default_initial(data: dict) -> dict:
    """Unset initial frame angles and rates default to zero for every link: the mapping to
    validate, with ``initial.theta`` / ``initial.theta_dot`` filled in where absent (a
    mapping, or ``initial`` absent; anything else is left to validation).  Filled in the data,
    not by copying the validated model (two ``model_copy`` calls: a third of a sweep's
    per-case planning); the fields count as set either way."""
    links = data.get("links")
    ini = data.get("initial", {})
    if not isinstance(links, list) or not isinstance(ini, dict):
        return data
    fill = {k: [0.0] * len(links) for k in ("theta", "theta_dot") if k not in ini}
    if not fill:
        return data
    return {**data, "initial": {**ini, **fill}}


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
    n_steps = steps_for(sim.duration, sim.dt)
    if sim.log_every > n_steps or n_steps % sim.log_every:
        divisors = [d for d in range(1, min(n_steps, 10_000) + 1) if n_steps % d == 0]
        near = min(divisors, key=lambda d: (abs(d - sim.log_every), d))
        raise ScenarioError("simulation.log_every", f"{sim.log_every} does not divide the "
                                                    f"{n_steps} steps of the run, so its last "
                                                    "step would not be logged (and the summary "
                                                    "would end early); give a divisor, e.g. "
                                                    f"{near}")
    rows = n_steps // sim.log_every + 1
    need = rows * log_row_bytes(spec)
    avail = available_memory()
    if need > LOG_MEMORY_FRACTION * avail:
        raise ScenarioError("simulation.duration", f"the log would hold {rows:.3g} records, about "
                                                   f"{need / 2**20:.3g} MiB, more than "
                                                   f"{LOG_MEMORY_FRACTION:.0%} of the available "
                                                   f"memory ({avail / 2**20:.3g} MiB); shorten "
                                                   "the duration or raise simulation.log_every")


#: the shortest maneuver, in steps: RK4 samples the torque at t, t + dt/2 and t + dt, so a
#: profile shorter than two steps falls between the samples (θ(T) = 0 without a word)
MIN_MANEUVER_STEPS = 2


def _check_maneuver_times(spec: ScenarioSpec) -> None:
    """``maneuver_time`` of every input and reference at least ``MIN_MANEUVER_STEPS`` steps."""
    dt = spec.simulation.dt
    for field in ("input", "reference"):
        items = getattr(spec, field, None)
        many = isinstance(items, list)
        for i, item in enumerate(items if many else [items]):
            T = getattr(item, "maneuver_time", None)
            if T is not None and T < MIN_MANEUVER_STEPS * dt * (1 - 1e-9):
                key = f"{field}[{i}].maneuver_time" if many else f"{field}.maneuver_time"
                raise ScenarioError(key, f"{T:g} s is shorter than {MIN_MANEUVER_STEPS} steps "
                                         f"of dt = {dt:g} s: the integrator would not see the "
                                         "maneuver; lengthen it or lower simulation.dt")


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
    links = data.get("links") if isinstance(data, dict) else None
    if isinstance(links, list) and len(links) > MAX_LINKS:   # before 3,000 links are validated
        raise ScenarioError("links", f"at most {MAX_LINKS} links, got {len(links)}")
    filled = _default_initial(data)
    try:
        spec = ScenarioSpec.model_validate(filled)
    except ValidationError as exc:
        raise format_validation_error(exc, filled) from None
    check_chain(spec)
    check_initial(spec)
    check_control(spec)
    _check_steps(spec)
    _check_maneuver_times(spec)
    check_files(spec, Path(base_dir), allow_outside)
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
    sc = validate(data, path.resolve().parent, path.stem, allow_outside=allow_outside)
    return dataclasses.replace(sc, path=path)


def with_overrides(scenario: Scenario, overrides: list[str] | tuple[str, ...],
                   keep_text: bool = True) -> Scenario:
    """A validated scenario with ``KEY=VALUE`` overrides applied to its text (the variants
    that estimate a run's own errors: fewer modes, twice the step, half the segments).
    ``keep_text=False``: the variant's ``text`` is empty (a variant whose log nobody writes
    and that derives no variant of its own; ``validate``)."""
    data = copy.deepcopy(_parsed_text(scenario.text)) if scenario.text else None
    if not isinstance(data, dict):
        raise ScenarioError("scenario", "no scenario text to derive a variant from")
    for item in overrides:
        apply_override(data, *parse_override(item))
    return validate(data, scenario.base_dir, scenario.name, keep_text=keep_text,
                    allow_outside=scenario.allow_outside)


@functools.lru_cache(maxsize=4)
def _parsed_text(text: str) -> Any:
    """``load_yaml_text(text)``, parsed once for a run's several variants (callers copy it)."""
    return load_yaml_text(text)


def steps_for(duration: float, dt: float) -> int:
    """Number of RK4 steps: the simulated time is rounded up to a whole number of steps."""
    return max(1, math.ceil(duration / dt - 1e-9))
