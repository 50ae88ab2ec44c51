"""The import graph of ``flexsim/`` (issue 22): no cycle, function-level imports included, and
a model layer that imports nothing above it.

The graph is read from the source with ``ast`` (every ``import`` and ``from ... import``
anywhere in a module: at module level, in functions, under ``TYPE_CHECKING``), resolved as
``/work/shared/tools/import_cycles.py`` resolves it: a name that is not a module counts as an
import of the longest module prefix it has; ``from package import name`` counts the package and,
where ``name`` is a submodule, the submodule.  A lazy import may defer a heavy module; it may
not hide a cycle, so lazy imports count like the others.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "flexsim"

#: modules outside ``flexsim.model`` that the model layer may import: leaves of the package
#: (they import nothing of flexsim, checked below): the error types and the version string
FOUNDATION = ("flexsim.errors", "flexsim._version")

#: imports that are known and whose removal is pending (none left: issue 26 moved
#: ``compiled_kernel``/``compiled_records`` into ``flexsim.model.single_link_numba`` and its
#: imports to the model layer); each entry must still exist (the test says when to delete one)
PENDING_CYCLES: set[frozenset[str]] = set()
PENDING_UP: dict[str, set[str]] = {}


def _modules() -> dict[str, Path]:
    mods = {}
    for path in PACKAGE.rglob("*.py"):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        mods[name.removesuffix(".__init__")] = path
    return mods


def _targets(mods: dict[str, Path], cur: str, node: ast.Import | ast.ImportFrom) -> set[str]:
    pkg = cur if mods[cur].name == "__init__.py" else cur.rsplit(".", 1)[0]
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        base = node.module or ""
        if node.level:
            parts = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
            base = ".".join(parts + ([base] if base else []))
        names = [base] + [f"{base}.{a.name}" for a in node.names]
    out = set()
    for n in names:
        while n and n not in mods:
            n = n.rsplit(".", 1)[0] if "." in n else ""
        if n and n != cur:
            out.add(n)
    return out


def import_graph() -> dict[str, set[str]]:
    """module -> the flexsim modules it imports (function-level imports included)."""
    mods = _modules()
    graph = {m: set() for m in mods}
    for m, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                graph[m] |= {t for t in _targets(mods, m, node) if t.startswith("flexsim")}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[frozenset[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(frozenset(comp))
    return out


def test_the_cycle_finder_finds_a_planted_cycle_and_passes_a_dag():
    # the referee itself: a 3-cycle plus a tail is one component; a DAG has none
    g = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"a"}}
    assert cycles(g) == [frozenset("abc")]
    assert cycles({"a": {"b", "c"}, "b": {"c"}, "c": set()}) == []
    assert cycles({"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"c"}}) == [frozenset("ab"),
                                                                         frozenset("cd")]


def test_function_level_imports_are_edges():
    # a lazy import inside a function counts: the engine registry reaches the chain's and the
    # exact engine's builders that way (flexsim.build._build_chain, _build_exact)
    g = import_graph()
    assert {"flexsim.build_chain", "flexsim.drivers.exact_run"} <= g["flexsim.build"]
    assert "flexsim.scenario.kind" in g["flexsim.system"]
    assert len(g) > 80


def test_the_import_graph_has_no_cycle():
    found = cycles(import_graph())
    new = [sorted(c) for c in found if c not in PENDING_CYCLES]
    assert not new, f"import cycles: {new}"
    gone = [sorted(c) for c in PENDING_CYCLES if c not in found]
    assert not gone, f"no longer cycles, delete them from PENDING_CYCLES: {gone}"


def test_the_model_layer_imports_nothing_above_it():
    g = import_graph()
    up = {m: {t for t in ts if not t.startswith("flexsim.model") and t not in FOUNDATION}
          for m, ts in g.items() if m.startswith("flexsim.model")}
    bad = {m: sorted(ts - PENDING_UP.get(m, set())) for m, ts in up.items()
           if ts - PENDING_UP.get(m, set())}
    assert not bad, f"flexsim.model imports from above it: {bad}"
    stale = {m: sorted(ts - up.get(m, set())) for m, ts in PENDING_UP.items()
             if ts - up.get(m, set())}
    assert not stale, f"delete from PENDING_UP, no longer imported: {stale}"
    for leaf in FOUNDATION:
        assert not g[leaf], f"{leaf} must stay a leaf, imports {sorted(g[leaf])}"


def test_scenario_kind_reads_the_scenario_only():
    # the one dispatch decides from the validated spec: no physics, no builder, no driver
    assert {t for t in import_graph()["flexsim.scenario.kind"]
            if not t.startswith("flexsim.scenario")} <= set(FOUNDATION)
