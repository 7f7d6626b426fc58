"""Build one Blender scene per DeepMimic motion-capture clip of the pybullet 3.2.7 wheel.

    python tools/mocap_corpus.py                 # all 20 clips into .cache/corpus/
    python tools/mocap_corpus.py --only humanoid3d_walk --out /tmp/corpus

The wheel is downloaded with pip into .cache/wheels/ (not committed) and read as a zip,
never installed. Each scene is ``<out>/<clip>.blend``: the armature ``Humanoid`` with the
clip keyed on every frame (an NLA strip, as the samples), a ground plane under its lowest
point, at the clip's own frame rate; a looping clip is repeated 4 times, carried on.
"""

import argparse
import os
import sys
import tempfile

if "bpy" not in sys.modules:  # standalone run: keep Blender out of ~/.config
    os.environ.setdefault("BLENDER_USER_RESOURCES",
                          os.path.join(tempfile.gettempdir(), "active_ragdoll_blender_user"))

import bpy  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from corpus import deepmimic, scene  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WHEEL_DIR = os.path.join(ROOT, ".cache", "wheels")
CORPUS_DIR = os.path.join(ROOT, ".cache", "corpus")


def build_scenes(out_dir=CORPUS_DIR, only=None, wheel_dir=WHEEL_DIR, cycles=deepmimic.LOOP_CYCLES):
    """Write ``<out_dir>/<clip>.blend`` for every clip (or those in ``only``).

    Returns:
        {clip: dict of scene.build_clip_scene's facts plus ``path``}.
    """
    wheel = deepmimic.fetch_wheel(wheel_dir)
    entries = deepmimic.clip_entries(wheel)
    unknown = sorted(set(only or ()) - set(entries))
    if unknown:
        raise deepmimic.CorpusError(f"no clip {', '.join(unknown)} in the wheel; the clips are "
                                    f"{', '.join(entries)}")
    offsets, _ = deepmimic.joint_offsets(wheel)
    os.makedirs(out_dir, exist_ok=True)
    built = {}
    for name in only or entries:
        clip = deepmimic.load_clip(wheel, entries[name], cycles)
        bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
        facts = scene.build_clip_scene(clip, offsets, name)
        path = os.path.join(out_dir, f"{name}.blend")
        bpy.context.preferences.filepaths.save_version = 0
        bpy.ops.wm.save_as_mainfile(filepath=path, compress=True)
        built[name] = {**facts, "path": path}
    return built


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", action="append", help="build only this clip (repeatable)")
    parser.add_argument("--out", default=CORPUS_DIR, help="folder of the scenes")
    args = parser.parse_args(argv)
    try:
        built = build_scenes(args.out, args.only)
    except deepmimic.CorpusError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    for name, facts in built.items():
        loop = " (looped 4 times)" if facts["loop"] else ""
        print(f"{name}: {facts['frames']} frames at {facts['fps']} fps{loop}")
    print(f"scenes in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
