"""Refusals in plain words, before any work (issue 26, small things): a flat load's refusal
printed a raw numpy array, and an --out naming a folder that does not exist yet was written
as a file of that name after the whole bake."""

import os

import numpy as np
import pytest

from active_ragdoll.addon.cli.command_base import UsageError, check_outputs
from active_ragdoll.physics import RagdollError
from active_ragdoll.physics.load.hold import LoadSpec
from conftest import WALK_BLEND
from test_cli import run_cli


@pytest.mark.parametrize("shape, shown", [
    ({"half_extents_m": np.array([0.3, 0.2, 0.0])}, "(60 x 40 x 0 cm along its x, y and z)"),
    ({"hull_vertices_m": np.array([[0, 0, 0], [0.5, 0, 0], [0, 0.25, 0], [0.5, 0.25, 0]])},
     "(50 x 25 x 0 cm along its x, y and z)"),
])
def test_a_flat_load_is_refused_with_its_size_in_cm(shape, shown):
    with pytest.raises(RagdollError) as refused:
        LoadSpec("Board", 5.0, np.eye(4), **shape)
    message = str(refused.value)
    assert shown in message and "[" not in message and "thickness" in message


@pytest.mark.parametrize("make", [True, False])
def test_an_out_that_names_a_folder_is_refused_up_front(tmp_path, make):
    folder = tmp_path / "bakes"
    if make:
        folder.mkdir()
    with pytest.raises(UsageError, match="--out .* is a folder: give the name of the file"):
        check_outputs([("the scene", WALK_BLEND)], [("--out", str(folder) + os.sep)])
    assert not os.path.exists(str(folder)) or folder.is_dir()


@pytest.mark.slow
def test_the_command_line_refuses_a_folder_out_before_the_bake(tmp_path):
    out = str(tmp_path / "bakes") + os.sep
    result = run_cli("bake", WALK_BLEND, "--out", out)
    assert result.returncode == 2 and "is a folder" in result.stderr
    assert "bake:" not in result.stderr, "refused before baking"
    assert os.listdir(tmp_path) == []
