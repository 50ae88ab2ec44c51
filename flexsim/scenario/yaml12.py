"""YAML 1.2 (core schema) reading and writing of scenario text (issues 13 and 14).

Scenario files, ``--set KEY=VALUE`` values and sweep values (``parse_scalar``) are read with
``Yaml12Loader``: ``1e-3``, ``1E3``, ``.5`` are numbers; ``010`` is the decimal 10 (``0o10`` is
octal 8, ``0x1F`` hexadecimal); ``1:30`` and ``2020-01-02`` stay strings (no sexagesimal numbers,
no dates); only ``true``/``false`` are booleans (``yes``, ``no``, ``on``, ``off`` are strings).
Only the core tags are constructed (``!!python/...``, ``!!binary``, ``!!timestamp`` are refused);
aliases are allowed but a value whose expansion exceeds ``MAX_YAML_NODES`` nodes (an alias bomb)
or refers to itself is refused.  ``dump_yaml`` writes text that reads back the same with this
loader and with ``yaml.safe_load``.
"""

from __future__ import annotations

import math
import re
from typing import Any

import yaml

from flexsim.errors import ScenarioError

MAX_YAML_NODES = 1_000_000                    # nodes of a YAML value with its aliases expanded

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


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.Node, deep: bool = False) -> dict:
    """A mapping whose keys are each given once: YAML 1.2 forbids a repeated key (PyYAML would
    keep the last: ``EI: 756.65`` then ``EI: -5``); merged keys (``<<``) may be overridden."""
    if isinstance(node, yaml.MappingNode):
        seen: set = set()
        for key_node, _ in node.value:
            if key_node.tag == _TAG + "merge":
                continue
            key = loader.construct_object(key_node, deep=True)
            try:
                dup = key in seen
            except TypeError:          # an unhashable key: PyYAML's own error follows
                continue
            if dup:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark,
                    f"duplicate key {key!r} (YAML 1.2 allows each key once)",
                    key_node.start_mark)
            seen.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep)


Yaml12Loader.construct_mapping = _construct_mapping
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
