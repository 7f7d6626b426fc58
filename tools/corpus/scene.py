"""A Blender scene of one DeepMimic clip: an armature with Mixamo-style names, on a ground.

The skeleton comes from the URDF's joint offsets (``deepmimic.joint_offsets``). Bones that
DeepMimic does not animate (head, toes, hands) follow the joint above them rigidly. The
foot is DeepMimic's foot box: the sole 5 cm below the ankle, the toe tip 13.35 cm ahead of
it; the foot bone runs from the ankle to the ball and the toe bone on to the tip, each as
high as its capsule's radius, so the physics' foot capsules lie on the sole. The clip's
lowest point (every capsule and the physics' heel sphere, over every frame) is put on the
ground plane at z = 0, as the samples stand on theirs (sample_scenes/build.py).
"""

import bpy
import numpy as np

from active_ragdoll.physics.anthropometry import HEEL_BACK_FRACTION
from active_ragdoll.sample_scenes import build as samples

from . import deepmimic

ARMATURE_NAME = "Humanoid"
SOLE_BELOW_ANKLE_M = 0.05      # DeepMimic's foot box: 0.055 high, centred 0.0225 below the ankle
BALL_AHEAD_M = 0.09            # the ball of the foot ahead of the ankle
TOE_TIP_AHEAD_M = 0.1335       # the front of the foot box ahead of the ankle
NECK_LENGTH_M = 0.07
HEAD_LENGTH_M = 0.21           # the head's sphere: radius 0.105, centred 0.175 above the neck joint
PELVIS_LENGTH_M = 0.12         # the pelvis's sphere: radius 0.096, centred 0.06 above the root
HAND_LENGTH_M = 0.08
SIDES = (("Right", "right", -1.0), ("Left", "left", 1.0))


def _solve_height(name, head, tail_xy, target=0.0):
    """z of a bone's tail that puts its capsule's lowest point at ``target`` (m)."""
    low, high = -0.2, 0.2
    for _ in range(60):
        middle = 0.5 * (low + high)
        lowest = samples.bone_lowest(name, head, (*tail_xy, middle))[2]
        low, high = (middle, high) if lowest < target else (low, middle)
    return 0.5 * (low + high)


def rest_bones(offsets):
    """[(name, parent, head (3,), tail (3,), DeepMimic joint)] of the rest pose, Blender frame.

    ``offsets``: {URDF joint: (3,) offset from its parent joint, m, DeepMimic frame}. The soles
    stand on z = 0; the character faces -Y, its left at +X.
    """
    change = deepmimic.DM_TO_BLENDER
    off = {name: change @ value for name, value in offsets.items()}
    leg = off["right_knee"] + off["right_ankle"]
    root = np.array([0.0, 0.0, SOLE_BELOW_ANKLE_M - leg[2]])
    chest = root + off["chest"]
    neck = chest + off["neck"]
    up = np.array([0.0, 0.0, 1.0])
    bones = [
        ("Hips", None, root, root + PELVIS_LENGTH_M * up, "root"),
        ("Spine", "Hips", chest, neck, "chest"),
        ("Neck", "Spine", neck, neck + NECK_LENGTH_M * up, "neck"),
        ("Head", "Neck", neck + NECK_LENGTH_M * up,
         neck + (NECK_LENGTH_M + HEAD_LENGTH_M) * up, "neck"),
    ]
    for side, dm, _ in SIDES:
        hip = root + off[f"{dm}_hip"]
        knee = hip + off[f"{dm}_knee"]
        ankle = knee + off[f"{dm}_ankle"]
        ball_xy = (ankle[0], ankle[1] - BALL_AHEAD_M)
        ball = np.array([*ball_xy, _solve_height(f"{side}Foot", ankle, ball_xy)])
        tip_xy = (ankle[0], ankle[1] - TOE_TIP_AHEAD_M)
        tip = np.array([*tip_xy, _solve_height(f"{side}ToeBase", ball, tip_xy)])
        shoulder = chest + off[f"{dm}_shoulder"]
        elbow = shoulder + off[f"{dm}_elbow"]
        wrist = elbow + off[f"{dm}_wrist"]
        bones += [
            (f"{side}UpLeg", "Hips", hip, knee, f"{dm}_hip"),
            (f"{side}Leg", f"{side}UpLeg", knee, ankle, f"{dm}_knee"),
            (f"{side}Foot", f"{side}Leg", ankle, ball, f"{dm}_ankle"),
            (f"{side}ToeBase", f"{side}Foot", ball, tip, f"{dm}_ankle"),
            (f"{side}Arm", "Spine", shoulder, elbow, f"{dm}_shoulder"),
            (f"{side}ForeArm", f"{side}Arm", elbow, wrist, f"{dm}_elbow"),
            (f"{side}Hand", f"{side}ForeArm", wrist, wrist - HAND_LENGTH_M * up, f"{dm}_elbow"),
        ]
    return bones


