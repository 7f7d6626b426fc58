"""Command-line entry point.

Two ways in, one implementation (``commands.run``):

- ``python -m active_ragdoll bake SCENE.blend ...`` with the bpy module installed (the root
  package's ``__main__.py`` calls ``main`` with its ``register`` and ``unregister``);
- ``blender -b SCENE.blend --python <extension>/addon/cli/main.py -- bake SCENE.blend ...``
  in a real Blender, where this file runs as a script and first imports its own package.
"""

import importlib.util
import os
import signal
import sys

PACKAGE = "active_ragdoll"


def main(argv=None, register=None, unregister=None):
    """Run the command line with ``argv`` (default: ``sys.argv[1:]``); returns the exit code.

    ``register`` and ``unregister`` are the extension's (the root package's): a command that
    opens a scene registers it for the rest of the process.
    """
    # A KeyboardInterrupt inside numpy's or bpy's import can surface as a SystemError: while
    # they load, SIGINT and SIGTERM are only noted.
    arrived = []
    previous = {signum: signal.signal(signum, lambda signum, frame: arrived.append(signum))
                for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        from .commands import run
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if arrived:
        interrupted = arrived[0] == signal.SIGINT
        print(f"error: {'interrupted' if interrupted else 'terminated'}", file=sys.stderr)
        return 130 if interrupted else 143

    return run(sys.argv[1:] if argv is None else argv, registration(register, unregister))


def registration(register, unregister):
    """A callable that registers the extension for the rest of the process (undone at exit
    where Blender needs it), or None without ``register``."""
    if register is None:
        return None

    def register_for_process():
        from ..compat import unregister_at_exit

        register()
        unregister_at_exit(unregister)
    return register_for_process


def _import_own_package():
    """Import the extension folder this file lives in as the package ``active_ragdoll``."""
    if PACKAGE in sys.modules:
        return sys.modules[PACKAGE]
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    spec = importlib.util.spec_from_file_location(
        PACKAGE, os.path.join(root, "__init__.py"), submodule_search_locations=[root])
    package = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = package
    spec.loader.exec_module(package)
    return package


if __name__ == "__main__":
    own = _import_own_package()
    from active_ragdoll.addon.cli.main import main as run_main

    script_args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    sys.exit(run_main(script_args, own.register, own.unregister))
