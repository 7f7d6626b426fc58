"""The modal bake (addon/modal_bake.py): driven tick by tick as the operator's timer drives
it, it bakes the same keys as the synchronous bake, keeps each tick short, shows a rising
progress, and a cancel, a file load or unregister leave the file as it was."""

import os
import threading
import time
from types import SimpleNamespace

import bpy
import numpy as np
import pytest

import active_ragdoll
from active_ragdoll.addon import modal_bake
from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.physics_rig import ragdoll_sources
from active_ragdoll.addon.settings_io import all_settings
from active_ragdoll.physics import RagdollError
from id_snapshot import diff, snapshot
from key_hashes import (REPO, SCENES, action_fingerprint, bake_scene_fingerprints,
                        blender_version, cpu_kind, recorded)
from test_control_rig import generated_rig  # noqa: F401 (a fixture)
from test_panels import RecordingLayout, StandIn, _context, _select

# The walk sample, lengthened to this many frames (it has 120).
FRAMES = 1000
# Longest main-thread time of one tick, s: Blender's interface must stay responsive.
MAX_TICK_S = 0.05
MAX_CANCEL_S = 0.2


def _walk(walk_scene, frames=FRAMES):
    walk_scene.frame_end = walk_scene.frame_start + frames - 1
    return walk_scene, walk_scene.objects["Humanoid"]


def _baked_keys():
    """{(action, slot, data path, index): keyframe co bytes} of every baked action."""
    keys = {}
    for action in bpy.data.actions:
        if "_physics" not in action.name:
            continue
        for layer in action.layers:
            for strip in layer.strips:
                for bag in strip.channelbags:
                    for curve in bag.fcurves:
                        co = np.empty(len(curve.keyframe_points) * 2, dtype=np.float32)
                        curve.keyframe_points.foreach_get("co", co)
                        keys[(action.name, bag.slot.identifier, curve.data_path,
                              curve.array_index)] = co.tobytes()
    return keys


def _settings(source):
    """Every setting of an armature, its status and last report (Python-defined properties,
    which Blender 5 keeps apart from the ID properties id_snapshot fingerprints)."""
    ragdoll = source.active_ragdoll
    return {**all_settings(source), "status": ragdoll.status, "report": ragdoll.last_report,
            "bake_to": ragdoll.bake_to, "live": ragdoll.live}


def _drive(bake, until=None, interval_s=0.002):
    """Tick ``bake`` as the operator's timer would until it finishes (or ``until()``);
    returns [(tick main-thread CPU time s, progress after it, phase after it)].

    The main thread's own time, not the wall clock: on this shared 2-core machine a tick of
    23 ms at a load of 2 took 36-60 ms of wall time under a load of 4-12, waiting for a core
    (make bench is where wall-clock figures belong)."""
    ticks = []
    while not (until and until()):
        begun = time.thread_time()
        done = bake.tick()
        ticks.append((time.thread_time() - begun, bake.fraction, bake.phase))
        if done:
            break
        time.sleep(interval_s)
    return ticks


@pytest.mark.slow
def test_modal_bake_matches_the_synchronous_bake_with_short_ticks(walk_scene):
    scene, source = _walk(walk_scene)
    assert bpy.ops.ragdoll.bake(armature=source.name) == {"FINISHED"}
    synchronous = _baked_keys()
    assert synchronous and len(next(iter(synchronous.values()))) == FRAMES * 2 * 4

    bpy.ops.wm.open_mainfile(filepath=bpy.data.filepath)
    scene, source = _walk(bpy.context.scene)
    bake = modal_bake.start([source], scene)
    assert modal_bake.running() is bake and bake.fraction == 0.0
    ticks = _drive(bake)
    assert bake.error is None and not bake.cancelled and modal_bake.running() is None
    progress = [0.0] + [fraction for _, fraction, _ in ticks]
    phases = {phase.split(" frame")[0] for _, _, phase in ticks}
    assert all(later >= earlier for earlier, later in zip(progress, progress[1:]))
    assert progress[-1] == 1.0 and len(set(progress)) > 20, "it rises step by step"
    assert {"reading", "stepping", "writing keys"} <= phases
    longest = max(seconds for seconds, _, _ in ticks)
    assert longest < MAX_TICK_S, f"a tick took {longest * 1000:.0f} ms"
    assert _baked_keys() == synchronous, "the same keys, bit for bit"
    assert bake.reports[0]["armature"] == source.name


@pytest.mark.slow
@pytest.mark.parametrize("scene_name", SCENES)
def test_every_sample_scene_bakes_modally_to_the_synchronous_keys(scene_name):
    expected = recorded().get(blender_version(), {}).get(cpu_kind(), {}).get(scene_name)
    if expected is None:
        expected = bake_scene_fingerprints(scene_name)
    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes",
                                                   f"{scene_name}.blend"))
    before = set(bpy.data.actions.keys())
    sources = ragdoll_sources(bpy.context.scene)
    for source in sources:
        source.active_ragdoll.bake_to = "PHYSICS"
    bake = modal_bake.start(sources, bpy.context.scene)
    _drive(bake, interval_s=0)
    assert bake.error is None and bake.fraction == 1.0
    assert {action.name: action_fingerprint(action) for action in bpy.data.actions
            if action.name not in before} == expected


