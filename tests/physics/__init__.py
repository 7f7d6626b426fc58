"""The physics tests: numpy, mujoco and pytest only (tests/physics/conftest.py)."""
