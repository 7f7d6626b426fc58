"""``plot`` and ``render`` from the command line: pictures of what the physics did."""

import json
import os
import subprocess
import sys

import bpy
import numpy as np
import pytest
from matplotlib.image import imread

from active_ragdoll.addon.ball.io import PROJECTILE_KEY
from conftest import REPO
from test_load import _carry_scene

# Slow (make test-all): three CLI bakes, then a CLI process per plot and render.
pytestmark = pytest.mark.slow

MASSES_KG = (0, 5, 30)
# matplotlib's first three curve colours (tab10): one per report.
CURVE_COLOURS = ((0x1f, 0x77, 0xb4), (0xff, 0x7f, 0x0e), (0x2c, 0xa0, 0x2c))


def run_cli(*args, env=None):
    """Run ``python -m active_ragdoll ARGS`` with extra environment variables ``env``."""
    return subprocess.run([sys.executable, "-m", "active_ragdoll", *args], capture_output=True,
                          text=True, cwd=REPO, timeout=300, env={**os.environ, **(env or {})})


@pytest.fixture(scope="module")
def bakes(tmp_path_factory):
    """The reaching test humanoid with a box and a projectile, baked at 0, 5 and 30 kg.

    Returns:
        {mass: (baked .blend path, report path)}.
    """
    folder = tmp_path_factory.mktemp("bakes")
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    _carry_scene(scene)
    bpy.ops.mesh.primitive_plane_add(size=20.0)
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.12, location=(0.0, -0.7, 1.0))
    bpy.context.active_object[PROJECTILE_KEY] = True
    scene_path = folder / "carry.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene_path))
    result = {}
    for mass in MASSES_KG:
        baked, report = folder / f"carry_{mass}kg.blend", folder / f"carry_{mass}kg.json"
        run = run_cli("bake", str(scene_path), "--out", str(baked), "--report", str(report),
                      "--set", f"load_mass_kg={mass}")
        assert run.returncode == 0, run.stderr
        result[mass] = (baked, report)
    return result


def _png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "a PNG file"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def _has_colour(pixels, rgb, tolerance=6):
    return bool((np.abs(pixels[..., :3] * 255 - rgb) <= tolerance).all(axis=-1).any())


