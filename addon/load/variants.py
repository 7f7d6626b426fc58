"""Bake variants from the Load panel: a sweep of load masses in background processes, whose
results come back as NLA tracks on the character's physics rig and load copy."""

import os
import re
import shutil
import subprocess
import tempfile
import threading

import bpy

from ...physics import RagdollError
from ..physics_rig import ensure_physics_rig
from ..variants import bake_command, default_jobs, label, parse_sweeps

PROGRESS = re.compile(r"variants: (\d+)/(\d+) done")


class VariantBake:
    """One background sweep of ``masses`` (text "0,5,30") for the armature ``source``: a copy
    of the open file is baked by ``bake --sweep`` in a child process (which runs the variants
    on a pool); ``poll`` says how far it got, ``cancel`` stops it, ``finish`` brings the
    variants into the open file."""

    def __init__(self, source, masses, jobs=None):
        self.values = parse_sweeps([f"load_mass_kg={masses}"])[0][1]
        self.source_name = source.name
        self.folder = tempfile.mkdtemp(prefix="ragdoll-variants-")
        scene = os.path.join(self.folder, "scene.blend")
        self.out = os.path.join(self.folder, "variants.blend")
        bpy.ops.wm.save_as_mainfile(filepath=scene, copy=True)
        self.process = subprocess.Popen(
            bake_command() + [scene, "--armature", source.name, "--out", self.out,
                              "--load-mass", masses, "--jobs", str(jobs or default_jobs())],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
            text=True)
        self.errors, self.done = [], 0
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for chunk in iter(lambda: self.process.stderr.read(256), ""):
            for found in PROGRESS.finditer(chunk):
                self.done = int(found.group(1))
            self.errors += [line for line in chunk.splitlines() if line.startswith("error:")]

    @property
    def total(self):
        return len(self.values)

    def poll(self):
        """None while it runs, else the process's exit status."""
        return self.process.poll()

    def cancel(self):
        """Stop the background bake (its variants stop too) and forget its files."""
        if self.process.poll() is None:
            self.process.terminate()
            self.process.wait()
        self._clean()

    def finish(self):
        """Add the variants to the open file as NLA tracks; returns the tracks' names.

        Raises:
            RagdollError: the bake failed (its error line).
        """
        self.process.wait()
        self._reader.join()
        try:
            if self.process.returncode != 0:
                detail = self.errors[-1].removeprefix("error: ") if self.errors else \
                    f"the bake ended with status {self.process.returncode}"
                raise RagdollError(f"Bake variants failed: {detail}")
            return self._bring_in()
        finally:
            self._clean()

    def _bring_in(self):
        source = bpy.data.objects[self.source_name]
        labels = [label({"load_mass_kg": value}) for value in self.values]
        with bpy.data.libraries.load(self.out, link=False) as (found, _):
            names = {name: text for name in found.actions for text in labels
                     if name.endswith(f" {text}")}
        for obj in bpy.data.objects:
            for track in list(obj.animation_data.nla_tracks if obj.animation_data else ()):
                if track.name in labels:
                    obj.animation_data.nla_tracks.remove(track)
        for name in names:
            if name in bpy.data.actions:
                bpy.data.actions.remove(bpy.data.actions[name])
        with bpy.data.libraries.load(self.out, link=False) as (_, loaded):
            loaded.actions = list(names)
        ensure_physics_rig(source)
        order = sorted(zip(names, loaded.actions), key=lambda pair: labels.index(names[pair[0]]))
        for name, action in order:
            owner = bpy.data.objects.get(action.slots[0].name_display)
            if owner is None:
                bpy.data.actions.remove(action)
                continue
            animation = owner.animation_data_create()
            animation.action = None
            track = animation.nla_tracks.new()
            track.name = names[name]
            strip = track.strips.new(action.name, int(action.frame_range[0]), action)
            strip.action_slot = action.slots[0]
            track.mute = names[name] != labels[0]
        return labels

    def _clean(self):
        shutil.rmtree(self.folder, ignore_errors=True)

