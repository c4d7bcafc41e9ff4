"""Import circles among the project's own modules: files that import each other, directly or
round a loop, in the Rust core (`use crate::...`, `super::...`, paths in the code) and in the
Python package (`import limbtrack...`, `from . import ...`, at any depth in a file).

    python scripts/import_circles.py

Prints each circle, its files and the names one takes from the next, and exits 1 if there is
one. A Rust module and the files it declares (`mod.rs` and its children) are one unit: a parent
names its children to declare them, and they take its types.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORE = ROOT / "crates" / "limbtrack-core" / "src"
PACKAGE = ROOT / "python" / "limbtrack"


def rust_module_of(path: Path, core: Path) -> tuple[str, ...]:
    parts = path.relative_to(core).with_suffix("").parts
    if parts[-1] in ("mod", "lib"):
        parts = parts[:-1]
    return parts


def rust_edges(core: Path = CORE) -> dict[Path, dict[Path, set[str]]]:
    """file -> file -> names, for `crate::a::b` and `super::c` paths in each file of `core`."""
    files = {rust_module_of(p, core): p for p in core.rglob("*.rs")}
    edges: dict[Path, dict[Path, set[str]]] = {p: {} for p in files.values()}
    for module, path in files.items():
        text = re.sub(r"//[^\n]*", "", path.read_text())
        text = text.split("#[cfg(test)]")[0]
        parent = module if path.name == "mod.rs" else module[:-1]
        for match in re.finditer(r"\b(crate|super)((?:::\w+)+)(?:::\{([^}]*)\})?", text):
            within = parent[:-1] if path.name == "mod.rs" else parent
            base = () if match.group(1) == "crate" else within
            segments = base + tuple(s for s in match.group(2).split("::") if s)
            group = (match.group(3) or "").split(",")
            items = [i.strip().split("::")[0] for i in group if i.strip()]
            for item in items or [None]:
                full = segments + ((item,) if item else ())
                target = next((full[:k] for k in range(len(full), 0, -1) if full[:k] in files),
                              None)
                if target is None or target == module:
                    continue
                if target == module[:-1] or module == target[:-1]:
                    continue
                name = full[len(target)] if len(full) > len(target) else full[-1]
                edges[path].setdefault(files[target], set()).add(name)
    return edges


def python_module_of(path: Path, package: Path) -> tuple[str, ...]:
    parts = (package.name,) + path.relative_to(package).with_suffix("").parts
    return parts[:-1] if parts[-1] == "__init__" else parts


def python_edges(root: Path = PACKAGE) -> dict[Path, dict[Path, set[str]]]:
    """file -> file -> names, for every import of the package `root` in each of its files."""
    files = {python_module_of(p, root): p for p in root.rglob("*.py")}
    edges: dict[Path, dict[Path, set[str]]] = {p: {} for p in files.values()}
    for module, path in files.items():
        package = module if path.name == "__init__.py" else module[:-1]
        for node in ast.walk(ast.parse(path.read_text())):
            targets: list[tuple[tuple[str, ...], str]] = []
            if isinstance(node, ast.Import):
                targets = [(tuple(a.name.split(".")), a.name) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = tuple((node.module or "").split(".")) if node.module else ()
                if node.level:
                    up = package[: len(package) - node.level + 1]
                    base = up + base
                for alias in node.names:
                    submodule = base + (alias.name,)
                    known = submodule in files or submodule == ("limbtrack", "_core")
                    chosen = submodule if known else base
                    targets.append((chosen, alias.name))
            for name_path, name in targets:
                # The compiled core is no file of the package.
                if name_path[:2] == ("limbtrack", "_core"):
                    continue
                target = next((name_path[:k] for k in range(len(name_path), 0, -1)
                               if name_path[:k] in files), None)
                if target is None or target == module:
                    continue
                edges[path].setdefault(files[target], set()).add(name)
    return edges


def circles(edges: dict[Path, dict[Path, set[str]]]) -> list[list[Path]]:
    """The strongly connected components of more than one file (Tarjan)."""
    index: dict[Path, int] = {}
    low: dict[Path, int] = {}
    stack: list[Path] = []
    on_stack: set[Path] = set()
    found: list[list[Path]] = []

    def visit(v: Path) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(10_000)
    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def main() -> int:
    status = 0
    for language, edges in (("Rust", rust_edges()), ("Python", python_edges())):
        for circle in circles(edges):
            status = 1
            print(f"{language} circle: " + ", ".join(str(p.relative_to(ROOT)) for p in circle))
            members = set(circle)
            for a in circle:
                for b, names in sorted(edges[a].items()):
                    if b in members:
                        print(f"  {a.relative_to(ROOT)} -> {b.relative_to(ROOT)}: "
                              + ", ".join(sorted(names)))
    if status == 0:
        print("no import circle")
    return status


if __name__ == "__main__":
    sys.exit(main())
