"""The physics tests: numpy, mujoco and pytest only, never bpy (``make test-physics`` runs
them in a virtual environment without it, ``--confcutdir`` keeping tests/conftest.py out).
Helpers shared with the Blender tests (humanoid_data, physics_helpers) live one folder up,
on the path as this package's root."""
