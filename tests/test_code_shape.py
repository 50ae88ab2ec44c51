"""The shape of the code (issue 22, "Done when"): no function outside the compiled kernels is
longer than 80 lines, and no compiled kernel that Python calls takes more than 20 positional
parameters (pack them into tuples of arrays, as ``flexsim.model.chain_numba._run`` does).

Read from the source with ``ast``.  A function's length runs from its ``def`` line to its last
line (decorators not counted, docstring and nested functions counted).  Compiled: decorated
with numba's ``njit`` / ``jit`` (with or without arguments), or rebound as
``f = njit(...)(f)`` anywhere in its module (``flexsim.model.chain_nl`` compiles that way).  An
entry point is a compiled function whose name is used outside every compiled function body (a
call from Python, ``run_cases(kernel, ...)``, an import into another module); a kernel only
other kernels call is internal and may take what it likes.

Pending: only functions in the files issue 26 is changing (the lead's), named one by one, and
the test fails when one of them is fixed (so the entry is deleted, not forgotten).
"""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 80
MAX_POSITIONAL = 20

#: too long (none left; a new one must be split, not listed)
PENDING_LONG: set[str] = set()
#: compiled entries with more than 20 positional parameters (none left)
PENDING_WIDE: set[str] = set()

_COMPILER = re.compile(r"\b(njit|jit)\b")


def _modules(root: Path) -> dict[str, Path]:
    out = {}
    for path in sorted((root / "flexsim").rglob("*.py")):
        name = ".".join(path.relative_to(root).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = path
    return out


def _functions(tree: ast.AST) -> list[tuple[str, ast.FunctionDef]]:
    """(qualified name inside the module, node) of every function, methods and nested ones."""
    out = []

    def walk(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out.append((prefix + child.name, child))
                walk(child, prefix + child.name + ".")
            elif isinstance(child, ast.ClassDef):
                walk(child, prefix + child.name + ".")
            else:
                walk(child, prefix)

    walk(tree, "")
    return out


def _rebound(tree: ast.AST) -> tuple[set[str], set[int]]:
    """Names compiled by ``f = njit(...)(f)`` / ``f = njit(f)``, and those statements' ids."""
    names, stmts = set(), set()
    for node in ast.walk(tree):
        if (isinstance(node, ast.Assign) and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name) and isinstance(node.value, ast.Call)
                and _COMPILER.search(ast.unparse(node.value.func))
                and any(isinstance(a, ast.Name) and a.id == node.targets[0].id
                        for a in node.value.args)):
            names.add(node.targets[0].id)
            stmts.add(id(node))
    return names, stmts


def _is_compiled(fn: ast.FunctionDef, rebound: set[str]) -> bool:
    return fn.name in rebound or any(_COMPILER.search(ast.unparse(d))
                                     for d in fn.decorator_list)


@functools.lru_cache(maxsize=4)     # the package is read once for the two rules
def _scan(root: Path = ROOT) -> tuple[dict[str, int], dict[str, tuple[int, str]], set[str]]:
    """(long non-compiled functions -> lines, compiled functions -> (positional parameters,
    ``module.name`` as Python refers to it), names used outside compiled bodies:
    ``module.name`` for the module's own uses and for imports from another module)."""
    long_fns: dict[str, int] = {}
    compiled: dict[str, tuple[int, str]] = {}
    used: set[str] = set()
    mods = _modules(root)
    for mod, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        rebound, rebind_stmts = _rebound(tree)
        inside: set[int] = set()      # ids of nodes inside compiled bodies
        for qual, fn in _functions(tree):
            n_lines = fn.end_lineno - fn.lineno + 1
            if _is_compiled(fn, rebound):
                compiled[f"{mod}.{qual}"] = (len(fn.args.posonlyargs) + len(fn.args.args),
                                             f"{mod}.{fn.name}")
                inside |= {id(n) for n in ast.walk(fn)}
            elif n_lines > MAX_LINES:
                long_fns[f"{mod}.{qual}"] = n_lines
        skip = inside | {id(n) for s in ast.walk(tree) if id(s) in rebind_stmts
                         for n in ast.walk(s)}
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load):
                used.add(f"{mod}.{node.id}")
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                used |= {f"{node.module}.{a.name}" for a in node.names}
    return long_fns, compiled, used


def _wide_entries(root: Path = ROOT) -> dict[str, int]:
    _, compiled, used = _scan(root)
    return {q: n for q, (n, ref) in compiled.items() if n > MAX_POSITIONAL and ref in used}


def test_no_long_function_outside_compiled_kernels():
    long_fns, _, _ = _scan(ROOT)
    new = {q: n for q, n in long_fns.items() if q not in PENDING_LONG}
    assert not new, f"functions longer than {MAX_LINES} lines (split them): {new}"
    fixed = PENDING_LONG - set(long_fns)
    assert not fixed, f"no longer too long: delete from PENDING_LONG: {sorted(fixed)}"


def test_no_wide_compiled_entry():
    wide = _wide_entries(ROOT)
    new = {q: n for q, n in wide.items() if q not in PENDING_WIDE}
    assert not new, (f"compiled entry points with more than {MAX_POSITIONAL} positional "
                     f"parameters (pack them into tuples): {new}")
    fixed = PENDING_WIDE - set(wide)
    assert not fixed, f"no longer too wide: delete from PENDING_WIDE: {sorted(fixed)}"


def test_the_scan_sees_compiled_and_long_functions(tmp_path):
    """The rules on a planted package: a long plain function, a long compiled one (decorated
    and rebound), a wide entry called from Python and a wide kernel only a kernel calls."""
    pkg = tmp_path / "flexsim"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    body = "\n".join(f"    x{i} = {i}" for i in range(81))
    wide = ", ".join(f"a{i}" for i in range(21))
    (pkg / "m.py").write_text(
        "from numba import njit\n"
        f"def plain():\n{body}\n"
        f"@njit(cache=True)\ndef deco():\n{body}\n"
        f"def later():\n{body}\n"
        "later = njit(cache=True)(later)\n"
        f"@njit\ndef inner({wide}):\n    return a0\n"
        f"@njit\ndef entry({wide}):\n    return inner({wide})\n"
        f"def call():\n    return entry({wide})\n")
    long_fns, compiled, _ = _scan(tmp_path)
    assert long_fns == {"flexsim.m.plain": 82}
    assert set(compiled) == {"flexsim.m.deco", "flexsim.m.later", "flexsim.m.inner",
                             "flexsim.m.entry"}
    assert _wide_entries(tmp_path) == {"flexsim.m.entry": 21}
