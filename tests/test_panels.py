"""Every registered panel draws headless, and every property, operator and icon it names exists.

A ``UILayout`` exists only while Blender draws a region, so ``RecordingLayout`` stands in for
it. It takes its schema from ``bpy.types.UILayout.bl_rna`` (each method's parameters, the icon
enum, the layout attributes), so a call Blender would refuse fails here too, and it checks
each ``data``/property pair, operator idname and operator property it is given. Panels and
UI lists are found among the classes Blender has registered from this package.
"""

import glob
import inspect
import os
from types import SimpleNamespace

import bpy
import pytest

from blender_rigs import make_armature
from conftest import REPO

import active_ragdoll
from active_ragdoll.addon.settings_io import settings_group
from active_ragdoll.physics.setting_tables import ALL_SETTINGS

PACKAGE = active_ragdoll.__name__
LAYOUT_RNA = bpy.types.UILayout.bl_rna
SAMPLE_SCENES = sorted(glob.glob(os.path.join(REPO, "sample_scenes", "*.blend")))
ROOT_PANEL = "VIEW3D_PT_active_ragdoll"
TAIL = {"DEF-tail.001": (None, (0, 0, 1.0), (0, 0.3, 1.0)),
        "DEF-tail.002": ("DEF-tail.001", (0, 0.3, 1.0), (0, 0.6, 1.0)),
        "DEF-tail.003": ("DEF-tail.002", (0, 0.6, 1.0), (0, 0.9, 1.0)),
        "tail_control": (None, (0, 0, 1.2), (0, 0.3, 1.2))}


def _registered(base):
    """This package's registered subclasses of ``base`` (any depth, any module)."""
    found, stack = [], list(base.__subclasses__())
    while stack:
        cls = stack.pop()
        stack.extend(cls.__subclasses__())
        if cls.__module__.startswith(PACKAGE + ".") and cls.is_registered:
            found.append(cls)
    return sorted(set(found), key=lambda cls: cls.__name__)


def _idname(cls):
    return getattr(cls, "bl_idname", cls.__name__)


def _check_value(function, parameter, value):
    where = f"{function}({parameter.identifier}={value!r})"
    if parameter.type == "ENUM":
        allowed = {item.identifier for item in parameter.enum_items}
        values = value if parameter.is_enum_flag else {value}
        assert set(values) <= allowed, f"{where}: not one of Blender's values"
    elif parameter.type == "POINTER":
        assert value is not None, f"{where}: no data"
    else:
        kinds = {"STRING": str, "BOOLEAN": (bool, int), "INT": int, "FLOAT": (int, float)}
        assert isinstance(value, kinds[parameter.type]), f"{where}: not a {parameter.type}"


def _check_property(data, name, function):
    assert isinstance(data, bpy.types.bpy_struct), f"{function}: {data!r} is not Blender data"
    assert name in data.bl_rna.properties, (
        f"{function}: {data.bl_rna.identifier} has no property '{name}'")
    return data.bl_rna.properties[name]


class OperatorProperties:
    """What ``layout.operator`` returns: assigning a property checks it exists and fits."""

    def __init__(self, idname):
        module, name = idname.split(".")
        try:
            rna = getattr(getattr(bpy.ops, module), name).get_rna_type()
        except KeyError:
            raise AssertionError(f"operator '{idname}' is not registered") from None
        object.__setattr__(self, "_idname", idname)
        object.__setattr__(self, "_rna", rna)

    def __setattr__(self, name, value):
        assert name in self._rna.properties, f"operator '{self._idname}' has no '{name}'"
        _check_value(self._idname, self._rna.properties[name], value)
        object.__setattr__(self, name, value)


