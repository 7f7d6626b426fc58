"""Sample scenes for the ragdoll's world: stairs, uneven terrain, a thrown ball, two walkers.

Run headless with the ``bpy`` module::

    python sample_scenes/world_scenes.py    # stairs, terrain, ball_hit and two_walkers .blend

Each builder fills the *current* (emptied) file, like the builders of ``build.py``, whose
walk (``build_walk_scene``) it reuses unchanged: the animation is always the flat walk
along -Y, and the ragdoll's foot placement lifts the feet onto the steps and bumps.

* ``build_stairs_scene()``: a 9 s walk and a straight staircase of boxes ``Step.001``...
  (0.16 m rise each, solid from z = 0 to the tread).  The layout is taken from the
  walk itself: the stance footfalls of foot.L / foot.R are found by evaluating the
  animation, and each step's tread is centred on one footfall's footprint (heel to toe
  tip), the risers half-way between successive footprints.  The last step is a deep
  landing that carries the rest of the walk.
* ``build_terrain_scene()``: a 7 s walk over ``Terrain``, a grid mesh with smooth bumps
  of +-4 cm (a fixed sum of gaussians and sines) whose edges blend to z = 0; the flat
  ``Ground`` is lowered below the bumps' lowest point so it never pokes through.
* ``build_ball_hit_scene()``: the plain 5 s walk with ``object.active_ragdoll.ball`` set
  up (0.5 kg, r = 0.1 m, 8 m/s at frame 48, aimed at the chest from 2 m).
* ``build_two_walkers_scene()``: a 4 s walk with ``Bystander``, a copy of the walker that
  stands still 1.6 m ahead in its path; baked together, the walker bumps into it.

Every mesh the ragdoll stands on gets the registered ``object.ragdoll_collider``.
Everything is deterministic.
"""

import math
import os
import sys