def test_plot_draws_one_curve_per_report_at_the_stated_size(bakes, tmp_path):
    reports = [str(bakes[mass][1]) for mass in MASSES_KG]
    out = tmp_path / "loads.png"
    result = run_cli("plot", *reports, "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert _png_size(out) == (1200, 900)
    pixels = imread(out)
    assert all(_has_colour(pixels, colour) for colour in CURVE_COLOURS)
    single = tmp_path / "one.png"
    assert run_cli("plot", reports[0], "--out", str(single), "--size", "800x600").returncode == 0
    assert _png_size(single) == (800, 600)
    pixels = imread(single)
    assert _has_colour(pixels, CURVE_COLOURS[0]) and not _has_colour(pixels, CURVE_COLOURS[2])


def test_plot_of_a_heavy_load_differs_from_no_load(bakes, tmp_path):
    light, heavy = tmp_path / "0.png", tmp_path / "30.png"
    for mass, out in ((0, light), (30, heavy)):
        result = run_cli("plot", str(bakes[mass][1]), "--label", "bake", "--out", str(out))
        assert result.returncode == 0, result.stderr
    assert not np.array_equal(imread(light), imread(heavy))
    reports = [json.loads(bakes[mass][1].read_text()) for mass in (0, 30)]
    assert reports[0]["per_frame"] != reports[1]["per_frame"]


def _bad_report(folder, kind, valid):
    path = folder / f"{kind}.json"
    text = valid.read_text()
    if kind == "truncated":
        path.write_text(text[:len(text) // 2])
    elif kind == "old":
        path.write_text(json.dumps(dict(json.loads(text), version=1)))
    elif kind == "incomplete":
        report = json.loads(text)
        del report["per_frame"]
        path.write_text(json.dumps(report))
    elif kind == "not_a_report":
        path.write_text("[1, 2, 3]")
    elif kind == "binary":
        path.write_bytes(bytes(range(256)))
    return path


@pytest.mark.parametrize("kind, message", [
    ("truncated", "not valid JSON"),
    ("old", "is version 1"),
    ("incomplete", "incomplete"),
    ("not_a_report", "not a bake report"),
    ("binary", "not a text (JSON) file"),
    ("missing", "does not exist"),
])
def test_plot_refuses_bad_reports_and_writes_nothing(bakes, tmp_path, kind, message):
    report = _bad_report(tmp_path, kind, bakes[0][1])
    before = set(tmp_path.iterdir())
    out = tmp_path / "plot.png"
    result = run_cli("plot", str(bakes[5][1]), str(report), "--out", str(out))
    assert result.returncode == 1
    assert message in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith("error:")
    assert set(tmp_path.iterdir()) == before, "nothing half-written"


@pytest.mark.parametrize("extra, status, message", [
    (("--out", "{tmp}/no/such/plot.png"), 1, "does not exist"),
    (("--out", "{tmp}"), 2, "is a folder"),
    (("--out", "{tmp}/p.png", "--label", "a", "--label", "b"), 2, "one per report"),
    (("--out", "{tmp}/p.png", "--size", "12x9"), 2, "--size"),
])
def test_plot_refuses_bad_arguments(bakes, tmp_path, extra, status, message):
    args = [text.format(tmp=tmp_path) for text in extra]
    result = run_cli("plot", str(bakes[0][1]), *args)
    assert result.returncode == status
    assert message in result.stderr
    assert not list(tmp_path.iterdir())


def _rows(path):
    """(bottom row, top row) pixels of a two-row sheet (matplotlib reads top row first)."""
    pixels = imread(path)
    half = pixels.shape[0] // 2
    return pixels[half:], pixels[:half]


def _count(pixels, colour):
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    if colour == "green":
        return int(((g > r + 0.08) & (g > b + 0.08)).sum())
    return int(((r > g + 0.25) & (r > b + 0.25) & (g < 0.5 * r)).sum())


def test_sheet_puts_target_and_load_copy_in_their_rows_without_a_gpu(bakes, tmp_path):
    sheets = {}
    for mass in (5, 30):
        out = tmp_path / f"sheet_{mass}.png"
        result = run_cli("render", str(bakes[mass][0]), "--frames", "1,24,48", "--out",
                         str(out), env={"LIBGL_ALWAYS_SOFTWARE": "1", "CUDA_VISIBLE_DEVICES": ""})
        assert result.returncode == 0, result.stderr
        assert _png_size(out) == (3 * 320, 2 * 240)
        sheets[mass] = _rows(out)
    ragdoll, target = sheets[30]
    assert _count(ragdoll, "green") > 200, "the simulated box is in the ragdoll row"
    assert _count(ragdoll, "red") > 400, "the projectile is in the ragdoll row"
    assert _count(target, "green") == 0 and _count(target, "red") == 0
    assert np.abs(sheets[5][1] - sheets[30][1]).max() < 0.02, "the animation row is the same"
    assert np.abs(sheets[5][0] - sheets[30][0]).max() > 0.2, "the ragdoll row shows the load"


def test_render_refuses_frames_outside_the_bake_and_bad_paths(bakes, tmp_path):
    baked = str(bakes[5][0])
    outside = run_cli("render", baked, "--frames", "1,49", "--out", str(tmp_path / "s.png"))
    assert outside.returncode == 2 and "outside the baked range 1-48" in outside.stderr
    bad = run_cli("render", baked, "--frames", "1,x", "--out", str(tmp_path / "s.png"))
    assert bad.returncode == 2 and "comma-separated" in bad.stderr
    folder = run_cli("render", baked, "--out", str(tmp_path / "no" / "s.png"))
    assert folder.returncode == 1 and "does not exist" in folder.stderr
    assert not list(tmp_path.iterdir())
    scene = os.path.join(os.path.dirname(baked), "carry.blend")
    unbaked = run_cli("render", scene, "--out", str(tmp_path / "s.png"))
    assert unbaked.returncode == 1 and "bake it first" in unbaked.stderr


def test_the_side_view_looks_from_the_walkers_left():
    """The side view's camera stands to the left of the way the root travels over the sheet:
    the sample walks along -Y (facing -Y, its left at +X), so the camera is at +X, level."""
    from active_ragdoll.addon.contact_sheet import SIDE_DISTANCE_M, _side_offset

    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", "walk.blend"))
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    offset = _side_offset(scene, source, source.pose.bones[0].name, [1, 60])
    assert np.allclose(np.array(offset), [SIDE_DISTANCE_M, 0.0, 0.0], atol=0.05 * SIDE_DISTANCE_M)
