"""What the commands share: usage errors, opening a scene, checking and saving outputs, the
progress line."""

import hashlib
import os
import sys

import bpy

from ...physics import RagdollError
from ..safe_output import cannot_write, find_clash


class UsageError(RagdollError):
    """Bad command-line arguments (exit status 2)."""


def open_scene(path):
    """Open a .blend file (the extension is registered by then: see commands.run)."""
    if not os.path.isfile(path):
        raise RagdollError(f"Scene file '{path}' does not exist")
    try:
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path), load_ui=False)
    except RuntimeError as error:
        detail = str(error).strip().splitlines()[-1] if str(error).strip() else "unreadable"
        raise RagdollError(f"Cannot open '{path}' as a .blend file: {detail}") from None
    return bpy.context.scene


def check_outputs(inputs, outputs):
    """Refuse (UsageError) an output that is an input or another output, then one that cannot
    be written; ``inputs`` and ``outputs`` are ``(label, path)`` pairs."""
    clash = find_clash(inputs, outputs)
    if clash:
        (label, path), (other_label, other) = clash
        raise UsageError(f"{label} '{path}' is the same file as {other_label} '{other}': "
                         f"it would be overwritten; choose another {label}")
    for label, path in outputs:
        if os.path.isdir(path) or path.endswith(tuple(filter(None, (os.sep, os.altsep)))):
            raise UsageError(f"{label} '{path}' is a folder: give the name of the file to "
                             "write (in it, or beside it)")
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise RagdollError(f"Cannot write '{path}': the folder '{folder}' does not exist")
        if not os.access(folder, os.W_OK):
            raise RagdollError(f"Cannot write '{path}': the folder '{folder}' is not writable")


_progress_line = {"open": False}


def progress_printer(label):
    def show(fraction, text):
        print(f"\r{label}: {fraction * 100:5.1f}% {text:<28}", end="", file=sys.stderr,
              flush=True)
        _progress_line["open"] = fraction < 1.0
        if fraction >= 1.0:
            print(file=sys.stderr)
    return show


def end_progress_line():
    """End an unfinished progress line so that an error message gets a line of its own."""
    if _progress_line["open"]:
        print(file=sys.stderr)
        _progress_line["open"] = False


def save_blend(path, shown_path):
    """Save a copy of the open file to ``path`` and read it back (Blender reports success
    for a file cut short by a full disk); ``shown_path`` is the output named in errors."""
    filepaths = bpy.context.preferences.filepaths
    versions, filepaths.save_version = filepaths.save_version, 0
    try:
        bpy.ops.wm.save_as_mainfile(filepath=path, copy=True, compress=True)
        with bpy.data.libraries.load(path):
            pass
    except (RuntimeError, OSError) as error:
        detail = str(error).strip().splitlines()[-1] if str(error).strip() else "failed"
        raise cannot_write(shown_path, detail.removeprefix("Error: ")) from None
    finally:
        filepaths.save_version = versions


def sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


