"""A sweep's varied values as arrays (issue 26, item 5): the scenario validated once, each
case's scenario the validated one with its values put in, without pydantic per case.

Which keys
----------
A varied key takes this path when it names a number the schema bounds and nothing else
(``FAST_FIELDS``): the torque profile's ``maneuver_time``, ``theta_final`` and ``amplitude``
(``input``, or ``input[j]`` of a chain), a link's ``length``, ``mass_per_length``, ``EI``,
``damping``, ``hub_inertia``, ``joint_damping``, the payload's ``mass`` and ``inertia``, the
pointwise-optimal weights (``controller.weights.*``) and the computed-torque gains
(``controller.gains.*``).  Any other key (a list, a mode count, a profile name, ``dt``, a
sensor, ...) and any sweep whose first case does not validate are planned case by case as
before (``flexsim.sweep.plan``).

How a case is checked
---------------------
The first planned case is validated as ``flexsim run`` validates a scenario
(``flexsim.scenario.validate``).  Every other case differs from it in the varied values only,
so ``suspects`` checks those as arrays against what the schema and the cross-checks would say
of them:

* the value is a Python ``int`` or ``float`` (not a bool, a string or null: strict mode), finite
  (``allow_inf_nan=False``) and within the field's bounds (``ge``/``le``/``gt``/``lt`` read
  from the pydantic field, so they are the schema's own);
* the cross-field rules that involve the key (``flexsim.scenario.checks``,
  ``flexsim.scenario.loader``), vectorised: ``maneuver_time`` at least
  ``MIN_MANEUVER_STEPS`` steps of ``dt`` (``loader._check_maneuver_times``); a link's
  ``length`` not shorter than the ``at`` of a sensor or a point torquer on that link
  (``checks._check_sensors``, ``_check_actuators``); a weight ``position`` or ``velocity`` of 0
  (``checks._check_law_keys``: not both 0; flagged whenever one is, conservatively).
  ``theta_final`` and ``amplitude`` (exactly one of them: ``TorqueProfileInput._one_target``)
  hold for every case because they hold for the first and a number stays a number.  The other
  keys take part in no rule.

A flagged case (a *suspect*) is validated and built the old way, so its error, when it has
one, is the one-line message per-case validation gives (the same ``ScenarioError`` naming the
key and the case); flagging a valid case costs only its speed.  The rules that need the
physics (the RK4 limit, a finite designed amplitude, a positive-definite mass matrix) are the
builders', which still run for every distinct arm and every input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from annotated_types import Ge, Gt, Le, Lt
from pydantic import BaseModel

from flexsim.scenario.loader import MIN_MANEUVER_STEPS, Scenario
from flexsim.scenario.schema import (
    GainsSpec,
    LinkSpec,
    PayloadSpec,
    ScenarioSpec,
    TorqueProfileInput,
    WeightsSpec,
)

#: schema model -> the fields a sweep may vary without per-case validation (module docstring)
FAST_FIELDS: dict[type[BaseModel], tuple[str, ...]] = {
    TorqueProfileInput: ("maneuver_time", "theta_final", "amplitude"),
    LinkSpec: ("length", "mass_per_length", "EI", "damping", "hub_inertia", "joint_damping"),
    PayloadSpec: ("mass", "inertia"),
    WeightsSpec: ("position", "velocity", "effort"),
    GainsSpec: ("C1", "C2"),
}


@dataclass(frozen=True)
class Leaf:
    """A varied key resolved on the validated first case: the path of attribute names and list
    indices from the ``ScenarioSpec`` to the number, the model holding it and its bounds."""

    key: str
    path: tuple[str | int, ...]
    model: type[BaseModel]
    field: str
    bounds: tuple[Any, ...]            # the field's annotated_types constraints

    @property
    def is_input(self) -> bool:
        """A torque profile's number (the arm is the same for every case)."""
        return self.model is TorqueProfileInput


def resolve(spec: ScenarioSpec, keys: tuple[str, ...]) -> list[Leaf] | None:
    """The leaves of ``keys`` on a validated spec, or None when any key is not one of
    ``FAST_FIELDS`` (then the sweep is planned case by case)."""
    out = []
    for key in keys:
        node: Any = spec
        path: list[str | int] = []
        parts = key.split(".")
        for part in parts[:-1]:
            if isinstance(node, list):
                if not (part.isascii() and part.isdigit()) or int(part) >= len(node):
                    return None
                node = node[int(part)]
                path.append(int(part))
            elif isinstance(node, BaseModel) and part in type(node).model_fields:
                node = getattr(node, part)
                path.append(part)
            else:
                return None
        field = parts[-1]
        model = type(node)
        if field not in FAST_FIELDS.get(model, ()):
            return None
        if path[:1] == ["input"] and len(path) > 2:       # (input or input[j] only)
            return None
        out.append(Leaf(key, (*path, field), model, field,
                        tuple(model.model_fields[field].metadata)))
    return out


