"""Live preview on the artist's own character: the armature itself shows the physics while
the timeline plays, and stopping gives back a file identical to the one before."""

import bpy
import numpy as np

from active_ragdoll.addon import live
from blender_rigs import action_keys
from conftest import WALK_BLEND

FRAMES = range(2, 41)


def heads(obj):
    """(n, 3) world position of every pose bone's head, in bone order."""
    return np.array([np.array(obj.matrix_world @ bone.head) for bone in obj.pose.bones])


def snapshot(source):
    """What Preview on Character must leave as it was: every action's keys, every object's
    modifiers, and the armature's pose (matrix_basis of every bone)."""
    actions = {(action.name, *key): co.tolist() for action in bpy.data.actions
               for key, co in action_keys(action).items()}
    modifiers = {(obj.name, modifier.name): (modifier.type, getattr(modifier, "object", None)
                                             and modifier.object.name)
                 for obj in bpy.data.objects for modifier in obj.modifiers}
    pose = {bone.name: [list(row) for row in bone.matrix_basis] for bone in source.pose.bones}
    return actions, modifiers, pose


def test_preview_on_character_poses_the_armature_and_leaves_the_file_as_it_was(tmp_path):
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    scene.frame_set(FRAMES[-1])
    animated, animated_pose = heads(source), snapshot(source)[2]
    scene.frame_set(1)
    before = snapshot(source)
    source.active_ragdoll.live_on_character = True
    live.start(source, scene)
    for frame in FRAMES:
        scene.frame_set(frame)
    rig = bpy.data.objects[f"{source.name}_ragdoll"]
    shown = heads(source)
    assert np.abs(shown - heads(rig)).max() < 1e-4, "the armature shows the physics rig's pose"
    assert np.abs(shown - animated).max() > 0.005, "which is not the animation's"
    during = str(tmp_path / "during.blend")
    bpy.ops.wm.save_as_mainfile(filepath=during, copy=True)
    source.active_ragdoll.live = False
    scene.frame_set(FRAMES[-1])
    assert np.abs(heads(source) - animated).max() < 1e-5, "the animation is back"
    scene.frame_set(1)
    path = str(tmp_path / "after.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    after = snapshot(bpy.data.objects["Humanoid"])
    assert after[0] == before[0], "every action's keys as before"
    assert after[1] == before[1], "every modifier as before"
    assert after[2] == before[2], "the pose as before"
    bpy.ops.wm.open_mainfile(filepath=during)
    saved = snapshot(bpy.data.objects["Humanoid"])
    assert saved[0] == before[0] and saved[1] == before[1]
    assert saved[2] == animated_pose, "saved during the preview: the animation's own pose"
