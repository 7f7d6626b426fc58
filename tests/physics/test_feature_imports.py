"""The core knows no feature: no module under physics/ imports another feature's modules,
except the registry (physics/feature_registry.py), which finds them by name."""

import ast
import os

import pytest

from active_ragdoll.physics.feature_registry import FEATURE_NAMES

PHYSICS = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))), "physics")


def _modules():
    """{dotted name under physics: path} of every physics module."""
    found = {}
    for folder, _, files in os.walk(PHYSICS):
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                parts = os.path.relpath(path, PHYSICS)[:-3].split(os.sep)
                found[".".join(part for part in parts if part != "__init__")] = path
    return found


def _feature(module):
    """The feature a physics module belongs to (its folder or file name), or None (core)."""
    head = module.split(".")[0]
    return head if head in FEATURE_NAMES else None


def _imported(module, path):
    """The physics modules that ``module`` imports, resolved to dotted names."""
    package = module.split(".") if path.endswith("__init__.py") else module.split(".")[:-1]
    names = []
    for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[:len(package) - node.level + 1] if node.level > 1 else package
            target = ".".join(base + ([node.module] if node.module else []))
            names += [target] + [f"{target}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and ".physics." in node.module:
            names.append(node.module.split(".physics.", 1)[1])
    return [name for name in names if name]


MODULES = _modules()


@pytest.mark.parametrize("module", sorted(MODULES))
def test_a_physics_module_imports_no_other_features_modules(module):
    own = _feature(module)
    others = sorted({name for name in _imported(module, MODULES[module])
                     if _feature(name) not in (None, own)})
    where = f"feature '{own}'" if own else "the core"
    assert not others, f"{module} ({where}) imports {others}: go through the registry"


def test_the_check_sees_a_feature_module_imported_by_the_core(tmp_path):
    path = tmp_path / "simulation.py"
    path.write_text("from .load.feature import LoadFeature\nfrom ..ball import projectile\n")
    assert "load.feature" in _imported("simulation", str(path))
    nested = tmp_path / "grip.py"
    nested.write_text("from ..ball import projectile\n")
    imported = _imported("load.grip", str(nested))
    assert "ball.projectile" in imported and _feature("ball.projectile") == "ball"
    assert _feature("simulation") is None and _feature("drag") == "drag"
