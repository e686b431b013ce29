"""The layout: each stage of the data flow is a subpackage, and every import points down the
stages (README, How it works): a module imports only its own stage and the ones below it."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).parent.parent / "coop_manip"
# From the bottom up; the entry points (__init__, __main__, _start) sit above them all.
STAGES = (
    "common",
    "geometry",
    "config",
    "world",
    "agents",
    "record",
    "evaluation",
    "runner",
    "view",
    "learning",
    "cli",
)
ENTRY = ("__init__", "__main__", "_start")


def stage_of(module: str) -> str:
    """`coop_manip.runner.episode` -> `runner`; `coop_manip` itself -> its __init__."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def imports(path: Path) -> set[str]:
    """The coop_manip modules `path` imports (at its top or inside functions)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "coop_manip":
                found |= {f"coop_manip.{alias.name}" for alias in node.names}
            elif node.module.startswith("coop_manip."):
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("coop_manip.")}
        assert not (isinstance(node, ast.ImportFrom) and node.level), f"relative import in {path}"
    return found


def test_every_module_belongs_to_a_stage() -> None:
    for path in PACKAGE.rglob("*.py"):
        relative = path.relative_to(PACKAGE)
        if relative.parts[0] in ("models", "scenarios"):
            continue
        stage = relative.parts[0].removesuffix(".py")
        assert stage in STAGES or stage in ENTRY, relative


def test_every_import_points_down_the_stages() -> None:
    upward = []
    for path in PACKAGE.rglob("*.py"):
        relative = path.relative_to(PACKAGE)
        stage = relative.parts[0].removesuffix(".py")
        if stage in ENTRY or stage not in STAGES:
            continue
        for module in imports(path):
            target = stage_of(module)
            if target == "__version__" or module == "coop_manip.__version__":
                continue  # the package's version, set in its __init__
            if target not in STAGES or STAGES.index(target) > STAGES.index(stage):
                upward.append(f"{relative} imports {module}")
    assert not upward, upward


def module_name(path: Path) -> str:
    """`coop_manip/runner/episode.py` -> `coop_manip.runner.episode` (a package: its name)."""
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    """Each module of `package` -> the modules of `package` it imports, at its top or inside
    functions (`from coop_manip.config import laws` imports `coop_manip.config.laws`)."""
    modules = {module_name(path): path for path in package.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module in modules:
                for alias in node.names:
                    submodule = f"{node.module}.{alias.name}"
                    found.add(submodule if submodule in modules else node.module)
            elif isinstance(node, ast.Import):
                found |= {alias.name for alias in node.names if alias.name in modules}
        graph[name] = found - {name}
    return graph


def import_circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of `graph`: each strongly connected set of two or more modules
    (Tarjan's algorithm), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(module: str) -> None:
        index[module] = low[module] = len(index)
        stack.append(module)
        for target in sorted(graph.get(module, ())):
            if target not in index:
                visit(target)
                low[module] = min(low[module], low[target])
            elif target in stack:
                low[module] = min(low[module], index[target])
        if low[module] == index[module]:
            members = []
            while True:
                member = stack.pop()
                members.append(member)
                if member == module:
                    break
            if len(members) > 1:
                circles.append(sorted(members))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    return sorted(circles)


def test_no_import_circle_between_modules() -> None:
    """No circle of imports between modules, through any number of them and whether the
    imports sit at a module's top or inside its functions (within a stage too)."""
    circles = import_circles(import_graph())
    assert not circles, circles


def test_the_circle_check_finds_circles() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}}
    assert import_circles(graph) == [["a", "b", "c"]]
    assert import_circles({"a": {"b"}, "b": set()}) == []


def test_the_package_names_its_entry_points_and_loads_them_on_use() -> None:
    """`from coop_manip import simulate` and the like: each name is its stage's own object,
    and importing the package alone loads neither numpy nor MuJoCo."""
    import subprocess
    import sys

    import coop_manip
    from coop_manip.runner import simulation

    assert coop_manip.simulate is simulation.simulate
    for name in coop_manip.__all__:
        assert getattr(coop_manip, name) is not None, name
    code = "import sys, coop_manip; print('numpy' in sys.modules, 'mujoco' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.stdout.split() == ["False", "False"], done