# build.py first: on a standalone run it keeps Blender out of ~/.config before bpy loads.
sys.path.append(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from sample_scenes import build as _build  # noqa: E402

import bpy  # noqa: E402
import numpy as np  # noqa: E402

build_walk_scene = _build.build_walk_scene

# --------------------------------------------------------------------------------------
# Layout constants (metres, seconds)
# --------------------------------------------------------------------------------------

STAIRS = dict(
    duration_s=9.0,
    rise=0.16,          # height of every step
    n_steps=8,          # steps of one tread each; one more step is the top landing
    first_y=-1.5,       # the first footfall whose ball lies beyond this y is on step 1
    width=1.6,          # across the path (X), centred on x = 0
    landing_beyond=1.2, # the landing ends this far beyond the last footfall's toe tip
)

TERRAIN = dict(
    duration_s=7.0,
    y_range=(-8.5, 0.5),    # along the path (the walk ends near y = -7.6)
    width=3.0,              # across the path (X), centred on x = 0
    cell=0.05,              # grid resolution
    amplitude=0.04,         # the bumps are scaled so that max |z| is exactly this
    blend=1.0,              # the edges blend to z = 0 over this distance
    flat_start=0.3,         # no bumps for y > -flat_start (the standing start)
    ground_z=-0.06,         # the flat Ground plane is lowered below the bumps
)

# Smooth bumps: gaussians (x, y, height, sigma) and sines (kx, ky, phase, weight)
# (k in rad/m).  Normalised to TERRAIN["amplitude"] afterwards.
TERRAIN_GAUSSIANS = (
    (0.10, -1.6, 1.0, 0.35),
    (-0.25, -2.7, -0.9, 0.40),
    (0.20, -3.6, 0.8, 0.30),
    (-0.05, -4.5, -1.0, 0.45),
    (0.30, -5.4, 0.9, 0.35),
    (-0.20, -6.2, -0.8, 0.30),
    (0.05, -7.0, 0.7, 0.40),
)
TERRAIN_SINES = (
    (2.1, 4.3, 0.3, 0.35),
    (-3.7, 5.9, 1.7, 0.25),
    (5.3, 2.6, 4.1, 0.20),
)

BALL = dict(enabled=True, ball_mass_kg=0.5, ball_radius_m=0.1, ball_speed_ms=8.0,
            ball_launch_frame=48, target_bone="chest", ball_distance_m=2.0)


# --------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------

def _ensure_registered():
    if not hasattr(bpy.types.Object, "ragdoll_collider"):
        import active_ragdoll

        active_ragdoll.register()


def mark_collider(obj):
    """Make ``obj`` a ragdoll collider (the registered property, not a custom one)."""
    _ensure_registered()
    obj.ragdoll_collider = True
    return obj


def stance_footfalls(arm, frames=None):
    """Stance phases of foot.L / foot.R, found by evaluating the animation.

    A foot is planted on a frame when its foot bone is flat (head and tail at one height)
    and its ball (the foot bone's tail) did not move since the previous frame.  Returns a
    list, by landing frame, of dicts: side, frame_land, frame_off, ball (world xyz of
    the foot's tail), heel_y / toe_y (world y of the foot's head and of the toe's tail),
    x.  The initial standing stance (frame 1) is included.
    """
    scene = bpy.context.scene
    if frames is None:
        frames = range(scene.frame_start, scene.frame_end + 1)
    frames = list(frames)
    mw = np.array(arm.matrix_world)
    pts = {s: np.zeros((len(frames), 3, 3)) for s in "LR"}
    current = scene.frame_current
    for i, f in enumerate(frames):
        scene.frame_set(f)
        for s in "LR":
            pf = arm.pose.bones[f"foot.{s}"]
            pt = arm.pose.bones[f"toe.{s}"]
            for j, p in enumerate((pf.head, pf.tail, pt.tail)):
                pts[s][i, j] = mw[:3, :3] @ np.array(p) + mw[:3, 3]
    scene.frame_set(current)
    out = []
    for s in "LR":
        d = pts[s]
        ball = d[:, 1]
        moved = np.r_[np.inf, np.linalg.norm(np.diff(ball, axis=0), axis=1)]
        planted = (np.abs(d[:, 0, 2] - d[:, 1, 2]) < 1e-4) & (moved < 1e-5)
        planted[0] = abs(d[0, 0, 2] - d[0, 1, 2]) < 1e-4
        i = 0
        while i < len(frames):
            if not planted[i]:
                i += 1
                continue
            j = i
            while j + 1 < len(frames) and planted[j + 1]:
                j += 1
            out.append(dict(side=s, frame_land=frames[i], frame_off=frames[j],
                            ball=d[i, 1].copy(), heel_y=float(d[i, 0, 1]),
                            toe_y=float(d[i, 2, 1]), x=float(d[i, 1, 0])))
            i = j + 1
    out.sort(key=lambda st: st["frame_land"])
    return out


def walk_end_y(arm):
    """World y of the hips on the last frame of the walk."""
    scene = bpy.context.scene
    current = scene.frame_current
    scene.frame_set(scene.frame_end)
    y = (arm.matrix_world @ arm.pose.bones["hips"].head).y
    scene.frame_set(current)
    return float(y)


def _box(name, x0, x1, y0, y1, z0, z1, scene):
    """A solid axis-aligned box: 8 vertices, 6 outward quads, origin at its centre."""
    c = np.array([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2])
    hx, hy, hz = (x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2
    verts = [(sx * hx, sy * hy, sz * hz)
             for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)]
    # vertex index = 4 * (z>0) + 2 * (y>0) + (x>0)
    faces = [(0, 2, 3, 1), (4, 5, 7, 6),      # bottom, top
             (0, 1, 5, 4), (2, 6, 7, 3),      # -y, +y
             (0, 4, 6, 2), (1, 3, 7, 5)]      # -x, +x
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    mesh.update()
    mesh.validate()
    obj = bpy.data.objects.new(name, mesh)
    obj.location = tuple(c)
    scene.collection.objects.link(obj)
    return obj


def _material(name, rgb):
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    mat.diffuse_color = (*rgb, 1.0)
    return mat


def frame_side_camera(scene, y0, y1, z0, z1, lens=35.0, margin=1.1, elevation_deg=10.0):
    """Aim ``scene.camera`` from the character's left (+X, a little ahead, looking down by
    ``elevation_deg``) at the box spanning y0..y1, z0..z1 around x = 0, so all of it is in
    the picture."""
    import mathutils

    cam = scene.camera
    aspect = scene.render.resolution_x / scene.render.resolution_y
    half_w = 0.5 * abs(y1 - y0) * margin
    half_h = 0.5 * abs(z1 - z0) * margin
    half_w = max(half_w, half_h * aspect)
    cam.data.sensor_fit = "HORIZONTAL"
    cam.data.lens = lens
    dist = half_w * lens / (0.5 * cam.data.sensor_width)
    tgt = mathutils.Vector((0.0, 0.5 * (y0 + y1), 0.5 * (z0 + z1)))
    el = math.radians(elevation_deg)
    direction = mathutils.Vector((math.cos(el), -0.1, math.sin(el))).normalized()
    cam.location = tgt + direction * dist
    cam.rotation_mode = "QUATERNION"
    cam.rotation_quaternion = (tgt - cam.location).to_track_quat("-Z", "Y")
    cam.data.clip_end = max(cam.data.clip_end, 3.0 * dist)
    return cam


# --------------------------------------------------------------------------------------
# Stairs
# --------------------------------------------------------------------------------------

def stair_layout(footfalls, rise=STAIRS["rise"], n_steps=STAIRS["n_steps"],
                 first_y=STAIRS["first_y"], landing_beyond=STAIRS["landing_beyond"]):
    """Steps from the walk's footfalls: list of dicts (y_back, y_front, height, footfalls).

    ``y_back`` is the riser (the edge the character meets first, larger y), ``y_front``
    the far edge (smaller y).  Footfall k (from the first one beyond ``first_y``) is on
    step k + 1; the footprint (heel to toe tip) is centred on its tread, risers lie
    half-way between successive footprint centres.  Step ``n_steps + 1`` is the landing.
    """
    on = [st for st in footfalls if st["ball"][1] < first_y]
    if len(on) < n_steps + 1:
        raise ValueError(f"the walk has {len(on)} footfalls beyond y = {first_y}; "
                         f"{n_steps + 1} are needed: make it longer")
    centres = [0.5 * (st["heel_y"] + st["toe_y"]) for st in on]
    gaps = np.diff(centres)
    depth = float(-np.median(gaps[:n_steps]))
    risers = [centres[0] + 0.5 * depth]
    risers += [0.5 * (centres[k] + centres[k + 1]) for k in range(n_steps)]
    steps = []
    for k in range(n_steps + 1):
        y_back = risers[k]
        if k < n_steps:
            y_front = risers[k + 1]
            feet = [on[k]]
        else:
            y_front = min(st["toe_y"] for st in on) - landing_beyond
            feet = on[n_steps:]
        steps.append(dict(y_back=y_back, y_front=y_front, height=rise * (k + 1),
                          footfalls=feet))
    return steps, depth


def build_stairs_scene(duration_s=STAIRS["duration_s"], fps=24):
    """The walk up a staircase of ``Step.001``... boxes; return the armature."""
    _ensure_registered()
    scene = bpy.context.scene
    arm = build_walk_scene(duration_s=duration_s, fps=fps)
    mark_collider(bpy.data.objects["Ground"])
    steps, depth = stair_layout(stance_footfalls(arm))
    half = 0.5 * STAIRS["width"]
    mat = _material("Stairs", (0.62, 0.55, 0.45))
    for k, st in enumerate(steps):
        obj = _box(f"Step.{k + 1:03d}", -half, half, st["y_front"], st["y_back"],
                   0.0, st["height"], scene)
        obj.data.materials.append(mat)
        obj["tread_depth_m"] = float(st["y_back"] - st["y_front"])
        mark_collider(obj)
    scene["stairs_tread_depth_m"] = depth
    frame_side_camera(scene, 0.6, walk_end_y(arm) - 0.6, 0.0, steps[-1]["height"] + 1.8)
    scene.frame_set(1)
    return arm


# --------------------------------------------------------------------------------------
# Terrain
# --------------------------------------------------------------------------------------

def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def terrain_heights(x, y, p=TERRAIN):
    """Height field on arrays x, y (same shape): bumps times the edge envelope."""
    h = np.zeros_like(x, dtype=float)
    for gx, gy, a, s in TERRAIN_GAUSSIANS:
        h += a * np.exp(-((x - gx) ** 2 + (y - gy) ** 2) / (2 * s * s))
    for kx, ky, ph, w in TERRAIN_SINES:
        h += w * np.sin(kx * x + ky * y + ph)
    y_lo, y_hi = p["y_range"]
    half = 0.5 * p["width"]
    b = p["blend"]
    env = (_smoothstep((half - np.abs(x)) / b)
           * _smoothstep((min(y_hi, -p["flat_start"]) - y) / b)
           * _smoothstep((y - y_lo) / b))
    return h * env


def terrain_grid(p=TERRAIN):
    """(xs, ys, z) of the terrain grid: z[iy, ix], scaled so that max |z| = amplitude."""
    half = 0.5 * p["width"]
    y_lo, y_hi = p["y_range"]
    nx = int(round(p["width"] / p["cell"]))
    ny = int(round((y_hi - y_lo) / p["cell"]))
    xs = np.linspace(-half, half, nx + 1)
    ys = np.linspace(y_lo, y_hi, ny + 1)
    X, Y = np.meshgrid(xs, ys)
    z = terrain_heights(X, Y, p)
    z *= p["amplitude"] / np.abs(z).max()
    return xs, ys, z


def build_terrain_scene(duration_s=TERRAIN["duration_s"], fps=24):
    """The walk across ``Terrain``, a bumpy grid mesh; return the armature."""
    _ensure_registered()
    scene = bpy.context.scene
    arm = build_walk_scene(duration_s=duration_s, fps=fps)
    ground = bpy.data.objects["Ground"]
    ground.location.z = TERRAIN["ground_z"]
    mark_collider(ground)

    xs, ys, z = terrain_grid()
    nx, ny = len(xs), len(ys)
    X, Y = np.meshgrid(xs, ys)
    co = np.column_stack((X.ravel(), Y.ravel(), z.ravel())).astype(np.float32)
    idx = np.arange(nx * ny).reshape(ny, nx)
    quads = np.column_stack((idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(),
                             idx[1:, 1:].ravel(), idx[1:, :-1].ravel()))
    mesh = bpy.data.meshes.new("Terrain")
    mesh.vertices.add(len(co))
    mesh.vertices.foreach_set("co", co.ravel())
    mesh.loops.add(quads.size)
    mesh.loops.foreach_set("vertex_index", quads.ravel().astype(np.int32))
    mesh.polygons.add(len(quads))
    mesh.polygons.foreach_set("loop_start", np.arange(0, quads.size, 4, dtype=np.int32))
    mesh.update(calc_edges=True)
    mesh.validate()
    mesh.shade_smooth()
    mesh.materials.append(_material("Terrain", (0.45, 0.58, 0.38)))
    obj = bpy.data.objects.new("Terrain", mesh)
    scene.collection.objects.link(obj)
    mark_collider(obj)
    scene["terrain_amplitude_m"] = TERRAIN["amplitude"]
    scene.display.shading.show_cavity = True    # Workbench: the bumps show in renders
    scene.display.shading.cavity_type = "WORLD"
    frame_side_camera(scene, 0.8, walk_end_y(arm) - 0.6, 0.0, 1.9)
    scene.frame_set(1)
    return arm


# --------------------------------------------------------------------------------------
# Ball
# --------------------------------------------------------------------------------------

def build_ball_hit_scene(duration_s=5.0, fps=24):
    """The plain walk with a ball thrown at the chest at frame 48; return the armature."""
    _ensure_registered()
    arm = build_walk_scene(duration_s=duration_s, fps=fps)
    mark_collider(bpy.data.objects["Ground"])
    ball = arm.active_ragdoll.ball
    for key, value in BALL.items():
        setattr(ball, key, value)
    if BALL["target_bone"] not in arm.data.bones:
        raise ValueError(f"no bone {BALL['target_bone']!r} to aim the ball at")
    return arm


# Where the bystander of the two_walkers scene stands: in the walker's path, which reaches
# it about 1.5 s into the walk.
BYSTANDER_OFFSET_M = (0.0, -1.6, 0.0)
# Their balance threshold (N*s): the walker's swinging thigh hits the bystander's with about
# 40 N*s, which at the default 20 N*s knocks both down; at 60 they stagger and push.
TWO_WALKERS_BALANCE_NS = 60.0


def build_two_walkers_scene(duration_s=4.0, fps=24):
    """The walk, with ``Bystander`` (a copy standing still) in the walker's path.

    Both are ragdolls of one world: baked together, the walker bumps into the bystander and
    pushes it along; both stagger. Returns the walker.
    """
    _ensure_registered()
    walker = build_walk_scene(duration_s=duration_s, fps=fps)
    bystander = _build.add_humanoid_copy(walker, "Bystander", BYSTANDER_OFFSET_M, animated=False)
    for character in (walker, bystander):
        character.active_ragdoll.balance.balance_threshold_ns = TWO_WALKERS_BALANCE_NS
    bpy.context.scene.frame_set(1)
    return walker


SCENES = {
    "two_walkers": build_two_walkers_scene,
    "stairs": build_stairs_scene,
    "terrain": build_terrain_scene,
    "ball_hit": build_ball_hit_scene,
}


def main(argv=None):
    """Build and save these scenes through build.py's command line (``--only`` narrows it)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--" in argv:
        argv = argv[argv.index("--") + 1:]
    if "--only" not in argv:
        argv += [word for name in SCENES for word in ("--only", name)]
    _ensure_registered()
    _build.main(argv)


if __name__ == "__main__":
    main()
