"""The layout rules of docs/architecture.md, checked on the source (a rule broken is a failing test).

- no import cycle between the project's modules (imports inside functions count: a lazy import
  hides a cycle, it does not remove it);
- no private name (``_x``) imported from another module;
- no module over 500 lines, no function over 80 lines (its docstring excluded);
- ``diagbench/`` holds at most four plain modules at its top level;
- the layers: ``diagbench.core`` imports nothing of the project, the physics (``vehicle_models``,
  ``observers``) only ``diagbench.core``, and no library package imports ``diagbench.cli``.

``python tests/test_architecture.py`` prints the figures (the ones quoted in the architecture note).
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("diagbench", "vehicle_models", "observers")
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80
MAX_TOP_LEVEL_MODULES = 4


def modules() -> dict[str, Path]:
    """{dotted module name: file} of every module of the three packages (a package is its __init__)."""
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def _base(name: str, file: Path, node: ast.ImportFrom) -> str:
    """The absolute module an ``ImportFrom`` names (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    package = name.split(".") if file.name == "__init__.py" else name.split(".")[:-1]
    package = package[:len(package) - node.level + 1]
    return ".".join(package + ([node.module] if node.module else []))


def imports(name: str, file: Path, known: dict) -> list[tuple[str, str | None]]:
    """(imported module, imported name or None) for every import in a module, the project's only."""
    out = []
    for node in ast.walk(ast.parse(file.read_text(), str(file))):
        if isinstance(node, ast.Import):
            out += [(a.name, None) for a in node.names if a.name.split(".")[0] in PACKAGES]
        elif isinstance(node, ast.ImportFrom):
            base = _base(name, file, node)
            if base.split(".")[0] not in PACKAGES:
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((sub, None) if sub in known else (base, a.name))
    return [(m, n) for m, n in out if m != name]


def _resolve(module: str, known: dict) -> str | None:
    while module and module not in known:
        module = module.rpartition(".")[0]
    return module or None


def import_graph() -> dict[str, set[str]]:
    known = modules()
    graph = {m: set() for m in known}
    for m, f in known.items():
        for target, _ in imports(m, f, known):
            t = _resolve(target, known)
            if t and t != m and not m.startswith(t + "."):  # a module importing its own package's __init__
                graph[m].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    sys.setrecursionlimit(10000)

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def private_imports() -> list[str]:
    """``module: from other import _name`` for every private name taken from another module."""
    known = modules()
    out = []
    for m, f in known.items():
        for target, name in imports(m, f, known):
            if name and name.startswith("_") and not name.startswith("__"):
                out.append(f"{m}: from {target} import {name}")
    return out


def long_modules() -> dict[str, int]:
    out = {}
    for m, f in modules().items():
        n = len(f.read_text().splitlines())
        if n > MAX_MODULE_LINES:
            out[m] = n
    return out


def long_functions() -> dict[str, int]:
    """{module.function: lines without the docstring} for functions over the limit."""
    out = {}
    for m, f in modules().items():
        for node in ast.walk(ast.parse(f.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            n = node.end_lineno - node.lineno + 1
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant) \
                    and isinstance(body[0].value.value, str):
                n -= body[0].end_lineno - body[0].lineno + 1
            if n > MAX_FUNCTION_LINES:
                out[f"{m}.{node.name}"] = n
    return out


def layer_violations() -> list[str]:
    """``importer -> imported`` for every import against the layers of docs/architecture.md."""
    out = []
    for m, targets in import_graph().items():
        for t in targets:
            if m.startswith("diagbench.core") and not t.startswith("diagbench.core"):
                out.append(f"{m} -> {t} (core imports nothing of the project)")
            elif m.split(".")[0] in ("vehicle_models", "observers") and t.startswith("diagbench") \
                    and not t.startswith("diagbench.core"):
                out.append(f"{m} -> {t} (the physics imports only diagbench.core)")
            elif m.startswith("vehicle_models") and t.startswith("observers"):
                out.append(f"{m} -> {t} (vehicle models know nothing of observers)")
            elif t.startswith("diagbench.cli") and not m.startswith("diagbench.cli"):
                out.append(f"{m} -> {t} (a library package never imports the CLI)")
    return sorted(out)


def top_level_modules() -> list[str]:
    return sorted(p.name for p in (ROOT / "diagbench").glob("*.py") if p.name != "__init__.py")


# --------------------------------------------------------------------------- the rules
def test_the_checker_finds_what_it_looks_for(tmp_path):
    """The rules are not vacuous: a cycle, a private import and the relative-import resolution are seen."""
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
    f = tmp_path / "x.py"
    f.write_text("from .errors import _shown\nfrom ..simulation import faults\nfrom vehicle_models import lti\nimport numpy\n")
    known = {"diagbench.core.errors": None, "diagbench.simulation.faults": None, "vehicle_models.lti": None}
    got = imports("diagbench.core.x", f, known)
    assert sorted(got) == sorted([("diagbench.core.errors", "_shown"), ("diagbench.simulation.faults", None),
                                  ("vehicle_models.lti", None)])
    assert len(modules()) > 50 and import_graph()["diagbench.cli.main"]


def test_no_import_cycle_between_modules():
    assert cycles(import_graph()) == []


def test_no_private_name_imported_from_another_module():
    assert private_imports() == []


def test_no_module_over_500_lines():
    assert long_modules() == {}


def test_no_function_over_80_lines():
    assert long_functions() == {}


def test_no_import_against_the_layers():
    assert layer_violations() == []


def test_diagbench_has_at_most_four_plain_modules_at_its_top_level():
    assert len(top_level_modules()) <= MAX_TOP_LEVEL_MODULES, top_level_modules()


if __name__ == "__main__":
    g = import_graph()
    print(f"modules: {len(g)}; lines: {sum(len(f.read_text().splitlines()) for f in modules().values())}")
    print(f"diagbench top-level plain modules: {len(top_level_modules())} {top_level_modules()}")
    print(f"import cycles: {len(cycles(g))}")
    for c in cycles(g):
        print("   ", " <-> ".join(c))
    p = private_imports()
    print(f"private names imported from another module: {len(p)}")
    for line in p:
        print("   ", line)
    print(f"modules over {MAX_MODULE_LINES} lines: {len(long_modules())}")
    for k, v in sorted(long_modules().items(), key=lambda kv: -kv[1]):
        print(f"    {k} {v}")
    print(f"imports against the layers: {len(layer_violations())}")
    for line in layer_violations():
        print("   ", line)
    print(f"functions over {MAX_FUNCTION_LINES} lines: {len(long_functions())} {long_functions()}")
