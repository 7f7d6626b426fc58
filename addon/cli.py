"""Command-line entry point.

Two ways in, one implementation (``commands.run``):

- ``python -m active_ragdoll bake SCENE.blend ...`` with the bpy module installed;
- ``blender -b SCENE.blend --python <extension>/addon/cli.py -- bake SCENE.blend ...`` in a
  real Blender, where this file runs as a script and first imports its own package.
"""

import importlib.util
import os
import sys

PACKAGE = "active_ragdoll"


def main(argv=None):
    """Run the command line with ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    try:
        from .commands import run
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130

    return run(sys.argv[1:] if argv is None else argv)


def _import_own_package():
    """Import the extension folder this file lives in as the package ``active_ragdoll``."""
    if PACKAGE in sys.modules:
        return sys.modules[PACKAGE]
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location(
        PACKAGE, os.path.join(root, "__init__.py"), submodule_search_locations=[root])
    package = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = package
    spec.loader.exec_module(package)
    return package


if __name__ == "__main__":
    _import_own_package()
    from active_ragdoll.addon.commands import run

    script_args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    sys.exit(run(script_args))
