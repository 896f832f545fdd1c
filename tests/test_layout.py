"""The layout's rules (docs/design.md §2), read from the code's imports (module-level and inside functions)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _module(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Absolute module names ``path`` imports anywhere in it (``from a.b import c`` counts as ``a.b`` and
    ``a.b.c``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return found


def _ancestors(name: str) -> set[str]:
    parts = name.split(".")
    return {".".join(parts[:k]) for k in range(1, len(parts))}


def _modules(package: str) -> dict[str, Path]:
    return {_module(path): path for path in sorted((ROOT / package).rglob("*.py"))}


CORE = _modules("codesign_core")


def _offenders(modules: dict[str, Path], forbidden: tuple[str, ...]) -> list[str]:
    return [f"{name} imports {imported}" for name, path in modules.items() for imported in sorted(_imports(path))
            if imported.split(".")[0] in forbidden or imported.startswith(tuple(f"{f}." for f in forbidden))]


def test_the_science_imports_neither_prefect_nor_ray_nor_the_orchestration():
    assert not _offenders(CORE, ("prefect", "prefect_ray", "ray", "orchestration", "tasks", "flows", "codesign_cli"))


def test_the_plumbing_imports_no_task_flow_or_command():
    assert not _offenders(_modules("orchestration"), ("tasks", "flows", "codesign_cli"))


def test_tasks_never_import_flows():
    assert not _offenders(_modules("tasks"), ("flows", "codesign_cli"))


def test_flows_never_import_the_command_line():
    assert not _offenders(_modules("flows"), ("codesign_cli",))


@pytest.mark.parametrize(("lower", "upper"), [
    ("codesign_core.vocabulary", ("codesign_core.config", "codesign_core.talents", "codesign_core.env",
                                  "codesign_core.policy", "codesign_core.learning", "codesign_core.evaluation",
                                  "codesign_core.reporting", "codesign_core.io")),
    ("codesign_core.limits", ("codesign_core.config", "codesign_core.vocabulary", "codesign_core.talents",
                              "codesign_core.env", "codesign_core.learning", "codesign_core.evaluation")),
    ("codesign_core.config", ("codesign_core.env", "codesign_core.policy", "codesign_core.learning",
                              "codesign_core.evaluation", "codesign_core.reporting")),
    ("codesign_core.env", ("codesign_core.policy", "codesign_core.learning", "codesign_core.evaluation",
                           "codesign_core.reporting")),
    ("codesign_core.policy", ("codesign_core.learning", "codesign_core.evaluation", "codesign_core.reporting")),
    ("codesign_core.talents", ("codesign_core.env", "codesign_core.policy", "codesign_core.learning",
                               "codesign_core.evaluation", "codesign_core.reporting")),
])
def test_imports_point_down(lower, upper):
    modules = {name: path for name, path in CORE.items() if name == lower or name.startswith(f"{lower}.")}
    assert modules, lower
    offenders = [f"{name} imports {imported}" for name, path in modules.items() for imported in _imports(path)
                 if imported.startswith(upper)]
    assert not offenders


def test_no_import_cycle_between_modules():
    """The project's imports form a DAG: those at module level, inside functions and for type checking alike
    (an import inside a function must not hide a cycle)."""
    packages = ("orchestration", "tasks", "flows", "codesign_cli")
    modules = {**CORE, **{name: path for package in packages for name, path in _modules(package).items()}}
    # a module's own packages are always being imported around it (Python's rule, not a cycle)
    graph = {name: {imported for imported in _imports(path) if imported in modules and
                    imported != name and imported not in _ancestors(name)} for name, path in modules.items()}
    state: dict[str, int] = {}

    def visit(name: str, trail: list[str]) -> None:
        if state.get(name) == 1:
            raise AssertionError("import cycle: " + " -> ".join([*trail[trail.index(name):], name]))
        if state.get(name) == 2:
            return
        state[name] = 1
        for imported in sorted(graph[name]):
            visit(imported, [*trail, name])
        state[name] = 2

    for name in sorted(graph):
        visit(name, [])


def test_the_repo_cites_no_work_sittings():
    """The repo speaks of the project for its users: history by date and commit, never by numbered work
    sitting (the word "session" and its number)."""
    import re
    import subprocess

    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=False).stdout.split()
    pattern = re.compile(r"\bsessions? \d+\b|\bsession \d+'s\b", re.IGNORECASE)
    hits = []
    for name in tracked or [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if ".venv" not in p.parts]:
        path = ROOT / name
        if path.suffix in {".py", ".md", ".yaml", ".yml", ".toml", ".txt"} and path.is_file():
            hits += [f"{name}:{n}" for n, line in enumerate(path.read_text().splitlines(), 1) if pattern.search(line)]
    assert not hits, f"numbered work sittings cited at {hits[:10]}"


def test_no_test_module_imports_another_test_module():
    """What tests share lives in tests/helpers.py (or conftest.py, processes.py, browser.py, soak.py): importing a test
    module would collect its tests twice and tie unrelated tests together."""
    offenders = [f"{name} imports {imported}" for name, path in _modules("tests").items()
                 for imported in sorted(_imports(path)) if imported.startswith("tests.test_")]
    assert not offenders, offenders
