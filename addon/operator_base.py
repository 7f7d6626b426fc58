"""Shared by every operator: find the armature to act on and report errors."""

import bpy

from .physics_rig import source_of
from ..physics import RagdollError


def armature_property():
    return bpy.props.StringProperty(
        name="Armature",
        description="Name of the animated armature (default: the active object, or the "
                    "armature whose physics rig is active)")


def active_source(context):
    """The animated armature for the active object (a physics rig maps to its source)."""
    obj = source_of(context.active_object)
    return obj if obj is not None and obj.type == "ARMATURE" else None


def resolve_armature(operator, context):
    """The armature named by ``operator.armature``, else the active one.

    Raises:
        RagdollError: with a message that says what to select or name.
    """
    if operator.armature:
        obj = bpy.data.objects.get(operator.armature)
        if obj is None:
            armatures = ", ".join(o.name for o in bpy.data.objects if o.type == "ARMATURE")
            raise RagdollError(f"No object named '{operator.armature}'; armatures in this file: "
                               f"{armatures or 'none'}")
        if obj.type != "ARMATURE":
            raise RagdollError(f"'{obj.name}' is a {obj.type.lower()}, not an armature")
        return source_of(obj)
    obj = active_source(context)
    if obj is None:
        raise RagdollError("Select an armature (or give the operator an armature name)")
    return obj


class RagdollOperatorMixin:
    """``execute`` runs ``run(context, source)``; a RagdollError becomes an error report."""

    armature: armature_property()

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        try:
            source = resolve_armature(self, context)
            return self.run(context, source)
        except RagdollError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
