"""The command-line commands: bake, export-mjcf, render, plot."""

import argparse
import os
import signal
import sys
import traceback

import bpy

from ...physics import RagdollError
from ...physics.setting_tables import ALL_SETTINGS, ALL_SETTINGS_BY_NAME
from ..bake import REPORT_VERSION, bake_together
from ..contact_sheet import VIEWS
from ..export import export_mjcf
from ..feature_registry import blender_features
from ..physics_rig import find_physics_rig, ragdoll_sources
from ..report_json import strict_json
from ..safe_output import OutputFiles
from ..settings_io import write_setting
from ..summary import summary_line
from ..variants import MAX_VARIANTS_UNASKED, SweepUsageError
from .command_base import (UsageError, check_outputs, end_progress_line, open_scene,
                           progress_printer, save_blend, sha256)
from .options import BakeOptions, BatchOptions

SET_KEYS = [setting.name for setting in ALL_SETTINGS]
# The commands that open .blend files, and so need the extension registered.
SCENE_COMMANDS = ("bake", "batch", "export-mjcf", "render")


class Terminated(BaseException):
    """SIGTERM arrived (raised like KeyboardInterrupt, so that outputs are cleaned up)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def build_parser():
    parser = _Parser(prog="python -m active_ragdoll",
                     description="MuJoCo active ragdoll for Blender armatures.")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an unexpected error")
    debug = argparse.ArgumentParser(add_help=False)
    debug.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help=argparse.SUPPRESS)
    commands = parser.add_subparsers(dest="command", required=True)

    bake_cmd = commands.add_parser(
        "bake", parents=[debug],
        help="simulate armatures (in one shared world) and key the result")
    bake_cmd.add_argument("scene", help=".blend file to read (it is not modified)")
    bake_cmd.add_argument("--armature", action="append", default=[],
                          help="armature to bake; repeat it to bake several together in one "
                               "world (default: every armature of the scene)")
    bake_cmd.add_argument("--start", type=int, help="first frame (default: scene start)")
    bake_cmd.add_argument("--end", type=int, help="last frame (default: scene end)")
    bake_cmd.add_argument("--out", help="baked .blend to write (default: SCENE_baked.blend)")
    bake_cmd.add_argument("--report", help="JSON report to write")
    bake_cmd.add_argument("--bake-to", choices=("source", "physics"),
                          help="key the physics on the source armature as a 'Ragdoll' NLA "
                               "track (and on the physics rig), or on the physics rig only "
                               "(default: each armature's Bake To setting)")
    bake_cmd.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                          help=f"override a setting ({', '.join(SET_KEYS)})")
    for side in ("back", "front"):
        bake_cmd.add_argument(f"--get-up-{side}", metavar="ACTION",
                              help=f"the action to get up with after a fall onto the {side}, "
                                   "for this bake (written into the baked file; default: each "
                                   f"armature's Get Up From {side.title()} setting)")
    bake_cmd.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                          help="bake one variant per combination of the sweeps' values, in "
                               "parallel processes, into one .blend (NLA strips per variant)")
    for flag, setting in sweep_shorthands():
        bake_cmd.add_argument(flag, metavar="V1,V2,...", dest=_shorthand_dest(flag),
                              help=f"shorthand for --sweep {setting}=V1,V2,...")
    bake_cmd.add_argument("--jobs", type=int, default=None,
                          help="variants baked at once (default: one per core)")
    bake_cmd.add_argument("--yes", action="store_true",
                          help=f"bake a sweep of more than {MAX_VARIANTS_UNASKED} variants")
    add_cluster_options(bake_cmd, "bake the sweep's variants on this Dask cluster")

    batch = commands.add_parser(
        "batch", parents=[debug],
        help="bake every job of a TOML file (scenes, settings, sweeps) into a folder, "
             "skipping jobs whose inputs did not change")
    batch.add_argument("jobs_file", metavar="JOBS.toml", help="the jobs ([[job]] tables)")
    batch.add_argument("--out", required=True, metavar="DIR",
                       help="folder of the outputs and their manifest.json")
    batch.add_argument("--jobs", type=int, default=None,
                       help="variants baked at once (default: one per core)")
    batch.add_argument("--yes", action="store_true",
                       help=f"bake a job whose sweep makes more than {MAX_VARIANTS_UNASKED} "
                            "variants")
    add_cluster_options(batch, "bake the variants on this Dask cluster")

    export = commands.add_parser("export-mjcf", parents=[debug],
                                 help="write the ragdoll as MuJoCo MJCF XML")
    export.add_argument("scene")
    export.add_argument("--armature", action="append", default=[],
                        help="armature to export; repeat it for one world of several "
                             "(default: every armature of the scene)")
    export.add_argument("--out", required=True, help="XML file to write")

    render = commands.add_parser(
        "render", parents=[debug],
        help="contact sheet of the animation (top) and the baked ragdoll (bottom)")
    render.add_argument("scene", help="a baked .blend (see bake --out)")
    render.add_argument("--armature")
    render.add_argument("--frames", help="comma-separated frames (default: 6 across the range)")
    render.add_argument("--out", required=True, help="PNG file to write")
    render.add_argument("--view", choices=VIEWS, default="three-quarter",
                        help="camera: beside, in front and above (default), or level from the "
                             "side, which shows the feet against stairs and ground")

    plot = commands.add_parser(
        "plot", parents=[debug],
        help="tracking error, root height and COM support over time, one curve per report")
    plot.add_argument("reports", nargs="+", metavar="REPORT.json",
                      help="bake reports (bake --report)")
    plot.add_argument("--out", required=True, help="PNG file to write")
    plot.add_argument("--label", action="append", default=[],
                      help="legend text, once per report in order (default: file name, load)")
    plot.add_argument("--size", default="1200x900", metavar="WxH",
                      help="picture size in pixels (default 1200x900)")
    return parser


def add_cluster_options(command, help_text):
    """--scheduler and the TLS files of a Dask cluster (see cluster.parse_scheduler)."""
    command.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                         help=f"{help_text} (tcp://HOST:PORT, or tls://HOST:PORT with the "
                              "TLS files below or Dask's distributed.comm.tls config)")
    command.add_argument("--tls-ca-file", metavar="CA.pem",
                         help="the CA certificate that signed the cluster's certificates")
    command.add_argument("--tls-cert", metavar="CERT.pem",
                         help="this client's certificate, signed by that CA")
    command.add_argument("--tls-key", metavar="KEY.pem",
                         help="this client's private key (unless it is in --tls-cert)")


def pick_scheduler(args):
    """``args.scheduler`` with its TLS files as a cluster.Scheduler, or None; a bad
    combination is a UsageError."""
    from .cluster import parse_scheduler

    try:
        return parse_scheduler(args.scheduler, args.tls_ca_file, args.tls_cert, args.tls_key)
    except ValueError as error:
        raise UsageError(str(error)) from None


def run(argv, register=None):
    """Run one command; returns the process exit status: 0 ok, 1 failed, 2 bad usage,
    130 interrupted (SIGINT, Ctrl-C), 143 terminated (SIGTERM).

    ``register`` registers the extension in this process (the entry point hands over the
    root package's: nothing in ``addon`` imports above itself); it is called before a
    command that opens a scene, unless the extension is registered already.
    """
    debug = "--debug" in argv
    previous = _raise_on_sigterm()
    try:
        args = build_parser().parse_args(argv)
        debug = args.debug
        if (register is not None and args.command in SCENE_COMMANDS
                and not hasattr(bpy.types.Object, "active_ragdoll")):
            register()
        return {"bake": _bake, "batch": _batch, "export-mjcf": _export, "render": _render,
                "plot": _plot}[args.command](args)
    except (UsageError, SweepUsageError) as error:
        return _fail(f"{error} (see --help)", 2)
    except RagdollError as error:
        return _fail(error, 1)
    except KeyboardInterrupt:
        return _fail("interrupted", 130)
    except Terminated:
        return _fail("terminated", 143)
    except Exception as error:
        if debug:
            end_progress_line()
            traceback.print_exc()
            return 1
        return _fail(f"{type(error).__name__}: {error}", 1)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _fail(message, status):
    end_progress_line()
    print(f"error: {message}", file=sys.stderr)
    return status


def _raise_on_sigterm():
    """Make SIGTERM raise Terminated (main thread only); returns the handler it replaced."""
    def terminate(signum, frame):
        raise Terminated()
    try:
        return signal.signal(signal.SIGTERM, terminate)
    except ValueError:
        return None


def pick_armatures(scene, names):
    """The armatures named ``names`` (each once), or every ragdoll armature of the scene."""
    if not names:
        armatures = ragdoll_sources(scene)
        if not armatures:
            raise RagdollError("The scene has no armature to ragdoll")
        return armatures
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise UsageError(f"--armature {', '.join(twice)} is given more than once")
    return [pick_armature(scene, name) for name in names]


def pick_armature(scene, name):
    """The armature named ``name``, or the scene's only animated armature."""
    armatures = ragdoll_sources(scene)
    if name:
        obj = bpy.data.objects.get(name)
        if obj is None or obj.type != "ARMATURE":
            listed = ", ".join(a.name for a in armatures) or "none"
            raise RagdollError(f"No armature named '{name}' in the scene; armatures: {listed}")
        return obj
    if not armatures:
        raise RagdollError("The scene has no armature to ragdoll")
    if len(armatures) > 1:
        listed = ", ".join(a.name for a in armatures)
        raise UsageError(f"The scene has several armatures ({listed}): choose one with --armature")
    return armatures[0]


def pick_get_up_actions(options):
    """{world property: action} of the bake's --get-up-back/--get-up-front (in the open file);
    an unknown action name is a UsageError listing the file's actions."""
    picked = {}
    for side, name in (("back", options.get_up_back), ("front", options.get_up_front)):
        if name is None:
            continue
        action = bpy.data.actions.get(name)
        if action is None:
            listed = ", ".join(sorted(action.name for action in bpy.data.actions)) or "none"
            raise UsageError(f"--get-up-{side}: no action named '{name}' in the file; "
                             f"actions: {listed}")
        picked[f"get_up_{side}_action"] = action
    return picked


def _parse_sets(pairs):
    """{setting name: value} from KEY=VALUE strings, checked by the settings' declarations;
    any bad one is a UsageError."""
    values = {}
    for pair in pairs:
        key, separator, text = (part.strip() for part in pair.partition("="))
        if not separator:
            raise UsageError(f"--set takes KEY=VALUE, got '{pair}'")
        setting = ALL_SETTINGS_BY_NAME.get(key)
        if setting is None:
            raise UsageError(f"Unknown setting '{key}'; known settings: {', '.join(SET_KEYS)}")
        try:
            values[key] = setting.parse(text)
        except RagdollError as error:
            raise UsageError(str(error)) from None
    return values


def sweep_shorthands():
    """(flag, setting name) of every feature's sweep shorthand (BlenderFeature)."""
    return [pair for feature in blender_features() for pair in feature.sweep_shorthands]


def _shorthand_dest(flag):
    return "shorthand_" + flag.lstrip("-").replace("-", "_")


def bake_options(args):
    """The BakeOptions of the bake parser's ``args`` (each feature's shorthand, such as the
    load's mass, as one more sweep)."""
    sweeps = list(args.sweep)
    for flag, setting in sweep_shorthands():
        values = getattr(args, _shorthand_dest(flag))
        if values is not None:
            sweeps.append(f"{setting}={values}")
    return BakeOptions(
        scene=args.scene, armatures=tuple(args.armature), start=args.start, end=args.end,
        out=args.out, report=args.report, bake_to=args.bake_to, get_up_back=args.get_up_back,
        get_up_front=args.get_up_front, sweeps=tuple(sweeps), jobs=args.jobs, yes=args.yes,
        scheduler=pick_scheduler(args))


def _bake(args):
    overrides = _parse_sets(args.set)
    options = bake_options(args)
    if options.sweeps:
        from .sweep import sweep_bake

        return sweep_bake(options, overrides)
    return bake_once(options, overrides)


def bake_once(options, overrides):
    """One bake of ``options`` (a BakeOptions without sweeps) with the --set ``overrides``;
    returns the exit status."""
    if options.scheduler:
        raise UsageError("--scheduler bakes the variants of a sweep: add --sweep KEY=V1,V2,...")
    out = options.out or f"{os.path.splitext(options.scene)[0]}_baked.blend"
    outputs = [("--out", out)] + ([("--report", options.report)] if options.report else [])
    check_outputs([("the scene", options.scene)], outputs)
    if options.start is not None and options.end is not None and options.end <= options.start:
        raise UsageError(f"--end {options.end} must be after --start {options.start}")
    with OutputFiles([path for _, path in outputs], "bake") as files:
        scene = open_scene(options.scene)
        sources = pick_armatures(scene, list(options.armatures))
        get_up_actions = pick_get_up_actions(options)
        # --set writes into the armatures, so the saved file says what was baked.
        for source in sources:
            for name, value in overrides.items():
                write_setting(source, name, value)
            if options.bake_to:
                source.active_ragdoll.bake_to = options.bake_to.upper()
            for prop, action in get_up_actions.items():
                setattr(source.active_ragdoll.balance, prop, action)
        reports = bake_together(sources, scene, options.start, options.end,
                                progress=progress_printer("bake"))
        saved = files.write(out, lambda path: save_blend(path, out))
        for report in reports:
            report["output_blend"] = os.path.abspath(out)
        if options.report:
            checksum = sha256(saved)
            for report in reports:
                report["output_blend_sha256"] = checksum
            content = reports[0] if len(reports) == 1 else {
                "version": REPORT_VERSION, "armatures": [r["armature"] for r in reports],
                "characters": reports}

            def write_report(path):
                with open(path, "w", encoding="utf-8") as stream:
                    stream.write(strict_json(content, indent=1))
            files.write(options.report, write_report)
        files.commit()
    for report in reports:
        print(summary_line(report))
    print(f"wrote {out}" + (f" and {options.report}" if options.report else ""))
    return 0


def _batch(args):
    from .batch import run_batch

    return run_batch(BatchOptions(jobs_file=args.jobs_file, out=args.out, jobs=args.jobs,
                                  yes=args.yes, scheduler=pick_scheduler(args)))


def _export(args):
    check_outputs([("the scene", args.scene)], [("--out", args.out)])
    scene = open_scene(args.scene)
    export_mjcf(pick_armatures(scene, args.armature), scene, args.out)
    print(f"wrote {args.out}")
    return 0


def _render(args):
    from ..contact_sheet import default_frames, render_contact_sheet

    check_outputs([("the scene", args.scene)], [("--out", args.out)])
    scene = open_scene(args.scene)
    source = pick_armature(scene, args.armature)
    rig = find_physics_rig(source)
    if rig is None or not (rig.animation_data and rig.animation_data.action):
        raise RagdollError(f"'{args.scene}' has no baked ragdoll of '{source.name}': "
                           "bake it first (bake --out BAKED.blend)")
    first, last = (int(round(f)) for f in rig.animation_data.action.frame_range)
    if args.frames:
        try:
            frames = [int(text) for text in args.frames.split(",") if text.strip()]
        except ValueError:
            raise UsageError(f"--frames takes comma-separated frame numbers, got '{args.frames}'") \
                from None
        if not frames:
            raise UsageError(f"--frames names no frame: '{args.frames}'")
    else:
        frames = default_frames(first, last)
    for frame in frames:
        if not first <= frame <= last:
            raise UsageError(f"Frame {frame} is outside the baked range {first}-{last}")
    companions = [(other, find_physics_rig(other)) for other in ragdoll_sources(scene)
                  if other is not source and find_physics_rig(other) is not None]
    with OutputFiles([args.out], "render") as files:
        files.write(args.out, lambda path: render_contact_sheet(
            scene, source, rig, frames, path, companions=companions, view=args.view))
        files.commit()
    shown = "".join(f", with '{other.name}'" for other, _ in companions)
    print(f"wrote {args.out} (top: animation, bottom: ragdoll{shown}; frames "
          f"{', '.join(map(str, frames))})")
    return 0


def _parse_size(text):
    """(width, height) pixels from 'WxH', each 200 to 8000."""
    width, separator, height = text.lower().partition("x")
    try:
        size = (int(width), int(height))
    except ValueError:
        size = None
    if not separator or size is None or not all(200 <= side <= 8000 for side in size):
        raise UsageError(f"--size takes WxH in pixels, each 200 to 8000, got '{text}'")
    return size


def _plot(args):
    from .plot import default_label, plot_reports, read_report

    size = _parse_size(args.size)
    check_outputs([(f"report {index + 1}", path) for index, path in enumerate(args.reports)],
                   [("--out", args.out)])
    files = [(path, read_report(path)) for path in args.reports]
    reports = [report for _, found in files for report in found]
    if args.label and len(args.label) != len(reports):
        raise UsageError(f"--label was given {len(args.label)} times for {len(reports)} "
                         "reports (a shared-world report holds one per armature): give one "
                         "per report or none")
    labels = args.label or [
        default_label(path, report, shared=len({r.get("armature") for r in found}) > 1)
        for path, found in files for report in found]
    with OutputFiles([args.out], "plot") as outputs:
        outputs.write(args.out, lambda path: plot_reports(reports, labels, path, size))
        outputs.commit()
    print(f"wrote {args.out} ({size[0]}x{size[1]}: {len(reports)} report"
          f"{'s' if len(reports) > 1 else ''})")
    return 0