class RecordingLayout:
    """A stand-in ``UILayout`` that checks every call against Blender's own definition.

    ``calls`` (shared by the layouts made from this one) lists (method, arguments) in order.
    """

    def __init__(self, context, calls=None):
        object.__setattr__(self, "context", context)
        object.__setattr__(self, "calls", [] if calls is None else calls)

    def __setattr__(self, name, value):
        assert name in LAYOUT_RNA.properties, f"UILayout has no attribute '{name}'"
        object.__setattr__(self, name, value)

    def __getattr__(self, name):
        function = LAYOUT_RNA.functions.get(name)
        if function is None:
            raise AttributeError(f"UILayout has no method '{name}'")
        return lambda *args, **kwargs: self._call(function, args, kwargs)

    def _call(self, function, args, kwargs):
        name = function.identifier
        inputs = [p for p in function.parameters if not p.is_output]
        assert len(args) <= len(inputs), f"{name}: too many positional arguments"
        bound = dict(zip((p.identifier for p in inputs), args))
        for key, value in kwargs.items():
            assert key not in bound, f"{name}: '{key}' given twice"
            bound[key] = value
        by_name = {p.identifier: p for p in inputs}
        for key, value in bound.items():
            assert key in by_name, f"UILayout.{name} has no parameter '{key}'"
            _check_value(name, by_name[key], value)
        missing = [p.identifier for p in inputs if p.is_required and p.identifier not in bound]
        assert not missing, f"{name}: missing {missing}"
        self.calls.append((name, bound))
        result = self._check(name, bound)
        outputs = [p.identifier for p in function.parameters if p.is_output]
        if outputs == ["layout"]:
            return RecordingLayout(self.context, self.calls)
        return result

    def _check(self, name, bound):
        if "data" in bound and "property" in bound:
            _check_property(bound["data"], bound["property"], name)
        if name == "prop_search":
            _check_property(bound["search_data"], bound["search_property"], name)
        if name in ("operator", "operator_menu_enum"):
            return OperatorProperties(bound["operator"])
        if name == "menu":
            assert isinstance(getattr(bpy.types, bound["menu"], None), type), (
                f"menu '{bound['menu']}' is not registered")
        if name == "popover":
            assert isinstance(getattr(bpy.types, bound["panel"], None), type), (
                f"panel '{bound['panel']}' is not registered")
        if name == "template_list":
            self._draw_list(bound)
        return None

    def _draw_list(self, bound):
        """Check both data paths, then filter and draw the list's items as Blender would."""
        collection = _check_property(bound["dataptr"], bound["propname"], "template_list")
        assert collection.type == "COLLECTION", f"'{bound['propname']}' is not a collection"
        active = _check_property(bound["active_dataptr"], bound["active_propname"],
                                 "template_list")
        assert active.type == "INT", f"'{bound['active_propname']}' is not an int"
        ui_list = getattr(bpy.types, bound["listtype_name"], None)
        assert isinstance(ui_list, type) and issubclass(ui_list, bpy.types.UIList), (
            f"UI list '{bound['listtype_name']}' is not registered")
        stand_in = StandIn(ui_list, filter_name="", use_filter_invert=False,
                           bitflag_filter_item=_UILIST_FLAG, use_filter_sort_alpha=False,
                           use_filter_sort_reverse=False, list_id=bound["list_id"])
        data, propname = bound["dataptr"], bound["propname"]
        items = getattr(data, propname)
        flags = [_UILIST_FLAG] * len(items)
        if "filter_items" in vars(ui_list):
            flags, order = stand_in.filter_items(self.context, data, propname)
            flags = flags or [_UILIST_FLAG] * len(items)
            assert len(flags) == len(items) and len(order) in (0, len(items))
        if "draw_filter" in vars(ui_list):
            stand_in.draw_filter(self.context, RecordingLayout(self.context, self.calls))
        self.calls.append(("list_items", [item.name for item, flag in zip(items, flags)
                                          if flag & _UILIST_FLAG]))
        for index, (item, flag) in enumerate(zip(items, flags)):
            if flag & _UILIST_FLAG:
                stand_in.draw_item(self.context, RecordingLayout(self.context, self.calls),
                                   data, item, 0, bound["active_dataptr"],
                                   bound["active_propname"], index)


# UILST_FLT_ITEM in Blender's DNA_screen_types.h: an item that passed the list's filter. Its
# RNA default is 0 (the real value comes from a C getter that needs a drawn list).
_UILIST_FLAG = 1 << 30


class StandIn:
    """``self`` for a panel's or list's methods: its class's attributes plus the given ones."""

    def __init__(self, cls, **attributes):
        self._cls = cls
        self.__dict__.update(attributes)

    def __getattr__(self, name):
        value = getattr(self._cls, name)
        return value.__get__(self) if inspect.isfunction(value) else value


def _depth(panel, by_id):
    parent = getattr(panel, "bl_parent_id", "")
    return 1 + _depth(by_id[parent], by_id) if parent in by_id else 0


