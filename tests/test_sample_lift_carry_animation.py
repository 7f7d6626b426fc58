"""The sample lift-and-carry scene is a physically consistent target for a ragdoll.

Real ``bpy`` (no mocks).  Checks ``sample_scenes/lift_carry.blend`` as saved: the box, the
load settings and the grab key, and facts computed from the evaluated pose with the physics
core's own collision shapes (``bone_role`` -> ``RADIUS_PER_LENGTH`` -> ``capsule_geometry``):
the hands touch the box's side faces when the grab turns on and then hold a box-sized gap
rigidly, the stance feet stand on the ground without sliding, and it carries the box away.
"""

import math
import os

import bpy
import numpy as np
import pytest

from capsules import (capsule_radius, capsule_segment, follow_lowest_foot_points, lowest_point,
                      stance_runs)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BLEND = os.path.join(ROOT, "sample_scenes", "lift_carry.blend")

BOX_SIZE = (0.40, 0.30, 0.30)
SIZE_TOL = 0.01
GROUND_TOL = 0.005        # stance foot within 5 mm of z = 0, nothing below -5 mm
MAX_STANCE_SPEED = 0.1    # m/s, mean horizontal speed of the stance foot at its contact
HAND_TOL = 0.01           # hand capsule surface to its box face at the grab frame
GAP_TOL = 0.02            # hand-to-hand distance vs box width + 2 hand radii
RIGID_TOL = 0.003         # ...and how little it may change while holding (m)
PENETRATION_TOL = 0.002   # no other capsule inside the box (resting or carried)


def _shape(matrix, bone, r):
    """(p0, p1, r): world segment of the bone's physics shape (points within r of it)."""
    head = (matrix @ np.array([0.0, 0.0, 0.0, 1.0]))[:3]
    tail = (matrix @ np.array([0.0, bone.length, 0.0, 1.0]))[:3]
    return capsule_segment(head, tail, r)


def _box_distance(p0, p1, r, lo, hi, samples=41):
    """Signed distance from a capsule to an axis-aligned box (negative: overlap)."""
    u = np.linspace(0.0, 1.0, samples)[:, None]
    q = p0 + u * (p1 - p0)
    outside = np.linalg.norm(np.maximum(np.maximum(lo - q, q - hi), 0.0), axis=1)
    inside = np.min(np.minimum(q - lo, hi - q), axis=1)
    d = np.where(outside > 0.0, outside, -np.maximum(inside, 0.0))
    return float(d.min() - r)


