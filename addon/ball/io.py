"""Read the thrown ball from Blender, and the sphere mesh that shows it, keyed after a bake
and moved during live preview."""

import bpy
import numpy as np
from mathutils import Matrix

from ...physics import RagdollError
from ...physics.ball.feature import BallFeature
from ...physics.ball.projectile import BALL_SETTINGS, ProjectileSpec
from ..physics_rig import find_tagged, tag
from ..settings_io import read_settings

BALL_SUFFIX = "_ball"
BALL_ROLE = "ball"
PROJECTILE_KEY = "active_ragdoll_projectile"
# The contact sheet's colour of a thrown ball (addon/contact_sheet.py), in its physics row.
PROJECTILE_COLOR = (0.9, 0.15, 0.15, 1.0)


def read_ball(source, layout):
    """ProjectileSpec of the armature's ball settings, or None when no ball is thrown."""
    ball = source.active_ragdoll.ball
    if not ball.enabled:
        return None
    if ball.target_bone not in layout.names:
        simulated = ", ".join(layout.names[:8])
        raise RagdollError(f"The ball's target bone '{ball.target_bone}' is not a simulated "
                           f"bone of '{source.name}' (simulated: {simulated}, ...)")
    values = read_settings(source, BALL_SETTINGS)
    return ProjectileSpec(f"{source.name}{BALL_SUFFIX}", values["ball_mass_kg"],
                          values["ball_radius_m"], values["ball_speed_ms"],
                          values["ball_launch_frame"], layout.names.index(ball.target_bone),
                          values["ball_distance_m"])


def ball_object(source, radius_m):
    """``<armature>_ball``: a sphere mesh that shows the thrown ball, found by its tag and
    created when missing (``.001`` when another object has the name)."""
    name = f"{source.name}{BALL_SUFFIX}"
    obj = find_tagged(bpy.data.objects, source, BALL_ROLE, legacy_name=name, name=name,
                      where=lambda found: found.get(PROJECTILE_KEY))
    if obj is None:
        mesh = bpy.data.meshes.new(name)
        segments, rings = 16, 8
        vertices = [(0.0, 0.0, radius_m), (0.0, 0.0, -radius_m)]
        for ring in range(1, rings):
            phi = np.pi * ring / rings
            for segment in range(segments):
                theta = 2 * np.pi * segment / segments
                vertices.append((radius_m * np.sin(phi) * np.cos(theta),
                                 radius_m * np.sin(phi) * np.sin(theta), radius_m * np.cos(phi)))
        faces = []
        for segment in range(segments):
            nxt = (segment + 1) % segments
            faces.append((0, 2 + segment, 2 + nxt))
            faces.append((1, 2 + (rings - 2) * segments + nxt, 2 + (rings - 2) * segments + segment))
            for ring in range(rings - 2):
                a, b = 2 + ring * segments, 2 + (ring + 1) * segments
                faces.append((a + segment, b + segment, b + nxt, a + nxt))
        mesh.from_pydata(vertices, [], faces)
        obj = bpy.data.objects.new(name, mesh)
        tag(obj, source, BALL_ROLE)
        obj[PROJECTILE_KEY] = True
        for collection in source.users_collection or (bpy.context.scene.collection,):
            collection.objects.link(obj)
    obj.rotation_mode = "QUATERNION"
    return obj


def read_ball_feature(source, session):
    """The armature's ProjectileSpec, or None, for its session."""
    return read_ball(source, session.layout)


def ball_features(projectile, colliders):
    """[BallFeature] of a ProjectileSpec, none without one."""
    return [BallFeature(projectile, 0)] if projectile is not None else []


def key_ball(session, source, report, frames):
    """Key the ball's sphere from the report's raw ``ball`` poses (the section is popped)."""
    from ..action_writer import write_object_action
    from ..bake import ACTION_SUFFIX

    ball = report.pop("ball", None)
    if ball is not None:
        shown = ball_object(source, session.specs["ball"].radius_m)
        write_object_action(shown, frames, ball["ball_pose"], f"{shown.name}{ACTION_SUFFIX}")


def show_ball(session, source):
    """Put the ball's sphere (``<armature>_ball``, as a bake keys it) where the simulated ball
    is: parked below the floor until its launch frame, then in flight and bouncing."""
    from ..live import detach_baked_action

    feature = session.simulation.feature(BallFeature)
    if feature is None:
        return
    data, body = session.simulation.data, feature.thrower.body
    shown = ball_object(source, session.specs["ball"].radius_m)
    detach_baked_action(shown)
    matrix = np.eye(4)
    matrix[:3, :3] = data.xmat[body].reshape(3, 3)
    matrix[:3, 3] = data.xpos[body]
    shown.matrix_world = Matrix(matrix.tolist())


def sheet_colours(scene, source):
    """The contact sheet's balls (none on top, {every projectile mesh: colour} below);
    BlenderFeature.sheet_colours."""
    return {}, {obj: PROJECTILE_COLOR for obj in scene.objects
                if obj.type == "MESH" and obj.get(PROJECTILE_KEY)}