@pytest.mark.slow
def test_a_cancel_at_half_leaves_every_id_as_before(walk_scene):
    scene, source = _walk(walk_scene)
    _select(source)
    before, settings = snapshot(), _settings(source)
    bake = modal_bake.start([source], scene)
    _drive(bake, until=lambda: bake.fraction >= 0.5)
    assert not bake.finished and not bake.writing
    worker = bake._job.thread if bake._job is not None else None
    begun = time.perf_counter()
    assert bpy.ops.ragdoll.cancel_bake() == {"FINISHED"}
    assert bake.tick() and bake.cancelled
    assert time.perf_counter() - begun < MAX_CANCEL_S
    assert modal_bake.running() is None
    bake.join()
    assert worker is None or not worker.is_alive(), "the worker stops too"
    assert diff(before, snapshot()) == [] and _settings(source) == settings
    assert "Humanoid_ragdoll" not in bpy.data.objects
    assert not [action for action in bpy.data.actions if "_physics" in action.name]


def test_scripts_and_background_mode_bake_at_once(walk_scene):
    scene, source = _walk(walk_scene, frames=12)
    assert bpy.app.background
    assert bpy.ops.ragdoll.bake("INVOKE_DEFAULT", armature=source.name) == {"FINISHED"}
    assert modal_bake.running() is None and "Humanoid_physics" in bpy.data.actions
    assert bpy.ops.ragdoll.bake_together("INVOKE_DEFAULT", scope="ALL") == {"FINISHED"}


def test_a_second_bake_is_refused_while_one_runs(walk_scene):
    scene, source = _walk(walk_scene, frames=12)
    bake = modal_bake.start([source], scene)
    try:
        with pytest.raises(RagdollError, match="is running"):
            modal_bake.start([source], scene)
        with pytest.raises(RuntimeError, match="is running"):
            bpy.ops.ragdoll.bake(armature=source.name)
    finally:
        bake.cancel()
    assert modal_bake.running() is None


def test_a_file_load_cancels_a_running_bake(walk_scene):
    scene, source = _walk(walk_scene, frames=200)
    bake = modal_bake.start([source], scene)
    _drive(bake, until=lambda: bake.fraction > 0.05)
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    assert bake.cancelled and modal_bake.running() is None


def test_a_save_cancels_a_running_bake_first(walk_scene, tmp_path):
    scene, source = _walk(walk_scene, frames=200)
    before = snapshot()
    bake = modal_bake.start([source], scene)
    _drive(bake, until=lambda: bake.fraction > 0.05)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "saved.blend"), copy=True)
    assert bake.cancelled and modal_bake.running() is None
    assert diff(before, snapshot()) == [], "what was saved is the file as it was"


def test_unregister_cancels_a_running_bake(walk_scene):
    scene, source = _walk(walk_scene, frames=200)
    before = snapshot()
    bake = modal_bake.start([source], scene)
    _drive(bake, until=lambda: bake.fraction > 0.05)
    active_ragdoll.unregister()
    active_ragdoll.register()
    assert bake.cancelled and modal_bake.running() is None
    assert diff(before, snapshot()) == []
    assert not [thread for thread in threading.enumerate() if thread.name == "ragdoll-bake"
                and thread.is_alive()]


@pytest.mark.parametrize("rebake", [False, True], ids=["first bake", "re-bake"])
@pytest.mark.parametrize("ticks", [1, 40])
def test_a_cancel_while_keys_are_written_undoes_them(walk_scene, rebake, ticks):
    scene, source = _walk(walk_scene, frames=200)
    if rebake:
        bake(source, scene)
    before = snapshot()
    modal = modal_bake.start([source], scene)
    _drive(modal, until=lambda: modal.writing)
    for _ in range(ticks):
        assert not modal.tick(), "still writing"
    modal.cancel()
    assert modal.cancelled and modal_bake.running() is None
    assert diff(before, snapshot()) == []


def _draw(panel_name, context):
    panel = getattr(bpy.types, panel_name)
    layout = RecordingLayout(context)
    panel.draw(StandIn(panel, layout=layout), context)
    return layout


