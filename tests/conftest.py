"""Shared fixtures: a clean Blender file with the extension registered, and test rigs."""

import os
import sys
import tempfile

import pytest

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="ragdoll-blender-"))
TESTS = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(TESTS)
sys.path.insert(0, TESTS)
sys.path.append(os.path.join(REPO, "tools"))  # the corpus converter, the stairs probe

import bpy  # noqa: E402
import addon_utils  # noqa: E402

import active_ragdoll  # noqa: E402

WALK_BLEND = os.path.join(REPO, "sample_scenes", "walk.blend")


@pytest.fixture(scope="session", autouse=True)
def registered():
    """The extension registered once for the whole test session."""
    active_ragdoll.register()
    yield
    active_ragdoll.unregister()


@pytest.fixture
def empty_scene():
    """A new empty file (registration survives read_homefile)."""
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    from active_ragdoll.addon import live

    live.forget()
    return bpy.context.scene


@pytest.fixture
def walk_scene():
    """The bundled sample walk, freshly opened."""
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    return bpy.context.scene


@pytest.fixture
def bvh_importer(empty_scene):
    """Blender's BVH importer enabled for one test."""
    addon_utils.enable("io_anim_bvh", default_set=True)
    yield empty_scene
    addon_utils.disable("io_anim_bvh", default_set=True)


HANDLER_LISTS = ("load_post", "load_pre", "save_pre", "save_post", "depsgraph_update_post",
                 "frame_change_post")


@pytest.fixture
def rigify(empty_scene):
    """Rigify enabled for one test (``default_set`` creates the preferences its register
    needs headless). Disabling it leaves its load_post handler behind: remove what it added."""
    before = {name: list(getattr(bpy.app.handlers, name)) for name in HANDLER_LISTS}
    addon_utils.enable("rigify", default_set=True)
    yield empty_scene
    addon_utils.disable("rigify", default_set=True)
    for name, functions in before.items():
        handlers = getattr(bpy.app.handlers, name)
        for function in [f for f in handlers if f not in functions]:
            handlers.remove(function)
