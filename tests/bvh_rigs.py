"""BVH files written by the tests (CMU, Mixamo and game-engine names) and a marching motion.

Skeletons are tables of joints in Blender's frame (metres, Z up, facing -Y, left at +X), with
the proportions of the test humanoid; ``write_bvh`` turns them into BVH's frame (Y up, facing
+Z) in the file's units. Every joint gets a role key of the motion, which bends it about the
body's left-right axis.
"""

import math

import bpy
import mathutils
import numpy as np

FPS = 30
SECONDS = 4.0
STEP_PERIOD_S = 1.2

# Peak angles (degrees) of the march: flexion is a rotation about the lateral (X) axis,
# negative X swings a limb forward.
HIP_FLEX_DEG = 35.0
KNEE_FLEX_DEG = 60.0
SHOULDER_SWING_DEG = 20.0
ELBOW_FLEX_DEG = 20.0


def march_angles(time_s):
    """{motion key: angle (rad) about the lateral axis} of marching in place at ``time_s``."""
    phase = 2.0 * math.pi * time_s / STEP_PERIOD_S
    lift = {"L": max(0.0, math.sin(phase)), "R": max(0.0, -math.sin(phase))}
    angles = {}
    for side, other in (("L", "R"), ("R", "L")):
        hip = -math.radians(HIP_FLEX_DEG) * lift[side]
        knee = math.radians(KNEE_FLEX_DEG) * lift[side]
        angles[f"hip.{side}"] = hip
        angles[f"knee.{side}"] = knee
        angles[f"ankle.{side}"] = -(hip + knee)
        swing = math.radians(SHOULDER_SWING_DEG) * (lift[other] - lift[side])
        angles[f"shoulder.{side}"] = -swing
        angles[f"elbow.{side}"] = -math.radians(ELBOW_FLEX_DEG) * abs(swing) / max(
            math.radians(SHOULDER_SWING_DEG), 1e-9)
    return angles


def _limbs(names, trunk, hand_children, head_end, pelvis, hip_helper=None, twist=None):
    """Joint table of one humanoid: [(name, parent, head (m), motion key)] and end sites.

    ``names`` maps our segment keys ('thigh', 'shin', 'foot', 'toe', 'clavicle', 'upper_arm',
    'forearm', 'hand') to a format with ``{side}`` and ``{Side}`` fields.
    """
    joints = list(trunk)
    ends = {}
    chest = next(j[0] for j in trunk if j[3] == "chest")
    for side, x in (("L", 1.0), ("R", -1.0)):
        fields = {"side": side.lower(), "Side": "Left" if side == "L" else "Right",
                  "S": side}
        name = {key: value.format(**fields) for key, value in names.items()}
        leg_parent = pelvis
        if hip_helper:
            helper = hip_helper.format(**fields)
            joints.append((helper, pelvis, (0.0, 0.0, 0.95), None))
            leg_parent = helper
        joints += [
            (name["thigh"], leg_parent, (0.09 * x, 0.0, 0.92), f"hip.{side}"),
            (name["shin"], name["thigh"], (0.09 * x, 0.0, 0.50), f"knee.{side}"),
            (name["foot"], name["shin"], (0.09 * x, 0.0, 0.085), f"ankle.{side}"),
            (name["toe"], name["foot"], (0.09 * x, -0.13, 0.031), None),
            (name["clavicle"], chest, (0.02 * x, 0.0, 1.42), None),
            (name["upper_arm"], name["clavicle"], (0.18 * x, 0.0, 1.42), f"shoulder.{side}"),
            (name["forearm"], name["upper_arm"], (0.23 * x, 0.0, 1.13), f"elbow.{side}"),
            (name["hand"], name["forearm"], (0.26 * x, -0.02, 0.88), None),
        ]
        ends[name["toe"]] = (0.09 * x, -0.20, 0.0245)
        for child, (dx, dy, dz) in hand_children:
            child_name = child.format(**fields)
            joints.append((child_name, name["hand"], (0.26 * x + dx * x, -0.02 + dy, 0.88 + dz),
                           None))
            ends[child_name] = (0.26 * x + dx * x, -0.02 + dy, 0.88 + dz - 0.05)
        if twist:
            for parent_key, fraction in (("thigh", 0.5), ("upper_arm", 0.5)):
                parent = name[parent_key]
                head = np.array(next(j[2] for j in joints if j[0] == parent))
                child = next(j for j in joints if j[1] == parent)
                point = head + fraction * (np.array(child[2]) - head)
                twist_name = twist.format(part=parent_key.replace("_", ""), **fields)
                joints.append((twist_name, parent, tuple(point), None))
                ends[twist_name] = tuple(point + 0.1 * (np.array(child[2]) - head))
    ends[head_end] = (0.0, 0.0, 1.75)
    return joints, ends


