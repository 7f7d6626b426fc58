"""A bake spread over timer ticks, so that Blender's interface stays responsive while it runs.

``ModalBake`` drives the bake's step generator (addon/bake.py ``bake_steps``, the code of the
synchronous bake) a short slice per ``tick``: bpy is only touched on the main thread, inside
``tick``; the offloaded work (the MuJoCo world's compile, the stepping, the report's and the
keys' numpy work) runs in a worker thread, and the frames the stepping asks for are read on
the main thread, a few per tick (``MainThreadFrames``). One bake runs at a time: ``running()``
is it (the panel draws its progress); a file load or save, an undo and ``unregister``
cancel it.

A cancel is immediate: the generator is closed at its yield, so its ``with`` blocks put
back what the bake changed for reading (frame, muted tracks, evaluability) and its
transaction (addon/bake_transaction.py) undoes the keys written so far, as for a failed bake;
the worker, which touches no bpy, is left to stop at its next frame request or progress
report.
"""

import re
import threading
import time

import bpy
from bpy.app.handlers import persistent

from ..physics import RagdollError
from .bake import bake_steps
from .bake_steps import PAUSE, WRITING, Offload

# Main-thread work per tick, s: Blender gets the rest of the time (timer TICK_INTERVAL_S).
TICK_BUDGET_S = 0.015
TICK_INTERVAL_S = 0.01
# Share of the progress bar the reading of the frames fills at least (a run that reads every
# frame before stepping reports 0.3 when it has read them all, see physics.bake_run).
READ_SHARE = 0.3
# How long unregister and a file load wait for a cancelled worker to stop, s.
WORKER_JOIN_S = 1.0
_FRAME_NUMBER = re.compile(r"frame (-?\d+)")
_state = {"bake": None}


class BakeCancelled(Exception):
    """Raised in the worker when its bake was cancelled (never reaches the user)."""


def running():
    """The ModalBake in progress, or None."""
    bake = _state["bake"]
    return bake if bake is not None and not bake.finished else None


class _Job:
    """An offloaded call running in a daemon thread (it must never block Blender's exit)."""

    def __init__(self, offload, args):
        self.value = self.error = None
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, args=(offload, args), daemon=True,
                                       name="ragdoll-bake")
        self.thread.start()

    def _run(self, offload, args):
        try:
            self.value = offload.run(args)
        except BaseException as error:  # noqa: BLE001 - handed back to the generator
            self.error = error
        finally:
            self.done.set()


class MainThreadFrames:
    """A frame source (physics.bake_run) whose ``read``, called from the worker, is served
    on the main thread by ``serve``, one frame at a time until a tick's deadline.

    Args:
        reader: the bake's addon.frame_reader.FrameReader.
        cancelled: threading.Event set when the bake is cancelled.
    """

    def __init__(self, reader, cancelled):
        self.reader, self.cancelled = reader, cancelled
        self.count = len(reader.frames)
        self.read_count = 0
        self._wanted = None
        self._served = threading.Event()
        self._lock = threading.Lock()

    def read(self, start, stop):
        """(worker) Have the frame indices ``start`` to ``stop`` - 1 read; waits for them."""
        with self._lock:
            self._served.clear()
            self._wanted = [start, stop]
        while not self._served.wait(0.05):
            if self.cancelled.is_set():
                raise BakeCancelled()
        if self.cancelled.is_set():
            raise BakeCancelled()

    @property
    def waiting(self):
        """Whether the worker waits for frames."""
        return self._wanted is not None

    def serve(self, deadline):
        """(main thread) Read the frames asked for until ``deadline`` (perf_counter s)."""
        with self._lock:
            wanted = self._wanted
            if wanted is None:
                return
            while wanted[0] < wanted[1] and time.perf_counter() < deadline:
                self.reader.read(wanted[0], wanted[0] + 1)
                wanted[0] += 1
                self.read_count = max(self.read_count, wanted[0])
            if wanted[0] >= wanted[1]:
                self._wanted = None
                self._served.set()

    def targets(self, character, start, stop):
        return self.reader.targets(character, start, stop)

    def characters(self):
        return self.reader.characters()

    def collider_poses(self):
        return self.reader.collider_poses()


