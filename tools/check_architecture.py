"""Check two rules of railrig's architecture by reading the source with :mod:`ast`.

    python tools/check_architecture.py [--root DIR] [--acyclic-folder NAME ...]

1. **No private name crosses a module boundary.**  No module of ``src/railrig`` and no test
   under ``tests`` may import a ``_private`` name from another railrig module
   (``from railrig.analysis.frequency import _balanced``), read one through a module it imported
   (``fr._balanced`` after ``import railrig.analysis.frequency as fr``), or import a private module
   (``railrig.cli.common``) from outside the package that holds it.  Dunder names
   (``__version__``) are public.
2. **No import cycle between the folders (sub-packages) of railrig.**  Folder ``P`` depends on
   folder ``Q`` when a module in ``P`` imports a module in ``Q``; the dependency graph must have
   no cycle.  Modules that sit directly in ``src/railrig`` are not units of this rule.
3. **No import cycle between the modules of an opted-in folder** (:data:`ACYCLIC_FOLDERS`,
   or ``--acyclic-folder``): inside such a folder (its sub-packages included), module ``a``
   depends on module ``b`` when ``a`` imports ``b`` by name; that graph must have no cycle.
   Folders not opted in may still have cycles between their own modules.

Imports inside functions (lazy imports) count like module-level ones: they are dependencies
all the same.  On a violation every offending import is printed with its file and line, a cycle
as the chain of folders with one import that makes each step; the exit status is then 1.
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import dataclass
from pathlib import Path

PACKAGE = "railrig"
ACYCLIC_FOLDERS = ("report",)
"""Folders whose modules must not import each other in a cycle (rule 3)."""


@dataclass(frozen=True)
class Import:
    """One import: ``source`` file, ``line``, the imported module, the names taken from it."""

    source: Path
    line: int
    module: str
    names: tuple[str, ...]
    alias: str | None  # the local name bound to the module (``import x as alias``)


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


class Tree:
    """The modules of one ``src/railrig`` tree."""

    def __init__(self, src: Path):
        self.src = src
        self.package_dir = src / PACKAGE
        self.modules: dict[str, Path] = {}
        for path in sorted(self.package_dir.rglob("*.py")):
            rel = path.relative_to(src).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            self.modules[".".join(parts)] = path

    def is_package(self, module: str) -> bool:
        path = self.modules.get(module)
        return path is not None and path.name == "__init__.py"

    def module_of(self, path: Path) -> str | None:
        for name, p in self.modules.items():
            if p == path:
                return name
        return None

    def folder(self, module: str) -> str | None:
        """The first-level sub-package holding ``module`` (``None`` for flat modules)."""
        parts = module.split(".")
        if len(parts) < 2 or parts[0] != PACKAGE:
            return None
        top = f"{PACKAGE}.{parts[1]}"
        return parts[1] if self.is_package(top) else None


def _imports(path: Path, tree: Tree, module: str | None) -> list[Import]:
    """Every railrig import in one file (all nesting levels), relative ones resolved."""
    node = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    if module is None:
        package = ""
    else:
        package = module if tree.is_package(module) else module.rpartition(".")[0]
    out: list[Import] = []
    for n in ast.walk(node):
        if isinstance(n, ast.Import):
            for a in n.names:
                if a.name == PACKAGE or a.name.startswith(PACKAGE + "."):
                    # ``import railrig.x.y`` binds ``railrig``; ``as z`` binds the module itself
                    out.append(Import(path, n.lineno, a.name, (), a.asname))
        elif isinstance(n, ast.ImportFrom):
            if n.level:
                base = package.split(".") if package else []
                if n.level > 1:
                    base = base[: len(base) - (n.level - 1)]
                target = ".".join(base + ([n.module] if n.module else []))
            else:
                target = n.module or ""
            if not (target == PACKAGE or target.startswith(PACKAGE + ".")):
                continue
            modules, names = [], []
            for a in n.names:
                sub = f"{target}.{a.name}"
                if sub in tree.modules:  # ``from railrig import frequency``: a module
                    modules.append((sub, a.asname or a.name))
                else:
                    names.append(a.name)
            if names:
                out.append(Import(path, n.lineno, target, tuple(names), None))
            for sub, alias in modules:
                out.append(Import(path, n.lineno, sub, (), alias))
    return out


def _private_module_part(module: str) -> str | None:
    """The package inside which ``module`` may be imported, when a part of its path is
    private (``railrig.cli.common`` → ``railrig.cli``)."""
    parts = module.split(".")
    for k, p in enumerate(parts):
        if _is_private(p):
            return ".".join(parts[:k])
    return None


def _within(module: str | None, package: str) -> bool:
    return module is not None and (module == package or module.startswith(package + "."))


def private_violations(tree: Tree, tests: Path | None) -> list[str]:
    """Rule 1 over the package and (when given) the tests folder."""
    files = [(p, m) for m, p in tree.modules.items()]
    if tests is not None and tests.is_dir():
        files += [(p, None) for p in sorted(tests.rglob("*.py"))]
    problems: list[str] = []
    for path, module in files:
        imports = _imports(path, tree, module)
        aliases: dict[str, str] = {}
        for imp in imports:
            where = f"{_show(path, tree)}:{imp.line}"
            inside = _private_module_part(imp.module)
            if inside is not None and not _within(module, inside):
                problems.append(f"{where}: imports the private module {imp.module} from "
                                f"outside {inside}")
            if imp.module != module:
                for name in imp.names:
                    if _is_private(name):
                        problems.append(f"{where}: imports the private name {name} from "
                                        f"{imp.module}")
            if imp.alias is not None and imp.module != module:
                aliases[imp.alias] = imp.module
        if aliases:
            node = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            for n in ast.walk(node):
                if (isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name)
                        and n.value.id in aliases and _is_private(n.attr)):
                    target = aliases[n.value.id]
                    if f"{target}.{n.attr}" in tree.modules:
                        continue  # a submodule reached as an attribute: judged as a module
                    problems.append(f"{_show(path, tree)}:{n.lineno}: uses the private name "
                                    f"{n.attr} of {target}")
    return sorted(set(problems))


def _show(path: Path, tree: Tree) -> str:
    for base in (tree.src.parent, tree.src):
        try:
            return str(path.relative_to(base))
        except ValueError:
            continue
    return str(path)


def folder_graph(tree: Tree) -> dict[str, dict[str, Import]]:
    """``{folder: {folder it imports: one import that makes the step}}``."""
    graph: dict[str, dict[str, Import]] = {}
    for module, path in tree.modules.items():
        a = tree.folder(module)
        if a is None:
            continue
        graph.setdefault(a, {})
        for imp in _imports(path, tree, module):
            b = tree.folder(imp.module)
            if b is not None and b != a and b not in graph[a]:
                graph[a][b] = imp
    return graph


def _strongly_connected(graph: dict[str, dict[str, Import]]) -> list[list[str]]:
    """Tarjan's algorithm (Tarjan 1972): the strongly connected components."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, {})):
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
            out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _cycle_in(component: list[str], graph: dict[str, dict[str, Import]]) -> list[str]:
    """One closed chain ``[a, b, …, a]`` through the first folder of a component."""
    members = set(component)
    start = component[0]
    # breadth-first search back to the start inside the component: the shortest cycle
    parent: dict[str, str] = {}
    frontier = [start]
    seen = {start}
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph.get(v, {})):
                if w not in members:
                    continue
                if w == start:
                    chain = [start]
                    u = v
                    while u != start:
                        chain.append(u)
                        u = parent[u]
                    chain.append(start)
                    chain = [start] + list(reversed(chain[1:-1])) + [start]
                    return chain
                if w not in seen:
                    seen.add(w)
                    parent[w] = v
                    nxt.append(w)
        frontier = nxt
    return component + [component[0]]


