"""The sample walk scene is a physically consistent target for a ragdoll.

Real ``bpy`` (no mocks).  Checks ``sample_scenes/walk.blend`` as saved, and a fresh
``build_walk_scene(duration_s=10)``: structure, and foot-contact facts computed from the
evaluated pose with the physics core's own collision shapes (``bone_role`` ->
``RADIUS_PER_LENGTH`` -> ``capsule_geometry``: caps end at the joints, short bones are
spheres).
"""

import importlib.util
import os
import sys
import tempfile

os.environ.setdefault(
    "BLENDER_USER_RESOURCES",
    os.path.join(tempfile.gettempdir(), "active_ragdoll_test_blender_user"),
)

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from capsules import (capsule_radius, capsule_segment, follow_lowest_foot_points,  # noqa: E402
                      lowest_point, stance_runs)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BUILD_PY = os.path.join(ROOT, "sample_scenes", "build.py")
WALK_BLEND = os.path.join(ROOT, "sample_scenes", "walk.blend")

EXPECTED_BONES = {
    "hips", "spine", "chest", "neck", "head",
    "shoulder.L", "upper_arm.L", "forearm.L", "hand.L",
    "shoulder.R", "upper_arm.R", "forearm.R", "hand.R",
    "thigh.L", "shin.L", "foot.L", "toe.L",
    "thigh.R", "shin.R", "foot.R", "toe.R",
}
REST_TOL = 0.002          # rest pose: lowest foot point within 2 mm of z = 0
GROUND_TOL = 0.005        # stance foot within 5 mm of z = 0, nothing below -5 mm
MAX_STANCE_SPEED = 0.1    # m/s, mean horizontal speed of the stance foot at its contact
MIN_CLEARANCE = 0.03      # swing foot lowest point at mid-swing, after the first step
MIN_FIRST_CLEARANCE = 0.015  # ...and in the first step (from standing, speed ramping up)
HEEL_TOL = 0.002          # the heel end of the foot capsule is "down" within this


def _load_build_module():
    name = "active_ragdoll_sample_scenes_build"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, BUILD_PY)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _lowest(head, tail, r):
    """Lowest point (x, y, z) of the bone's capsule (or sphere)."""
    return lowest_point(*capsule_segment(head, tail, r))


def _heel_z(head, tail, r):
    """Height of the bottom of the capsule's head end (for the foot: the heel end)."""
    p0, _, r = capsule_segment(head, tail, r)
    return p0[2] - r


def _measure(scene, obj):
    """Per-frame lowest points of each foot (foot+toe capsules) and of everything else.

    For each foot it also keeps the pose (world matrix) of the bone the lowest point is on,
    so the speed of the foot's own material at that point (slip) can be computed.
    """
    bones = obj.data.bones
    radius = {b.name: capsule_radius(b) for b in bones}
    frames = range(scene.frame_start, scene.frame_end + 1)
    feet = {s: [] for s in "LR"}
    contact_slip = {s: [] for s in "LR"}
    heel = {s: [] for s in "LR"}
    body_min = []
    hips = []
    prev = {}
    for f in frames:
        scene.frame_set(f)
        mw = np.array(obj.matrix_world)
        low = {}
        mats = {}
        for pb in obj.pose.bones:
            m = mw @ np.array(pb.matrix)
            h = (mw @ np.append(np.array(pb.head), 1.0))[:3]
            t = (mw @ np.append(np.array(pb.tail), 1.0))[:3]
            low[pb.name] = _lowest(h, t, radius[pb.name])
            mats[pb.name] = m
            if pb.name.startswith("foot."):
                heel[pb.name[-1]].append(_heel_z(h, t, radius[pb.name]))
        follow_lowest_foot_points(mats, low, feet, prev, contact_slip)
        body_min.append(min(p[2] for n, p in low.items() if not n.startswith(("foot.", "toe."))))
        hips.append(np.array(obj.pose.bones["hips"].head))
    fps = scene.render.fps / scene.render.fps_base
    return dict(
        fps=fps,
        n=len(frames),
        feet={s: np.array(v) for s, v in feet.items()},
        slip={s: np.array(v) * fps for s, v in contact_slip.items()},  # (n-1,) m/s
        heel={s: np.array(v) for s, v in heel.items()},
        body_min=np.array(body_min),
        hips=np.array(hips),
    )