CMU_NAMES = {"thigh": "{Side}UpLeg", "shin": "{Side}Leg", "foot": "{Side}Foot",
             "toe": "{Side}ToeBase", "clavicle": "{Side}Shoulder", "upper_arm": "{Side}Arm",
             "forearm": "{Side}ForeArm", "hand": "{Side}Hand"}
MIXAMO_NAMES = {key: f"mixamorig:{value}" for key, value in CMU_NAMES.items()}
UNREAL_NAMES = {"thigh": "thigh_{side}", "shin": "calf_{side}", "foot": "foot_{side}",
                "toe": "ball_{side}", "clavicle": "clavicle_{side}",
                "upper_arm": "upperarm_{side}", "forearm": "lowerarm_{side}",
                "hand": "hand_{side}"}


def cmu_skeleton():
    """CMU names: zero offsets at the hips and upper spine, as in the CMU BVH conversions."""
    trunk = [("Hips", None, (0.0, 0.0, 0.95), None),
             ("LowerBack", "Hips", (0.0, 0.0, 0.95), None),
             ("Spine", "LowerBack", (0.0, 0.0, 1.07), None),
             ("Spine1", "Spine", (0.0, 0.0, 1.25), "chest"),
             ("Neck", "Spine1", (0.0, 0.0, 1.25), None),
             ("Neck1", "Neck", (0.0, 0.0, 1.45), None),
             ("Head", "Neck1", (0.0, 0.0, 1.55), None)]
    joints, ends = _limbs(CMU_NAMES, trunk, [("{Side}FingerBase", (0.005, 0.0, -0.08)),
                                             ("{S}Thumb", (0.0, -0.02, -0.02))],
                          "Head", "Hips", hip_helper="{S}HipJoint")
    joints = [(n, p, (0.0, 0.0, 1.25) if n.endswith("Shoulder") else h, k)
              for n, p, h, k in joints]
    return joints, ends


def mixamo_skeleton():
    """Mixamo names, with the HeadTop_End and Toe_End joints Mixamo exports."""
    trunk = [("mixamorig:Hips", None, (0.0, 0.0, 0.95), None),
             ("mixamorig:Spine", "mixamorig:Hips", (0.0, 0.0, 1.05), None),
             ("mixamorig:Spine1", "mixamorig:Spine", (0.0, 0.0, 1.15), None),
             ("mixamorig:Spine2", "mixamorig:Spine1", (0.0, 0.0, 1.25), "chest"),
             ("mixamorig:Neck", "mixamorig:Spine2", (0.0, 0.0, 1.45), None),
             ("mixamorig:Head", "mixamorig:Neck", (0.0, 0.0, 1.55), None),
             ("mixamorig:HeadTop_End", "mixamorig:Head", (0.0, 0.0, 1.75), None)]
    joints, ends = _limbs(MIXAMO_NAMES, trunk,
                          [("mixamorig:{Side}HandIndex1", (0.01, 0.0, -0.09)),
                           ("mixamorig:{Side}HandThumb1", (0.0, -0.02, -0.03))],
                          "mixamorig:HeadTop_End", "mixamorig:Hips")
    ends.pop("mixamorig:HeadTop_End")
    ends["mixamorig:HeadTop_End"] = (0.0, 0.0, 1.80)
    for side in ("Left", "Right"):
        toe = f"mixamorig:{side}ToeBase"
        tip = ends.pop(toe)
        joints.append((f"mixamorig:{side}Toe_End", toe, tip, None))
        ends[f"mixamorig:{side}Toe_End"] = (tip[0], tip[1] - 0.02, tip[2])
    return joints, ends


def unreal_skeleton():
    """Unreal names: a root bone at the origin, twist bones, IK foot bones under the root."""
    trunk = [("root", None, (0.0, 0.0, 0.0), None),
             ("pelvis", "root", (0.0, 0.0, 0.95), None),
             ("spine_01", "pelvis", (0.0, 0.0, 1.02), None),
             ("spine_02", "spine_01", (0.0, 0.0, 1.13), None),
             ("spine_03", "spine_02", (0.0, 0.0, 1.25), "chest"),
             ("neck_01", "spine_03", (0.0, 0.0, 1.45), None),
             ("head", "neck_01", (0.0, 0.0, 1.55), None)]
    joints, ends = _limbs(UNREAL_NAMES, trunk, [("index_01_{side}", (0.01, 0.0, -0.09)),
                                                ("thumb_01_{side}", (0.0, -0.02, -0.03))],
                          "head", "pelvis", twist="{part}_twist_01_{side}")
    joints.append(("ik_foot_root", "root", (0.0, 0.0, 0.0), None))
    for side, x in (("l", 1.0), ("r", -1.0)):
        joints.append((f"ik_foot_{side}", "ik_foot_root", (0.09 * x, 0.0, 0.085), None))
        ends[f"ik_foot_{side}"] = (0.09 * x, -0.1, 0.085)
    return _parents_first(joints), ends


