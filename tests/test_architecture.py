"""The layering of docs/architecture.md, read from the sources: which package may import which,
no import cycle, no command module importing another, no module over 400 lines."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
PACKAGES = ("blind_engine", "sim_scenes", "services", "clients")
#: third-party packages the engine may use: computation only, no I/O or transport
ENGINE_LIBRARIES = {"numpy", "scipy", "pinocchio", "coal", "piqp", "ompl"}
#: the engine's stages: each may import only itself and the stages before it
ENGINE_STAGES = ("map", "robot", "trajopt", "task", "learning", "loop", "methods")
#: which of our packages each package may import
ALLOWED = {
    "blind_engine": {"blind_engine"},
    "sim_scenes": {"blind_engine", "sim_scenes"},
    "services": {"blind_engine", "sim_scenes", "services"},
    "clients": {"blind_engine", "sim_scenes", "services", "clients"},
}
#: modules that may use the exact checker on the full world (the planner must never)
TRUTH_USERS = {
    "clients.oracle",
    "clients.critic_cmd",
    "clients.eval_worlds",
    "clients.bench_cmd",
    "sim_scenes",
}
MAX_LINES = 400


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


MODULES = _modules()


def _imports(path: Path, top_level_only: bool) -> set[str]:
    """Modules a file imports (everywhere, or only at module level)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else ast.walk(tree)
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found |= {
                f"{node.module}.{a.name}"
                for a in node.names
                if f"{node.module}.{a.name}" in MODULES
            }
    return found


def _ours(name: str) -> str | None:
    """The module of ours an imported name refers to (the longest known prefix)."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        candidate = ".".join(parts[:n])
        if candidate in MODULES:
            return candidate
    return None


@pytest.mark.parametrize("module", sorted(MODULES))
def test_each_package_imports_only_what_it_may(module: str) -> None:
    package = module.split(".")[0]
    for name in _imports(MODULES[module], top_level_only=False):
        top = name.split(".")[0]
        if top in PACKAGES:
            assert top in ALLOWED[package], f"{module} imports {name}"
        elif package == "blind_engine":
            assert top in ENGINE_LIBRARIES or top in sys.stdlib_module_names, (
                f"{module} imports {name}: the engine is computation only"
            )


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.startswith("blind_engine.")))
def test_engine_stages_import_only_earlier_stages(module: str) -> None:
    stage = module.split(".")[1]
    if stage not in ENGINE_STAGES:
        return
    rank = ENGINE_STAGES.index(stage)
    for name in _imports(MODULES[module], top_level_only=False):
        parts = name.split(".")
        if parts[0] == "blind_engine" and len(parts) > 1 and parts[1] in ENGINE_STAGES:
            assert ENGINE_STAGES.index(parts[1]) <= rank, f"{module} imports {name}"


def test_only_critics_evaluation_and_benchmarks_use_the_ground_truth() -> None:
    for module, path in MODULES.items():
        if any(n.startswith("sim_scenes.ground_truth") for n in _imports(path, False)):
            assert module in TRUTH_USERS or module.split(".")[0] in TRUTH_USERS, module


def test_no_command_module_imports_another() -> None:
    commands = {m for m in MODULES if m.endswith("_cmd") or m == "clients.cli"}
    for module in commands:
        others = {_ours(n) for n in _imports(MODULES[module], False)} & commands
        assert others <= {module}, f"{module} imports {others - {module}}"


def test_no_import_cycle_at_module_level() -> None:
    graph = {
        m: {o for n in _imports(p, top_level_only=True) if (o := _ours(n)) and o != m}
        for m, p in MODULES.items()
    }
    state: dict[str, int] = {}

    def visit(module: str, trail: list[str]) -> None:
        state[module] = 1
        for other in sorted(graph[module]):
            if state.get(other) == 1:
                cycle = [*trail[trail.index(other) :], other] if other in trail else [other]
                pytest.fail(f"import cycle: {' -> '.join(cycle)}")
            if other not in state:
                visit(other, [*trail, other])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_stay_small(module: str) -> None:
    lines = len(MODULES[module].read_text().splitlines())
    assert lines <= MAX_LINES, f"{module} has {lines} lines: split it by idea"


def test_the_rules_see_every_package() -> None:
    """A rule that matches no module would pass for nothing."""
    assert {m.split(".")[0] for m in MODULES} == set(PACKAGES)
    assert all(any(m.startswith(f"blind_engine.{s}") for m in MODULES) for s in ENGINE_STAGES)
    assert len({m for m in MODULES if m.endswith("_cmd")}) >= 8
    assert {m for m in TRUTH_USERS if "." in m} <= set(MODULES)
