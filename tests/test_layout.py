"""The layout's rules (CHANGELOG.md, issue #9), checked on the source tree: small modules,
lower layers that do not know the env versions, one reproduction chain, MuJoCo only under
sim/, no sys.path patching, no import cycle between the package's modules."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "percussion_gym"
LOWER_LAYERS = ("audio", "sim", "robot", "trajectory", "demo", "reproduction")
SOURCES = sorted(PACKAGE.rglob("*.py"))


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, top_level_only: bool = False) -> set[str]:
    """Modules ``path`` imports (at module level only, if asked: the imports that run on import)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else ast.walk(tree)
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return found


def test_no_module_is_over_700_lines():
    long = {str(p.relative_to(ROOT)): n for p in SOURCES if (n := len(p.read_text().splitlines())) > 700}
    assert long == {}


def test_lower_layers_do_not_name_env_versions():
    pattern = re.compile(r"\bv[0-9]\b[^\n]{0,12}\benvs?\b|-v[0-9]\b|\bV[0-9]_KWARGS\b")
    named = [f"{p.relative_to(ROOT)}:{k}" for p in SOURCES if p.relative_to(PACKAGE).parts[0] in LOWER_LAYERS
             for k, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert named == []


@pytest.mark.parametrize("name", ["solve_trajectory", "enforce_limits_qp"])
def test_ik_and_limit_qp_are_called_from_one_module_outside_robot(name):
    callers = {module_name(p) for p in SOURCES if p.relative_to(PACKAGE).parts[0] != "robot"
               and re.search(rf"\b{name}\(", p.read_text())}
    assert callers == {"percussion_gym.reproduction.chain"}


def test_mujoco_is_imported_only_under_sim():
    users = {module_name(p) for p in SOURCES if any(m == "mujoco" or m.startswith("mujoco.") for m in imports(p))}
    assert users and all(name.startswith("percussion_gym.sim.") for name in users), users


def test_nothing_patches_sys_path():
    files = [p for folder in ("src", "agents", "scripts", "tests") for p in (ROOT / folder).rglob("*.py")]
    patched = [str(p.relative_to(ROOT)) for p in files if p != Path(__file__).resolve()
               and re.search(r"sys\.path\.(insert|append)|syspath_prepend", p.read_text())]
    assert patched == []


# Demonstration's convenience methods (gaps, resample, summary) import their modules when
# called, and those modules take a Demonstration: the one cycle allowed, on purpose.
LAZY_METHOD_EDGES = {"percussion_gym.demo.demonstration": {f"percussion_gym.demo.{m}" for m in ("gaps", "resample", "inspect")}}


def test_no_import_cycle_between_modules():
    """Function-level imports count too: deferring an import hides a cycle, it does not remove it."""
    graph = {}
    for p in SOURCES:
        name = module_name(p)
        graph[name] = {m for m in imports(p) if m.startswith("percussion_gym.")} - LAZY_METHOD_EDGES.get(name, set())
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            nxt = nxt if nxt in graph else nxt.rsplit(".", 1)[0]  # "from pkg.mod import name"
            if state.get(nxt) == 1:
                pytest.fail("import cycle: " + " -> ".join(path[path.index(nxt):] + [nxt]))
            if nxt in graph and state.get(nxt) is None:
                visit(nxt, path + [nxt])
        state[node] = 2

    for module in sorted(graph):
        if state.get(module) is None:
            visit(module, [module])
