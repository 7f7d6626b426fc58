"""Rig states a bake or a preview must not be fooled by (issue 26, items 8-10): constraints
that move simulated bones, keyed and zero bone and object scales, and every route that ends
Preview on Character."""

import bpy
import numpy as np
import pytest
from bpy.app.handlers import persistent

import active_ragdoll
from active_ragdoll.addon import live
from conftest import WALK_BLEND

PREVIEW_FRAMES = range(2, 21)


def channels(source):
    """{bone: every pose channel of live.POSE_CHANNELS, one flat array}."""
    return {bone.name: np.concatenate([np.array(getattr(bone, channel), dtype=float)
                                       for channel in live.POSE_CHANNELS])
            for bone in source.pose.bones}


def changed_bones(shown, own):
    """Bones of ``shown`` whose channels are not exactly those of ``own``."""
    return sorted(name for name in own if not np.array_equal(shown[name], own[name]))


@pytest.fixture
def previewing():
    """walk.blend's Humanoid showing the physics on itself at the last preview frame, and its
    own channels there (the animation's, read before the preview)."""
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    scene.frame_set(PREVIEW_FRAMES[-1])
    own = channels(source)
    scene.frame_set(1)
    source.active_ragdoll.live_on_character = True
    live.start(source, scene)
    for frame in PREVIEW_FRAMES:
        scene.frame_set(frame)
    assert changed_bones(channels(source), own), "the preview shows the physics"
    yield scene, source, own
    live.forget()


def test_preview_ends_by_the_toggle_with_the_armatures_own_pose(previewing):
    scene, source, own = previewing
    source.active_ragdoll.live = False
    assert changed_bones(channels(source), own) == []


def test_a_renamed_armature_ends_its_preview_at_the_next_frame(previewing):
    scene, source, own = previewing
    source.name = "Hero"
    scene.frame_set(PREVIEW_FRAMES[-1] + 1)
    assert not source.active_ragdoll.live, "the preview does not freeze with live on"
    assert "'Humanoid' was renamed 'Hero'" in source.active_ragdoll.live_error
    assert live.live_session_names() == []
    scene.frame_set(PREVIEW_FRAMES[-1])
    assert changed_bones(channels(source), own) == []


def test_a_renamed_armature_turned_off_gets_its_own_pose(previewing):
    scene, source, own = previewing
    source.name = "Hero"
    source.active_ragdoll.live = False
    assert changed_bones(channels(source), own) == []


def test_unregister_during_the_preview_saves_the_armatures_own_pose(previewing, tmp_path):
    scene, source, own = previewing
    path = str(tmp_path / "unregistered.blend")
    active_ragdoll.unregister()
    try:
        assert changed_bones(channels(source), own) == []
        bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    finally:
        active_ragdoll.register()
    bpy.ops.wm.open_mainfile(filepath=path)
    assert changed_bones(channels(bpy.data.objects["Humanoid"]), own) == []


def test_loading_a_file_gives_the_armature_its_own_pose_first(previewing):
    scene, source, own = previewing
    seen = {}

    @persistent
    def record(*_args):
        seen.update(channels(bpy.data.objects["Humanoid"]))

    bpy.app.handlers.load_pre.append(record)
    try:
        bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    finally:
        bpy.app.handlers.load_pre.remove(record)
    assert seen and changed_bones(seen, own) == [], "load_pre handlers see the own pose"


def test_a_deleted_physics_rig_leaves_the_armature_its_own_pose(previewing):
    scene, source, own = previewing
    bpy.data.objects.remove(bpy.data.objects["Humanoid_ragdoll"])
    scene.frame_set(PREVIEW_FRAMES[-1] + 1)
    source.active_ragdoll.live = False
    scene.frame_set(PREVIEW_FRAMES[-1])
    assert changed_bones(channels(source), own) == []
