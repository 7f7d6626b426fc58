"""NLA states that broke or fooled the bake (issue 26, items 6 and 7), and the promise that
a failed bake leaves the file exactly as it was: every ID hashed before and after."""

import json
import os

import bpy
import numpy as np
import pytest

from active_ragdoll.addon import action_writer
from active_ragdoll.addon import bake as bake_module
from active_ragdoll.addon.bake import bake, bake_together
from active_ragdoll.addon.physics_rig import SOURCE_KEY
from active_ragdoll.addon.source_bake import ragdoll_track
from active_ragdoll.physics import RagdollError
from conftest import REPO
from id_snapshot import diff, snapshot

FRAMES = (5, 12, 20)


def open_sample(name):
    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", f"{name}.blend"))
    return bpy.context.scene, bpy.data.objects["Humanoid"]


def enter_tweak_mode(source, track_name="Walk"):
    animation = source.animation_data
    track = animation.nla_tracks[track_name]
    animation.nla_tracks.active = track
    track.strips[0].select = True
    animation.use_tweak_mode = True
    assert animation.use_tweak_mode and animation.action == track.strips[0].action


def shown_against_keys(source, scene, action, frames):
    """Largest difference between the pose the armature shows (evaluated at ``frames``) and
    the keys of ``action`` (location and rotation of every bone it keys)."""
    curves = [curve for layer in action.layers for strip in layer.strips
              for bag in strip.channelbags for curve in bag.fcurves
              if curve.data_path.startswith("pose.bones[")
              and curve.data_path.endswith(("location", "rotation_quaternion",
                                            "rotation_euler"))]
    assert curves
    worst = 0.0
    for frame in frames:
        scene.frame_set(frame)
        for curve in curves:
            shown = source.path_resolve(curve.data_path)[curve.array_index]
            worst = max(worst, abs(shown - curve.evaluate(frame)))
    return worst


def test_a_file_in_tweak_mode_bakes_and_stays_in_tweak_mode():
    scene, source = open_sample("walk")
    enter_tweak_mode(source)
    animation = source.animation_data
    walk = animation.action
    assert bpy.ops.ragdoll.bake(armature="Humanoid", frame_start=1, frame_end=20) \
        == {"FINISHED"}
    assert animation.use_tweak_mode and animation.action == walk
    report = json.loads(source.active_ragdoll.last_report)
    assert any("NLA tweak mode" in warning and "'Walk'" in warning
               for warning in report["warnings"])
    animation.use_tweak_mode = False
    assert [track.name for track in animation.nla_tracks] == ["Walk", "Ragdoll"]
    assert [s.name for t in animation.nla_tracks for s in t.strips] == ["Walk", "Ragdoll"]
    assert not [a.name for a in bpy.data.actions if a.name.endswith(".baking")]
    assert shown_against_keys(source, scene, ragdoll_track(source).strips[0].action,
                              FRAMES) < 1e-5