def test_the_panel_shows_the_progress_and_disables_the_inputs(walk_scene):
    scene, source = _walk(walk_scene, frames=200)
    _select(source)
    bake = modal_bake.start([source], scene)
    try:
        _drive(bake, until=lambda: bake.phase.startswith("reading") and bake.fraction > 0)
        context = _context()
        main = _draw("VIEW3D_PT_active_ragdoll", context)
        bars = [arguments for name, arguments in main.calls if name == "progress"]
        assert bars and bars[0]["factor"] == pytest.approx(bake.fraction)
        assert bars[0]["text"].startswith("reading frame ") and " of 200" in bars[0]["text"]
        assert ("operator", {"operator": "ragdoll.cancel_bake", "text": "Cancel",
                             "icon": "CANCEL"}) in main.calls
        from active_ragdoll.panels.feature_panels import CLASSES as FEATURE_CLASSES

        features = [cls.__name__ for cls in FEATURE_CLASSES if issubclass(cls, bpy.types.Panel)]
        assert "VIEW3D_PT_active_ragdoll_wind" in features
        for panel in ["VIEW3D_PT_active_ragdoll_settings", "VIEW3D_PT_active_ragdoll_roles",
                      *features]:
            assert _draw(panel, context).enabled is False, panel
    finally:
        bake.cancel()
    assert _draw("VIEW3D_PT_active_ragdoll_settings", _context()).enabled is True


def _event(kind, value="PRESS"):
    """A synthetic window event, as the operator's ``modal`` reads it."""
    return SimpleNamespace(type=kind, value=value, ctrl=False, oskey=False)


def _modal_operator(scene, sources):
    """The bake operator as ``invoke`` leaves it in the UI (a stand-in for its instance:
    Blender makes operator instances only in its own calls), and the reports it gives."""
    reports = []
    window_manager = bpy.context.window_manager
    operator = StandIn(bpy.types.RAGDOLL_OT_bake, sources=sources,
                       report=lambda kind, text: reports.append((kind, text)),
                       bake=modal_bake.start(sources, scene),
                       timer=window_manager.event_timer_add(modal_bake.TICK_INTERVAL_S,
                                                            window=bpy.context.window))
    window_manager.progress_begin(0, 100)
    context = SimpleNamespace(window_manager=window_manager, workspace=bpy.context.workspace,
                              screen=bpy.context.screen)
    return operator, context, reports


def test_the_operator_bakes_on_its_timer_events_and_stops_on_escape(walk_scene):
    scene, source = _walk(walk_scene, frames=40)
    operator, context, reports = _modal_operator(scene, [source])
    assert bpy.types.RAGDOLL_OT_bake.modal(operator, context, _event("MOUSEMOVE")) == {
        "PASS_THROUGH"}
    result = {"PASS_THROUGH"}
    while result == {"PASS_THROUGH"}:
        result = bpy.types.RAGDOLL_OT_bake.modal(operator, context, _event("TIMER", "NOTHING"))
    assert result == {"FINISHED"} and "Humanoid_physics" in bpy.data.actions
    assert source.active_ragdoll.status and reports

    before = snapshot()
    operator, context, reports = _modal_operator(scene, [source])
    for _ in range(3):
        bpy.types.RAGDOLL_OT_bake.modal(operator, context, _event("TIMER", "NOTHING"))
    begun = time.perf_counter()
    assert bpy.types.RAGDOLL_OT_bake.modal(operator, context, _event("ESC")) == {"CANCELLED"}
    assert time.perf_counter() - begun < MAX_CANCEL_S
    assert reports == [({"WARNING"}, "Bake cancelled: nothing was changed")]
    assert modal_bake.running() is None and diff(before, snapshot()) == []


@pytest.mark.slow
def test_a_control_rig_is_solved_a_frame_per_tick(generated_rig):
    """The controls are solved a frame per tick: a frame's solve (it evaluates the rig a few
    times) is the shortest step that cannot be cut, since a frame change between two ticks
    would reset the animated controls. Re-bakes of this Rigify rig differ from the first
    bake even when synchronous (in the physics rig's last bits, and in the controls by the
    solver's path), so the physics rig's keys are compared to 1e-4 and the controls by how
    close they bring the deform bones to the physics pose."""
    rig, scene, _ = generated_rig
    first = bake(rig, scene, 1, 16)["control_rig"]
    synchronous = _baked_keys()
    bake_ = modal_bake.start([rig], scene, 1, 16)
    ticks = _drive(bake_)
    assert bake_.error is None
    assert len([phase for _, _, phase in ticks if phase == "writing keys"]) > 2 * 16
    modal = _baked_keys()
    assert modal.keys() == synchronous.keys()
    for key, keys in modal.items():
        if not key[0].endswith("_physics_source"):
            assert np.allclose(np.frombuffer(keys, np.float32),
                               np.frombuffer(synchronous[key], np.float32), atol=1e-4), key
    controls = bake_.reports[0]["control_rig"]
    assert controls["controls"] == first["controls"]
    assert controls["max_position_error_m"] < max(2 * first["max_position_error_m"], 0.01)
    assert controls["max_rotation_error_rad"] < max(2 * first["max_rotation_error_rad"], 0.02)
