"""Active Ragdoll: a MuJoCo active ragdoll for Blender armatures.

Blender calls ``register``/``unregister``; they register every layer from here, the top, so
that no layer imports the one above it. Importing the package does not import bpy, so the
physics core and the command line can be imported anywhere.
"""


def register():
    from . import operators, panels
    from .addon import bone_roles, diagnostics, live, properties

    properties.register()
    diagnostics.register()
    operators.register()
    panels.register()
    live.register()
    bone_roles.register()


def unregister():
    from . import operators, panels
    from .addon import bone_roles, diagnostics, live, modal_bake, properties

    bone_roles.unregister()
    modal_bake.unregister()
    live.unregister()
    panels.unregister()
    operators.unregister()
    diagnostics.unregister()
    properties.unregister()