def pose_frames(bones, root, world):
    """Armature-space head (n, b, 3) and rotation (n, b, 3, 3) of every bone at every frame.

    A bone turns with its DeepMimic joint's world rotation; its head is carried by its
    parent's rotation from where the parent's head is (the root's: the clip's root position).
    """
    frames = len(root)
    index = {name: i for i, (name, *_) in enumerate(bones)}
    heads = np.empty((frames, len(bones), 3))
    rotations = np.empty((frames, len(bones), 3, 3))
    for i, (name, parent, head, _, joint) in enumerate(bones):
        rotations[:, i] = world[joint]
        if parent is None:
            heads[:, i] = root
        else:
            p = index[parent]
            offset = head - bones[p][2]
            heads[:, i] = heads[:, p] + np.einsum("fij,j->fi", rotations[:, p], offset)
    return heads, rotations


def lowest_point(bones, heads, rotations):
    """Lowest z (m) over every frame of the physics' capsules and heel spheres."""
    lowest = np.inf
    for i, (name, _, head, tail, _) in enumerate(bones):
        length = float(np.linalg.norm(tail - head))
        radius = samples.capsule_radius(name, length)
        p0, p1, r = samples.capsule_segment(head, tail, radius)
        points = [p0, p1]
        if samples.bone_role(name) == "foot":
            forward = (tail - head) * (1.0, 1.0, 0.0)
            heel = head - forward / np.linalg.norm(forward) * HEEL_BACK_FRACTION * length
            heel[2] = r
            points.append(heel)
        for point in points:
            posed = heads[:, i] + np.einsum("fij,j->fi", rotations[:, i], point - head)
            lowest = min(lowest, float(posed[:, 2].min()) - r)
    return lowest


def create_armature(bones, name=ARMATURE_NAME):
    """Armature object ``name`` in the rest pose of ``bones`` (see rest_bones), built as the
    samples' rig is (sample_scenes/build.py): a bone is connected where it starts at its
    parent's tail."""
    tails = {bone_name: tuple(tail) for bone_name, _, _, tail, _ in bones}
    return samples.armature_from_bones(name, {
        bone_name: (tuple(head), tuple(tail), parent,
                    bool(parent) and bool(np.allclose(tails[parent], head)))
        for bone_name, parent, head, tail, _ in bones})


def build_clip_scene(clip, offsets, name):
    """Fill the current (empty) file with one clip; return facts about it.

    Args:
        clip: deepmimic.load_clip's dict. offsets: deepmimic.joint_offsets' first value.
        name: the action's and NLA track's name.

    Returns:
        dict: fps, frames, loop, ground_offset_m (how far the clip was lowered, m).
    """
    bones = rest_bones(offsets)
    heads, rotations = pose_frames(bones, clip["root"], clip["world"])
    drop = lowest_point(bones, heads, rotations)
    heads[..., 2] -= drop
    frames, fps = len(heads), clip["fps"]
    scene = bpy.context.scene
    samples._setup_scene(scene, frames, fps)
    obj = create_armature(bones)
    rest = samples._rest_data(obj)
    order = {bone_name: i for i, (bone_name, *_) in enumerate(bones)}
    rest_rotation = [np.array(obj.data.bones[b[0]].matrix_local)[:3, :3] for b in bones]

    def pose(time_s):
        frame = int(round(time_s * fps))
        matrices = {}
        for bone_name, i in order.items():
            matrix = np.eye(4)
            matrix[:3, :3] = rotations[frame, i] @ rest_rotation[i]
            matrix[:3, 3] = heads[frame, i]
            matrices[bone_name] = matrix
        return matrices

    names, quats, locs = samples.basis_channels(obj, rest, pose, frames, fps)
    action, slot, _ = samples.key_pose_action(obj, name, names, quats, locs, frames)
    animation = obj.animation_data_create()
    animation.action = None
    track = animation.nla_tracks.new()
    track.name = name
    strip = track.strips.new(name, 1, action)
    strip.action_slot = slot
    strip.extrapolation = "HOLD"
    samples.add_ground(scene, size=2.0 * float(np.abs(heads[..., :2]).max()) + 20.0)
    path = heads[:, 0]
    centre = 0.5 * (path.min(axis=0) + path.max(axis=0))
    half_width = 0.5 * float(np.ptp(path[:, :2], axis=0).max()) + 0.9
    samples.add_camera(scene, (centre[0], centre[1], 0.85), half_width)
    samples.add_sun(scene)
    scene.frame_set(1)
    return {"fps": fps, "frames": frames, "loop": clip["loop"], "ground_offset_m": drop}
