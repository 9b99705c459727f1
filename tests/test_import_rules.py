"""The import rules of docs/architecture.md, read from the source: each folder imports only the
folders below it, and no module reaches itself through its imports. Imports inside functions
count too, because a lazy import is still a dependency: it only moves the failure to run time.
test_layers.py checks in a fresh interpreter what flight really loads."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "service" / "riskland"

FOUNDATIONS = "foundations"  # config, errors, geometry, telemetry, camera_view
CORE = ("risk", "perception", "control")
# What each part may import, besides itself. The table is docs/architecture.md's.
ALLOWED: dict[str, set[str]] = {
    FOUNDATIONS: set(),
    "risk": {FOUNDATIONS},
    "perception": {FOUNDATIONS, "risk"},
    "control": {FOUNDATIONS, "risk"},
    "vehicle": {FOUNDATIONS, "control"},
    "emulation": {FOUNDATIONS, *CORE, "vehicle"},
    "camera": {FOUNDATIONS, "emulation"},
    "records": {FOUNDATIONS, *CORE, "camera", "emulation"},
    "training": {FOUNDATIONS, "perception", "emulation"},
    "evaluation": {FOUNDATIONS, *CORE, "emulation", "records"},
    "daemon": {FOUNDATIONS, *CORE, "vehicle", "camera", "emulation", "records"},
    "bench": {FOUNDATIONS, *CORE, "vehicle", "emulation", "daemon"},
}
ALLOWED["cli"] = set(ALLOWED)  # the command line sits on top of everything
# The one module of camera/ that is the emulator's by nature: a scene rendered at the reported pose.
EMULATOR_CAMERA = "riskland.camera.scene_source"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def part_of(module: str) -> str:
    """The folder a module belongs to: the first name below riskland, or the foundations."""
    names = module.split(".")
    if len(names) == 1 or (len(names) == 2 and (PACKAGE / f"{names[1]}.py").is_file()):
        return FOUNDATIONS
    return names[1]


def riskland_imports(source: str, filename: str = "<source>") -> set[str]:
    """Every riskland module the source imports, at the top or inside a function."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("riskland"))
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and node.module.startswith("riskland"):
            for alias in node.names:  # `from riskland.x import y` names module y when there is one
                candidate = f"{node.module}.{alias.name}"
                found.add(candidate if _is_module(candidate) else node.module)
    return found


def _is_module(name: str) -> bool:
    rel = Path(*name.split(".")[1:])
    return (PACKAGE / rel).with_suffix(".py").is_file() or (PACKAGE / rel / "__init__.py").is_file()


def import_graph() -> dict[str, set[str]]:
    return {module_name(p): riskland_imports(p.read_text(encoding="utf-8"), str(p)) for p in sorted(PACKAGE.rglob("*.py"))}


def rule_breaks(graph: dict[str, set[str]]) -> list[str]:
    breaks = []
    for module, imported in graph.items():
        part = part_of(module)
        for target in sorted(imported):
            other = part_of(target)
            if other == part or other in ALLOWED[part]:
                continue
            if module == EMULATOR_CAMERA and other == "emulation":
                continue
            breaks.append(f"{module} ({part}) imports {target} ({other})")
    for module in (m for m in graph if part_of(m) == "camera" and m != EMULATOR_CAMERA):
        breaks += [f"{module}: a real camera imports the emulator ({t})" for t in graph[module] if part_of(t) == "emulation"]
    return breaks


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Each import circle once, as the path that closes it (depth-first, white/grey/black)."""
    found, colour, stack = [], dict.fromkeys(graph, 0), []

    def visit(module: str) -> None:
        colour[module] = 1
        stack.append(module)
        for target in sorted(graph.get(module, ())):
            if target not in graph or target.startswith(module + "."):
                continue
            if colour[target] == 1:
                found.append(stack[stack.index(target) :] + [target])
            elif colour[target] == 0:
                visit(target)
        stack.pop()
        colour[module] = 2

    for module in graph:
        if colour[module] == 0:
            visit(module)
    return found


def test_every_module_belongs_to_a_part_the_rules_name() -> None:
    unknown = {part_of(m) for m in import_graph()} - set(ALLOWED)
    assert not unknown, f"folders the import rules do not name: {sorted(unknown)}; add them to docs/architecture.md and ALLOWED"


def test_each_folder_imports_only_the_folders_below_it() -> None:
    breaks = rule_breaks(import_graph())
    assert not breaks, "imports against docs/architecture.md:\n" + "\n".join(breaks)


def test_no_module_imports_itself_round_a_circle() -> None:
    found = cycles(import_graph())
    assert not found, "import circles:\n" + "\n".join(" -> ".join(c) for c in found)


@pytest.mark.parametrize(
    ("module", "code", "why"),
    [
        ("riskland.perception.segmenter", "from riskland.emulation.scene import Scene", "perception imports the emulator"),
        ("riskland.risk.memory", "from riskland.daemon.service import Daemon", "the core imports the shell"),
        ("riskland.vehicle.link", "import riskland.emulation.mavlink_vehicle", "vehicle imports the emulator"),
        ("riskland.camera.opencv_source", "from riskland.emulation.scene_camera import SceneCamera", "a real camera imports the emulator"),
        ("riskland.control.lander", "from riskland.training.data import samples", "the core imports training"),
    ],
)
def test_the_rules_catch_a_forbidden_import(module: str, code: str, why: str) -> None:
    graph = import_graph()
    assert not rule_breaks(graph)
    graph[module] = graph[module] | riskland_imports(code)
    assert rule_breaks(graph), why


def test_the_circle_check_catches_a_circle() -> None:
    graph = import_graph()
    graph["riskland.training.data"] = graph["riskland.training.data"] | {"riskland.training.train"}
    assert any("riskland.training.train" in c and "riskland.training.data" in c for c in cycles(graph))
