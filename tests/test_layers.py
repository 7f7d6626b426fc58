"""Layers point one way: imports only run down the layers and never in a circle, physics
needs no bpy, the bake and sessions use the scene they are given, and one helper writes output
files."""

import ast
import functools
import os

from conftest import REPO

PACKAGES = ("addon", "operators", "panels", "physics")
ROOT = "active_ragdoll"
# Bottom to top. A module imports its own layer's modules and those of lower layers; the
# front ends (the command line, the operators, the panels) never import one another.
LAYERS = (("physics",), ("addon",), ("addon.cli", "operators", "panels"), (ROOT,))
MAIN = ROOT + ".__main__"


def _modules(repo=REPO):
    """{dotted module name: path} of the extension's Python files (the root's are ROOT and
    MAIN, the others named from the root)."""
    found = {ROOT: os.path.join(repo, "__init__.py"), MAIN: os.path.join(repo, "__main__.py")}
    found = {name: path for name, path in found.items() if os.path.isfile(path)}
    for package in PACKAGES:
        for folder, _, files in os.walk(os.path.join(repo, package)):
            for name in files:
                if name.endswith(".py"):
                    path = os.path.join(folder, name)
                    parts = os.path.relpath(path, repo)[:-3].split(os.sep)
                    if parts[-1] == "__init__":
                        parts = parts[:-1]
                    found[".".join(parts)] = path
    return found


def _imports(module, path, modules):
    """Modules of the extension that ``module`` imports anywhere in its file."""
    if module in (ROOT, MAIN):
        package = []
    else:
        package = module.split(".") if path.endswith("__init__.py") else module.split(".")[:-1]
    targets = set()
    for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
        if isinstance(node, ast.Import):
            targets |= {alias.name.removeprefix(ROOT + ".") for alias in node.names
                        if alias.name.startswith(ROOT + ".")}
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level:
            base = package[:len(package) - node.level + 1]
            stem = base + (node.module.split(".") if node.module else [])
        elif node.module and (node.module + ".").startswith(ROOT + "."):
            stem = node.module.split(".")[1:]
        else:
            continue
        for alias in node.names:
            candidate = ".".join(stem + [alias.name])
            targets.add(candidate if candidate in modules else ".".join(stem) or ROOT)
    return {target for target in targets if target in modules and target != module}


@functools.lru_cache(maxsize=None)
def _graph(repo=REPO):
    """{module: the extension's modules it imports} (read once per folder)."""
    modules = _modules(repo)
    return {module: _imports(module, path, modules) for module, path in modules.items()}


def _layer(module):
    """(layer index, front end) of ``module``: the longest name in LAYERS it falls under."""
    best = None
    for index, names in enumerate(LAYERS):
        for name in names:
            if module == name or module.startswith(name + "."):
                if best is None or len(name) > len(best[1]):
                    best = (index, name)
    return best


def upward_imports(graph):
    """The (module, imported) pairs of ``graph`` that run up the layers or across to another
    front end."""
    wrong = set()
    for module, imports in graph.items():
        here = _layer(module)
        for imported in imports:
            there = _layer(imported)
            if there[0] > here[0] or (there[0] == here[0] and there[1] != here[1]):
                wrong.add((module, imported))
    return wrong


def import_circles(graph):
    """Import circles of ``graph`` ([a, b, ..., a] each), a package's ``__init__`` included."""
    circles = []

    def visit(module, trail):
        for target in graph[module]:
            if target in trail:
                circles.append(trail[trail.index(target):] + [target])
            elif target not in done:
                visit(target, trail + [target])
        done.add(module)

    done = set()
    for module in sorted(graph):
        if module not in done:
            visit(module, [module])
    return circles


def test_no_import_circle_between_modules():
    assert not import_circles(_graph())


def test_no_import_runs_up_the_layers():
    """addon/ imports neither its command line nor the operators or panels; physics/ imports
    nothing above it; the command line imports no operator or panel; only the root package
    registers them all."""
    assert not upward_imports(_graph())


def test_every_module_is_in_a_layer():
    assert not [module for module in _graph() if _layer(module) is None]


def test_the_checks_catch_an_upward_import_and_a_circle(tmp_path):
    """A synthetic extension whose addon/ imports operators/ (as addon/__init__.py once did to
    register them), and whose two addon modules import each other."""
    for name, text in {"__init__.py": "", "addon/__init__.py": "",
                       "addon/bake.py": "from ..operators import bake\nfrom . import rig\n",
                       "addon/rig.py": "from .bake import BAKED\n",
                       "operators/__init__.py": "", "operators/bake.py": "",
                       "physics/__init__.py": "", "panels/__init__.py": ""}.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    graph = _graph(str(tmp_path))
    assert graph["addon.bake"] == {"operators.bake", "addon.rig"}
    assert upward_imports(graph) == {("addon.bake", "operators.bake")}
    assert import_circles(graph) == [["addon.bake", "addon.rig", "addon.bake"]]
    assert upward_imports({"addon.cli.commands": {"operators.bake"}})
    assert upward_imports({"physics.simulation": {"addon.bake"}})
    assert not upward_imports({ROOT: {"operators", "panels", "addon.live"}})


def test_physics_never_imports_blender():
    for module, path in _modules().items():
        if module.startswith("physics"):
            tree = ast.parse(open(path, encoding="utf-8").read())
            names = {alias.name.split(".")[0] for node in ast.walk(tree)
                     if isinstance(node, (ast.Import, ast.ImportFrom))
                     for alias in node.names}
            assert not names & {"bpy", "mathutils"}, module


def test_bake_and_session_use_the_scene_they_are_given():
    for name in ("bake.py", "session.py", "frame_reader.py"):
        with open(os.path.join(REPO, "addon", name), encoding="utf-8") as stream:
            assert "bpy.context.scene" not in stream.read(), name
    # The control rig's solve evaluates through the given scene's view layer too.
    with open(os.path.join(REPO, "addon", "control_rig.py"), encoding="utf-8") as stream:
        text = stream.read()
    for context_use in ("bpy.context.scene", "bpy.context.view_layer",
                        "bpy.context.evaluated_depsgraph_get"):
        assert context_use not in text, context_use


def test_only_safe_output_moves_files_into_place():
    """One atomic-write helper (addon/safe_output.OutputFiles): no other module of the
    extension renames, moves or makes named temporary files of its own."""
    moves = {("os", "replace"), ("os", "rename"), ("os", "renames"), ("shutil", "move"),
             ("tempfile", "mkstemp"), ("tempfile", "NamedTemporaryFile")}
    found = []
    for module, path in _modules().items():
        if module == "addon.safe_output":
            continue
        for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and (node.value.id, node.attr) in moves):
                found.append(f"{module}: {node.value.id}.{node.attr}")
            if isinstance(node, ast.ImportFrom) and node.module in ("os", "shutil", "tempfile"):
                found += [f"{module}: from {node.module} import {alias.name}"
                          for alias in node.names if (node.module, alias.name) in moves]
    assert not found, found
    assert "OutputFiles" in open(os.path.join(REPO, "addon", "export.py"), encoding="utf-8").read()