def _parents_first(joints):
    order, placed = [], set()
    while len(order) < len(joints):
        for joint in joints:
            if joint[0] not in placed and (joint[1] is None or joint[1] in placed):
                order.append(joint)
                placed.add(joint[0])
    return order


def _to_bvh(point, units_per_m):
    x, y, z = point
    return np.array([x, z, -y]) * units_per_m


def _bvh_rotation(rotation):
    """A rotation (3, 3) of Blender's frame in BVH's frame (x, y, z) -> (x, z, -y)."""
    change = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    return change @ np.asarray(rotation, float) @ change.T


def write_bvh(path, joints, ends, units_per_m=100.0, fps=FPS, seconds=SECONDS,
              root_bob_m=0.01, rest_turns=None, along_x=False):
    """Write a BVH file of ``joints`` marching in place (``march_angles``) for ``seconds``.

    The first joint is the root (position and rotation channels); the others rotate. Units
    are ``units_per_m`` per metre (100: centimetres, as CMU and game engines write them).
    ``rest_turns`` ({joint: (3, 3) rotation in Blender's frame}) turns those joints' rest
    frames: their children's offsets turn with them and the motion undoes it, so the joints'
    world positions are the same at every frame while the rest pose is not standing.
    ``along_x`` writes every offset (end sites too) along X at its length, so the rest pose is
    one line, and gives every joint position channels that put it back where it belongs.
    """
    turns = {name: _bvh_rotation((rest_turns or {}).get(name, np.eye(3)))
             for name, *_ in joints}
    children = {name: [] for name, *_ in joints}
    for name, parent, _, _ in joints:
        if parent:
            children[parent].append(name)
    heads = {name: np.array(head, float) for name, _, head, _ in joints}
    keys = {name: key for name, _, _, key in joints}
    lines = ["HIERARCHY"]

    def emit(name, depth):
        pad = "  " * depth
        parent = next(p for n, p, _, _ in joints if n == name)
        offset = heads[name] - (heads[parent] if parent else 0.0)
        offset = (turns[parent] if parent else np.eye(3)) @ _to_bvh(offset, units_per_m)
        if along_x and parent:
            offset = np.array([np.linalg.norm(offset), 0.0, 0.0])
        kind = "ROOT" if parent is None else "JOINT"
        lines.append(f"{pad}{kind} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {' '.join(f'{v:.5f}' for v in offset)}")
        channels = ("6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
                    if parent is None or along_x else "3 Zrotation Xrotation Yrotation")
        lines.append(f"{pad}  CHANNELS {channels}")
        for child in children[name]:
            emit(child, depth + 1)
        if name in ends:
            end = turns[name] @ _to_bvh(np.array(ends[name]) - heads[name], units_per_m)
            if along_x:
                end = np.array([np.linalg.norm(end), 0.0, 0.0])
            lines.extend([f"{pad}  End Site", f"{pad}  {{",
                          f"{pad}    OFFSET {' '.join(f'{v:.5f}' for v in end)}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit(joints[0][0], 0)
    frames = int(round(seconds * fps)) + 1
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1.0 / fps:.6f}"]
    order = []

    def walk(name):
        order.append(name)
        for child in children[name]:
            walk(child)

    walk(joints[0][0])
    root = heads[joints[0][0]]
    for frame in range(frames):
        time_s = frame / fps
        angles = march_angles(time_s)
        bob = root_bob_m * 0.5 * (1.0 - math.cos(4.0 * math.pi * time_s / STEP_PERIOD_S))
        values = list(_to_bvh(root + (0.0, 0.0, -bob), units_per_m))
        for name in order:
            angle = angles.get(keys[name], 0.0) if keys[name] else 0.0
            parent = next(p for n, p, _, _ in joints if n == name)
            if along_x and parent:
                values += list((turns[parent]) @ _to_bvh(heads[name] - heads[parent],
                                                         units_per_m))
            local = (turns[parent] if parent else np.eye(3)) @ _bvh_rotation(
                mathutils.Matrix.Rotation(angle, 3, "X")) @ turns[name].T
            # BVH's "Zrotation Xrotation Yrotation" is Rz @ Rx @ Ry: Blender's order YXZ.
            euler = mathutils.Matrix(local.tolist()).to_euler("YXZ")
            values += [math.degrees(euler.z), math.degrees(euler.x), math.degrees(euler.y)]
        lines.append(" ".join(f"{v:.5f}" for v in values))
    with open(path, "w") as handle:
        handle.write("\n".join(lines) + "\n")


def import_bvh(path, global_scale=1.0):
    """Import a BVH with Blender's own importer (io_anim_bvh, enabled); returns the armature."""
    before = set(bpy.data.objects)
    bpy.ops.import_anim.bvh(filepath=str(path), global_scale=global_scale,
                            rotate_mode="NATIVE", update_scene_fps=False,
                            update_scene_duration=False)
    (obj,) = set(bpy.data.objects) - before
    return obj
