"""Layers point one way: no import circle, the CLI needs no operator, physics needs no bpy,
the bake and sessions use the scene they are given, and one helper writes output files."""

import ast
import os

from conftest import REPO

PACKAGES = ("addon", "operators", "panels", "physics")


def _modules():
    """{dotted module name: path} of the extension's Python files."""
    found = {}
    for package in PACKAGES:
        for folder, _, files in os.walk(os.path.join(REPO, package)):
            for name in files:
                if name.endswith(".py"):
                    path = os.path.join(folder, name)
                    parts = os.path.relpath(path, REPO)[:-3].split(os.sep)
                    if parts[-1] == "__init__":
                        parts = parts[:-1]
                    found[".".join(parts)] = path
    return found


def _imports(module, path, modules):
    """Modules of the extension that ``module`` imports anywhere in its file."""
    package = module.split(".") if path.endswith("__init__.py") else module.split(".")[:-1]
    targets = set()
    for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
        if not isinstance(node, ast.ImportFrom) or not node.level:
            continue
        base = package[:len(package) - node.level + 1]
        stem = base + (node.module.split(".") if node.module else [])
        for alias in node.names:
            candidate = ".".join(stem + [alias.name])
            targets.add(candidate if candidate in modules else ".".join(stem))
    return {target for target in targets if target in modules and target != module}


def _graph():
    modules = _modules()
    return {module: _imports(module, path, modules) for module, path in modules.items()}


def test_no_import_circle_between_modules():
    graph = _graph()
    circles = []

    def visit(module, trail):
        for target in graph[module]:
            if target in trail:
                circles.append(trail[trail.index(target):] + [target])
            elif target not in done:
                visit(target, trail + [target])
        done.add(module)

    done = set()
    for module in [m for m in graph if "." in m]:
        if module not in done:
            visit(module, [module])
    packages = set(PACKAGES)
    real = [c for c in circles if not packages & set(c)]
    assert not real, real


def test_the_command_line_imports_no_operator():
    assert not {m for m in _graph()["addon.cli.commands"] if m.startswith("operators")}


def test_imports_point_down_from_operators_and_panels_to_addon_to_physics():
    """addon/ never imports operators/ or panels/; physics/ imports neither of the others."""
    upward = {(module, imported) for module, imports in _graph().items() for imported in imports
              if (module.startswith("addon.") and imported.startswith(("operators", "panels")))
              or (module.startswith("physics.")
                  and imported.startswith(("addon", "operators", "panels")))}
    assert not upward, sorted(upward)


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