@pytest.mark.slow
def test_the_cli_bakes_a_file_saved_in_tweak_mode(tmp_path):
    import subprocess
    import sys

    _, source = open_sample("walk")
    enter_tweak_mode(source)
    saved, out = tmp_path / "tweak.blend", tmp_path / "baked.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(saved))
    result = subprocess.run([sys.executable, "-m", "active_ragdoll", "bake", str(saved),
                             "--start", "1", "--end", "20", "--out", str(out)],
                            capture_output=True, text=True, cwd=REPO, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "NLA tweak mode" in result.stdout + result.stderr
    bpy.ops.wm.open_mainfile(filepath=str(out))
    animation = bpy.data.objects["Humanoid"].animation_data
    assert animation.use_tweak_mode
    animation.use_tweak_mode = False
    assert [track.name for track in animation.nla_tracks] == ["Walk", "Ragdoll"]


def test_a_solo_track_no_longer_hides_the_physics():
    """The armature shows the physics keys after the bake (evaluated), and muting the
    Ragdoll track shows what the solo track showed before."""
    scene, source = open_sample("walk")
    animation = source.animation_data
    walk = animation.nla_tracks["Walk"]
    hidden = animation.nla_tracks.new(prev=walk)
    hidden.name = "Hidden"
    hidden.strips.new("Hidden", 1, bpy.data.actions.new("Hidden"))
    walk.is_solo = True
    animated = {}
    for frame in FRAMES:
        scene.frame_set(frame)
        animated[frame] = [tuple(bone.matrix_basis.col[3]) + tuple(bone.rotation_quaternion)
                           for bone in source.pose.bones]
    report = bake(source, scene, 1, 20)
    assert any("'Walk'" in warning and "solo" in warning and "Hidden" in warning
               for warning in report["warnings"]), report["warnings"]
    track = ragdoll_track(source)
    assert shown_against_keys(source, scene, track.strips[0].action, FRAMES) < 1e-5
    assert hidden.mute and not walk.is_solo and not walk.mute
    track.mute = True
    for frame in FRAMES:
        scene.frame_set(frame)
        shown = [tuple(bone.matrix_basis.col[3]) + tuple(bone.rotation_quaternion)
                 for bone in source.pose.bones]
        assert np.allclose(shown, animated[frame], atol=1e-6), frame


def failing_after(monkeypatch, module, name, calls=1, error=RagdollError):
    """Make ``module.name`` raise ``error`` after its ``calls``-th call has done its work: a
    failure in the middle of a bake's writes."""
    real, count = getattr(module, name), []

    def fails(*args, **kwargs):
        result = real(*args, **kwargs)
        count.append(1)
        if len(count) >= calls:
            raise error("failure injected by the test")
        return result
    monkeypatch.setattr(module, name, fails)


@pytest.mark.parametrize("state", ["first bake", "rebake", "rebake keeping the previous",
                                   "rebake of an out-of-date rig", "tweak mode",
                                   "tweak mode, sync length", "solo", "to the physics rig"])
def test_a_failed_bake_leaves_every_id_as_it_was(monkeypatch, state):
    """The ball is keyed last: a failure there comes after the rig (a new one in place of an
    out-of-date one), its action, the source's Ragdoll track and the diagnostics were
    written. The operator reports the error (which
    bpy.ops raises in background mode)."""
    scene, source = open_sample("ball_hit")
    settings = source.active_ragdoll
    if state.startswith("rebake"):
        bake(source, scene, 1, 40)
        settings.keep_previous_bakes = state.endswith("previous")
    if state.endswith("out-of-date rig"):
        bones = bpy.data.objects["Humanoid_ragdoll"].data.bones
        bones[-1].name = "renamed"
    if state.startswith("tweak mode"):
        walk = source.animation_data.nla_tracks["Walk"].strips[0]
        walk.use_sync_length = state.endswith("sync length")
        walk.action_frame_end = 30
        enter_tweak_mode(source)
    if state == "solo":
        source.animation_data.nla_tracks["Walk"].is_solo = True
    if state == "to the physics rig":
        settings.bake_to = "PHYSICS"
    before = snapshot()
    failing_after(monkeypatch, action_writer, "write_object_action")
    with pytest.raises(RuntimeError, match="injected"):
        bpy.ops.ragdoll.bake(armature="Humanoid", frame_start=1, frame_end=60)
    assert diff(before, snapshot()) == []
    monkeypatch.undo()
    bake(source, scene, 1, 60)
    rigs = [obj for obj in bpy.data.objects if obj.type == "ARMATURE" and obj.get(SOURCE_KEY)]
    assert [rig.name for rig in rigs] == ["Humanoid_ragdoll"]
    assert "renamed" not in rigs[0].data.bones


def test_a_bake_of_two_interrupted_undoes_the_first_ones_writes(monkeypatch):
    """Ctrl+C (KeyboardInterrupt) while the second armature is keyed."""
    scene = open_sample("two_walkers")[0]
    sources = [bpy.data.objects["Humanoid"], bpy.data.objects["Bystander"]]
    bake_together(sources, scene, 1, 20)
    before = snapshot()
    failing_after(monkeypatch, bake_module, "highlight_worst_bones", calls=2,
                  error=KeyboardInterrupt)
    with pytest.raises(KeyboardInterrupt, match="injected"):
        bake_together(sources, scene, 1, 30)
    assert diff(before, snapshot()) == []
