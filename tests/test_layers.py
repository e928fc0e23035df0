"""The house in folders (docs/architecture.md): every import keeps its package's row, no circles.

The rules are read from the table in docs/architecture.md, so the document and the folders
cannot drift apart. Every import counts: at the top of a module, inside a function (imported
where used), and under ``if TYPE_CHECKING`` (a type is a dependency too).
"""

from __future__ import annotations

import ast
import pathlib
import re

from .golden import HERE

ROOT = HERE.parent.parent
PACKAGE = ROOT / "rbcnc"
DOC = ROOT / "docs" / "architecture.md"
ROW = re.compile(r"^\| (\d+) \| `(\w+)/` \| .* \| ([^|]*) \|$")


def table(text: str) -> dict[str, tuple[int, set[str]]]:
    """package -> (row, the packages it may import), from the document's table."""
    rules = {}
    for line in text.splitlines():
        found = ROW.match(line)
        if found:
            rules[found[2]] = (int(found[1]), set(re.findall(r"`(\w+)`", found[3])))
    return rules


def modules(root: pathlib.Path) -> dict[str, pathlib.Path]:
    """Every module of the package at ``root``, by dotted name (a package by its own name)."""
    found = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def imports(name: str, path: pathlib.Path, known: dict[str, pathlib.Path]) -> list[tuple[int, str]]:
    """(line, module) for each module of the package that ``name`` imports, wherever the import stands."""
    top = name.split(".")[0]
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else []))
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known and "." in target:
                target = target.rsplit(".", 1)[0]
            if target in known and target != name and target.split(".")[0] == top:
                out.append((node.lineno, target))
    return out


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def problems(root: pathlib.Path, rules: dict[str, tuple[int, set[str]]]) -> list[str]:
    """Every way the package at ``root`` breaks the table: an import up a row or past the row's list, a circle,
    a package the table does not name (or a row with no package), a loose module at the top."""
    top = root.name
    known = modules(root)
    said = []
    for path in sorted(root.iterdir()):
        if path.suffix == ".py" and path.name not in ("__init__.py", "__main__.py"):
            said.append(f"{top}/{path.name} is a module at the top of {top}/: it belongs in a package of the table")
    folders = {p.name for p in root.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    said += [f"{top}/{name}/ is not in the table of docs/architecture.md" for name in sorted(folders - set(rules))]
    said += [f"the table names {name}/, which is not a package of {top}/" for name in sorted(set(rules) - folders)]
    graph: dict[str, set[str]] = {}
    for name, path in known.items():
        graph[name] = set()
        here = name.split(".")[1] if name.count(".") else None
        for line, target in imports(name, path, known):
            graph[name].add(target)
            there = target.split(".")[1] if target.count(".") else None
            if here is None or there is None or here == there or here not in rules:
                continue
            row, allowed = rules[here]
            where = f"{path.relative_to(root.parent)}:{line}"
            if there not in rules:
                continue  # said above
            if rules[there][0] >= row:
                said.append(f"{where} imports {target}: {there}/ (row {rules[there][0]}) is not below {here}/ "
                            f"(row {row})")
            elif there not in allowed:
                said.append(f"{where} imports {target}: {here}/ may import {', '.join(sorted(allowed)) or 'nothing'}")
    for name, (row, allowed) in rules.items():
        above = sorted(other for other in allowed if other in rules and rules[other][0] >= row)
        if above:
            said.append(f"the table lets {name}/ (row {row}) import {', '.join(above)}, not below it")
    said += ["a circle of imports: " + " -> ".join(component) for component in circles(graph)]
    return said


def test_every_import_keeps_its_row_and_none_closes_a_circle():
    assert problems(PACKAGE, table(DOC.read_text(encoding="utf-8"))) == []


def test_the_table_names_every_package_and_ranks_them():
    rules = table(DOC.read_text(encoding="utf-8"))
    assert len(rules) >= 12 and rules["canon"][1] == set() and rules["cli"][0] == max(row for row, _ in rules.values())


def test_an_upward_import_a_circle_and_a_loose_module_are_each_found(tmp_path):
    root = tmp_path / "pkg"
    for folder in ("low", "high"):
        (root / folder).mkdir(parents=True)
        (root / folder / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "loose.py").write_text("")
    (root / "low" / "a.py").write_text("def f():\n    from pkg.high import b  # imported where used: still an import\n")
    (root / "low" / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .d import X\n")
    (root / "low" / "d.py").write_text("from . import c\n")
    (root / "high" / "b.py").write_text("from pkg.low.a import f\n")
    rules = {"low": (0, set()), "high": (1, {"low"})}
    found = problems(root, rules)
    assert any(p.startswith("pkg/low/a.py:2 imports pkg.high.b: high/ (row 1) is not below low/") for p in found), found
    assert "a circle of imports: pkg.low.c -> pkg.low.d" in found
    assert "a circle of imports: pkg.high.b -> pkg.low.a" in found
    assert any("pkg/loose.py is a module at the top" in p for p in found)
    assert problems(root, {"low": (0, set())})[-1:] != [] and any("high/ is not in the table" in p
                                                                   for p in problems(root, {"low": (0, set())}))


def test_no_cli_module_is_longer_than_400_lines():
    lengths = {path.name: len(path.read_text(encoding="utf-8").splitlines()) for path in (PACKAGE / "cli").glob("*.py")}
    assert lengths and max(lengths.values()) <= 400, lengths
