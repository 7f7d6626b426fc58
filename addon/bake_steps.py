"""Steps of a bake: Blender-side code written as a generator, so that one driver runs it at
once (``run_inline``: scripts, the command line) and another spreads it over a modal
operator's timer ticks (addon/modal_bake.py) with the same code and the same result.

A step generator runs on the main thread (it alone touches bpy) and yields:

- ``Offload(function, *args)``: work that touches no bpy (numpy, MuJoCo); the driver sends
  back its result, or throws its exception in at the yield. ``reads`` names a frame source
  among the arguments (physics.bake_run) whose ``read`` must still run on the main thread.
- ``PAUSE``: the main thread may give Blender its turn here (a short slice ends).
- ``WRITING``: from here on the bake writes keys into the file (the phase the modal bake
  shows); a generator closed after it undoes them through its transaction.
"""

PAUSE = "pause"
WRITING = "writing"


class Offload:
    """A call that may run off the main thread: ``function(*args)``.

    Args:
        reads: the frame source among ``args`` whose ``read`` touches bpy, or None.
    """

    def __init__(self, function, *args, reads=None):
        self.function, self.args, self.reads = function, args, reads

    def run(self, args=None):
        """Call it (with ``args`` in place of its own, e.g. a frame source served from the
        main thread)."""
        return self.function(*(self.args if args is None else args))


def run_inline(steps):
    """Drive a step generator to its end on this thread; returns its return value.

    Exceptions of an offloaded call are thrown into the generator where it yielded, so its
    ``with`` and ``finally`` blocks run as for a plain call.
    """
    value, error = None, None
    while True:
        try:
            request = steps.throw(error) if error is not None else steps.send(value)
        except StopIteration as stop:
            return stop.value
        value, error = None, None
        if isinstance(request, Offload):
            try:
                value = request.run()
            except Exception as raised:  # noqa: BLE001 - handed back to the generator
                error = raised
