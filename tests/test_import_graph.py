"""The package's modules import each other without a cycle, counting imports inside functions too (they hide a
cycle from Python at import time, not from a reader), and every import between package modules sits at module
level (a function-local import is how the old cycles were hidden)."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "cardswipe_drake"


def _module_name(path: Path) -> str:
    """cardswipe_drake/station/build.py -> "station.build"; a package's __init__.py is the package itself."""
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict:
    return {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _targets(node, path: Path, modules: dict) -> set:
    """Package modules (dotted, without the "cardswipe_drake." prefix) that one import statement names."""
    if isinstance(node, ast.Import):
        candidates = [a.name for a in node.names]
    else:
        if node.level:
            here = _module_name(path).split(".") if path.name == "__init__.py" else _module_name(path).split(".")[:-1]
            base = ".".join(here[: len(here) - node.level + 1] + ([node.module] if node.module else []))
            base = "cardswipe_drake" + ("." + base if base else "")
        else:
            base = node.module or ""
        candidates = [base] + [f"{base}.{a.name}" for a in node.names]
    found = set()
    for name in candidates:
        if name.startswith("cardswipe_drake."):
            name = name[len("cardswipe_drake."):]
            if name in modules:
                found.add(name)
    return found


def _graph() -> dict:
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                edges |= _targets(node, path, modules)
        # A package's own __init__ importing its submodules is not a cycle with them.
        graph[name] = {e for e in edges if e != name and not name.startswith(e + ".") and not e.startswith(name + ".")}
    return graph


def _cycle(graph: dict):
    """One cycle as a list of modules, or None (depth-first search)."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for child in sorted(graph[node]):
            if state.get(child) == "open":
                return stack[stack.index(child):] + [child]
            if child not in state:
                found = visit(child)
                if found:
                    return found
        state[node] = "done"
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_cycle_finder_finds_a_planted_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_the_parser_resolves_relative_and_absolute_imports(tmp_path):
    modules = {"x.y": None, "x.z": None, "scenario": None}
    here = PACKAGE / "x" / "y.py"
    assert _targets(ast.parse("from .z import f").body[0], here, modules) == {"x.z"}
    assert _targets(ast.parse("from ..scenario import S").body[0], here, modules) == {"scenario"}
    assert _targets(ast.parse("from cardswipe_drake.x import z").body[0], here, modules) == {"x.z"}
    assert _targets(ast.parse("import cardswipe_drake.x.z as m").body[0], here, modules) == {"x.z"}


def test_the_package_has_no_import_cycle():
    graph = _graph()
    assert "scenario" in graph and "sequencing.anchors" in graph["tasks.card_swipe"], "the parser sees the imports"
    assert "tasks" in graph["station.build"], "the parser sees `from cardswipe_drake.tasks import get_task`"
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_package_modules_import_each_other_at_module_level():
    """No function-local import between package modules (they hid the old cycles), except in the command line
    (cli.py and its per-verb cli_*.py), whose verbs load the library when they run (cli.py's docstring says
    why)."""
    local = []
    for name, path in _modules().items():
        if name == "cli" or name.startswith("cli_"):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        top = {id(node) for node in tree.body}
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in top and _targets(node, path, _modules()):
                local.append(f"{name}:{node.lineno}")
    assert not local, local


# The layer order (issue 22 item 1; docs/architecture.md draws it): from the bottom up, each layer may import only
# itself and the layers below it. A layer is a set of groups: a subpackage, a top-level module, or "cli" for
# cli.py and its cli_*.py. Every module of the package belongs to one (a new subpackage must be placed here).
LAYERS = [
    {"scenario", "scenario_fields", "outputs", "value_checks", "joint_logs"},  # the parameters and plain checks;
    # recorded joint states (no Drake)
    {"world"},  # the robot, the geometry, the kinematics, the move-command format
    {"reader", "detection", "sequencing"},  # the paper's concepts
    {"station"},  # the one Drake Diagram
    {"tasks"},  # what a task adds; the conditions
    {"runs"},  # one scripted motion, one sequence, one trial; calibration; the detector comparison's runs
    {"experiments", "benchmarks"},  # many trials: the pool, Ray, the stores, reports; the timings
    {"cli"},  # the command line
]

# The imports that still go upward, each with why. This list must only shrink: an entry whose import is gone fails
# the test too (remove it), and a new upward import is not added here but moved to its layer.
ALLOWED_UPWARD = {
    # The key-lock task's scenario section sits in world/ to dodge a cycle, and scenario.py names it (issue 22
    # item 2: scenario sections registered by their task).
    ("scenario", "world.key_lock_config"),
    # build_station finds the task by name and calls its hooks (issue 22 item 2: a task registry below the
    # station); it names no task.
    ("station.build", "tasks"),
    ("station.build", "tasks.base"),
    # The key-lock task's report reads the trial store and draws the experiments' curves: a task's report is an
    # experiments-layer tool (issue 22 item 2 decides where a task's report lives).
    ("tasks.key_lock.report", "experiments.records"),
    ("tasks.key_lock.report", "experiments.report"),
}


def _group(module: str) -> str:
    """"station.build" -> "station"; "cli_args" -> "cli"."""
    head = module.split(".")[0]
    return "cli" if head == "cli" or head.startswith("cli_") else head


def _layer_of(group: str, layers) -> int:
    found = [i for i, layer in enumerate(layers) if group in layer]
    assert len(found) == 1, f"{group!r} belongs to {len(found)} layers of LAYERS; place it in exactly one"
    return found[0]


def _upward_imports(graph: dict, layers) -> set:
    """(importer, imported) for each import from a layer to a higher one (the package's own __init__ aside)."""
    return {(a, b) for a, targets in graph.items() if a for b in targets
            if _layer_of(_group(b), layers) > _layer_of(_group(a), layers)}


def _group_graph(graph: dict, skip=frozenset()) -> dict:
    """The groups and which others they import, leaving out the imports in `skip`."""
    groups = {_group(a): set() for a in graph if a}
    for a, targets in graph.items():
        for b in targets:
            if a and (a, b) not in skip and _group(a) != _group(b):
                groups[_group(a)].add(_group(b))
    return groups


def test_the_layer_check_catches_a_planted_upward_import():
    layers = [{"world"}, {"station"}, {"cli"}]
    graph = {"world.poses": {"station.motion"}, "station.motion": {"world.min_jerk"}, "world.min_jerk": set(),
             "cli_sweep": {"world.poses"}, "cli": {"cli_sweep"}}
    assert _upward_imports(graph, layers) == {("world.poses", "station.motion")}
    assert _cycle(_group_graph(graph)) == ["world", "station", "world"]
    assert _cycle(_group_graph(graph, skip={("world.poses", "station.motion")})) is None
    graph["world.poses"] = {"world.min_jerk"}
    assert _upward_imports(graph, layers) == set()


def test_every_module_belongs_to_one_layer():
    for group in sorted({_group(m) for m in _graph() if m}):
        _layer_of(group, LAYERS)


def test_the_package_imports_only_downward_in_the_layer_order():
    upward = _upward_imports(_graph(), LAYERS)
    new, gone = sorted(upward - ALLOWED_UPWARD), sorted(ALLOWED_UPWARD - upward)
    assert not new, f"upward imports (move the code to its layer): {new}"
    assert not gone, f"no longer imported: remove them from ALLOWED_UPWARD: {gone}"


def test_the_subpackages_import_each_other_without_a_cycle_beyond_the_allowed_imports():
    """Groups of one layer may import each other, but not around a cycle (two that import each other, say)."""
    cycle = _cycle(_group_graph(_graph(), skip=ALLOWED_UPWARD))
    assert cycle is None, " -> ".join(cycle)
