"""Blender-facing package: properties, handlers, the Blender<->physics bridge; the command line
in ``cli/``. The root package registers it (see ``active_ragdoll.register``)."""
