"""The house's floors hold: no import cycle between modules, no import from a lower floor to a
higher one, the numerical core never imports plotting, the explorer or the command line, and no
source file is over 600 lines but the few named below (docs/architecture.md)."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).parents[1] / "src"
PACKAGE = SRC / "mechatron"

FLOORS = [  # bottom to top: a room imports from its own floor or the floors below it, never above
    {"mechatron", "atomic", "geometry", "layout", "metrics", "references", "statedata"},
    {"simulation", "lane_width"},
    {"controllers", "modeling", "plants"},
    {"executors"},
    {"problems"},
    {"robust", "examples"},
    {"algorithms"},
    {"io"},
    {"plotting"},
    {"experiments"},
    {"explore"},
    {"cli"},
]
NUMERICAL_CORE = {"atomic", "geometry", "layout", "metrics", "references", "statedata", "simulation", "lane_width", "controllers",
                  "modeling", "plants", "executors", "problems", "robust", "algorithms"}
NEVER_FROM_THE_CORE = {"plotting", "explore", "cli"}
MAX_LINES = 600
LONG_FILES: dict = {}  # path under src/mechatron -> why it may be longer (none now)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(path: Path) -> set[str]:
    """The mechatron modules ``path`` imports anywhere (top level or inside a function)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return {name for name in found if name in MODULES}


IMPORTS = {name: _imports(path) for name, path in MODULES.items()}


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _floor(room: str) -> int:
    floors = [k for k, rooms in enumerate(FLOORS) if room in rooms]
    assert floors, f"room {room!r} is on no floor: add it to FLOORS and docs/architecture.md"
    return floors[0]


def _is_parent(module: str, imported: str) -> bool:
    """``imported`` is a package ``module`` lives in (a submodule reaching its package's face)."""
    return module.startswith(imported + ".")


def test_every_room_is_on_a_floor():
    for module in MODULES:
        _floor(_room(module))


def test_no_import_from_a_lower_floor_to_a_higher_one():
    upward = [f"{module} ({_room(module)}, floor {_floor(_room(module))}) imports {imported} "
              f"(floor {_floor(_room(imported))})"
              for module, imported_set in IMPORTS.items() for imported in sorted(imported_set)
              if _floor(_room(imported)) > _floor(_room(module))]
    assert upward == []


def test_the_numerical_core_never_imports_plotting_the_explorer_or_the_cli():
    bad = [f"{module} imports {imported}" for module, imported_set in IMPORTS.items()
           if _room(module) in NUMERICAL_CORE for imported in sorted(imported_set)
           if _room(imported) in NEVER_FROM_THE_CORE]
    assert bad == []


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, on_stack, stack, out, counter = {}, {}, set(), [], [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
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
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_between_modules():
    graph = {m: {i for i in imported if i != m and not _is_parent(m, i)} for m, imported in IMPORTS.items()}
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_source_file_over_600_lines_but_the_named_ones(name):
    path = MODULES[name]
    relative = path.relative_to(PACKAGE).as_posix()
    n_lines = len(path.read_text().splitlines())
    if relative in LONG_FILES:
        return
    assert n_lines <= MAX_LINES, f"{relative} has {n_lines} lines (at most {MAX_LINES}): split it"


def test_the_long_files_named_exist_and_are_long():
    for relative in LONG_FILES:
        path = PACKAGE / relative
        assert path.is_file(), relative
        assert len(path.read_text().splitlines()) > MAX_LINES, f"{relative} is short now: drop it from LONG_FILES"
