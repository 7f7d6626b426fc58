"""All or nothing for a bake's writes: a failure leaves the file as it was.

Inside ``with transaction():`` the writers record what they change. Data-blocks created in
the block are removed if it fails; a change to an existing data-block registers how to undo
it (``undo``), and an existing data-block the bake replaces is only renamed out of the way
(``retire``) and removed once the whole bake has succeeded, as is what ``after_commit``
is given. Outside a transaction the same calls act at once (``retire`` removes,
``after_commit`` runs, ``undo`` forgets).
"""

import contextlib

import bpy

ID_TYPES = {"objects": "Object", "armatures": "Armature", "meshes": "Mesh", "actions": "Action"}
ID_COLLECTIONS = tuple(ID_TYPES)
RETIRED_SUFFIX = ".replaced"
FAILED_SUFFIX = ".failed"

_active = []


class _Transaction:
    """What one bake changed: undo steps, retired data-blocks, steps for its success, and
    the data-blocks that existed before it (by pointer)."""

    def __init__(self):
        self.undos = []
        self.retired = []
        self.commits = []
        self.existing = {name: {block.as_pointer() for block in getattr(bpy.data, name)}
                         for name in ID_COLLECTIONS}

    def roll_back(self):
        """Free the names the new data-blocks took, undo the changes in reverse order,
        remove the new data-blocks and give the retired ones their names back.

        Returns:
            Messages of the undo steps that failed (the others still ran).
        """
        failed = []
        created = [(getattr(bpy.data, name), block) for name in ID_COLLECTIONS
                   for block in getattr(bpy.data, name)
                   if block.as_pointer() not in self.existing[name]]
        for _, block in created:
            block.name = f"{block.name}{FAILED_SUFFIX}"
        for action in reversed(self.undos):
            try:
                action()
            except Exception as error:  # noqa: BLE001 - the other steps must still run
                failed.append(f"{type(error).__name__}: {error}")
        for blocks, block in created:
            blocks.remove(block)
        for block, name in self.retired:
            block.name = name
        return failed

    def commit(self):
        for action in self.commits:
            action()
        for block, name in self.retired:
            if not _remove_unused(block):
                block.name = name


def _remove_unused(block):
    """Remove ``block`` (an object always, other data when nothing uses it); whether it was."""
    if block.users and not isinstance(block, bpy.types.Object):
        return False
    _collection_of(block).remove(block)
    return True


def _collection_of(block):
    """The bpy.data collection that holds ``block``."""
    return next(getattr(bpy.data, name) for name, kind in ID_TYPES.items()
                if isinstance(block, getattr(bpy.types, kind)))


@contextlib.contextmanager
def transaction():
    """Record the writes made inside; on an exception undo them all, then re-raise."""
    if _active:
        yield
        return
    record = _Transaction()
    _active.append(record)
    try:
        yield
    except BaseException as error:
        _active.pop()
        for failed in record.roll_back():
            error.add_note(f"Undoing the bake's writes failed in part: {failed}")
        raise
    _active.pop()
    record.commit()


def undo(action):
    """Call ``action()`` if the running transaction fails (nothing outside one)."""
    if _active:
        _active[-1].undos.append(action)


def after_commit(action):
    """Call ``action()`` once the running transaction succeeds (at once outside one)."""
    if _active:
        _active[-1].commits.append(action)
    else:
        action()


def restore_attributes(owner, *names):
    """Undo later changes to attributes ``names`` of ``owner`` if the transaction fails."""
    if _active:
        values = [(name, _copied(getattr(owner, name))) for name in names]
        undo(lambda: [setattr(owner, name, value) for name, value in values])


def restore_action(animation):
    """Undo later changes to the AnimData ``animation``'s action and slot if the
    transaction fails."""
    if _active:
        action, slot = animation.action, animation.action_slot

        def put_back():
            animation.action = action
            if action is not None:
                animation.action_slot = slot
        undo(put_back)


def restore_props(block):
    """Undo later changes to ``block``'s custom properties if the transaction fails. The
    add-on's registered settings groups are not among them (Blender before 5.0 keeps them
    in the same place, and refuses a plain value written over one)."""
    if _active:
        registered = block.bl_rna.properties.keys()
        saved = {key: _copied(value) for key, value in block.items() if key not in registered}

        def put_back():
            for key in [key for key in block.keys()
                        if key not in saved and key not in registered]:
                del block[key]
            for key, value in saved.items():
                block[key] = value
        undo(put_back)


def retire(block):
    """Replace the data-block ``block``: removed now outside a transaction, else renamed out
    of the way (its name is free for its successor) and removed once the bake succeeds. An
    object is always removed, other data only when nothing uses it (else it gets its name
    back, or Blender's ``.001`` when its successor holds it)."""
    if not _active:
        _remove_unused(block)
        return
    _active[-1].retired.append((block, block.name))
    block.name = f"{block.name}{RETIRED_SUFFIX}"


def _copied(value):
    """A copy of an attribute's or property's value that later writes do not change."""
    if hasattr(value, "to_dict"):
        return value.to_dict()
    if hasattr(value, "to_list"):
        return value.to_list()
    if hasattr(value, "copy") and not isinstance(value, bpy.types.ID):
        return value.copy()
    return value
