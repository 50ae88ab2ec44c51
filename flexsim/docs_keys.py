"""Generate ``docs/scenario_keys.md``, the reference of every scenario key, from the schema.

The page is rendered from ``flexsim.scenario.ScenarioSpec`` (its pydantic fields, walked
recursively through nested mappings, list items and unions), so it cannot drift from the loader.
A discriminated union of mappings (``input``, ``reference``: ``flexsim.scenario.schema.
VariantUnion``) gets one table of every key of its members, with the members that use each key
(the "used by" column) and, where the members differ, the default of each;
``tests/test_docs.py`` checks the committed page against ``render_keys_markdown()``.  Units are
the bracketed part of each field's description (``"L [m]"`` -> unit ``m``, meaning ``L``).

Regenerate with ``python -m flexsim.docs_keys`` (writes ``docs/scenario_keys.md``).
"""

from __future__ import annotations

import os
import re
import sys
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import annotated_types as at
from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from flexsim.scenario import ScenarioSpec
from flexsim.scenario.schema import VariantUnion

PAGE = Path(__file__).resolve().parents[1] / "docs" / "scenario_keys.md"

# meanings of the few fields that carry no description in the schema
_FALLBACK = {
    "name": "names the output files; default: the file stem",
    "description": "free text",
    "links": "the links, from the base outwards",
    "model": "which terms the equations of motion keep",
    "gravity": "gravitational acceleration, along −y of the inertial frame (y up, the links "
               "in the x–y plane) when plane: vertical or base_rotation (ψ about y); none in a "
               "horizontal plane",
    "simulation": "time stepping (fixed-step RK4)",
    "initial": "initial state; default: at rest, undeformed",
    "controller": "closed-loop control (issue #4)",
    "reference": "reference trajectory of a closed-loop run",
    "links[i].length": "link length",
    "links[i].mass_per_length": "mass per unit length",
    "initial.theta_dot": "frame angle rates",
    "initial.psi_dot": "base rate ψ̇",
    "input.maneuver_time": "rest-to-rest: maneuver time",
    "input.amplitude": "torque amplitude",
    "controller.law": "feedback law (Eq. 26 pointwise-optimal, Eq. 24 computed torque)",
    "reference.shape": "reference trajectory θ_a(t)",
    "reference.start": "initial reference angle",
    "reference.peak_rate": "triangular-velocity: peak rate",
    "reference.duration": "triangular-velocity: duration",
    "reference.profile": "rest-to-rest: rigid trajectory of this torque profile",
    "reference.maneuver_time": "rest-to-rest: maneuver time",
    "sensors": "sensors of a closed-loop run",
    "sensors[i].kind": "what the sensor reads",
}


@dataclass(frozen=True)
class KeyRow:
    """One documented key: its dotted path and the columns of the table."""

    path: str
    type: str
    unit: str
    default: str
    constraints: str
    meaning: str
    used_by: str | None = None  # keys of a union of mappings: the members that use the key


def _is_model(tp: Any) -> bool:
    """A mapping type: a model, or a union of models (``VariantUnion``)."""
    return (isinstance(tp, type) and issubclass(tp, BaseModel)) or isinstance(tp, VariantUnion)


def _union_args(tp: Any) -> tuple[Any, ...]:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return tuple(_plain(a) for a in typing.get_args(tp))
    return (_plain(tp),)


def _plain(tp: Any) -> Any:
    """``Annotated[float, Field(le=...)]`` -> ``float`` (its constraints: ``_item_constraints``);
    a discriminated union of mappings -> its ``VariantUnion``."""
    if typing.get_origin(tp) is typing.Annotated:
        unions = [m for m in tp.__metadata__ if isinstance(m, VariantUnion)]
        return unions[0] if unions else typing.get_args(tp)[0]
    return tp


def _type_name(tp: Any) -> str:
    """A reader's name for an annotation: number, integer, list of numbers, a | b, mapping."""
    parts = []
    for a in _union_args(tp):
        if a is type(None):
            continue
        origin = typing.get_origin(a)
        if origin is Literal:
            parts.append(" \\| ".join(f"`{v}`" for v in typing.get_args(a)))
        elif origin is list:
            (item,) = typing.get_args(a)
            inner = _type_name(item)
            parts.append(f"list of ({inner})" if " " in inner else f"list of {inner}s")
        elif _is_model(a):
            parts.append("mapping")
        else:
            parts.append({float: "number", int: "integer", bool: "boolean",
                          str: "string"}.get(a, getattr(a, "__name__", str(a))))
    if type(None) in _union_args(tp):
        parts.append("null")
    return " or ".join(parts)


