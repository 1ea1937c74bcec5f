"""The import graph of rlga_ros has no circles, and nothing imports the command line.

Read from the source with ``ast`` (nothing is imported): every ``import``/``from ... import``
anywhere in a module counts, the deferred ones inside functions too. A circle that only works
because one side imports late is still a circle: neither module can be read, tested or moved
without the other.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = "rlga_ros"


def _modules(root: Path = ROOT) -> dict[str, Path]:
    """Dotted module name -> file, for every .py file of the package (a package is its __init__)."""
    out = {}
    for f in sorted((root / PKG).rglob("*.py")):
        parts = list(f.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def _is_package(name: str, mods: dict[str, Path]) -> bool:
    return mods[name].name == "__init__.py"


def import_edges(root: Path = ROOT) -> dict[str, dict[str, int]]:
    """module -> {imported rlga_ros module: first line}; parent packages of a dotted import are not
    edges (importing ``a.b.c`` runs ``a/__init__`` but does not depend on what it defines)."""
    mods = _modules(root)
    edges: dict[str, dict[str, int]] = {m: {} for m in mods}

    def add(src, dst, line):
        while dst and dst not in mods:  # ``from .x import name``: name is an attribute of x
            dst = dst.rpartition(".")[0]
        if dst and dst != src:
            edges[src].setdefault(dst, line)

    for name, path in mods.items():
        base = name if _is_package(name, mods) else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name == PKG or a.name.startswith(PKG + "."):
                        add(name, a.name, node.lineno)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    pkg = base
                    for _ in range(node.level - 1):
                        pkg = pkg.rpartition(".")[0]
                    target = f"{pkg}.{node.module}" if node.module else pkg
                elif node.module and (node.module == PKG or node.module.startswith(PKG + ".")):
                    target = node.module
                else:
                    continue
                for a in node.names:  # ``from . import launcher``: the submodule
                    sub = f"{target}.{a.name}"
                    add(name, sub if sub in mods else target, node.lineno)
    return edges


def cycles(edges: dict[str, dict[str, int]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = counter[0]
        counter[0] += 1
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def _describe(comp, edges, mods):
    lines = []
    for m in comp:
        for d, line in sorted(edges[m].items()):
            if d in comp:
                lines.append(f"  {mods[m].relative_to(ROOT)}:{line} imports {d}")
    return f"circle of {len(comp)} modules:\n" + "\n".join(lines)


def test_no_import_cycles():
    edges, mods = import_edges(), _modules()
    found = cycles(edges)
    assert not found, "\n".join(_describe(c, edges, mods) for c in found)


def test_the_command_line_is_imported_by_nothing():
    """cli.py is parser + dispatch: a helper another module needs lives with its concept."""
    users = {m: line for m, e in import_edges().items() for d, line in e.items() if d == f"{PKG}.cli"}
    assert not users, f"modules importing {PKG}.cli: {users}"


def test_the_cycle_finder_sees_a_deferred_circle(tmp_path):
    """The checker itself: a circle closed by an import inside a function is found."""
    pkg = tmp_path / PKG
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from ..a import g\n")
    (pkg / "c.py").write_text("from . import a\n")
    edges = import_edges(tmp_path)
    assert cycles(edges) == [[f"{PKG}.a", f"{PKG}.sub.b"]]
