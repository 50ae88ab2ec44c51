"""Property-based hardening of the scenario loader (hypothesis).

Random and mutated scenarios (wrong types, missing and extra keys, NaN/inf, huge and negative
values, nesting, non-UTF-8 and binary files, YAML anchor/alias bombs, random overrides) must each
end as a ``Scenario`` or a clean ``ScenarioError`` -- never another exception -- within a bounded
time; the CLI on a handful of them exits 0 or 2 (3: a valid run that diverged) with no traceback.

Deterministic by default (``derandomize``); ``FLEXSIM_FUZZ_EXAMPLES=N`` runs N random examples
per property instead.  The crashes this file found (deep nesting, > 4300-digit integers, keys
with line breaks, overflowing link data) are fixed and pinned by the tests at the end.
"""

from __future__ import annotations

import copy
import math
import os
import tempfile
import tracemalloc
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.configuration import set_hypothesis_home_dir
from typer.testing import CliRunner

from flexsim.cli import app
from flexsim.errors import ScenarioError
from flexsim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
set_hypothesis_home_dir(Path(tempfile.gettempdir()) / "flexsim-hypothesis")  # not in the checkout
BASES = {name: yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())
         for name in ("seed_open_loop", "planar_two_link", "closed_loop_fig9_rigid_frame",
                      "spinup_6_stiffening")}
SINGLE = ("seed_open_loop", "closed_loop_fig9_rigid_frame", "spinup_6_stiffening")

_N = int(os.environ.get("FLEXSIM_FUZZ_EXAMPLES", "0"))
FAST = settings(max_examples=_N or 150, deadline=2000, derandomize=not _N, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def _load(path: Path, overrides: list[str] | None = None) -> Scenario | ScenarioError:
    """The property: a Scenario or a ScenarioError with a non-empty key and message (no hang:
    hypothesis' own deadline catches a slow case; no wall-clock assertion here)."""
    try:
        result: Scenario | ScenarioError = load_scenario(path, overrides or [])
    except ScenarioError as exc:
        assert exc.key and exc.message and "\n" not in exc.message
        if not any(c in exc.key for c in "\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029"):
            assert "\n" not in str(exc)  # (keys with line breaks: see the end)
        result = exc
    return result


# ---- values and mutations --------------------------------------------------------------------

scalars = st.one_of(
    st.none(), st.booleans(),
    st.integers(min_value=-10**300, max_value=10**300),  # (> 4300 digits: see the end)
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e308, -1e308, 5e-324, 2**63, "3", "nan", ".inf", "1e999", "",
                     "pinned-free", "sine", "table", "encoder", "spin-up", "\x00", "é" * 50]),
    st.text(max_size=30),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=12)
key_names = st.one_of(st.sampled_from(["links", "EI", "modes", "input", "profile", "dt",
                                       "duration", "simulation", "controller", "sensors",
                                       "prescribe", "file", "theta", "modal", "x", "<<"]),
                      st.text(max_size=10))


def _paths(node, prefix=()) -> list[tuple]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


def _parent(data, path):
    node = data
    for p in path[:-1]:
        node = node[p]
    return node


@st.composite
def mutated(draw, bases=tuple(BASES)):
    """A shipped scenario with 1-4 mutations: set, delete, add a key, or wrap in nesting."""
    data = copy.deepcopy(BASES[draw(st.sampled_from(bases))])
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(data)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _parent(data, path)
        op = draw(st.sampled_from(["set", "set", "delete", "add", "nest", "numeric"]))
        if op == "set":
            parent[path[-1]] = draw(values)
        elif op == "numeric":  # keep the type, change the size and sign
            old = parent[path[-1]]
            if isinstance(old, float):
                parent[path[-1]] = draw(st.floats(allow_nan=True, allow_infinity=True))
            elif isinstance(old, int) and not isinstance(old, bool):
                parent[path[-1]] = draw(st.integers(-10**20, 10**20))
        elif op == "delete":
            del parent[path[-1]]
        elif op == "add":
            target = parent if isinstance(parent, dict) else data
            target[draw(key_names)] = draw(values)
        else:
            depth = draw(st.integers(1, 60))
            v = parent[path[-1]]
            for _ in range(depth):
                v = [v] if draw(st.booleans()) else {"k": v}
            parent[path[-1]] = v
    return data


def _write(folder: Path, name: str, content: bytes | str) -> Path:
    p = folder / name
    (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
    return p


@FAST
@given(data=mutated())
def test_mutated_scenarios(folder, data):
    result = _load(_write(folder, "mut.yaml", yaml.safe_dump(data, allow_unicode=True)))
    if isinstance(result, Scenario):  # a valid scenario is written back as loadable YAML
        assert isinstance(yaml.safe_load(result.text), dict)


@FAST
@given(data=st.dictionaries(key_names, values, max_size=8))
def test_random_mappings(folder, data):
    assert isinstance(_load(_write(folder, "rnd.yaml", yaml.safe_dump(data))), ScenarioError)


@FAST
@given(raw=st.one_of(st.binary(max_size=400),
                     st.binary(max_size=100).map(lambda b: b"name: x\nlinks: " + b + b"\xff\xfe"),
                     st.text(alphabet="[]{}:,-&*!|>'\"#%@`?\n \t\\abc019.eE+", max_size=200)
                     .map(lambda s: s.encode("utf-8"))))
def test_binary_and_yaml_noise(folder, raw):
    assert isinstance(_load(_write(folder, "raw.yaml", raw)), ScenarioError)


@FAST
@given(key=st.sampled_from([".".join(map(str, p)) for p in _paths(BASES["seed_open_loop"])]
                           + ["links.5.EI", "links.x", "input.profile.x", "", "a..b", "=",
                              "initial.theta.0", "controller.law"]),
       value=st.one_of(scalars.map(lambda v: yaml.safe_dump(v).replace("\n...\n", "").strip()),
                       st.text(max_size=20)))
def test_random_overrides(key, value):
    seed = ROOT / "scenarios" / "seed_open_loop.yaml"
    _load(seed, [f"{key}={value}"])


def _bomb(levels: int, width: int = 9, where: str = "x") -> str:
    lines = [f"l0: &l0 [{', '.join(['lol'] * width)}]"]
    for k in range(1, levels):
        lines.append(f"l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * width)}]")
    lines.append(f"{where}: *l{levels - 1}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("levels, where", [(9, "description"), (9, "links"), (12, "name"),
                                           (9, "initial.theta"), (10, "sensors")])