def draw_panels(context):
    """Poll and draw every registered panel as Blender would (a subpanel only under a drawn
    parent); returns {bl_idname: calls} of the panels drawn."""
    panels = _registered(bpy.types.Panel)
    by_id = {_idname(panel): panel for panel in panels}
    drawn = {}
    for panel in sorted(panels, key=lambda panel: _depth(panel, by_id)):
        parent = getattr(panel, "bl_parent_id", "")
        if (parent and parent not in drawn) or (hasattr(panel, "poll")
                                                 and not panel.poll(context)):
            continue
        calls = []
        stand_in = StandIn(panel, layout=RecordingLayout(context, calls))
        if hasattr(panel, "draw_header"):
            stand_in.draw_header(context)
        panel.draw(stand_in, context)
        drawn[_idname(panel)] = calls
    return drawn


def _select(obj):
    view_layer = bpy.context.view_layer
    for other in view_layer.objects:
        other.select_set(False)
    view_layer.objects.active = obj
    if obj is not None:
        obj.select_set(True)


def _context():
    """The context a sidebar draws with: the real scene, active and selected objects."""
    context = bpy.context
    return SimpleNamespace(scene=context.scene, view_layer=context.view_layer,
                           active_object=context.view_layer.objects.active,
                           object=context.view_layer.objects.active,
                           selected_objects=list(context.selected_objects),
                           preferences=context.preferences, mode="OBJECT")


def _subpanels_of(parent):
    return {_idname(panel) for panel in _registered(bpy.types.Panel)
            if getattr(panel, "bl_parent_id", "") == parent}


def _draw_for_each_object():
    """Draw all panels with no active object, then with each object active."""
    _select(None)
    results = {None: draw_panels(_context())}
    for obj in bpy.context.scene.objects:
        _select(obj)
        results[obj.name] = draw_panels(_context())
    return results


def _setting_rows(obj, drawn):
    """Names of the settings tables' settings that ``drawn`` (panel: calls) shows as a
    ``prop`` row on the property group of ``obj`` that holds them, in the tables' order."""
    rows = {(arguments["data"].as_pointer(), arguments["property"])
            for calls in drawn.values() for name, arguments in calls if name == "prop"}
    return [setting.name for setting in ALL_SETTINGS
            if (settings_group(obj, setting.name).as_pointer(), setting.name) in rows]


def _labels(calls):
    return [arguments.get("text", "") for name, arguments in calls if name == "label"]


def test_the_extension_registers_panels_to_draw():
    panels = {_idname(panel) for panel in _registered(bpy.types.Panel)}
    assert ROOT_PANEL in panels and len(_subpanels_of(ROOT_PANEL)) >= 5
    assert _registered(bpy.types.UIList), "the Bone Roles list"


@pytest.mark.parametrize("path", SAMPLE_SCENES, ids=os.path.basename)
def test_every_panel_draws_for_every_object_of_a_sample_scene(path):
    bpy.ops.wm.open_mainfile(filepath=path)
    results = _draw_for_each_object()
    assert set(results[None]) == {ROOT_PANEL}
    assert "Select an animated armature" in _labels(results[None][ROOT_PANEL])
    armatures = [obj for obj in bpy.context.scene.objects if obj.type == "ARMATURE"]
    assert armatures
    for obj in armatures:
        drawn = results[obj.name]
        assert _subpanels_of(ROOT_PANEL) - {"VIEW3D_PT_active_ragdoll_bone"} <= set(drawn), (
            obj.name)
        roles = drawn["VIEW3D_PT_active_ragdoll_roles"]
        listed = [arguments for name, arguments in roles if name == "list_items"]
        assert listed and listed[0], f"{obj.name}: the Bone Roles list shows its bones"
        assert "Humanoid: " in " ".join(_labels(roles)), obj.name
        assert _setting_rows(obj, drawn) == [s.name for s in ALL_SETTINGS], (
            f"{obj.name}: every setting has its panel row, on the group that holds it")
    for obj in bpy.context.scene.objects:
        if obj.type == "MESH":
            assert "VIEW3D_PT_ragdoll_collider" in results[obj.name]


def test_panels_of_a_tail_chain_say_it_is_no_humanoid_and_hide_its_control_bone(empty_scene):
    tail = make_armature("Tail", TAIL)
    _select(tail)
    drawn = draw_panels(_context())
    roles = drawn["VIEW3D_PT_active_ragdoll_roles"]
    assert any(text.startswith("Generic (not a humanoid)") for text in _labels(roles))
    assert ("list_items", ["DEF-tail.001", "DEF-tail.002", "DEF-tail.003"]) in roles
    tail.active_ragdoll.show_all_bones = True
    roles = draw_panels(_context())["VIEW3D_PT_active_ragdoll_roles"]
    assert ("list_items", list(TAIL)) in roles, "the control bone is listed on request"


