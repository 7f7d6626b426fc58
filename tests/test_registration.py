"""Registering the extension, its handlers and the live preview."""

import subprocess
import sys

import bpy
import numpy as np

import active_ragdoll
from active_ragdoll.addon import live
from blender_rigs import live_humanoid
from conftest import WALK_BLEND


def _handler_names():
    return {name: [getattr(f, "__name__", repr(f)) for f in getattr(bpy.app.handlers, name)]
            for name in ("frame_change_post", "load_post")}


def test_unregister_restores_handlers():
    registered = _handler_names()
    active_ragdoll.unregister()
    try:
        after = _handler_names()
        assert "on_frame_change" not in after["frame_change_post"]
        assert "on_load" not in after["load_post"]
        assert not hasattr(bpy.types.Object, "active_ragdoll")
    finally:
        active_ragdoll.register()
    assert _handler_names() == registered


def test_register_in_a_fresh_process_leaves_handlers_as_found():
    code = """
import bpy, active_ragdoll
names = lambda: [len(bpy.app.handlers.frame_change_post), len(bpy.app.handlers.load_post)]
before = names()
active_ragdoll.register()
assert hasattr(bpy.ops.ragdoll, "bake")
active_ragdoll.unregister()
active_ragdoll.register()
active_ragdoll.unregister()
assert names() == before, (names(), before)
print("ok")
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith("ok")


def _live_humanoid(scene):
    return live_humanoid(scene), bpy.data.objects["Humanoid_ragdoll"]


def test_live_preview_steps_forward_and_resets_on_jump(empty_scene):
    obj, rig = _live_humanoid(empty_scene)
    session = live.live_session(obj.name)
    for frame in range(2, 13):
        empty_scene.frame_set(frame)
    assert session.simulation.frame == 12
    stepped = np.array(rig.pose.bones["upper_arm.L"].rotation_quaternion)
    animated = np.array(obj.pose.bones["upper_arm.L"].rotation_quaternion)
    animated /= np.linalg.norm(animated)
    assert not np.allclose(stepped, animated, atol=1e-4), "the live rig is simulated"
    assert np.dot(stepped, animated) > np.cos(0.2), "and it follows the animation"

    empty_scene.frame_set(30)
    assert session.simulation.frame == 30
    reset = np.array(rig.pose.bones["upper_arm.L"].rotation_quaternion)
    animated = np.array(obj.pose.bones["upper_arm.L"].rotation_quaternion)
    animated /= np.linalg.norm(animated)
    assert abs(np.dot(reset, animated)) > 1 - 1e-6, "a jump resets the ragdoll to the animation"


def test_live_gain_change_applies_without_rebuild(empty_scene):
    obj, _ = _live_humanoid(empty_scene)
    session = live.live_session(obj.name)
    obj.active_ragdoll.kp = 100.0
    empty_scene.frame_set(2)
    assert live.live_session(obj.name) is session
    assert session.config.kp == 100.0
    obj.active_ragdoll.total_mass_kg = 90.0
    empty_scene.frame_set(3)
    assert live.live_session(obj.name) is not session, "a mass change rebuilds the model"


def test_live_preview_off_and_file_load_forget_sessions(empty_scene):
    obj, _ = _live_humanoid(empty_scene)
    assert bpy.ops.ragdoll.live(armature=obj.name) == {"FINISHED"}
    assert not obj.active_ragdoll.live and obj.name not in live.live_session_names()
    bpy.ops.ragdoll.live(armature=obj.name)
    assert live.live_session_names() == [obj.name]
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    live.on_load()
    assert not live.live_session_names()


def test_bake_is_not_disturbed_by_live_preview(empty_scene):
    obj, rig = _live_humanoid(empty_scene)
    assert bpy.ops.ragdoll.bake(armature=obj.name) == {"FINISHED"}
    assert rig.animation_data.action.name == "Humanoid_physics"


def test_a_file_load_and_unregister_forget_the_bone_roles_panels_cache(walk_scene):
    """The Bone Roles panel's cache and its pending timers name armatures of the open file:
    opening a file drops them, and so does unregister, the timers unregistered with Blender."""
    from active_ragdoll.addon import bone_roles

    def fill():
        bone_roles.role_summary(bpy.data.objects["Humanoid"])
        bone_roles._summarise_later("Humanoid")
        timer = bone_roles._pending["Humanoid"]
        assert "Humanoid" in bone_roles._cache and bpy.app.timers.is_registered(timer)
        return timer

    timer = fill()
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    assert not bone_roles._cache and not bone_roles._pending
    assert not bpy.app.timers.is_registered(timer)

    timer = fill()
    active_ragdoll.unregister()
    try:
        assert not bone_roles._cache and not bone_roles._pending
        assert not bpy.app.timers.is_registered(timer)
        assert bone_roles.on_load not in bpy.app.handlers.load_post
    finally:
        active_ragdoll.register()
