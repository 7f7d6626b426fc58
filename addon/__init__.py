"""Blender-facing package: registration, properties, handlers, the Blender<->physics bridge, CLI."""


def register():
    from .. import operators, panels
    from . import diagnostics, live, properties

    properties.register()
    diagnostics.register()
    operators.register()
    panels.register()
    live.register()


def unregister():
    from .. import operators, panels
    from . import diagnostics, live, modal_bake, properties

    modal_bake.unregister()
    live.unregister()
    panels.unregister()
    operators.unregister()
    diagnostics.unregister()
    properties.unregister()