def number_array(values: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    """(values as float64, mask of those that are not a plain finite int or float): what strict
    mode with ``allow_inf_nan=False`` refuses, or an int too large to be a float exactly."""
    out = np.empty(len(values))
    bad = np.zeros(len(values), bool)
    for i, v in enumerate(values):
        t = type(v)
        if t is float:
            out[i] = v
        elif t is int and abs(v) <= 2**53:
            out[i] = v
        else:
            out[i] = np.nan
            bad[i] = True
    bad |= ~np.isfinite(out)
    return out, bad


def _outside(leaf: Leaf, x: np.ndarray) -> np.ndarray:
    """Where the values break the field's bounds (as pydantic compares them)."""
    bad = np.zeros(x.shape, bool)
    with np.errstate(invalid="ignore"):
        for c in leaf.bounds:
            if isinstance(c, Ge):
                bad |= ~(x >= c.ge)
            elif isinstance(c, Gt):
                bad |= ~(x > c.gt)
            elif isinstance(c, Le):
                bad |= ~(x <= c.le)
            elif isinstance(c, Lt):
                bad |= ~(x < c.lt)
            else:                      # a constraint this module does not know: check per case
                bad[:] = True
    return bad


def _breaks_rule(leaf: Leaf, x: np.ndarray, spec: ScenarioSpec) -> np.ndarray:
    """Where the values may break a cross-field rule of the key (module docstring)."""
    if leaf.model is TorqueProfileInput and leaf.field == "maneuver_time":
        dt = spec.simulation.dt       # (loader._check_maneuver_times, the same expression)
        return x < MIN_MANEUVER_STEPS * dt * (1 - 1e-9)
    if leaf.model is LinkSpec and leaf.field == "length":
        j = leaf.path[1]
        ats = [s.at for s in spec.sensors if s.link == j and s.at is not None]
        ats += [a.at for a in spec.actuators if a.link == j]
        return x < max(ats) if ats else np.zeros(x.shape, bool)
    if leaf.model is WeightsSpec and leaf.field in ("position", "velocity"):
        return x == 0.0               # (checks._check_law_keys: not both 0)
    return np.zeros(x.shape, bool)


def suspects(leaves: list[Leaf], columns: list[np.ndarray], bad_type: list[np.ndarray],
             spec: ScenarioSpec) -> np.ndarray:
    """The cases (a mask) that must be validated one by one: a value of a wrong type, outside
    its bounds or possibly breaking a rule.  ``spec``: the validated first case."""
    out = np.zeros(len(columns[0]) if columns else 0, bool)
    for leaf, x, bad in zip(leaves, columns, bad_type):
        out |= bad | _outside(leaf, x) | _breaks_rule(leaf, x, spec)
    return out


# ------------------------------------------------------------------- the cases' scenarios ---

_set = object.__setattr__


def copy_model(m: BaseModel, update: dict[str, Any]) -> BaseModel:
    """``m`` with the fields ``update`` set, not validated: pydantic's ``model_copy(update=)``
    (the same ``__dict__``, fields set, extra and private), in a fraction of its time."""
    new = object.__new__(type(m))
    d = dict(m.__dict__)
    d.update(update)
    _set(new, "__dict__", d)
    fs = m.__pydantic_fields_set__
    _set(new, "__pydantic_fields_set__", fs if fs.issuperset(update) else fs | set(update))
    _set(new, "__pydantic_extra__", m.__pydantic_extra__)
    _set(new, "__pydantic_private__", m.__pydantic_private__)
    return new


def update_tree(leaves: list[Leaf]) -> dict:
    """The leaves' paths as one tree (name or index -> subtree, the leaf's column at the end):
    the models on a shared path are copied once per case."""
    tree: dict = {}
    for j, leaf in enumerate(leaves):
        node = tree
        for part in leaf.path[:-1]:
            node = node.setdefault(part, {})
        node[leaf.path[-1]] = j
    return tree


def _put(node: Any, tree: dict, values: tuple[float, ...]) -> Any:
    if isinstance(node, list):
        out = list(node)
        for k, sub in tree.items():
            out[k] = _put(node[k], sub, values)
        return out
    return copy_model(node, {k: (values[sub] if isinstance(sub, int) else
                                 _put(getattr(node, k), sub, values))
                             for k, sub in tree.items()})


def case_spec(spec: ScenarioSpec, tree: dict, values: tuple[float, ...]) -> ScenarioSpec:
    """The spec of a case: the validated first case's with this case's numbers (``tree``:
    ``update_tree`` of the leaves; ``values`` as floats, as strict mode stores an int given for
    a float field), every model and list on their paths copied, the rest shared (the models
    are frozen)."""
    return _put(spec, tree, values)


def case_scenario(first: Scenario, spec: ScenarioSpec, text: str = "") -> Scenario:
    """``validate``'s ``Scenario`` of a case whose spec is ``spec``: the first case's with this
    spec (and text); its name is the same (``spec.name`` is not a number)."""
    new = object.__new__(Scenario)
    d = dict(first.__dict__)
    d["spec"], d["text"] = spec, text
    _set(new, "__dict__", d)
    return new
