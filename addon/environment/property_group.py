"""The collider toggle any mesh has (``object.ragdoll_collider``)."""

import bpy


def register_collider_toggle():
    bpy.types.Object.ragdoll_collider = bpy.props.BoolProperty(
        name="Ragdoll Collider", default=False,
        description="Ragdolls collide with this mesh (static, or following its animation)")


def unregister_collider_toggle():
    del bpy.types.Object.ragdoll_collider
