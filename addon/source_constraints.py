"""Constraints that would pull the bones a bake keys on the source rig off the physics pose.

Blender applies a bone's constraints after its keyed channels, so an IK chain (or any other
constraint) on a baked bone moves it away from the keyed physics pose: the IK chain stays at
its target. The Ragdoll strip therefore also keys the influence of each such constraint to 0,
so the constraints are off exactly while (and as much as) the Ragdoll track plays; the
constraints themselves are not edited. Their influence before the first bake is remembered
with the strip's other channels that only it keys (source_bake.remember_static_channels):
the add-on puts it back whenever it mutes the track (live preview, the next bake).
"""

import bpy
import numpy as np


def _influence_path(bone, constraint):
    return (f'pose.bones["{bpy.utils.escape_identifier(bone)}"].constraints'
            f'["{bpy.utils.escape_identifier(constraint)}"].influence')


def mute_constraints(source, channels, frame_count, remembered):
    """Add to ``channels`` an influence of 0 for every constraint that is on on a keyed bone
    of ``source``; returns the warnings that name them (and the driven ones, which a key
    cannot turn off).

    Args:
        channels: {bone name: [(data path, (F, k) values)]} the Ragdoll strip keys; the
            influence channels join their bone's list.
        frame_count: F, the number of baked frames.
        remembered: {data path: [value]} the channels' values from before the first bake
            (a Ragdoll track that played has left its own values in them).
    """
    animation = source.animation_data
    driven = {driver.data_path for driver in (animation.drivers if animation else ())}
    muted, kept = [], []
    for bone in channels:
        for constraint in source.pose.bones[bone].constraints:
            path = _influence_path(bone, constraint.name)
            influence = remembered.get(path, [constraint.influence])[0]
            if constraint.mute or influence <= 0:
                continue
            if path in driven:
                kept.append(f"{bone} '{constraint.name}'")
                continue
            channels[bone].append((path, np.zeros((frame_count, 1))))
            muted.append(f"{bone} '{constraint.name}' ({constraint.type.lower()}, influence "
                         f"{influence:.3g})")
    warnings = []
    if muted:
        warnings.append(
            f"Constraints on baked bones of '{source.name}' would pull them off the physics: "
            f"the Ragdoll strip keys their influence to 0 while it plays: "
            f"{', '.join(muted[:8])}{', ...' if len(muted) > 8 else ''}. Muting or deleting "
            "the track by hand leaves that influence at 0: set it back as listed here")
    if kept:
        warnings.append(
            f"Constraints with a driven influence on baked bones of '{source.name}' stay on "
            f"and pull them off the physics: {', '.join(kept)} (drivers override the NLA)")
    return warnings