class ModalBake:
    """One bake of ``sources`` driven tick by tick; see the module docstring.

    Args:
        sources, scene, frame_start, frame_end, configs: as addon.bake.bake_together.

    Attributes:
        fraction: progress 0..1, never decreasing; 1 when finished well.
        phase: what it does now ("reading frame 412 of 1000", "stepping", "writing keys").
        reports: the reports (as bake_together's) once finished well.
        error: the exception that ended it (a RagdollError for the user), or None.
        cancelled: whether it was cancelled (the file is as it was before).
        writing: whether it writes keys (or has written them).
        longest_tick_s: the longest main-thread time of one tick so far.
    """

    def __init__(self, sources, scene, frame_start=None, frame_end=None, configs=None):
        self.source_names = [source.name for source in sources]
        self.fraction, self.phase, self.detail = 0.0, "preparing", ""
        self.reports = self.error = None
        self.cancelled = self.finished = self.writing = False
        self.longest_tick_s = 0.0
        self.started = time.perf_counter()
        self._cancel = threading.Event()
        self._main = threading.current_thread()
        self._job = self._frames = None
        self._reply = self._thrown = None
        self._steps = bake_steps(list(sources), scene, frame_start, frame_end, configs,
                                 self._progress)

    def _progress(self, fraction, text):
        """The bake's progress callback, called from the worker (stepping) and the main
        thread (keys); a cancelled worker stops here."""
        if self._cancel.is_set() and threading.current_thread() is not self._main:
            raise BakeCancelled()
        self.fraction = max(self.fraction, min(float(fraction), 1.0))
        self.detail = text

    def seconds_left(self):
        """Estimated seconds to the end, or None while too early to tell."""
        elapsed = time.perf_counter() - self.started
        if self.fraction < 0.02 or elapsed < 0.5:
            return None
        return elapsed * (1.0 - self.fraction) / self.fraction

    def status_text(self):
        """The phase and the time left, e.g. "reading frame 412 of 1000, 3 s left"."""
        left = self.seconds_left()
        return self.phase + (f", {left:.0f} s left" if left is not None else "")

    def cancel(self):
        """Stop the bake and put the file back as it was (nothing once it has finished)."""
        if self.finished:
            return
        self._cancel.set()
        self.cancelled = self.finished = True
        self._steps.close()

    def join(self, timeout=WORKER_JOIN_S):
        """Wait up to ``timeout`` s for the worker of a cancelled bake to stop."""
        if self._job is not None:
            self._job.thread.join(timeout)

    def tick(self, budget_s=TICK_BUDGET_S):
        """Do up to ``budget_s`` of the bake's main-thread work; returns True once finished
        (well, with an error, or cancelled)."""
        begun = time.perf_counter()
        deadline = begun + budget_s
        try:
            while not self.finished and time.perf_counter() < deadline:
                if self._job is not None and not self._wait_job(deadline):
                    break
                self._advance()
        finally:
            self.longest_tick_s = max(self.longest_tick_s, time.perf_counter() - begun)
        if self.finished:
            _watch_files(False)
        return self.finished

    def _wait_job(self, deadline):
        """Serve the running job's frames; True once it is done (its result is the reply)."""
        if self._frames is not None:
            self._frames.serve(deadline)
            self._show_reading()
        if not self._job.done.is_set():
            return False
        job, self._job, self._frames = self._job, None, None
        self._reply, self._thrown = job.value, job.error
        return True

    def _show_reading(self):
        frames = self._frames
        if frames.waiting:
            self.phase = f"reading frame {min(frames.read_count + 1, frames.count)} of " \
                         f"{frames.count}"
            self.fraction = max(self.fraction, READ_SHARE * frames.read_count / frames.count)
        else:
            number = _FRAME_NUMBER.search(self.detail or "")
            self.phase = "stepping" + (f" frame {number[1]}" if number else "")

    def _advance(self):
        """Run the generator to its next yield and act on what it asks for."""
        reply, thrown = self._reply, self._thrown
        self._reply = self._thrown = None
        try:
            request = self._steps.throw(thrown) if thrown is not None else \
                self._steps.send(reply)
        except StopIteration as stop:
            self.reports, self.fraction, self.phase = stop.value, 1.0, "done"
            self.finished = True
            return
        except Exception as error:  # noqa: BLE001 - the operator reports it
            self.error, self.finished = error, True
            return
        if request is WRITING:
            self.writing, self.phase = True, "writing keys"
        elif isinstance(request, Offload):
            args = request.args
            if request.reads is not None:
                self._frames = MainThreadFrames(request.reads, self._cancel)
                args = tuple(self._frames if arg is request.reads else arg for arg in args)
            elif not self.writing:
                self.phase = "preparing" if self.fraction == 0 else "measuring"
            self._job = _Job(request, args)
        elif request is not PAUSE:
            raise TypeError(f"a bake step yielded {request!r}")


def start(sources, scene, frame_start=None, frame_end=None, configs=None):
    """Begin a ModalBake of ``sources`` (the one running bake); see ``running``.

    Raises:
        RagdollError: another bake is running.
    """
    require_idle()
    _state["bake"] = ModalBake(sources, scene, frame_start, frame_end, configs)
    _watch_files(True)
    return _state["bake"]


def require_idle():
    """Raise RagdollError while a bake runs (one bake at a time)."""
    current = running()
    if current is not None:
        raise RagdollError(f"A bake of {', '.join(current.source_names)} is running: wait for "
                           "it, or cancel it (Esc, or Cancel in the Ragdoll panel)")


def cancel_running(wait=True):
    """Cancel the running bake, if any."""
    bake = running()
    if bake is None:
        return
    bake.cancel()
    if wait:
        bake.join()


@persistent
def on_file_change(*_args):
    """A file load, an undo or a redo (Edit menu) replaces the data the bake holds, and a
    save would write what the bake changed for reading (muted tracks, the frame): the bake
    ends first, while that data is still valid."""
    cancel_running()


def _handler_lists():
    handlers = bpy.app.handlers
    return handlers.load_pre, handlers.undo_pre, handlers.redo_pre, handlers.save_pre


def _watch_files(watching):
    """Add ``on_file_change`` to the file handlers while a bake runs, remove it after. It is
    never there otherwise: a command-line bake runs no Python in a save (a Ctrl+C during the
    save would land in the handler, where Blender prints it and saves on)."""
    for handlers in _handler_lists():
        while not watching and on_file_change in handlers:
            handlers.remove(on_file_change)
        if watching and on_file_change not in handlers:
            handlers.append(on_file_change)



def unregister():
    cancel_running()
    _state["bake"] = None
    _watch_files(False)
