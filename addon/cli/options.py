"""What the commands below the argparse layer are given: plain frozen option objects.

``commands.py`` turns the parsed command line into these; ``sweep`` and ``batch`` read only
them, so a script or a test can call them without building an argparse Namespace.
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class BakeOptions:
    """A ``bake``: the scene, what to bake of it, and, for a sweep, how to run the variants.

    Attributes:
        scene: the .blend file to read (never written).
        armatures: the armatures to bake (--armature); empty: every ragdoll armature.
        start, end: the frame range (--start/--end); None: the scene's.
        out: the baked .blend (--out); None: SCENE_baked.blend.
        report: the JSON report (--report), or for a sweep its summary; None: none, or
            OUT_sweep.json for a sweep.
        bake_to: "source" or "physics" (--bake-to); None: each armature's setting.
        get_up_back, get_up_front: action names (--get-up-back/--get-up-front), or None.
        sweeps: KEY=V1,V2,... strings (--sweep, and the features' shorthands as theirs).
        jobs: variants baked at once (--jobs); None: one per core.
        yes: bake a sweep of more than MAX_VARIANTS_UNASKED variants (--yes).
        scheduler: the cluster.Scheduler to bake the variants on, or None (a local pool).
    """

    scene: str
    armatures: tuple[str, ...] = ()
    start: int | None = None
    end: int | None = None
    out: str | None = None
    report: str | None = None
    bake_to: str | None = None
    get_up_back: str | None = None
    get_up_front: str | None = None
    sweeps: tuple[str, ...] = ()
    jobs: int | None = None
    yes: bool = False
    scheduler: object = None


@dataclass(frozen=True)
class BatchOptions:
    """A ``batch``: the jobs file, the output folder and how to run the variants.

    Attributes:
        jobs_file: the JOBS.toml to read.
        out: the folder of the outputs and their manifest.json.
        jobs: variants baked at once (--jobs); None: one per core.
        yes: bake a job whose sweep makes more than MAX_VARIANTS_UNASKED variants (--yes).
        scheduler: the cluster.Scheduler to bake the variants on, or None (a local pool).
    """

    jobs_file: str
    out: str
    jobs: int | None = None
    yes: bool = False
    scheduler: object = None