def cycle_violations(tree: Tree) -> list[str]:
    """Rule 2: one message per cycle, the chain of folders and the import of every step."""
    graph = folder_graph(tree)
    problems = []
    for comp in _strongly_connected(graph):
        if len(comp) < 2:
            continue
        chain = _cycle_in(comp, graph)
        lines = ["import cycle between folders: " + " -> ".join(chain)]
        for a, b in zip(chain, chain[1:], strict=False):
            imp = graph[a][b]
            lines.append(f"    {_show(imp.source, tree)}:{imp.line}: {a} imports {imp.module}")
        if len(comp) > len(chain) - 1:
            lines.append("    (the cycle is part of a larger knot: " + ", ".join(comp) + ")")
        problems.append("\n".join(lines))
    return problems


def module_graph(tree: Tree, folder: str) -> dict[str, dict[str, Import]]:
    """``{module: {module it imports: the import}}`` between the modules of ``folder``
    (``railrig.<folder>`` and everything under it; module names relative to ``railrig``)."""
    prefix = f"{PACKAGE}.{folder}"
    graph: dict[str, dict[str, Import]] = {}
    for module, path in tree.modules.items():
        if not _within(module, prefix):
            continue
        a = module.removeprefix(PACKAGE + ".")
        graph.setdefault(a, {})
        for imp in _imports(path, tree, module):
            if imp.module == module or not _within(imp.module, prefix) \
                    or imp.module not in tree.modules:
                continue
            b = imp.module.removeprefix(PACKAGE + ".")
            graph[a].setdefault(b, imp)
    return graph


def module_cycle_violations(tree: Tree, folder: str) -> list[str]:
    """Rule 3 for one folder: one message per cycle, the chain of modules and the import of
    every step."""
    graph = module_graph(tree, folder)
    problems = []
    for comp in _strongly_connected(graph):
        if len(comp) < 2:
            continue
        chain = _cycle_in(comp, graph)
        lines = [f"import cycle between modules of {folder}/: " + " -> ".join(chain)]
        for a, b in zip(chain, chain[1:], strict=False):
            imp = graph[a][b]
            lines.append(f"    {_show(imp.source, tree)}:{imp.line}: {a} imports {b}")
        problems.append("\n".join(lines))
    return problems


def check(root: Path, acyclic_folders: tuple[str, ...] = ACYCLIC_FOLDERS) -> list[str]:
    """All violations in the repository at ``root`` (``root/src/railrig``, ``root/tests``);
    rule 3 for each of ``acyclic_folders`` that exists."""
    tree = Tree(root / "src")
    problems = private_violations(tree, root / "tests") + cycle_violations(tree)
    for folder in acyclic_folders:
        if tree.is_package(f"{PACKAGE}.{folder}"):
            problems += module_cycle_violations(tree, folder)
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1],
                        help="repository root holding src/railrig and tests (default: this "
                             "script's repository)")
    parser.add_argument("--acyclic-folder", dest="acyclic", action="append", default=None,
                        metavar="NAME", help="a folder whose modules must not import each "
                        "other in a cycle (repeatable; default: "
                        + ", ".join(ACYCLIC_FOLDERS) + ")")
    args = parser.parse_args(argv)
    problems = check(args.root, tuple(args.acyclic) if args.acyclic else ACYCLIC_FOLDERS)
    for p in problems:
        print(p)
    if problems:
        print(f"{len(problems)} architecture problem(s)")
        return 1
    print("architecture: no private names across modules, no import cycles between folders "
          "nor between the modules of " + ", ".join(f"{f}/" for f in ACYCLIC_FOLDERS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
