"""How long a big terrain collider takes to sample into its height field.

Builds a bumpy grid mesh of ``--faces`` faces (default 1M) over ``--size`` metres (default
100) and reads it as a collider (addon/environment/io.py ``read_collider``: one downward ray per
5 cm, cast in batches by Blender's Geometry Nodes Raycast). With ``--per-point`` it also
times the earlier way, one ``Object.ray_cast`` call per point from Python, and checks both
give the same heights to the bit.

Run: ``.venv/bin/python bench/bench_terrain.py [--faces 1000000] [--size 100] [--per-point]``
"""

import argparse
import os
import sys
import tempfile
import time

import numpy as np

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="ragdoll-bench-"))


def bumpy_grid(faces, size_m):
    """A ``faces``-face square grid mesh object of ``size_m``, with 10 cm bumps."""
    import bpy

    side = int(round(np.sqrt(faces)))
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=side, y_subdivisions=side,
                                    size=size_m)
    grid = bpy.context.active_object
    co = np.empty(len(grid.data.vertices) * 3)
    grid.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    co[:, 2] = 0.1 * np.sin(co[:, 0] * 1.3) * np.cos(co[:, 1] * 0.7)
    grid.data.vertices.foreach_set("co", co.ravel())
    grid.data.update()
    return grid


def per_point_heights(obj, low, high, cell_m):
    """The earlier sampling: one Object.ray_cast per grid point, from Python."""
    scale = np.linalg.norm(np.array(obj.matrix_world)[:3, :3], axis=0)
    cols = max(2, int(np.ceil((high[0] - low[0]) / cell_m)) + 1)
    rows = max(2, int(np.ceil((high[1] - low[1]) / cell_m)) + 1)
    heights = np.full((rows, cols), low[2])
    for row, y in enumerate(np.linspace(low[1], high[1], rows)):
        for col, x in enumerate(np.linspace(low[0], high[0], cols)):
            hit, location, _, _ = obj.ray_cast(np.array([x, y, high[2] + 1.0]) / scale,
                                               (0.0, 0.0, -1.0))
            if hit:
                heights[row, col] = location[2] * scale[2]
    return heights - 0.5 * (low[2] + high[2])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--faces", type=int, default=1_000_000)
    parser.add_argument("--size", type=float, default=100.0)
    parser.add_argument("--per-point", action="store_true")
    args = parser.parse_args()
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from active_ragdoll.addon.environment.io import HEIGHTFIELD_CELL_M, read_collider

    grid = bumpy_grid(args.faces, args.size)
    started = time.perf_counter()
    shown = []
    spec = read_collider(grid, [], lambda fraction, text: shown.append(text))
    batched_s = time.perf_counter() - started
    print(f"{len(grid.data.polygons)} faces, {args.size:g} m: {spec.kind} of "
          f"{spec.heights_m.shape[0]} x {spec.heights_m.shape[1]} samples in {batched_s:.2f} s "
          f"({len(shown)} progress calls, last '{shown[-1] if shown else ''}')")
    if args.per_point:
        co = np.empty(len(grid.data.vertices) * 3)
        grid.data.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        started = time.perf_counter()
        old = per_point_heights(grid, co.min(axis=0), co.max(axis=0), HEIGHTFIELD_CELL_M)
        print(f"per point: {time.perf_counter() - started:.2f} s; same heights to the bit: "
              f"{np.array_equal(old, spec.heights_m)}")


if __name__ == "__main__":
    main()
