"""pydantic's validation errors -> one ``ScenarioError`` naming the key, on one line.

An unknown key is reported before anything else, with the closest valid key
(``links[0].mass_per_lenght: unknown key; did you mean mass_per_length?``); otherwise the deepest
error names the real key (within a union pydantic reports one error per member).  Key paths never
show pydantic's union-member names (``TorqueProfileInput``, the ``Tag``s of ``schema.INPUT``,
``function-before[...]``); an error of the schema's own key rules (``schema.VariantUnion``) carries
the key it names in its context.
"""

from __future__ import annotations

import difflib
from typing import Annotated, Any

from pydantic import BaseModel, ValidationError

from flexsim.errors import ScenarioError, key_path
from flexsim.scenario.schema import MODEL_NAMES, TAGS, ScenarioSpec, VariantUnion, shown

_MESSAGES = {
    "extra_forbidden": "unknown key",
    "missing": "required key missing",
}


_OWN = ("scenario_key", "scenario_rule")  # errors the schema words itself (messages verbatim)


def _is_tag(p: Any) -> bool:
    """A location part that pydantic adds: a union member's model name or ``Tag``, a validator
    (``function-before[...]``), a union or list member (``list[nullable[...]]``)."""
    return isinstance(p, str) and (p.startswith("function-") or "[" in p or p in MODEL_NAMES
                                   or p in TAGS)


def _clean_loc(loc: tuple, keep_last: bool = False) -> tuple:
    """Drop pydantic's union-member tags from a path (the last part, an unknown key as the user
    wrote it, is kept with ``keep_last``)."""
    body = loc[:-1] if keep_last and loc else loc
    out = tuple(p for p in body if not _is_tag(p))
    return out + (loc[-1],) if keep_last and loc else out


def _where(e: dict) -> tuple:
    """The key path an error names: its cleaned location, and the key the schema's own rules
    name in the error's context (``schema.VariantUnion``)."""
    loc = _clean_loc(e["loc"])
    key = (e.get("ctx") or {}).get("key") if e["type"] == "scenario_key" else None
    return loc + (key,) if isinstance(key, str) else loc


Node = type[BaseModel] | VariantUnion


def _nested(annotation: Any) -> Node | None:
    """The mapping type of a field: a model, or a union of models (``VariantUnion``)."""
    import types
    import typing

    todo = [annotation]
    while todo:
        a = todo.pop(0)
        if isinstance(a, type) and issubclass(a, BaseModel):
            return a
        if typing.get_origin(a) is Annotated:
            found = [m for m in a.__metadata__ if isinstance(m, VariantUnion)]
            if found:
                return found[0]
        if typing.get_origin(a) in (typing.Union, types.UnionType, list, Annotated):
            todo.extend(typing.get_args(a))
    return None


def _fields(node: Node) -> dict[str, Any]:
    """Key -> pydantic field of a mapping type (of a union: of every member, in its key order)."""
    if isinstance(node, VariantUnion):
        return {k: m.model_fields[k] for k in node.keys for m in node.using(k)[:1]}
    return dict(node.model_fields)


def _model_at(loc: tuple) -> Node | None:
    """The schema type of the mapping at a (cleaned) location; None where there is none."""
    node: Node | None = ScenarioSpec
    for part in loc:
        if isinstance(part, int):
            continue
        fields = _fields(node) if node is not None else {}
        if part not in fields:
            return None
        node = _nested(fields[part].annotation)
    return node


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
    node = _model_at(parent)
    if node is None or not isinstance(name, str):
        return None
    fields = list(_fields(node))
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


def format_validation_error(err: ValidationError, data: Any = None) -> ScenarioError:
    """The one ``ScenarioError`` of a pydantic ``ValidationError`` of ``ScenarioSpec`` (``data``:
    the validated mapping, for the "did you mean" suggestion)."""
    errors = err.errors()
    unknown = [e for e in errors if e["type"] == "extra_forbidden"]
    if unknown:  # an unknown key first: it is often the cause of the other errors (a typo)
        e = max(unknown, key=lambda x: len(_clean_loc(x["loc"], keep_last=True)))
        loc = _clean_loc(e["loc"], keep_last=True)
        hint = _suggest(loc[-1], loc[:-1], errors, data) if loc else None
        msg = _MESSAGES["extra_forbidden"] + (f"; did you mean {hint}?" if hint else "")
        return ScenarioError(key_path(loc), msg)
    # within a union, pydantic reports one error per member: the deepest names the real key
    e = max(errors, key=lambda x: len(_where(x)))
    if e["type"] in _OWN:
        return ScenarioError(key_path(_where(e)), e["msg"])
    msg = _MESSAGES.get(e["type"], e["msg"][0].lower() + e["msg"][1:])
    if e["type"] not in _MESSAGES and "input" in e:
        msg += f", got {shown(e['input'])}"
    return ScenarioError(key_path(_where(e)), msg)