def test_alias_bombs_are_bounded(folder, levels, where):
    """'Billion laughs': 9^9 ≈ 4e8 (9^12 ≈ 3e11) strings if expanded; refused cheaply."""
    seed_text = (ROOT / "scenarios" / "seed_open_loop.yaml").read_text()
    if "." in where:  # the alias in place of a valid key's value
        top, sub = where.split(".")
        text = seed_text + _bomb(levels, where="bomb") + f"{top}:\n  {sub}: *l{levels - 1}\n"
    else:
        text = _bomb(levels, where=where) + "\n".join(
            ln for ln in seed_text.splitlines() if not ln.startswith(where + ":")) + "\n"
    path = _write(folder, "bomb.yaml", text)
    tracemalloc.start()
    try:
        result = _load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert isinstance(result, ScenarioError)
    assert peak < 50e6


@pytest.mark.parametrize("text", ["name: !!python/object/apply:os.system ['echo pwned']\n",
                                  "!!python/name:os.system\n", "a: !!binary AAAA\n"])
def test_unsafe_tags_are_refused(folder, text):
    assert isinstance(_load(_write(folder, "tag.yaml", text)), ScenarioError)


# ---- the CLI on a handful of cases -----------------------------------------------------------

runner = CliRunner()


@settings(max_examples=int(os.environ.get("FLEXSIM_FUZZ_EXAMPLES", "0")) or 8, deadline=None,
          derandomize=not _N, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=mutated(SINGLE))
def test_cli_run_exit_status(folder, data):
    path = _write(folder, "cli.yaml", yaml.safe_dump(data, allow_unicode=True))
    out = folder / "cli.h5"
    out.unlink(missing_ok=True)
    r = runner.invoke(app, ["run", str(path), "--no-plots", "--out", str(out),
                            "--set", "simulation.duration=0.01", "--set", "simulation.dt=0.001"])
    assert "Traceback" not in r.output
    assert r.exit_code in (0, 2, 3), r.output  # 3: diverged (a valid run, partial log kept)
    if r.exit_code == 2:
        assert r.stderr.startswith("error: ") and r.stderr.count("\n") == 1, r.stderr
        assert not out.exists()
    else:
        assert out.exists()


# ---- crashes found by this file (loader bugs, reported; not fixed here) ------------------------


def test_deep_nesting_is_a_clean_error(folder):
    # PyYAML composes nested nodes recursively: ~500 levels of [ used to escape as RecursionError
    exc = _load(_write(folder, "deep.yaml", "links: " + "[" * 1000 + "]" * 1000 + "\n"))
    assert isinstance(exc, ScenarioError) and exc.key == "scenario" and "nesting" in exc.message


def test_huge_integer_is_a_clean_error(folder):
    # > 4300 digits: Python's int-from-string limit used to escape from yaml.safe_load
    seed = (ROOT / "scenarios" / "seed_open_loop.yaml").read_text()
    exc = _load(_write(folder, "bigint.yaml", seed.replace("modes: 3", "modes: " + "9" * 5000)))
    assert isinstance(exc, ScenarioError) and exc.key == "scenario"
    r = runner.invoke(app, ["run", str(ROOT / "scenarios" / "seed_open_loop.yaml"), "--no-plots",
                            "--out", str(folder / "b.h5"), "--set", "links.0.modes=" + "9" * 5000])
    assert r.exit_code == 2 and r.stderr.startswith("error: links.0.modes:")


def test_key_with_line_break_stays_one_line(folder):
    seed = (ROOT / "scenarios" / "seed_open_loop.yaml").read_text()
    exc = _load(_write(folder, "nl.yaml", seed + '"a\\nb": 1\n'))
    assert isinstance(exc, ScenarioError) and "\n" not in str(exc) and "a\\nb" in str(exc)


def test_huge_length_is_a_clean_error(folder):
    # 3.55e102 m passes the schema; the modal integrals overflow: refused naming the input
    data = copy.deepcopy(BASES["seed_open_loop"])
    data["links"][0]["length"] = 3.550940021659768e102
    r = runner.invoke(app, ["run", str(_write(folder, "huge.yaml", yaml.safe_dump(data))),
                            "--no-plots", "--out", str(folder / "huge.h5"),
                            "--set", "simulation.duration=0.01"])
    assert r.exit_code == 2 and r.stderr.startswith("error: "), r.output
    assert "Traceback" not in r.output and "\n" not in r.stderr.strip()


def test_finite_values_are_kept_exactly(folder):
    """Reference check of the 'valid Scenario' branch: a mutated but valid number survives."""
    data = copy.deepcopy(BASES["seed_open_loop"])
    data["links"][0]["EI"] = math.nextafter(756.65, 1e9)
    sc = _load(_write(folder, "ok.yaml", yaml.safe_dump(data)))
    assert isinstance(sc, Scenario) and sc.spec.links[0].EI == math.nextafter(756.65, 1e9)
