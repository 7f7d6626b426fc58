"""Several ragdolls in one MuJoCo world: they collide, and a far-away one changes nothing."""

import os

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake, bake_together
from active_ragdoll.physics import RagdollError
from blender_rigs import action_keys
from conftest import REPO, WALK_BLEND

TWO_WALKERS_BLEND = os.path.join(REPO, "sample_scenes", "two_walkers.blend")


def _copy(source, name, offset_m, animated=True):
    """A second character: ``source`` copied (own armature data) and moved by ``offset_m``."""
    obj = source.copy()
    obj.data = source.data.copy()
    obj.name = name
    obj.location = [a + b for a, b in zip(source.location, offset_m)]
    if not animated:
        obj.animation_data_clear()
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _baked_keys(source):
    """(F-curve path, index) -> key values of the action on ``source``'s physics rig."""
    action = bpy.data.objects[f"{source.name}_ragdoll"].animation_data.action
    return {key: co[1::2] for key, co in action_keys(action).items()}


def test_two_characters_bake_together_and_collide():
    bpy.ops.wm.open_mainfile(filepath=TWO_WALKERS_BLEND)
    scene = bpy.context.scene
    walker, bystander = bpy.data.objects["Humanoid"], bpy.data.objects["Bystander"]
    alone = bake(bystander, scene)
    assert alone["tracking"]["max_root_position_error_m"] < 0.02, "it stands still alone"

    walker_report, bystander_report = bake_together([walker, bystander], scene)
    # The walker runs into the bystander, which is pushed well off the spot it holds, and
    # the walker is held back off its walk: both only after they touch. Pushed on by its own
    # feet (the leg pull), the walker knocks the bystander over (frame 93) and stays up,
    # held back 2 m behind its animation. Which of them stumbles how far is chaotic: the
    # walker fell over the bystander at frame 78 two stops ago, and last stop it bent over
    # to 86% of its height; in each the bystander went down after the touch.
    first_touch = min(impact["frame"] for impact in walker_report["impacts"])
    for report, pushed in ((walker_report, 0.2), (bystander_report, 0.2)):
        assert report["shared_world"] == {"armatures": ["Humanoid", "Bystander"], "shared": True}
        error = np.array(report["per_frame"]["root_position_error_m"])
        frames = np.arange(report["frame_start"], report["frame_end"] + 1)
        assert error[frames < first_touch].max() < 0.06
        assert error[frames >= first_touch].max() > pushed
    for report in (walker_report, bystander_report):
        if report["fell"]:
            assert report["fall_frame"] > first_touch, "nobody falls before they touch"
    assert bystander_report["fell"], "the walker knocks the bystander over"
    rig = bpy.data.objects["Bystander_ragdoll"]
    values = np.concatenate([v for v in _baked_keys(bystander).values()])
    assert np.isfinite(values).all()
    assert rig.animation_data.action.name == bystander_report["output_action"]


def test_a_hard_bump_knocks_the_bystander_down_at_a_low_balance_threshold():
    bpy.ops.wm.open_mainfile(filepath=TWO_WALKERS_BLEND)
    scene = bpy.context.scene
    sources = [bpy.data.objects["Humanoid"], bpy.data.objects["Bystander"]]
    for source in sources:
        source.active_ragdoll.balance.balance_threshold_ns = 20.0
    _, bystander = bake_together(sources, scene)
    blows = [impact for impact in bystander["impacts"] if impact["broke_balance"]]
    assert blows and blows[0]["by"].startswith("Humanoid/")
    assert blows[0]["speed_ms"] >= 0.5, "pressure is not a blow: only fast contact counts"
    assert bystander["fell"]


def test_a_far_away_second_character_changes_nothing():
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    scene = bpy.context.scene
    scene.frame_end = 72
    walker = bpy.data.objects["Humanoid"]
    bake(walker, scene)
    alone = _baked_keys(walker)
    far = _copy(walker, "FarAway", (40.0, 0.0, 0.0))
    reports = bake_together([walker, far], scene)
    together = _baked_keys(walker)
    assert alone.keys() == together.keys()
    worst = max(float(np.abs(alone[key] - together[key]).max()) for key in alone)
    assert worst < 1e-9
    # and the far one walks too, on its own
    assert not reports[1]["fell"]
    assert reports[1]["tracking"]["mean_joint_error_rad"] == pytest.approx(
        reports[0]["tracking"]["mean_joint_error_rad"], rel=1e-6)


def test_characters_that_start_inside_each_other_are_refused():
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    scene = bpy.context.scene
    walker = bpy.data.objects["Humanoid"]
    twin = _copy(walker, "Twin", (0.05, 0.0, 0.0))
    with pytest.raises(RagdollError, match="start inside each other"):
        bake_together([walker, twin], scene)
    assert bpy.data.objects.get("Twin_ragdoll") is None or not (
        bpy.data.objects["Twin_ragdoll"].animation_data
        and bpy.data.objects["Twin_ragdoll"].animation_data.action)
    with pytest.raises(RagdollError, match="more than once"):
        bake_together([walker, walker], scene)


def test_bake_together_operator_bakes_the_selected_or_all_armatures():
    bpy.ops.wm.open_mainfile(filepath=TWO_WALKERS_BLEND)
    scene = bpy.context.scene
    scene.frame_end = 30
    walker, bystander = bpy.data.objects["Humanoid"], bpy.data.objects["Bystander"]
    for obj in scene.objects:
        obj.select_set(False)
    with pytest.raises(RuntimeError, match="No armature to bake together"):
        bpy.ops.ragdoll.bake_together(scope="SELECTED")
    walker.select_set(True)
    bystander.select_set(True)
    assert bpy.ops.ragdoll.bake_together(scope="SELECTED") == {"FINISHED"}
    for source in (walker, bystander):
        assert "Baked 30 frames" in source.active_ragdoll.status
        assert bpy.data.objects[f"{source.name}_ragdoll"].animation_data.action is not None
    for obj in scene.objects:
        obj.select_set(False)
    bystander.active_ragdoll.status = ""
    assert bpy.ops.ragdoll.bake_together(scope="ALL") == {"FINISHED"}
    assert "Baked 30 frames of 'Bystander'" in bystander.active_ragdoll.status


def test_live_armatures_share_one_world_and_collide():
    from active_ragdoll.addon import live

    bpy.ops.wm.open_mainfile(filepath=TWO_WALKERS_BLEND)
    scene = bpy.context.scene
    walker, bystander = bpy.data.objects["Humanoid"], bpy.data.objects["Bystander"]
    scene.frame_set(1)
    live.start(bystander, scene)
    alone = live.live_session("Bystander").simulation
    assert len(alone.world.simulations) == 1
    live.start(walker, scene)
    sessions = live.live_session("Humanoid"), live.live_session("Bystander")
    assert sessions[0].simulation.world is sessions[1].simulation.world
    start = sessions[1].simulation.body_world()[0, :3, 3].copy()
    moved = 0.0
    for frame in range(2, 80):
        scene.frame_set(frame)
        moved = max(moved, float(np.linalg.norm(
            live.live_session("Bystander").simulation.body_world()[0, :3, 3] - start)))
    assert live.live_session("Humanoid").simulation.frame == 79, "it stepped, never reset"
    assert moved > 0.1, "the walker pushes the bystander in live preview too (then trips)"
    bystander.active_ragdoll.live = False
    scene.frame_set(80)
    assert len(live.live_session("Humanoid").simulation.world.simulations) == 1
    walker.active_ragdoll.live = False
