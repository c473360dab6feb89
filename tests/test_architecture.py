"""The package's shape (docs/architecture.md): no import circle, imports that only go down
the layers, pure stage packages, and a CLI whose help texts say what the code says."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from package_tree import ROOT, source_modules

#: layers of gearcm.pipelines, lowest first; a module may import its own layer and those below
LAYERS = [
    {"errors", "common"},
    {"formats", "executors"},
    {"config"},
    {"history"},
    {"stages"},
    {"report"},
    {"run"},
    {"cli"},
]
PURE = ("gearcm.simulate", "gearcm.features", "gearcm.detect")


def _is_type_checking(node: ast.If) -> bool:
    return isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"


def imported_modules(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package modules that ``name`` imports anywhere (functions included), except under
    ``if TYPE_CHECKING``."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            found.add(target)
            found.update(f"{target}.{a.name}" for a in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(), str(path)))
    return {m for m in found if m in modules and m != name}


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    modules = source_modules()
    return {name: imported_modules(name, path, modules) for name, path in modules.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` as a path that returns to its start, or None."""
    state: dict[str, int] = {}  # 1: on the DFS stack, 2: done
    stack: list[str] = []

    def dfs(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := dfs(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := dfs(node)):
            return cycle
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_the_graph_sees_imports_inside_functions(graph):
    # stages.simulate reads torque files only for file-driven wind, inside a function
    assert "gearcm.pipelines.formats.torque" in graph["gearcm.pipelines.stages.simulate"]


def test_no_import_cycle(graph):
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph) or [])


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if parts[:2] != ["gearcm", "pipelines"] or len(parts) < 3:
        return None
    return next(i for i, layer in enumerate(LAYERS) if parts[2] in layer)


def test_every_pipelines_part_has_a_layer():
    names = {
        p.stem if p.is_file() else p.name
        for p in (ROOT / "pipelines").iterdir()
        if p.name != "__init__.py" and (p.suffix == ".py" or (p / "__init__.py").exists())
    }
    assert names == set().union(*LAYERS)


def test_imports_go_down_the_layers(graph):
    climbing = [
        (module, target)
        for module, targets in graph.items()
        for target in targets
        if _layer(module) is not None and _layer(target) is not None and _layer(target) > _layer(module)
    ]
    assert not climbing


def test_pure_packages_do_not_import_pipelines(graph):
    impure = [(m, t) for m, ts in graph.items() if m.startswith(PURE) for t in ts if t.startswith("gearcm.pipelines")]
    assert not impure


def test_pure_packages_do_no_file_io():
    """No open(), no file writers or readers, no CLI in the pure packages."""
    forbidden_calls = {
        "open",
        "to_parquet",
        "to_csv",
        "read_csv",
        "read_parquet",
        "savez",
        "save",
        "write_text",
        "read_text",
        "write_bytes",
        "read_bytes",
    }
    forbidden_modules = {"typer", "rich", "matplotlib", "pathlib", "tomllib"}
    for folder in ("simulate", "features", "detect"):
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Call):
                    func = node.func
                    name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
                    assert name not in forbidden_calls, (str(path), name)
                elif isinstance(node, (ast.Import, ast.ImportFrom)):
                    names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                    assert not {n.split(".")[0] for n in names} & forbidden_modules, (str(path), names)


def _commands(command, path=()):
    yield path, command
    if hasattr(command, "commands"):  # a group (typer's own, not always a click.Group)
        for name, sub in command.commands.items():
            yield from _commands(sub, (*path, name))


def test_help_texts_keep_bracketed_names():
    """Every command's --help renders; a ``[section]`` written in a help text or docstring
    (a config table such as ``[detect]``) appears in it, not swallowed as markup."""
    import typer
    from typer.testing import CliRunner

    from gearcm.pipelines.cli import app

    runner = CliRunner()
    checked = 0
    for path, command in _commands(typer.main.get_command(app)):
        result = runner.invoke(app, [*path, "--help"], env={"COLUMNS": "200"})
        assert result.exit_code == 0, (path, result.output)
        texts = [command.help or ""] + [getattr(p, "help", None) or "" for p in command.params]
        for text in texts:
            for bracketed in re.findall(r"\[[a-z_.]+\]", text):
                assert bracketed in result.output, (path, bracketed, result.output)
                checked += 1
    assert checked >= 3  # [detect] twice and [features] at least: the test sees them
