"""docs/scenario_keys.md: equal to what the schema generates, and every key in it is accepted.

The page's claims (paths, types, required keys, defaults) are checked against the loader at run
time, reading them back from the committed page itself.
"""

import copy
import re
from pathlib import Path

import pytest
import yaml

from flexsim.docs_keys import PAGE, render_keys_markdown
from flexsim.errors import ScenarioError
from flexsim.scenario import ScenarioSpec, validate

ROOT = Path(__file__).resolve().parents[1]
SEED = yaml.safe_load((ROOT / "scenarios" / "seed_open_loop.yaml").read_text())


def test_page_is_generated_from_the_schema():
    assert PAGE == ROOT / "docs" / "scenario_keys.md"
    assert PAGE.read_text(encoding="utf-8") == render_keys_markdown(), (
        "docs/scenario_keys.md is stale: run `python -m flexsim.docs_keys`")


def _rows() -> dict[str, dict[str, str]]:
    rows = {}
    for line in PAGE.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^\| `([^`]+)` \| (.*) \|$", line)
        if m:
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", m.group(2))]
            rows[m.group(1)] = dict(zip(("type", "unit", "default", "constraint", "meaning",
                                         "used_by"), cells))
    return rows


ROWS = _rows()


def _variants(path: str) -> list[str]:
    """The kinds of mapping that take ``path`` (the page's "used by" column: ``profile: sine,
    bang-bang, versine``, ``prescribe: spin-up``, ...); [] outside a union or for "all"."""
    return re.findall(r"`([^`]+)`", ROWS.get(path, {}).get("used_by", ""))


def _variant_mapping(parent: str, variant: str) -> dict:
    """The smallest mapping of one kind of a union at ``parent`` that the page describes: its
    discriminating key and every key the page says that kind requires.  A designed torque
    profile also needs its amplitude or its target (the kind's description: "of amplitude
    ``amplitude``, or of the amplitude that brings the rigid arm from rest to rest at
    ``theta_final``"): ``theta_final`` is added."""
    key, values = variant.split(": ", 1)
    out = {key: values.split(", ")[0]}
    for p, r in ROWS.items():
        if p.rsplit(".", 1)[0] != parent or p == f"{parent}.{key}":
            continue
        d = r["default"]
        if variant in _variants(p) and (d == "required where used"
                                        or f"required ({variant})" in d):
            out[p.rsplit(".", 1)[1]] = _example(p)
    if key == "profile" and out["profile"] != "table" and "amplitude" not in out:
        out.setdefault("theta_final", 1.0)
    return out


def _union_mapping(parent: str) -> dict | None:
    """For a union at ``parent`` (``input``, ``reference``): the mapping of its first kind."""
    kinds = [v for p in ROWS if p.rsplit(".", 1)[0] == parent for v in _variants(p)]
    return _variant_mapping(parent, kinds[0]) if kinds else None


def _example(path: str):
    """A value of the documented type (within every documented constraint)."""
    union = _union_mapping(path)
    if union is not None:
        return union
    t = ROWS[path]["type"]
    if t.startswith("`"):
        return re.findall(r"`([^`]+)`", t)[0]
    first = t.split(" or ")[0]
    if first.startswith("mapping"):
        return _required_mapping(path)
    if first == "list of mappings":
        return [_required_mapping(path + "[i]")]
    return {"number": 0.5, "integer": 1, "boolean": True, "string": "x",
            "list of numbers": [0.0]}[first]


def _required_mapping(path: str) -> dict:
    """The mapping at ``path`` with only its documented required keys (example values)."""
    out = {}
    for p, r in ROWS.items():
        if "." in p and p.rsplit(".", 1)[0] == path and r["default"] == "required":
            out[p.rsplit(".", 1)[1]] = _example(p)
    return out


def _place(data: dict, path: str, value) -> None:
    """Set ``path`` (``a.b``, ``links[i].x``) in ``data``, creating what is missing from the
    page's required keys."""
    parts = path.split(".")
    node = data
    walked = ""
    for k, part in enumerate(parts):
        name, is_item = (part[:-3], True) if part.endswith("[i]") else (part, False)
        walked = f"{walked}.{part}" if walked else part
        last = k == len(parts) - 1
        if is_item:
            lst = node.setdefault(name, [])
            if not lst:
                lst.append(_required_mapping(walked))
            node = lst[0]
        elif last:
            node[name] = value
        else:
            if not isinstance(node.get(name), dict):
                node[name] = _required_mapping(walked)
            node = node[name]


def test_page_lists_the_known_keys():
    for p in ("links[i].EI", "simulation.dt", "input.profile", "controller.weights.position",
              "sensors[i].kind", "initial.modal"):
        assert p in ROWS
    assert ROWS["links[i].EI"]["unit"] == "N m^2"
    assert ROWS["simulation.duration"]["default"] == "required"


@pytest.mark.parametrize("path", sorted(ROWS))
def test_every_documented_key_is_accepted(path):
    data = copy.deepcopy(SEED)
    kinds = _variants(path)
    if kinds:  # a key of one kind of a union: in a mapping of the first kind that takes it
        parent, key = path.rsplit(".", 1)
        mapping = _variant_mapping(parent, kinds[0])
        mapping[key] = _example(path)
        if key == "amplitude":          # instead of theta_final (the page's meaning)
            mapping.pop("theta_final", None)
        _place(data, parent, mapping)
    else:
        _place(data, path, _example(path))
    # the strict schema of the loader takes the key with a value of the documented type ...
    ScenarioSpec.model_validate(data)
    # ... and the loader ends in a Scenario or a clean error of a cross-check (never "unknown key")
    try:
        validate(data, ROOT / "scenarios", "x")
    except ScenarioError as exc:
        assert exc.message != "unknown key", exc


@pytest.mark.parametrize("path", ["stiffness", "links[i].stiffness", "model.damping",
                                  "controller.weights.foo", "sensors[i].position"])
def test_an_invented_key_is_refused(path):
    assert path not in ROWS
    data = copy.deepcopy(SEED)
    _place(data, path, 1.0)
    with pytest.raises(ScenarioError) as e:
        validate(data, ROOT / "scenarios", "x")
    assert e.value.message == "unknown key"
    assert e.value.key == path.replace("[i]", "[0]")


def test_list_form_of_input_takes_the_same_keys():
    data = copy.deepcopy(SEED)
    data["input"] = [{"profile": "sine", "amplitude": 1.0, "maneuver_time": 1.0}]
    sc = validate(data, ROOT / "scenarios", "x")
    assert sc.spec.input[0].amplitude == 1.0
    data["input"] = [{"profile": "sine", "amplitud": 1.0, "maneuver_time": 1.0}]
    with pytest.raises(ScenarioError) as e:  # (the message names the union, not the key)
        validate(data, ROOT / "scenarios", "x")
    assert e.value.key.startswith("input")


def _get(spec, path: str):
    node = spec
    for part in path.split("."):
        node = getattr(node, part[:-3])[0] if part.endswith("[i]") else getattr(node, part)
    return node


@pytest.mark.parametrize("path", [p for p, r in ROWS.items()
                                  if r["default"] not in ("required", "(all defaults)")
                                  and p.split(".")[0].split("[")[0] in
                                  ("links", "model", "simulation", "gravity", "base_rotation",
                                   "plane", "name", "description", "source")])
def test_documented_defaults_are_the_loader_defaults(path):
    data = copy.deepcopy(SEED)
    node = data
    parts = path.replace("[i]", ".0").split(".")
    for part in parts[:-1]:   # (a mapping the seed scenario does not give: empty)
        node = node[int(part)] if part.isdigit() else node.setdefault(part, {})
    node.pop(parts[-1], None)
    spec = validate(data, ROOT / "scenarios", "x").spec
    assert _get(spec, path) == yaml.safe_load(ROWS[path]["default"])