@pytest.fixture(scope="module")
def scene_facts():
    assert os.path.isfile(BLEND), "run: python sample_scenes/lift_carry.py"
    bpy.ops.wm.open_mainfile(filepath=BLEND)
    scene = bpy.context.scene
    obj = bpy.data.objects["Humanoid"]
    box = bpy.data.objects.get("Box")
    ad = obj.animation_data
    strips = [s for t in ad.nla_tracks for s in t.strips] if ad else []
    grab_fcurves = []
    bone_keys = {}
    for s in strips:
        for layer in s.action.layers:
            for st in layer.strips:
                bag = st.channelbag(s.action_slot)
                for fc in bag.fcurves if bag else ():
                    if fc.data_path == "active_ragdoll.load.grab":
                        grab_fcurves.append(fc)
                    else:
                        bone_keys[(fc.data_path, fc.array_index)] = len(fc.keyframe_points)
    facts = dict(
        fps=scene.render.fps / scene.render.fps_base,
        frames=(scene.frame_start, scene.frame_end),
        active_action=ad.action if ad else "no animation data",
        n_strips=len(strips),
        bone_names=[b.name for b in obj.data.bones],
        bone_keys=bone_keys,
        grab_interp={kp.interpolation for fc in grab_fcurves for kp in fc.keyframe_points},
        n_grab_fcurves=len(grab_fcurves),
        load_object=obj.active_ragdoll.load.object,
        load_mass=obj.active_ragdoll.load.load_mass_kg,
        box=box,
    )
    if box is not None:
        corners = np.array([box.matrix_world @ v.co for v in box.data.vertices])
        facts.update(box_lo=corners.min(axis=0), box_hi=corners.max(axis=0),
                     box_animated=bool(box.animation_data and (
                         box.animation_data.action or box.animation_data.nla_tracks)))

    # per-frame measures of the evaluated pose
    bones = obj.data.bones
    radius = {b.name: capsule_radius(b) for b in bones}
    mw = np.array(obj.matrix_world)
    feet = {s: [] for s in "LR"}
    slip = {s: [] for s in "LR"}
    prev = {}
    grab, hands, hand_rot, shapes, hips, lean = [], [], [], [], [], []
    for f in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(f)
        grab.append(bool(obj.active_ragdoll.load.grab))
        mats = {pb.name: mw @ np.array(pb.matrix) for pb in obj.pose.bones}
        shp = {n: _shape(m, bones[n], radius[n]) for n, m in mats.items()}
        shapes.append(shp)
        low = {n: lowest_point(*s) for n, s in shp.items()}
        follow_lowest_foot_points(mats, low, feet, prev, slip)
        hands.append({s: 0.5 * (shp[f"hand.{s}"][0] + shp[f"hand.{s}"][1]) for s in "LR"})
        hand_rot.append(mats["hand.L"][:3, :3].T @ mats["hand.R"][:3, :3])
        hips.append(mats["hips"][:3, 3])
        v = mats["neck"][:3, 3] - mats["hips"][:3, 3]
        lean.append(math.degrees(math.atan2(-v[1], v[2])))
        facts.setdefault("hand_radius", {s: radius[f"hand.{s}"] for s in "LR"})
    fps = facts["fps"]
    facts.update(
        grab=np.array(grab),
        feet={s: np.array(v) for s, v in feet.items()},
        slip={s: np.array(v) * fps for s, v in slip.items()},
        hands=hands, hand_rot=hand_rot, shapes=shapes, hips=np.array(hips), lean=np.array(lean),
    )
    return facts


def test_structure(scene_facts):
    st = scene_facts
    assert st["fps"] == 24
    first, last = st["frames"]
    assert first == 1 and 7.0 <= (last - first + 1) / st["fps"] <= 8.5
    assert st["active_action"] is None, "the NLA must drive it, not an active action"
    assert st["n_strips"] == 1
    for b in st["bone_names"]:
        for i in range(4):
            assert st["bone_keys"][(f'pose.bones["{b}"].rotation_quaternion', i)] >= last - first + 1
    assert len(st["bone_names"]) == 21
    assert st["n_grab_fcurves"] == 1, "load.grab must be keyed in the strip's action"
    assert st["grab_interp"] == {"CONSTANT"}
    assert st["load_object"] is st["box"]
    assert st["load_mass"] == pytest.approx(10.0)


def test_box_rests_on_the_ground_in_front(scene_facts):
    st = scene_facts
    assert st["box"] is not None and st["box"].type == "MESH"
    size = st["box_hi"] - st["box_lo"]
    assert np.allclose(size, BOX_SIZE, atol=SIZE_TOL), size
    assert abs(st["box_lo"][2]) <= 0.002
    assert not st["box_animated"]
    centre = 0.5 * (st["box_lo"] + st["box_hi"])
    assert abs(centre[0]) < 0.05 and -1.9 < centre[1] < -1.3   # ahead, along -Y


