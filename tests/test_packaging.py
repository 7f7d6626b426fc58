"""pyproject.toml lists every package folder, so a plain ``pip install .`` (not editable)
installs the feature folders and the command line too."""

import os
import tomllib

from conftest import REPO


def test_pyproject_lists_every_package_folder():
    with open(os.path.join(REPO, "pyproject.toml"), "rb") as file:
        listed = set(tomllib.load(file)["tool"]["setuptools"]["packages"])
    found = {"active_ragdoll"}
    for top in ("addon", "operators", "panels", "physics"):
        for folder, _, files in os.walk(os.path.join(REPO, top)):
            if "__init__.py" in files:
                found.add(".".join(["active_ragdoll"] + os.path.relpath(folder, REPO).split(os.sep)))
    assert listed == found
