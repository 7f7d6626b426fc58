"""What a bake measured, shown in Blender: animated custom properties and bone colours.

A bake keys its per-frame measures as custom properties on the physics rig (one key per
frame, in the bake's action), so they show as curves in the Graph Editor and can drive other
things; with ``per_bone`` on, each simulated bone's pose bone also gets its joint error. The
worst-tracking bones of the physics rig are coloured red.
"""

import bpy
import numpy as np

# (custom property, where its values are in the report, subtype, description)
CURVES = (
    ("ragdoll_joint_error_rad", ("tracking", "per_frame_mean_joint_error_rad"), "ANGLE",
     "Mean angle between the simulated and the animated joint rotations (rad)"),
    ("ragdoll_root_error_m", ("per_frame", "root_position_error_m"), "DISTANCE",
     "Distance between the simulated and the animated root (m)"),
    ("ragdoll_trunk_lean_rad", ("per_frame", "trunk_lean_rad"), "ANGLE",
     "Tilt of the simulated trunk away from upright (rad)"),
    ("ragdoll_com_support_m", ("per_frame", "com_support_distance_m"), "DISTANCE",
     "Horizontal distance of the centre of mass outside the feet's support (m); 0 over it "
     "or with no foot on the ground"),
    ("ragdoll_torque_nm", ("per_frame", "joint_torque_nm"), "NONE",
     "Mean joint control torque, the effort (N*m)"),
    ("ragdoll_external_force_n", ("per_frame", "external_force_norm_n"), "NONE",
     "Force the root pin applies to the body from outside, the help beyond physics (N)"),
    ("ragdoll_external_torque_nm", ("per_frame", "external_torque_norm_nm"), "NONE",
     "Torque the root pin applies to the body from outside (N*m)"),
)
BONE_PROPERTY = "ragdoll_error_rad"
GROUP = "Diagnostics"
HIGHLIGHT_PALETTE = "THEME01"


class RagdollDiagnosticsSettings(bpy.types.PropertyGroup):
    """What a bake shows besides its keys (``object.active_ragdoll_diagnostics``)."""

    per_bone: bpy.props.BoolProperty(
        name="Per-Bone Error",
        description="Also key each simulated bone's joint error (rad) as a custom property "
                    f"'{BONE_PROPERTY}' of its pose bone on the physics rig",
        default=False)
    highlight_count: bpy.props.IntProperty(
        name="Highlight Worst",
        description="Colour this many worst-tracking bones of the physics rig red after a bake",
        default=3, min=0, soft_max=20)


def curve_values(report):
    """{custom property: (F,) float array} of a bake report; undefined values (None) are 0."""
    values = {}
    for name, (section, key), _, _ in CURVES:
        series = report[section][key]
        values[name] = np.array([0.0 if v is None else v for v in series], dtype=np.float32)
    return values


def key_diagnostics(rig, action, frames, report, bone_errors=None):
    """Key the report's per-frame measures as custom properties of ``rig`` in ``action``.

    Args:
        rig: the physics rig, with ``action`` assigned (see action_writer.write_bone_action).
        action: the bake's action; its first strip receives the curves.
        frames: (F,) frame numbers.
        report: the bake report (tracking.TrackingLog.summary fields at least).
        bone_errors: {bone name: (F,) joint error, rad} to key on pose bones, or None.
    """
    frames = np.asarray(frames, dtype=np.float32)
    channelbag = action.layers[0].strips[0].channelbag(rig.animation_data.action_slot,
                                                        ensure=True)
    descriptions = {name: (subtype, text) for name, _, subtype, text in CURVES}
    for name, values in curve_values(report).items():
        rig[name] = float(values[0])
        subtype, text = descriptions[name]
        rig.id_properties_ui(name).update(description=text, subtype=subtype)
        _key(channelbag, f'["{name}"]', GROUP, frames, values)
    for pose_bone in rig.pose.bones:
        if BONE_PROPERTY in pose_bone:
            del pose_bone[BONE_PROPERTY]
    for bone, errors in (bone_errors or {}).items():
        pose_bone = rig.pose.bones[bone]
        pose_bone[BONE_PROPERTY] = float(errors[0])
        pose_bone.id_properties_ui(BONE_PROPERTY).update(
            description="Angle between this bone's simulated and animated rotation (rad)",
            subtype="ANGLE")
        path = f'pose.bones["{bpy.utils.escape_identifier(bone)}"]["{BONE_PROPERTY}"]'
        _key(channelbag, path, bone, frames, np.asarray(errors, dtype=np.float32))


def _key(channelbag, path, group, frames, values):
    coords = np.empty((len(frames), 2), dtype=np.float32)
    coords[:, 0], coords[:, 1] = frames, values
    curve = channelbag.fcurves.new(path, index=0)
    curve.group = channelbag.groups.get(group) or channelbag.groups.new(group)
    curve.keyframe_points.add(len(frames))
    curve.keyframe_points.foreach_set("co", coords.ravel())
    curve.update()


def worst_bones(bones, count):
    """Names of the ``count`` bones with the largest mean error, worst first.

    Args:
        bones: the report's ``bones``: {name: {"mean_error_rad": ..., ...}}.
    """
    ranked = sorted(bones, key=lambda name: bones[name]["mean_error_rad"], reverse=True)
    return ranked[:max(0, count)]


def highlight_worst_bones(rig, bones, count):
    """Colour the ``count`` worst-tracking pose bones of ``rig`` red, the others default.

    Returns:
        The highlighted bone names, worst first.
    """
    worst = worst_bones(bones, count)
    for pose_bone in rig.pose.bones:
        pose_bone.color.palette = HIGHLIGHT_PALETTE if pose_bone.name in worst else "DEFAULT"
    return worst


def register():
    bpy.utils.register_class(RagdollDiagnosticsSettings)
    bpy.types.Object.active_ragdoll_diagnostics = bpy.props.PointerProperty(
        type=RagdollDiagnosticsSettings)


def unregister():
    del bpy.types.Object.active_ragdoll_diagnostics
    bpy.utils.unregister_class(RagdollDiagnosticsSettings)
