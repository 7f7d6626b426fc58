"""Output files that are whole or absent, written by one process at a time, never an input.

Every command and the MJCF export write through ``OutputFiles``: each output is written to a
hidden temporary file beside it (``.NAME.XXXXXXXX.tmp.EXT``: unique, so it is never another
file), and all outputs are renamed into place together at the end, all or none. Temporary
files are removed on any error, KeyboardInterrupt included; a process killed outright
(SIGKILL) leaves only such hidden files, never one that looks like a finished output.
"""

import contextlib
import errno
import ntpath
import os
import re
import shutil
import signal
import tempfile
import time
import unicodedata

try:
    import fcntl
except ImportError:  # Windows: outputs are not locked.
    fcntl = None

from ..physics import RagdollError

# Below this many free bytes in the output's folder a failed write is reported as disk full.
# Blender 5.3 removes what a failed save wrote and says only "Failed to write blendfile",
# leaving ~100 KB free on a disk that could not take a 300 KB file: 1 MiB catches that.
DISK_FULL_BYTES = 1024 * 1024
# A file name longer than this (in UTF-8 bytes) leaves no room for the suffixes a command adds
# (``_sweep_v1000.json``) under the 255-byte limit of most file systems.
MAX_NAME_BYTES = 200


def same_file(a, b):
    """Whether the paths ``a`` and ``b`` name one file (symlinks, relative paths and hard
    links included)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def file_name_problem(name):
    """Why ``name`` is not a plain file name (one that names a file inside the folder it is
    joined to, on every system), or None when it is one."""
    if not name:
        return "it is empty"
    if name in (".", ".."):
        return f"'{name}' is a folder, not a file name"
    if os.path.isabs(name) or ntpath.isabs(name):
        return "it is an absolute path"
    if "/" in name or "\\" in name:
        return "it has a path separator (/ or \\)"
    drive = ntpath.splitdrive(name)[0]
    if drive:
        return f"it starts with a drive ({drive}), which Windows reads as a path"
    control = next((c for c in name if unicodedata.category(c) == "Cc"), None)
    if control is not None:
        return f"it has a control character (U+{ord(control):04X})"
    if len(name.encode("utf-8", "surrogatepass")) > MAX_NAME_BYTES:
        return f"it is longer than {MAX_NAME_BYTES} bytes"
    return None


def inside_folder(path, folder):
    """Whether ``path`` resolves (symlinks followed, as far as they exist) to a place inside
    ``folder`` (resolved the same way)."""
    root = os.path.realpath(folder)
    resolved = os.path.realpath(path)
    return resolved != root and os.path.commonpath([root, resolved]) == root


def find_clash(inputs, outputs):
    """The first ``(output, other)`` of the ``(label, path)`` pairs where an output is one of
    the inputs or another output; None when every output is a file of its own."""
    for index, output in enumerate(outputs):
        for other in list(inputs) + list(outputs[:index]):
            if same_file(output[1], other[1]):
                return output, other
    return None


def cannot_write(path, detail, code=None):
    """RagdollError for a failed write of ``path``, saying "disk full" when the error's errno
    ``code`` is ENOSPC, or when there is none (Blender's save) and the message or the free
    space says so."""
    folder = os.path.dirname(os.path.abspath(path))
    try:
        nearly_full = shutil.disk_usage(folder).free < DISK_FULL_BYTES
    except OSError:
        nearly_full = False
    if code == errno.ENOSPC or (code is None and (nearly_full or "No space left" in detail)):
        detail = "disk full: free some space or write elsewhere"
    return RagdollError(f"Cannot write '{path}': {detail}")


class OutputFiles:
    """Context manager that locks the outputs ``paths`` against other processes, hands out
    temporary files for them, and ``commit`` moves them all into place.

    Leaving the context without a commit (an error, an interrupt) removes every temporary
    file and keeps the outputs as they were. ``writer`` names this command in the message a
    second process gets while it writes.
    """

    def __init__(self, paths, writer):
        self.paths = [os.path.abspath(path) for path in paths]
        self.writer = writer
        self._temporary = {}
        self._locks = []

    def __enter__(self):
        with _signals_held():
            try:
                for path in sorted(set(self.paths)):
                    self._locks.append(_lock(path, self.writer))
            except BaseException:
                self._release()
                raise
        return self

    def __exit__(self, *exc_info):
        with _signals_held():
            self._release()

    def write(self, path, write):
        """Call ``write(temporary_path)`` for the output ``path``; an OSError becomes a
        RagdollError that names ``path``. Returns the temporary path."""
        path = os.path.abspath(path)
        folder, name = os.path.split(path)
        extension = os.path.splitext(name)[1]
        with _signals_held():
            try:
                handle, temporary = tempfile.mkstemp(dir=folder, prefix=f".{name}.",
                                                     suffix=f".tmp{extension}")
                os.close(handle)
            except OSError as error:
                raise cannot_write(path, error.strerror, error.errno) from None
            self._temporary[path] = temporary
        try:
            write(temporary)
        except OSError as error:
            raise cannot_write(path, error.strerror or str(error), error.errno) from None
        return temporary

    def commit(self):
        """Move every written temporary file onto its output: all of them or none (a failure
        puts back the files that were there before; SIGINT and SIGTERM wait until the end)."""
        missing = [path for path in self.paths if path not in self._temporary]
        if missing:
            raise ValueError(f"OutputFiles.commit: nothing was written for {missing}")
        moved = []
        with _signals_held():
            try:
                for path in self.paths:
                    os.chmod(self._temporary[path], _mode_for(path))
                    moved.append([path, _keep_aside(path), False])
                    os.replace(self._temporary[path], path)
                    del self._temporary[path]
                    moved[-1][2] = True
            except OSError as error:
                for moved_path, backup, replaced in reversed(moved):
                    if backup is not None:
                        os.replace(backup, moved_path)
                    elif replaced:
                        _remove(moved_path)
                raise cannot_write(path, error.strerror or str(error), error.errno) from None
            for _, backup, _ in moved:
                if backup is not None:
                    _remove(backup)

    def _release(self):
        for temporary in self._temporary.values():
            # Blender saves to "<path>@" and renames it; a ".blend1" is its backup copy.
            for leftover in (temporary, temporary + "@", temporary + "1"):
                _remove(leftover)
        self._temporary.clear()
        while self._locks:
            lock_path, handle = self._locks.pop()
            if handle is not None:
                _remove(lock_path)
                os.close(handle)


def _mode_for(path):
    """The permissions of the file ``path`` if there is one, else those of a new file."""
    try:
        return os.stat(path).st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def _keep_aside(path):
    """A hard link (else a renamed copy) of the existing file or symlink ``path``, to put
    back if the commit fails; None when there is none (or a folder is in the way)."""
    if not os.path.lexists(path) or (os.path.isdir(path) and not os.path.islink(path)):
        return None
    folder, name = os.path.split(path)
    backup = os.path.join(folder, f".{name}.{os.getpid()}.old")
    _remove(backup)
    try:
        os.link(path, backup, follow_symlinks=False)
    except OSError:
        os.replace(path, backup)
    return backup


def _holder(handle, wait_s=0.2):
    """Who holds the lock file open as ``handle``, as it wrote itself there ("bake (process
    N)"), or "process". The holder writes its name just after it takes the lock, so a name
    still empty is read again for up to ``wait_s`` seconds."""
    deadline = time.monotonic() + wait_s
    while True:
        holder = os.pread(handle, 200, 0).decode("utf-8", "replace").strip()
        if holder or time.monotonic() >= deadline:
            return holder or "process"
        time.sleep(0.005)


def _lock(path, writer):
    """Take the lock file ``.NAME.lock`` beside ``path`` without waiting; returns
    ``(lock_path, handle)``, or ``(None, None)`` where there is no flock (Windows)."""
    folder, name = os.path.split(path)
    lock_path = os.path.join(folder, f".{name}.lock")
    if fcntl is None:
        return None, None
    while True:
        handle = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            holder = _holder(handle)
            os.close(handle)
            if error.errno not in (errno.EAGAIN, errno.EACCES):
                raise cannot_write(path, f"cannot lock it ({error.strerror})",
                                   error.errno) from None
            raise RagdollError(f"another {holder} is writing '{path}': wait for it to finish "
                               "or choose another output") from None
        try:
            current = os.stat(lock_path)
        except FileNotFoundError:
            current = None
        if current is not None and os.path.samestat(os.fstat(handle), current):
            os.ftruncate(handle, 0)
            os.write(handle, f"{writer} (process {os.getpid()})".encode())
            _remove_stale_temporaries(folder, name)
            return lock_path, handle
        # The holder finished and removed the lock file between our open and our flock.
        os.close(handle)


def _remove_stale_temporaries(folder, name):
    """Remove the temporary files of ``name`` that a killed process left behind (called with
    the lock held: no live process writes them)."""
    extension = re.escape(os.path.splitext(name)[1])
    stale = re.compile(rf"\.{re.escape(name)}\.[a-z0-9_]{{8}}\.tmp{extension}(@|1)?")
    for entry in os.listdir(folder):
        if stale.fullmatch(entry):
            _remove(os.path.join(folder, entry))


def _remove(path):
    try:
        os.remove(path)
    except FileNotFoundError:
        pass


_SIGNALS = {signal.SIGINT, signal.SIGTERM}


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT and SIGTERM back (they arrive at the end) while files are being made,
    renamed or removed, so that an interrupt never leaves one untracked.

    Python runs signal handlers in the main thread whichever thread the signal reached (a
    thread mask would not do: numpy's and Blender's threads take it), so for the duration
    the handlers only note the signal, and it is raised again once they are put back.
    Outside the main thread, where handlers cannot change, nothing is held.
    """
    pending = []
    previous = {}
    try:
        for signum in _SIGNALS:
            previous[signum] = signal.signal(signum, lambda number, frame: pending.append(number))
    except ValueError:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        yield
        return
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for signum in pending:
            signal.raise_signal(signum)