def _yaml_value(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return "[" + ", ".join(_yaml_value(x) for x in v) + "]"
    if isinstance(v, BaseModel):
        return "(all defaults)"
    return str(v)


def _default(field) -> str:
    if field.is_required():
        return "required"
    if field.default_factory is not None:
        return _yaml_value(field.default_factory())
    if field.default is PydanticUndefined:  # pragma: no cover - required handled above
        return "required"
    return _yaml_value(field.default)


def _bounds(metadata) -> list[str]:
    out = []
    for c in metadata:
        for cls, op, attr in ((at.Gt, ">", "gt"), (at.Ge, "≥", "ge"), (at.Lt, "<", "lt"),
                              (at.Le, "≤", "le"), (at.MinLen, "length ≥", "min_length"),
                              (at.MaxLen, "length ≤", "max_length")):
            if isinstance(c, cls):
                out.append(f"{op} {getattr(c, attr):g}")
    return out


def _item_constraints(tp: Any) -> list[str]:
    """Bounds on the items of a list annotation (``list[Annotated[float, Field(...)]]``)."""
    for a in typing.get_args(tp) if typing.get_origin(tp) in (typing.Union,
                                                               types.UnionType) else (tp,):
        if typing.get_origin(a) is list:
            (item,) = typing.get_args(a)
            if typing.get_origin(item) is typing.Annotated:
                found = []
                for m in typing.get_args(item)[1:]:
                    found += _bounds(getattr(m, "metadata", [m]))
                return found
    return []


def _constraints(field) -> str:
    out = _bounds(field.metadata)
    each = _item_constraints(field.annotation)
    if each:
        out.append("each " + ", ".join(each))
    return ", ".join(out)


_BRACKET = re.compile(r"\s*\[([^\]]*)\]")


def _unit_and_meaning(description: str | None) -> tuple[str, str]:
    """``"h [s], a multiple of dt"`` -> (``s``, ``h, a multiple of dt``)."""
    if not description:
        return "", ""
    found = [b for b in _BRACKET.findall(description) if ":" not in b]  # [default: ...] is text
    if len(set(found)) != 1:  # none, or several units: keep the text whole
        return "", description
    m = next(m for m in _BRACKET.finditer(description) if ":" not in m.group(1))
    meaning = (description[:m.start()] + description[m.end():]).strip()
    meaning = re.sub(r"^[,;]\s*", "", meaning)
    return m.group(1).strip(), meaning


def _first_line(doc: str | None) -> str:
    """First sentence of a docstring, reST literals as Markdown code, no final period."""
    text = " ".join((doc or "").split()).replace("``", "`")
    return _SENTENCE_END.split(text)[0].rstrip(".")


# a sentence ends at ". " but not after an abbreviation ("Eq. 26", "Figs. 9", "e.g. ")
_SENTENCE_END = re.compile(r"(?<!\bEq)(?<!\bEqs)(?<!\bFig)(?<!\bFigs)(?<!e\.g)(?<!i\.e)\. ")


def _models_in(tp: Any) -> list[tuple[str, type[BaseModel]]]:
    """Nested models of an annotation with the path suffix they sit at ('' or '[i]')."""
    found = []
    for a in _union_args(tp):
        if _is_model(a):
            found.append(("", a))
        elif typing.get_origin(a) is list:
            for item in _union_args(typing.get_args(a)[0]):
                if _is_model(item):
                    found.append(("[i]", item))
    return found


@dataclass(frozen=True)
class Section:
    """The keys of one nested mapping: where it sits (``paths``) and its rows."""

    paths: tuple[str, ...]
    model: type[BaseModel] | VariantUnion
    rows: tuple[KeyRow, ...]


def _index_name(prefix: str) -> str:
    return "j" if prefix.startswith("input") else "i"


def _merged_type(fields: list) -> Any:
    """One annotation for a key that several members declare: their literals merged (in order),
    then the other types, null last."""
    literals: list = []
    others: list = []
    for f in fields:
        for a in _union_args(f.annotation):
            if typing.get_origin(a) is Literal:
                literals += [v for v in typing.get_args(a) if v not in literals]
            elif a not in others:
                others.append(a)
    args = ([Literal[tuple(literals)]] if literals else []) + [a for a in others
                                                              if a is not type(None)]
    args += [type(None)] if type(None) in others else []
    return typing.Union[tuple(args)] if len(args) > 1 else args[0]  # noqa: UP007


def _merged(values: list[str], labels: list[str]) -> str:
    """The one value of a column, or each distinct value with the members it is for."""
    distinct = list(dict.fromkeys(values))
    if len(distinct) == 1:
        return distinct[0]
    return "; ".join(f"{v} ({', '.join(lb for lb, x in zip(labels, values) if x == v)})"
                     for v in distinct)


@dataclass(frozen=True)
class _Key:
    """A key of a mapping type, as the page shows it (of a union: merged over its members)."""

    name: str
    annotation: Any
    description: str | None
    default: str
    constraints: str
    used_by: str | None  # None: not a union; "all" or the members' names


def _keys(node: type[BaseModel] | VariantUnion) -> list[_Key]:
    if not isinstance(node, VariantUnion):
        return [_Key(n, f.annotation, f.description, _default(f), _constraints(f), None)
                for n, f in node.model_fields.items()]
    out = []
    for name in node.keys:
        members = node.using(name)
        fields = [m.model_fields[name] for m in members]
        labels = [m.variant for m in members]
        desc = "; ".join(dict.fromkeys(f.description for f in fields if f.description))
        used = ("all" if len(members) == len(node.members)
                else "; ".join(f"`{lb}`" for lb in labels))
        default = _merged([_default(f) for f in fields], labels)
        if default == "required" and len(members) < len(node.members):
            default = "required where used"
        out.append(_Key(name, _merged_type(fields), desc or None, default,
                        _merged([_constraints(f) for f in fields], labels), used))
    return out


def _doc(node: type[BaseModel] | VariantUnion) -> str | None:
    return node.doc if isinstance(node, VariantUnion) else node.__doc__


def sections() -> list[Section]:
    """Every mapping of the schema, depth first from the top level."""
    out: list[Section] = []

    def walk(model: type[BaseModel] | VariantUnion, paths: tuple[str, ...]) -> None:
        rows, children = [], []
        base = paths[0]
        for key in _keys(model):
            path = f"{base}.{key.name}" if base else key.name
            unit, meaning = _unit_and_meaning(key.description)
            nested = _models_in(key.annotation)
            fallback = _FALLBACK.get(re.sub(r"\[[ij]\]", "[i]", path))
            if fallback:
                meaning = f"{fallback} ({meaning})" if meaning else fallback
            if not meaning and nested:
                meaning = _first_line(_doc(nested[0][1]))
            if nested:
                meaning = (meaning + "; " if meaning else "") + "keys below"
            rows.append(KeyRow(path, _type_name(key.annotation), unit, key.default,
                               key.constraints, meaning, key.used_by))
            if nested:
                idx = _index_name(path)
                sub = tuple(path + suffix.replace("i", idx) for suffix, _ in nested)
                children.append((nested[0][1], sub))
        out.append(Section(paths, model, tuple(rows)))
        for m, sub in children:
            walk(m, sub)

    walk(ScenarioSpec, ("",))
    return out


def _cell(s: str) -> str:
    return s.replace("|", "\\|") if "`" not in s else s


def _steps_text() -> str:
    from flexsim.scenario import MAX_STEPS

    return f"{MAX_STEPS:,}".replace(",", " ")


def _table_limits_text() -> str:
    from flexsim.scenario.tables import MAX_TABLE_BYTES, MAX_TABLE_ROWS

    return f"{MAX_TABLE_BYTES >> 20} MiB and {MAX_TABLE_ROWS:,} rows".replace(",", " ")


def render_keys_markdown() -> str:
    """The reference page: one table per mapping (dotted path, type, unit, default, meaning)."""
    lines = [
        "# Scenario keys",
        "",
        "<!-- generated by `python -m flexsim.docs_keys` from flexsim/scenario/; do not edit: "
        "tests/test_docs.py checks this page against the loader -->",
        "",
        "Every key a scenario YAML file may hold, in SI units. Paths are written as the loader's "
        "error messages write them (`links[0].EI`); on the command line `--set` takes the same "
        "path with list indices as dotted parts (`--set links.0.EI=800`). Unknown keys are "
        "refused, values are checked strictly (`\"3\"` is not read as 3; NaN and infinity are "
        "refused). Checks between keys (which keys a profile needs, the RK4 step limit, ...) are "
        "described with the keys and reported by the loader as one-line errors naming the key.",
        "",
        "## How values are read",
        "",
        "- **Numbers follow YAML 1.2** in files, in `--set KEY=VALUE` and in `--vary` lists: "
        "`1e-3`, `1E3`, `-2.5e-4` and `.5` are numbers; `010` is ten (decimal; write `0o10` for "
        "octal, `0x1F` for hexadecimal); `1:30` is not 90 but a string, refused where a number "
        "is expected; `1_000` is a string too. Only `true` and `false` are booleans (`yes`, `no`, "
        "`on`, `off` are strings). Tags such as `!!python/...` are refused, never executed.",
        "- **Unknown keys** are reported first, with the closest valid key: "
        "`links[0].mass_per_lenght: unknown key; did you mean mass_per_length?`.",
        "- **Bounds**: the constraint column gives the range of each magnitude (lengths up to "
        "10 km, rates up to 10⁴ rad/s, times from 1 ns to 10⁹ s, ...), chosen so that no product "
        "of them overflows; `name` has at most 100 characters (it names the output files). A run "
        f"has at most {_steps_text()} steps (`simulation.duration` / `simulation.dt`), and its "
        "log (every `simulation.log_every`-th step) must fit in half the available memory; both "
        "are checked before any work, naming `simulation.duration`.",
        "- **Table files** (`input.file`, `reference.file`) are read relative to the scenario's "
        "folder and must lie under it (after `..` and symbolic links are resolved); pass "
        "`--allow-outside` to read one elsewhere. They must be regular files (no FIFOs, devices "
        f"or folders) of at most {_table_limits_text()}. A first row is a header only when none "
        "of its fields is a number; a torque table gives zero torque after its last row (a "
        "warning says so when its last torque is not zero).",
        "",
    ]
    for sec in sections():
        if sec.paths == ("",):
            lines += ["## Top level", ""]
        else:
            title = " / ".join(f"`{p}`" for p in sec.paths)
            lines += [f"## {title}", ""]
            doc = " ".join((_doc(sec.model) or "").split()).replace("``", "`")
            if doc and not doc.startswith(getattr(sec.model, "__name__", "") + "("):
                lines += [doc, ""]
            if len(sec.paths) > 1:
                lines += [f"`{sec.paths[0]}` is one mapping, or a list with one item (a mapping "
                          f"or null) per actuated coordinate, `{sec.paths[1]}`; each item takes "
                          f"the keys below.", ""]
        union = isinstance(sec.model, VariantUnion)
        if union:
            lines += ["Each mapping is one of these kinds, and takes only the keys its kind uses "
                      "(the column \"used by\"); a key of another kind is refused, naming it:", ""]
            lines += [f"- `{m.variant}`: {_first_line(m.__doc__)}."
                      for m in sec.model.members.values()]
            lines.append("")
        extra = (" used by |", "---|") if union else ("", "")
        lines += [f"| key | type | unit | default | constraint | meaning |{extra[0]}",
                  f"|---|---|---|---|---|---|{extra[1]}"]
        for r in sec.rows:
            used = f" {_cell(r.used_by)} |" if union else ""
            lines.append(f"| `{r.path}` | {r.type} | {r.unit} | {_cell(r.default)} | "
                         f"{r.constraints} | {_cell(r.meaning)} |{used}")
        lines.append("")
    return "\n".join(lines)


def key_paths() -> list[str]:
    """The dotted paths of every documented key (first path of each mapping)."""
    return [r.path for s in sections() for r in s.rows]


def write_page(path: Path = PAGE) -> Path:
    """Write the page atomically."""
    from flexsim.results.log import atomic_target

    tmp = atomic_target(path, ".md")
    try:
        tmp.write_text(render_keys_markdown(), encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


if __name__ == "__main__":  # pragma: no cover
    print(write_page(Path(sys.argv[1]) if len(sys.argv) > 1 else PAGE))
