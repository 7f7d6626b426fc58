"""The peer a Blender user has today: Blender's own rigid-body ragdoll of the sample walk.

One rigid body per simulated bone of our bake (``RagdollSession.layout``: same bones, capsule
radii, lengths and masses), each a capsule mesh (a sphere for a bone no longer than its
diameter, as ``model_builder.capsule_geometry`` does) posed as the walk's first frame; parent
and child joined by a GENERIC_SPRING constraint at the child's head with the linear axes
locked and every angular axis limited to +-cone (Blender limits per axis, our joint is a cone);
connected pairs do not collide (the constraint's default, as MuJoCo's parent-child filter);
a passive ground (the scene's own ``Ground`` plane, MESH shape); the bake's substeps per
frame (``RagdollModel.substeps``: 25 at 24 fps) and Blender's default solver iterations.
The bodies are unpowered: the peer cannot follow the animation, it only costs what a
Blender-native physical bake of the same bodies costs.

Timed: (c1) ``ptcache.bake_all`` of the point cache over the frames, (c2) Blender's own
``rigidbody.bake_to_keyframes`` of the bodies, (c) both. Runs in its own process (freeing
a scene after bake-to-keyframes can crash background mode) and prints one JSON line
(prefix ``PEER_JSON``) that ``bench_bake.py`` reads.

Run: ``.venv/bin/python bench/peer_rigidbody.py [--frames N] [--phases]``; ``--phases``
also splits bake_to_keyframes into its phases (see PhaseTimer).
"""

import argparse
import contextlib
import json
import math
import os
import sys
import tempfile
import time

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="ragdoll-bench-"))
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

import bpy  # noqa: E402  (before bmesh and mathutils: bpy provides them)
import bmesh  # noqa: E402
from mathutils import Matrix  # noqa: E402

import active_ragdoll  # noqa: E402
from active_ragdoll.addon.session import RagdollSession  # noqa: E402
from active_ragdoll.physics.anthropometry import RADIUS_PER_LENGTH  # noqa: E402
from active_ragdoll.physics.segments import bone_role  # noqa: E402
from sample_scenes.build import build_walk_scene  # noqa: E402

FPS = 24
# A body's local Z is its bone's +Y (Blender's capsule shape lies along the object's Z).
BONE_Y_TO_Z = Matrix.Rotation(-math.pi / 2.0, 4, "X")


def capsule_mesh(name, length, radius):
    """A capsule (caps included) of ``length`` along Z centred on the origin, or a sphere."""
    mesh = bpy.data.meshes.new(name)
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=16, v_segments=8, radius=radius)
    half = max(0.0, 0.5 * length - radius)
    for vert in bm.verts:
        if vert.co.z > 1e-9:
            vert.co.z += half
        elif vert.co.z < -1e-9:
            vert.co.z -= half
    bm.to_mesh(mesh)
    bm.free()
    return mesh, "CAPSULE" if half > 0.0 else "SPHERE"


def make_active(objects):
    """Select ``objects`` only and make the first active: the rigid-body operators read the
    view layer (under ``context.temp_override`` ``constraint_add`` crashes in bpy 5.0.1)."""
    view_layer = bpy.context.view_layer
    for obj in view_layer.objects:
        obj.select_set(False)
    for obj in objects:
        obj.select_set(True)
    view_layer.objects.active = objects[0]


def build_peer(source, scene):
    """Add the rigid-body ragdoll of ``source`` to ``scene``; return its body objects."""
    session = RagdollSession(source, scene)
    layout = session.layout
    substeps = int(session.ragdoll.substeps)
    scene.frame_set(scene.frame_start)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    posed = source.evaluated_get(depsgraph)

    bpy.ops.rigidbody.world_add()
    world = scene.rigidbody_world
    world.substeps_per_frame = substeps
    world.point_cache.frame_start = scene.frame_start
    world.point_cache.frame_end = scene.frame_end

    ground = bpy.data.objects["Ground"]
    make_active([ground])
    bpy.ops.rigidbody.object_add(type="PASSIVE")
    ground.rigid_body.collision_shape = "MESH"

    bodies, bone_frames = [], []
    for index, name in enumerate(layout.names):
        length = float(layout.lengths_m[index])
        radius = RADIUS_PER_LENGTH[bone_role(name)] * length
        assert abs(radius - float(layout.radii_m[index])) < 1e-9, name
        mesh, shape = capsule_mesh(f"RB_{name}", length, radius)
        body = bpy.data.objects.new(f"RB_{name}", mesh)
        scene.collection.objects.link(body)
        bone_world = posed.matrix_world @ posed.pose.bones[name].matrix
        middle = bone_world @ Matrix.Translation((0.0, 0.5 * length, 0.0))
        body.matrix_world = middle @ BONE_Y_TO_Z
        make_active([body])
        bpy.ops.rigidbody.object_add(type="ACTIVE")
        body.rigid_body.collision_shape = shape
        body.rigid_body.mass = float(layout.masses_kg[index])
        bodies.append(body)
        bone_frames.append(bone_world)

    for index, name in enumerate(layout.names):
        parent = int(layout.parents[index])
        if parent < 0:
            continue
        pivot = bpy.data.objects.new(f"RBC_{name}", None)
        scene.collection.objects.link(pivot)
        pivot.matrix_world = bone_frames[index]  # at the child's head, in its bone frame
        make_active([pivot])
        bpy.ops.rigidbody.constraint_add(type="GENERIC_SPRING")
        constraint = pivot.rigid_body_constraint
        constraint.object1 = bodies[parent]
        constraint.object2 = bodies[index]
        constraint.disable_collisions = True
        cone = float(layout.cone_rad[index])
        for axis in "xyz":
            setattr(constraint, f"use_limit_lin_{axis}", True)
            setattr(constraint, f"limit_lin_{axis}_lower", 0.0)
            setattr(constraint, f"limit_lin_{axis}_upper", 0.0)
            setattr(constraint, f"use_limit_ang_{axis}", True)
            setattr(constraint, f"limit_ang_{axis}_lower", -cone)
            setattr(constraint, f"limit_ang_{axis}_upper", cone)
    return bodies, {"bodies": len(bodies), "constraints": len(bodies) - 1,
                    "substeps_per_frame": world.substeps_per_frame,
                    "solver_iterations": world.solver_iterations}


