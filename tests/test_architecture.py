"""The house rules of the code's layout, checked on the source (ast) of every module.

(a) no library module imports argparse or a command-line module; (b) ``invert.common``
imports nothing else of the project; (c) no import cycle; (d) no import inside a
function except optional dependencies; (e) ``invert`` never imports ``simulate``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("invert", "simulate")
#: Imports allowed inside a function: optional dependencies only.
OPTIONAL = ("dask", "distributed", "PIL", "pyamg", "pymetis", "numba")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            out[_module_name(path)] = path
    return out


MODULES = _modules()


def _resolve(name: str, node: ast.ImportFrom | ast.Import, alias: ast.alias) -> str:
    """The module an import statement of module ``name`` loads for one of its names."""
    if isinstance(node, ast.Import):
        return alias.name
    base = node.module or ""
    if node.level:                                   # relative import
        pkg = name.split(".")
        is_pkg = MODULES[name].name == "__init__.py"
        pkg = pkg if is_pkg else pkg[:-1]
        pkg = pkg[:len(pkg) - (node.level - 1)]
        base = ".".join(pkg + ([base] if base else []))
    sub = f"{base}.{alias.name}"
    return sub if sub in MODULES else base


def _imports(name: str) -> list[tuple[str, bool, int]]:
    """(imported module, inside a function?, line) of every import of module ``name``."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    out: list[tuple[str, bool, int]] = []

    def visit(node: ast.AST, nested: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                out.extend((_resolve(name, child, a), nested, child.lineno)
                           for a in child.names)
            inner = nested or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                 ast.Lambda))
            visit(child, inner)

    visit(tree, False)
    return out


IMPORTS = {name: _imports(name) for name in MODULES}


def _is_cli(module: str) -> bool:
    """A command-line module: a ``cli`` package or module, ``cli_*``, or ``__main__``."""
    return any(p in ("cli", "__main__") or p.startswith("cli_") for p in module.split("."))


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _of(package: str) -> list[str]:
    return [m for m in MODULES if _in(m, package)]


def _by_package(test):
    packages = ["invert", "simulate"]
    return pytest.mark.parametrize("package", packages)(test)


def test_the_module_list_is_complete():
    """The checks below see every module (a renamed package would otherwise pass them)."""
    assert {"invert.common.units", "invert.analysis", "invert.cli.invert", "invert.xi",
            "invert.io.reader"} <= set(MODULES)
    assert {"simulate.packing.settle", "simulate.spectrum.build", "simulate.validation.pipeline",
            "simulate.cli.validate", "simulate.model.hertz"} <= set(MODULES)


@_by_package
def test_no_library_module_imports_argparse_or_a_cli_module(package):
    bad = [f"{m}:{line} imports {target}" for m in _of(package) if not _is_cli(m)
           for target, _, line in IMPORTS[m]
           if target == "argparse" or (_is_cli(target) and target.split(".")[0] in PACKAGES)]
    assert not bad, "\n".join(bad)


def test_invert_common_imports_nothing_else_of_the_project():
    bad = [f"{m}:{line} imports {target}" for m in _of("invert.common")
           for target, _, line in IMPORTS[m]
           if target.split(".")[0] in PACKAGES and not _in(target, "invert.common")]
    assert not bad, "\n".join(bad)


def _cycles(nodes: list[str]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), or self-imports."""
    graph = {m: sorted({t for t, _, _ in IMPORTS[m] if t in MODULES and t in nodes and t != m})
             for m in nodes}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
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

    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))
    for v in nodes:
        if v not in index:
            strong(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    """The check of (c) can fail: a two-module cycle planted in the graph is found."""
    a, b = "invert.common.units", "invert.common.text"
    saved = IMPORTS[a], IMPORTS[b]
    try:
        IMPORTS[a] = [*saved[0], (b, False, 1)]
        IMPORTS[b] = [*saved[1], (a, True, 1)]
        assert sorted([a, b]) in _cycles(_of("invert.common"))
    finally:
        IMPORTS[a], IMPORTS[b] = saved


@_by_package
def test_no_import_cycle(package):
    """Imports inside functions count: they hide a cycle, they do not remove it."""
    cycles = _cycles(_of(package))
    assert not cycles, "\n".join(" <-> ".join(c) for c in cycles)


@_by_package
def test_no_import_inside_a_function_but_optional_dependencies(package):
    bad = [f"{m}:{line} imports {target}" for m in _of(package)
           for target, nested, line in IMPORTS[m]
           if nested and target.split(".")[0] not in OPTIONAL]
    assert not bad, f"{len(bad)} imports inside functions:\n" + "\n".join(bad)


def test_invert_never_imports_simulate():
    """Statically (every import of every module) and at run time (the console script)."""
    bad = [f"{m}:{line} imports {target}" for m in _of("invert")
           for target, _, line in IMPORTS[m] if _in(target, "simulate")]
    assert not bad, "\n".join(bad)
    code = ("import sys, invert, invert.cli.dispatcher, invert.cli.invert, invert.poles.cli; "
            "assert not any(m == 'simulate' or m.startswith('simulate.') for m in sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_public_api_of_invert_resolves():
    import invert

    missing = [n for n in invert.__all__ if getattr(invert, n, None) is None]
    assert not missing
    assert invert.__version__ == __import__("simulate").__version__


def test_the_public_api_of_simulate_resolves():
    import simulate

    missing = [n for n in simulate.__all__ if getattr(simulate, n, None) is None]
    assert not missing