def _check_contacts(m):
    feet, fps, n = m["feet"], m["fps"], m["n"]
    zl, zr = feet["L"][:, 2], feet["R"][:, 2]

    # nothing of the feet goes into the ground, nothing else touches it
    assert min(zl.min(), zr.min()) >= -GROUND_TOL
    assert m["body_min"].min() >= -0.001, "a non-foot capsule reaches the ground"

    # the stance foot (the lower one) is on the ground
    stance = np.where(zl <= zr, 0, 1)
    z_stance = np.minimum(zl, zr)
    assert np.abs(z_stance).max() <= GROUND_TOL

    # ...and does not slide: horizontal speed of the foot's own material at its lowest
    # point (lowest at f, followed to f + 1 on its bone).  The lowest point itself may
    # jump along a flat foot (heel end, ball end and toe cap are all on the ground), or
    # roll forward on the toe cap; only the material at the contact must stay put.
    speed = np.array([m["slip"]["LR"[stance[f]]][f] for f in range(n - 1)])
    assert speed.mean() < MAX_STANCE_SPEED
    # per stance (a run of frames with the same lower foot), averaged over the stance
    runs = stance_runs(stance)
    for a, b in runs:
        assert speed[a:b].mean() < MAX_STANCE_SPEED, (a, b, speed[a:b])

    # the heel is down in stance: the foot capsule's heel end touches the ground on
    # several frames of every complete stance
    for a, b in runs[1:-1]:
        heel = m["heel"]["LR"[stance[a]]][a:b + 1]
        assert np.abs(heel).min() <= HEEL_TOL and (heel <= HEEL_TOL).sum() >= 3, (a, b, heel)

    # the swing foot clears the ground at mid-swing
    swings = []
    for s, z in (("L", zl), ("R", zr)):
        up = z > GROUND_TOL
        f = 0
        while f < n:
            if up[f]:
                g = f
                while g < n and up[g]:
                    g += 1
                if f > 0 and g < n:  # complete swings only
                    swings.append((f, s, g, z[(f + g - 1) // 2]))
                f = g
            else:
                f += 1
    swings.sort()
    for i, (f, s, g, z_mid) in enumerate(swings):
        assert z_mid >= (MIN_CLEARANCE if i else MIN_FIRST_CLEARANCE), (s, f, g, z_mid)
    duration = n / fps
    assert len(swings) >= 2 * int(duration / 1.1) - 2  # ~two steps per 1.1 s cycle

    # it walks: > 3 m forward (-Y), mostly straight
    travel = m["hips"][-1] - m["hips"][0]
    assert np.hypot(travel[0], travel[1]) > 3.0
    assert travel[1] < -3.0


@pytest.fixture(scope="module")
def walk_file():
    assert os.path.isfile(WALK_BLEND), "run: python sample_scenes/build.py"
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    scene = bpy.context.scene
    obj = bpy.data.objects["Humanoid"]
    structure = _structure(scene, obj)
    return structure, _measure(scene, obj)


def _structure(scene, obj):
    """Facts about the file that are read before anything else changes it."""
    ad = obj.animation_data
    strips = [(t.name, s) for t in ad.nla_tracks for s in t.strips] if ad else []
    fcurves = []
    for _, s in strips:
        act, slot = s.action, s.action_slot
        for layer in act.layers:
            for st in layer.strips:
                bag = st.channelbag(slot)
                if bag:
                    fcurves += [(fc.data_path, fc.array_index, len(fc.keyframe_points))
                                for fc in bag.fcurves]
    bones = obj.data.bones
    ground = bpy.data.objects.get("Ground")
    return dict(
        obj_type=obj.type,
        data_name=obj.data.name,
        bone_names={b.name for b in bones},
        rot_modes={pb.rotation_mode for pb in obj.pose.bones},
        matrix_world=np.array(obj.matrix_world),
        active_action=ad.action if ad else "no animation data",
        strips=[(tn, s.name, s.action.name if s.action else None,
                 s.action_slot.identifier if s.action_slot else None) for tn, s in strips],
        fcurves=fcurves,
        fps=scene.render.fps / scene.render.fps_base,
        frame_range=(scene.frame_start, scene.frame_end),
        ground=ground is not None and bool(ground.get("ragdoll_collider")),
        ground_type=ground.type if ground else None,
        camera=scene.camera is not None and scene.camera.name == "Camera",
        rest_foot_low=min(
            _lowest(np.array(b.head_local), np.array(b.tail_local), capsule_radius(b))[2]
            for b in bones if b.name.startswith(("foot.", "toe."))),
        rest_heel=[_heel_z(np.array(b.head_local), np.array(b.tail_local), capsule_radius(b))
                   for b in bones if b.name.startswith("foot.")],
    )


def _check_structure(st, n_frames=None):
    assert st["obj_type"] == "ARMATURE"
    assert st["data_name"] == "Humanoid"
    assert st["bone_names"] == EXPECTED_BONES
    assert st["rot_modes"] == {"QUATERNION"}
    assert np.allclose(st["matrix_world"], np.eye(4))
    assert st["active_action"] is None, "the NLA must drive it, not an active action"
    assert len(st["strips"]) == 1
    track, strip, action, slot = st["strips"][0]
    assert (track, strip, action) == ("Walk", "Walk", "Walk")
    assert slot is not None
    paths = {(p, i) for p, i, _ in st["fcurves"]}
    for b in EXPECTED_BONES:
        for i in range(4):
            assert (f'pose.bones["{b}"].rotation_quaternion', i) in paths
    assert st["fps"] == 24
    first, last = st["frame_range"]
    assert first == 1
    assert (last - first + 1) / st["fps"] >= 4.0
    if n_frames is not None:
        assert last - first + 1 == n_frames
    assert all(k >= last - first + 1 for _, _, k in st["fcurves"])
    assert st["ground"] and st["ground_type"] == "MESH"
    assert st["camera"]
    assert abs(st["rest_foot_low"]) <= REST_TOL, "rest pose must stand on z = 0"
    assert max(abs(z) for z in st["rest_heel"]) <= REST_TOL, "rest heels must touch z = 0"


def test_walk_blend_structure(walk_file):
    _check_structure(walk_file[0])


def test_walk_blend_foot_contacts(walk_file):
    _check_contacts(walk_file[1])


def test_build_walk_scene_10s():
    build = _load_build_module()
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    obj = build.build_walk_scene(duration_s=10)
    scene = bpy.context.scene
    assert obj.name == "Humanoid"
    assert scene.frame_end - scene.frame_start + 1 == 240
    _check_structure(_structure(scene, obj), n_frames=240)
    _check_contacts(_measure(scene, obj))
