"""The hooks a feature of a character offers the core: the base classes every feature extends.

In the style of dm_control's entities, a feature (a load it can grab and carry, a ball
thrown at it, the weak balance that lets it fall, foot placement, air drag) is one object
that

- adds itself to the MjSpec before the model is compiled (``add_to_spec``);
- finds its parts in the compiled model (``attach``);
- says whether a bake must step frame by frame for it (``interactive``);
- changes the whole range's animated targets before the run (``adapt_targets``), one frame
  at a time in live preview (``adapt_frame``), and again for a frame whose animation was
  moved (``moved_targets``);
- scales the joints' gains when the core writes them (``scale_gains``);
- names the geoms that may hit the character (``hitters``) and says whether they are
  moving now (``hitting``);
- changes the targets and the state before each animation frame (``before_frame``);
- may watch every physics step of the frame (``substep_watcher``), and set joint torques
  for the next step there;
- looks at the frame once it is stepped (``after_frame``);
- records what it needs frame by frame and reports it (``recorder``), changes the targets
  the report measures against (``reported_targets``) and warns (``warnings``).

Every hook has a default that does nothing, so a feature implements only what it needs.
The core (physics.simulation, physics.bake_run) calls the hooks on its list of features,
in the order of physics.feature_registry, and knows none by name; a feature finds another
with ``simulation.feature(kind)``. Each built-in feature lives in a folder of its own
(physics/load/, physics/ball/, ...); docs/DESIGN.md, "How to add a feature".
"""

from dataclasses import dataclass


class BuildContext:
    """What the features of every character share while one world is built.

    Attributes:
        balls: how many balls the world has so far (each is parked in its own place).
    """

    def __init__(self):
        self.balls = 0


class Feature:
    """A feature of one character; see the module docstring for the hooks."""

    interactive = False
    adapts_targets = False
    # What the hands hold (an object with ``held``, ``body`` and ``carried_mass_kg``), for
    # the core's support and measures (Simulation.hold); None for a feature that holds none.
    hold = None

    def add_to_spec(self, spec, layout, prefix, context):
        """Add bodies, geoms, equalities or options to the world's MjSpec (before compile).

        Args:
            spec: the world's mujoco.MjSpec, with every character's bodies already in it.
            layout: the character's physics.layout.BodyLayout.
            prefix: the character's name prefix.
            context: the world's BuildContext.
        """

    def attach(self, simulation):
        """Find this feature's parts in the compiled model of ``simulation``."""

    def adapt_targets(self, simulation, world, frames):
        """Change the animated bone world frames (F, n, 4, 4) at ``frames`` (F,) of the whole
        range before the run (only when ``adapts_targets``); returns them, changed."""
        return world

    def adapt_frame(self, simulation, frame, world, continuing, keep=True):
        """Change frame ``frame``'s animated bone world frames ``world`` (n, 4, 4) in place,
        one frame at a time for live preview (only when ``adapts_targets``); ``continuing``:
        the frame follows the one just stepped (else it was jumped to). With ``keep`` False
        the frame is read ahead of the one just adapted (a moving start): it follows on from
        that one, and nothing of it is kept."""

    def moved_targets(self, simulation, move):
        """(target, next target) of the frame about to be stepped when the animation is
        moved rigidly by ``move`` (4, 4) (to where the character stands after a fall), adapted
        again where it now is; None when this feature does not adapt it
        (Simulation.moved_targets)."""
        return None

    def scale_gains(self, simulation, gain, damping):
        """Scale the joints' gain and damping multipliers, (nb-1,) each, in place, while the
        core writes the gains (Simulation.apply_gains)."""

    def hitters(self, simulation):
        """Geom ids of this feature that may hit a character (a thrown ball)."""
        return []

    def hitting(self, simulation):
        """Whether this feature's hitters are in flight now (a hit must be watched)."""
        return False

    def before_frame(self, simulation, target, next_target, inputs):
        """Act before the next frame is stepped; returns (target, next_target), changed or not.

        Args:
            simulation: the character's Simulation (its state is the frame just done).
            target, next_target: one-frame TargetPoses the frame tracks from and to.
            inputs: this frame's animated inputs, {name: value} (a load's ``grab`` switch;
                the Blender side reads them, BlenderFeature.frame_inputs).
        """
        return target, next_target

    def substep_watcher(self, simulation):
        """A callable to run after every physics step of the coming frame, or None."""
        return None

    def after_frame(self, simulation):
        """Look at the frame that was just stepped."""

    def recorder(self, simulation, frames):
        """A Recorder of this feature over ``frames`` (F,), or None when it records nothing."""
        return None

    def reported_targets(self, simulation, targets, frames):
        """The many-frame TargetPose the report measures against (the animation as the
        feature moved it), from ``targets`` at ``frames`` (F,)."""
        return targets

    def warnings(self, simulation, frames, report):
        """Warnings of a finished run over ``frames`` (F,), given the character's ``report``."""
        return []


class Recorder:
    """Records one feature frame by frame during a bake and reports it."""

    name = ""

    def record(self, index, world):
        """Record the state at frame ``index``; ``world`` is the character's (F, n, 4, 4)
        animated bone world frames, for measures against the animation."""

    def report(self, inputs):
        """The report's part of this feature (JSON-ready, raw arrays allowed for the keys).

        Args:
            inputs: {name: (F,) the animation's value at each frame} of the animated inputs.
        """
        return {}


@dataclass(frozen=True)
class FeatureKind:
    """One feature as the registry lists it (physics.feature_registry), declared in its own
    folder's ``__init__.py`` as ``FEATURE``.

    Attributes:
        name: the feature's name: its folder, its settings' group (in Blender,
            ``object.active_ragdoll.<name>``) and its section of docs/SETTINGS.md.
        settings: its settings table (physics.settings.Setting rows: numbers, switches and
            choices).
        report: callable(simulation, log, targets, frames) -> {report key: section}, run for
            every character with or without the feature (the feet's figures, the falls), or
            None.
        warnings: callable(report) -> [str], run on every character's finished report
            (the feet: an animation that stands above its floor), or None.
        build: callable({setting name: checked value}) -> list of Feature, for a feature
            made from its settings alone (drag, wind); None where its Blender package makes
            them from more than settings (an object, actions).
        needs: (capability, ((role, side), ...)) of what only a humanoid with those bodies
            can do (the load's posture leans the spine; foot IK needs both legs down to the
            feet): the report's ``features`` and the Bone Roles panel say whether a rig has
            them (physics.recognition).
    """

    name: str
    settings: tuple = ()
    report: object = None
    warnings: object = None
    build: object = None
    needs: tuple = ()
