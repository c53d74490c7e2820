"""The package's import graph, read from the source with ``ast`` (imports inside functions included):
data flows down the stages (ARCHITECTURE.md), never back up, and no library module reaches the CLI."""

from __future__ import annotations

import ast
from pathlib import Path

import evoplan_cli

PACKAGE = Path(evoplan_cli.__file__).parent
#: The stages from the bottom up; a unit (subpackage or top-level module) imports only lower layers.
LAYERS: tuple[frozenset[str], ...] = tuple(
    frozenset(layer.split())
    for layer in (
        "errors",
        "__init__ paths processes progress",
        "inputs",
        "data",
        "plant",
        "timing",
        "recipe",
        "recipe_keys",
        "planning",
        "simulation",
        "baselines fmu",
        "cell",
        "learning",
        "evaluation",
        "depalletize sweep export suite",
        "commands",
        "cli",
    )
)
COMMAND_LINE = {"cli", "commands"}


def unit_of(module: str, root: str) -> str | None:
    """The unit of a dotted module name inside ``root`` (``root.a.b`` -> ``a``; ``root`` -> ``__init__``)."""
    if module == root:
        return "__init__"
    if not module.startswith(root + "."):
        return None
    return module.split(".")[1]


def _module_name(path: Path, package: Path) -> str:
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, package: Path) -> set[str]:
    """Every module ``path`` imports, anywhere in the file, as absolute dotted names."""
    name = _module_name(path, package)
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the module's package, up level - 1 more
                base = name.split(".")[: len(name.split(".")) - node.level + (1 if is_package else 0)]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            found.add(module)
            found |= {f"{module}.{alias.name}" for alias in node.names}  # `from pkg import submodule`
    return found


def import_graph(package: Path) -> dict[str, dict[str, set[str]]]:
    """unit -> {imported unit -> the files that import it}, over every module of ``package``."""
    root = package.name
    units = {p.stem for p in package.glob("*.py")} | {p.parent.name for p in package.glob("*/*.py")}
    graph: dict[str, dict[str, set[str]]] = {}
    for path in sorted(package.rglob("*.py")):
        source = unit_of(_module_name(path, package), root)
        edges = graph.setdefault(source, {})
        for module in imported_modules(path, package):
            target = unit_of(module, root)
            if target in units and target != source:  # `from evoplan_cli import __version__`: not a unit
                edges.setdefault(target, set()).add(str(path.relative_to(package.parent)))
    return graph


def cycles(graph: dict[str, dict[str, set[str]]]) -> list[list[str]]:
    """The strongly connected components with more than one unit (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(unit: str) -> None:
        index[unit] = low[unit] = len(index)
        stack.append(unit)
        for other in graph.get(unit, {}):
            if other not in index:
                visit(other)
                low[unit] = min(low[unit], low[other])
            elif other in stack:
                low[unit] = min(low[unit], index[other])
        if low[unit] == index[unit]:
            component = []
            while True:
                other = stack.pop()
                component.append(other)
                if other == unit:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for unit in sorted(graph):
        if unit not in index:
            visit(unit)
    return found


def command_line_imports(graph: dict[str, dict[str, set[str]]]) -> list[str]:
    """Files outside the command line that import ``cli`` or ``commands``."""
    return sorted(
        f"{file} imports {target}"
        for source, edges in graph.items()
        if source not in COMMAND_LINE
        for target, files in edges.items()
        if target in COMMAND_LINE
        for file in files
    )


def upward_imports(graph: dict[str, dict[str, set[str]]]) -> list[str]:
    """Edges that do not go to a strictly lower layer, and units in no layer."""
    layer = {unit: i for i, units in enumerate(LAYERS) for unit in units}
    problems = [f"{unit}: not in LAYERS" for unit in graph if unit not in layer]
    for source, edges in graph.items():
        for target, files in edges.items():
            if source in layer and target in layer and layer[target] >= layer[source]:
                problems += [f"{file} ({source}) imports {target}, not a lower stage" for file in sorted(files)]
    return sorted(problems)


def test_no_import_cycle_between_the_stages() -> None:
    assert cycles(import_graph(PACKAGE)) == []


def test_no_library_module_imports_the_command_line() -> None:
    assert command_line_imports(import_graph(PACKAGE)) == []


def test_every_stage_imports_only_lower_stages() -> None:
    assert upward_imports(import_graph(PACKAGE)) == []


def test_the_checks_catch_a_cycle_an_upward_and_a_command_import(tmp_path: Path) -> None:
    """A package with the violations the checks exist for, one each, imports inside functions included."""
    package = tmp_path / "evoplan_cli"
    files = {
        "__init__.py": "",
        "plant/__init__.py": "",
        "plant/model.py": "def f():\n    from evoplan_cli.timing.path import JointPath\n",
        "timing/__init__.py": "",
        "timing/path.py": "from ..plant import model\n",
        "learning/__init__.py": "",
        "learning/train.py": "from evoplan_cli import commands\n",
        "commands/__init__.py": "",
    }
    for name, text in files.items():
        (package / name).parent.mkdir(parents=True, exist_ok=True)
        (package / name).write_text(text)
    graph = import_graph(package)
    assert cycles(graph) == [["plant", "timing"]]
    assert command_line_imports(graph) == ["evoplan_cli/learning/train.py imports commands"]
    assert upward_imports(graph) == [
        "evoplan_cli/learning/train.py (learning) imports commands, not a lower stage",
        "evoplan_cli/plant/model.py (plant) imports timing, not a lower stage",
    ]