class PhaseTimer:
    """Split bake_to_keyframes (bl_operators/rigidbody.py) into its phases without editing
    it: time every nested ``bpy.ops`` call by name (each includes the two view-layer updates
    ``bpy.ops`` does around an operator) and stamp the first call of
    ``anim_utils.action_get_channelbag_for_slot``, which is where its key clean-up begins.
    The loop that reads the cache ends where the first key insertion begins.
    """

    def __enter__(self):
        from bpy.ops import _BPyOpsSubModOp
        from bpy_extras import anim_utils

        self.op_s, self.first, self.last_end, self.cleanup_started = {}, {}, {}, None
        self._ops, self._call = _BPyOpsSubModOp, _BPyOpsSubModOp.__call__
        self._utils, self._channelbag = anim_utils, anim_utils.action_get_channelbag_for_slot
        timer = self

        def timed_call(op, *args, **kw):
            name = op.idname_py()
            began = time.perf_counter()
            timer.first.setdefault(name, began)
            try:
                return timer._call(op, *args, **kw)
            finally:
                timer.last_end[name] = time.perf_counter()
                timer.op_s[name] = timer.op_s.get(name, 0.0) + timer.last_end[name] - began

        def stamped_channelbag(*args, **kw):
            if timer.cleanup_started is None:
                timer.cleanup_started = time.perf_counter()
            return timer._channelbag(*args, **kw)

        _BPyOpsSubModOp.__call__ = timed_call
        anim_utils.action_get_channelbag_for_slot = stamped_channelbag
        return self

    def __exit__(self, *exc):
        self._ops.__call__ = self._call
        self._utils.action_get_channelbag_for_slot = self._channelbag

    def phases(self, started, finished):
        insert, remove = "anim.keyframe_insert_by_name", "rigidbody.objects_remove"
        read_end = self.first[insert]
        key_loop = self.first[remove] - read_end
        return {
            "read_loop_s (frame_set from cache, copy matrices)": read_end - started,
            "key_loop_s (all)": key_loop,
            "  keyframe_insert_by_name_s (incl. its view-layer updates)": self.op_s[insert],
            "  frame_set_and_set_transforms_s": key_loop - self.op_s[insert],
            "objects_remove_s": self.op_s[remove],
            "cleanup_loop_s (keyframe_points.remove)": finished - self.cleanup_started,
        }


def bake_peer(scene, bodies, phases=False):
    """Bake the point cache, then Blender's bake_to_keyframes; return the timings."""
    world = scene.rigidbody_world
    start, end = scene.frame_start, scene.frame_end
    scene.frame_set(start)
    started = time.perf_counter()
    bpy.ops.ptcache.bake_all(bake=True)
    cache_s = time.perf_counter() - started
    baked = world.point_cache.is_baked

    scene.frame_set(start)
    make_active(bodies)
    # It keys through anim.keyframe_insert_by_name, which polls for an area: run it from the
    # 3D viewport, as the menu entry (Object > Rigid Body > Bake to Keyframes) does.
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=window, area=area, region=region), \
            (PhaseTimer() if phases else contextlib.nullcontext()) as timer:
        started = time.perf_counter()
        bpy.ops.rigidbody.bake_to_keyframes(frame_start=start, frame_end=end, step=1)
        finished = time.perf_counter()
    keys_s = finished - started

    keyed = 0
    for body in bodies:
        ad = body.animation_data
        if ad and ad.action:
            for layer in ad.action.layers:
                for strip in layer.strips:
                    for bag in strip.channelbags:
                        keyed += sum(len(fc.keyframe_points) for fc in bag.fcurves)
    scene.frame_set(end)  # the keyed end state: an unpowered ragdoll lies on the ground
    lowest = min(body.matrix_world.translation.z for body in bodies)
    root_z = bodies[0].matrix_world.translation.z
    result = {"frames": end - start + 1, "cache_s": cache_s, "bake_to_keyframes_s": keys_s,
              "total_s": cache_s + keys_s, "cache_was_baked": bool(baked),
              "keys_left_after_cleanup": keyed, "lowest_body_z_at_end_m": lowest,
              "root_z_at_end_m": root_z}
    if phases:
        result["bake_to_keyframes_phases_s"] = timer.phases(started, finished)
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--phases", action="store_true",
                        help="also split bake_to_keyframes into its phases")
    args = parser.parse_args()

    active_ragdoll.register()
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    source = build_walk_scene(duration_s=args.frames / FPS, fps=FPS)
    scene = bpy.context.scene
    scene.frame_end = scene.frame_start + args.frames - 1
    bodies, setup = build_peer(source, scene)
    result = bake_peer(scene, bodies, phases=args.phases)
    result.update(setup)
    print("PEER_JSON " + json.dumps(result), flush=True)
    # Skip Blender's exit-time freeing of the baked scene (it can crash background mode).
    os._exit(0)


if __name__ == "__main__":
    main()