def test_grab_when_the_hands_touch_the_side_faces(scene_facts):
    st = scene_facts
    grab = st["grab"]
    assert not grab[0] and grab.any()
    g = int(np.argmax(grab))
    assert grab[g:].all(), "grab must stay on to the end"
    lo, hi = st["box_lo"], st["box_hi"]
    centre = 0.5 * (lo + hi)
    for side, sx in (("L", 1.0), ("R", -1.0)):
        p0, p1, r = st["shapes"][g][f"hand.{side}"]
        # surface gap to the side face (+X face for the left hand, -X for the right)
        face = hi[0] if sx > 0 else lo[0]
        gaps = [sx * (p[0] - face) - r for p in (p0, p1)]
        assert -PENETRATION_TOL <= min(gaps) <= HAND_TOL, (side, gaps)
        # ...over the face, at mid-height
        for p in (p0, p1):
            assert lo[1] < p[1] < hi[1] and lo[2] < p[2] < hi[2], (side, p)
        mid = 0.5 * (p0 + p1)
        assert abs(mid[2] - centre[2]) < 0.05
        assert abs(_box_distance(p0, p1, r, lo, hi)) <= HAND_TOL
    # not touching before: the hands close in on the box in the frames before the grab
    for side in "LR":
        p0, p1, r = st["shapes"][g - 6][f"hand.{side}"]
        assert _box_distance(p0, p1, r, lo, hi) > HAND_TOL


def test_hands_hold_a_box_rigidly(scene_facts):
    st = scene_facts
    g = int(np.argmax(st["grab"]))
    gap = np.array([np.linalg.norm(h["L"] - h["R"]) for h in st["hands"][g:]])
    expected = BOX_SIZE[0] + st["hand_radius"]["L"] + st["hand_radius"]["R"]
    assert np.abs(gap - expected).max() <= GAP_TOL, (gap.min(), gap.max(), expected)
    assert gap.max() - gap.min() <= RIGID_TOL
    # the two hands keep their relative orientation: a box welded to both is not twisted
    r0 = st["hand_rot"][g]
    for r in st["hand_rot"][g:]:
        angle = math.degrees(math.acos(min(1.0, (np.trace(r0.T @ r) - 1.0) / 2.0)))
        assert angle < 1.0


def test_carried_box_clears_the_body(scene_facts):
    """The box moved rigidly with the left hand after the grab (as a weld would carry it)
    never overlaps another capsule, nor does the resting box before the grab."""
    st = scene_facts
    g = int(np.argmax(st["grab"]))
    lo0, hi0 = st["box_lo"], st["box_hi"]
    start = st["hands"][g]["L"]
    for f, shp in enumerate(st["shapes"]):
        shift = st["hands"][f]["L"] - start if f >= g else np.zeros(3)
        lo, hi = lo0 + shift, hi0 + shift
        for name, (p0, p1, r) in shp.items():
            if name.startswith("hand."):
                continue
            assert _box_distance(p0, p1, r, lo, hi) > -PENETRATION_TOL, (f + 1, name)
    end = st["hands"][-1]["L"] - start
    assert hi0[2] + end[2] > 0.9 and lo0[2] + end[2] > 0.6, "carried in front of the belly"


def test_feet_stand_on_the_ground_without_sliding(scene_facts):
    st = scene_facts
    feet = st["feet"]
    zl, zr = feet["L"][:, 2], feet["R"][:, 2]
    n = len(zl)
    assert min(zl.min(), zr.min()) >= -GROUND_TOL
    stance = np.where(zl <= zr, 0, 1)
    assert np.abs(np.minimum(zl, zr)).max() <= GROUND_TOL
    speed = np.array([st["slip"]["LR"[stance[f]]][f] for f in range(n - 1)])
    assert speed.mean() < MAX_STANCE_SPEED
    for a, b in stance_runs(stance):
        assert speed[a:b].mean() < MAX_STANCE_SPEED, (a, b, speed[a:b])
    # it really walks: several steps before and after the lift
    swings = sum(1 for z in (zl, zr) for f in range(1, n) if z[f] > 0.02 >= z[f - 1])
    assert swings >= 8


def test_squat_and_carry_away(scene_facts):
    st = scene_facts
    g = int(np.argmax(st["grab"]))
    assert 40.0 <= st["lean"][g] <= 55.0, st["lean"][g]          # trunk forward at the grab
    assert st["hips"][g, 2] < 0.65                                # hips down (squat)
    travel = st["hips"][-1] - st["hips"][g]
    assert math.hypot(travel[0], travel[1]) > 1.0 and travel[1] < -1.0
    assert abs(st["lean"][-1]) < 10.0                             # upright again