def test_panels_of_an_armature_without_bones_show_why(empty_scene):
    _select(make_armature("Empty", {}))
    roles = draw_panels(_context())["VIEW3D_PT_active_ragdoll_roles"]
    assert "has no bones" in " ".join(_labels(roles))
    assert {name for name, _ in roles} == {"label"}, "the error alone, no list of bones"


def test_every_panel_draws_after_a_bake_with_every_option_on(walk_scene):
    source = walk_scene.objects["Humanoid"]
    settings = source.active_ragdoll
    settings.use_frame_range, settings.frame_start, settings.frame_end = True, 1, 6
    _select(source)
    assert bpy.ops.ragdoll.bake(armature=source.name) == {"FINISHED"}
    assert settings.last_report
    box = bpy.data.objects.new("Box", bpy.data.meshes.new("Box"))
    walk_scene.collection.objects.link(box)
    settings.load.object = box
    settings.ball.enabled = settings.feet.foot_placement = True
    settings.live_error, settings.status = "a test error", "a test status"
    source.data.bones.active = source.data.bones[0]
    results = _draw_for_each_object()
    every_panel = {_idname(panel) for panel in _registered(bpy.types.Panel)}
    assert set().union(*map(set, results.values())) == every_panel
    main = _labels(results[source.name][ROOT_PANEL])
    assert any("a test error" in text for text in main) and "a test status" in main
    diagnostics = _labels(results[source.name]["VIEW3D_PT_active_ragdoll_diagnostics"])
    assert any(text.startswith("6 frames in") for text in diagnostics)
    rig = next(obj for obj in walk_scene.objects if obj.name.endswith("_ragdoll"))
    assert set(results[rig.name]) == set(results[source.name]), "a physics rig shows its source"


@pytest.mark.parametrize("call", [
    lambda layout, obj: layout.prop(obj.active_ragdoll, "no_such_setting"),
    lambda layout, obj: layout.prop(obj.active_ragdoll, "kp", icon="NO_SUCH_ICON"),
    lambda layout, obj: layout.row(heading_text="wrong keyword"),
    lambda layout, obj: layout.operator("ragdoll.no_such_operator"),
    lambda layout, obj: setattr(layout.operator("ragdoll.bake"), "no_such_input", 1),
    lambda layout, obj: setattr(layout.operator("ragdoll.bake_together"), "scope", "NONE"),
    lambda layout, obj: layout.template_list("RAGDOLL_UL_bone_roles", "", obj.pose, "bones",
                                             obj.active_ragdoll, "no_such_index"),
    lambda layout, obj: setattr(layout.column(), "no_such_attribute", True),
    lambda layout, obj: layout.no_such_method(),
], ids=["property", "icon", "keyword", "operator", "operator-input", "operator-enum",
        "list-index", "attribute", "method"])
def test_the_stand_in_layout_refuses_what_blender_would(empty_scene, call):
    obj = make_armature("Tail", TAIL)
    with pytest.raises((AssertionError, AttributeError)):
        call(RecordingLayout(_context()), obj)


def _live_button(drawn):
    """The text of the main panel's live preview button."""
    return next(arguments["text"] for name, arguments in drawn[ROOT_PANEL]
                if name == "operator" and arguments["operator"] == "ragdoll.live")


def test_live_preview_stopped_by_an_unexpected_error_is_off_and_its_button_says_so(empty_scene):
    """Not only a RagdollError: any exception in a live frame turns live preview off."""
    from active_ragdoll.addon import live

    source = make_armature()
    _select(source)
    empty_scene.frame_set(1)
    assert bpy.ops.ragdoll.live(armature=source.name) == {"FINISHED"}
    empty_scene.frame_set(2)
    assert _live_button(draw_panels(_context())) == "Stop Live"
    rig = next(obj for obj in empty_scene.objects if obj.name.endswith("_ragdoll"))
    # The rig's bones are gone: writing the pose raises TypeError, no RagdollError.
    rig.data = bpy.data.armatures.new("Other")
    empty_scene.frame_set(3)
    settings = source.active_ragdoll
    assert not settings.live and settings.live_error.startswith("unexpected TypeError")
    assert live.live_session(source.name) is None
    drawn = draw_panels(_context())
    assert _live_button(drawn) == "Live Preview"
    assert "Live preview stopped: unexpected TypeError" in " ".join(_labels(drawn[ROOT_PANEL]))
    empty_scene.frame_set(4)
    assert not settings.live and live.live_session(source.name) is None
