"""``batch JOBS.toml --out DIR``: many bakes (each job a scene, its settings and sweeps) on
one pool, outputs under DIR with a manifest, jobs whose inputs did not change skipped.

A job's inputs are the scene file's content hash, its settings (armatures, range, ``set``,
``sweep``) and the extension's version; a job that failed, or whose outputs are gone, runs
again. A job fails alone (a missing scene, a field of the wrong type, a bad setting, a
variant that failed twice) and writes nothing; the others go on. A job's name is a folder
under DIR and the stem of its files: a name that is not a plain file name is refused before
anything bakes.

Each job's files are moved into DIR as soon as its last variant is baked, and the manifest
is rewritten (atomically) after each job, so an interrupted batch keeps its finished jobs
and the next run resumes from them. A baked variant's .blend waits in a temporary file, not
in memory, until the rest of its job is baked.
"""

import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
import tomllib

from ...physics import RagdollError
from ...physics.setting_tables import ALL_SETTINGS_BY_NAME
from ..bake import REPORT_VERSION
from ..report_json import strict_json
from ..safe_output import OutputFiles, file_name_problem, find_clash, inside_folder
from ..variants import (FOLDER_PREFIX, check_count, default_jobs, expand, label, run_local,
                       set_arguments, variant_count)
from .command_base import UsageError, end_progress_line
from .sweep import Progress, output_paths, print_table, write_sweep

MANIFEST = "manifest.json"
JOB_KEYS = {"name", "scene", "armatures", "start", "end", "set", "sweep"}
PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def extension_version():
    """The version in blender_manifest.toml."""
    with open(os.path.join(PACKAGE_ROOT, "blender_manifest.toml"), "rb") as stream:
        return tomllib.load(stream)["version"]


def read_jobs(path):
    """[job dict] of the JOBS file, each scene made absolute and each name defaulted to its
    scene's stem. A file that is not a list of jobs, a job name that is not a plain file name
    and two jobs of one name are UsageErrors; a job with a field missing or of the wrong type
    fails alone later (plan_job)."""
    if not os.path.isfile(path):
        raise RagdollError(f"Jobs file '{path}' does not exist")
    try:
        with open(path, "rb") as stream:
            content = tomllib.load(stream)
    except tomllib.TOMLDecodeError as error:
        raise UsageError(f"Jobs file '{path}' is not valid TOML: {error}") from None
    jobs = content.get("job")
    if not isinstance(jobs, list) or not jobs or not all(isinstance(j, dict) for j in jobs):
        raise UsageError(f"Jobs file '{path}' has no [[job]] tables: each job is a [[job]] "
                         "with at least scene = \"SCENE.blend\"")
    folder = os.path.dirname(os.path.abspath(path))
    for index, job in enumerate(jobs):
        named, scene = "name" in job, job.get("scene")
        if isinstance(scene, str) and scene:
            job["scene"] = os.path.join(folder, scene)
            job.setdefault("name", os.path.splitext(os.path.basename(scene))[0])
        name = job.get("name")
        problem = job_name_problem(name) if isinstance(name, str) else None
        if problem:
            given = "has the name" if named else "gets from its scene the name"
            raise UsageError(f"Job {index + 1} of '{path}' {given} {name!r}, which is not a plain "
                             f"file name: {problem}. A job's name is its folder under --out: "
                             "give it a name = \"...\" without / or \\, not . or ..")
    same = {}
    for job in jobs:
        if isinstance(job.get("name"), str):
            same.setdefault(job["name"].casefold(), []).append(job["name"])
    twice = [" / ".join(names) for names in same.values() if len(names) > 1]
    if twice:
        raise UsageError(f"Jobs file '{path}' has several jobs named {', '.join(twice)}: give "
                         "each job its own name = \"...\" (names that differ only in case are "
                         "one folder on Windows and macOS)")
    return jobs


def job_name_problem(name):
    """Why ``name`` cannot be a job's folder under --out, or None."""
    problem = file_name_problem(name)
    if problem is None and name.startswith("."):
        problem = "it starts with '.' (hidden, like the batch's own temporary files)"
    if problem is None and name.casefold() == MANIFEST:
        problem = "it is the name of the batch's manifest"
    return problem


def job_label(index, job):
    """How the summary names job ``index``: its name, or its place when it has none."""
    name = job.get("name")
    return name if isinstance(name, str) else f"job {index + 1}"


def _kind(value):
    """The type of a TOML value, in words."""
    kinds = ((bool, "true/false"), (int, "a whole number"), (float, "a number"), (str, "text"),
             (list, "a list"), (dict, "a table"))
    return next((text for kind, text in kinds if isinstance(value, kind)),
                f"a {type(value).__name__}")


def _wrong(field, expected, value):
    return RagdollError(f"{field} must be {expected}, got {value!r} ({_kind(value)})")


def _is_frame(value):
    return isinstance(value, int) and not isinstance(value, bool)


def check_fields(job):
    """RagdollError naming the first field of ``job`` that is unknown, missing or of the
    wrong type."""
    unknown = sorted(set(job) - JOB_KEYS)
    if unknown:
        raise RagdollError(f"unknown job key {', '.join(unknown)}; a job takes "
                           f"{', '.join(sorted(JOB_KEYS))}")
    if "scene" not in job:
        raise RagdollError("scene = \"SCENE.blend\" is missing")
    if not isinstance(job["scene"], str) or not job["scene"]:
        raise _wrong("scene", "the path of a .blend file (text)", job["scene"])
    if not isinstance(job.get("name"), str):
        raise _wrong("name", "text (a plain file name)", job.get("name"))
    armatures = job.get("armatures", [])
    if not isinstance(armatures, str) and not (
            isinstance(armatures, list) and all(isinstance(name, str) for name in armatures)):
        raise _wrong("armatures", "an armature name or a list of names (text)", armatures)
    for key in ("start", "end"):
        if key in job and not _is_frame(job[key]):
            raise _wrong(key, "a frame number (a whole number)", job[key])
    for key, form in (("set", "[job.set] key = value"), ("sweep", "[job.sweep] key = [values]")):
        if not isinstance(job.get(key, {}), dict):
            raise _wrong(key, f"a table ({form})", job[key])


def _setting(key, table):
    setting = ALL_SETTINGS_BY_NAME.get(key)
    if setting is None:
        raise RagdollError(f"unknown setting '{key}' in {table}: see docs/SETTINGS.md")
    return setting


def plan_job(job, confirmed=False):
    """(variants, whether it sweeps, common bake arguments) of a job; RagdollError names what
    is wrong. More than MAX_VARIANTS_UNASKED variants need ``confirmed`` (``--yes``), checked
    from the sweep's lengths before any variant is made."""
    check_fields(job)
    if not os.path.isfile(job["scene"]):
        raise RagdollError(f"Scene file '{job['scene']}' does not exist")
    overrides = {key: _setting(key, "set").check(value)
                 for key, value in job.get("set", {}).items()}
    sweep = {key: values if isinstance(values, list) else [values]
             for key, values in job.get("sweep", {}).items()}
    for key, values in sweep.items():
        _setting(key, "sweep")
        if not values:
            raise RagdollError(f"sweep {key} = [] has no values: give them as {key} = [V1, V2]")
    both = sorted(set(overrides) & set(sweep))
    if both:
        raise RagdollError(f"{', '.join(both)} is in both set and sweep: use one")
    check_count(variant_count(sweep.items()), confirmed)
    sweeps = [(key, [_setting(key, "sweep").check(value) for value in values])
              for key, values in sweep.items()]
    arguments = []
    armatures = job.get("armatures", [])
    for name in [armatures] if isinstance(armatures, str) else armatures:
        arguments += ["--armature", name]
    for key in ("start", "end"):
        if key in job:
            arguments += [f"--{key}", str(job[key])]
    return expand(sweeps), bool(sweeps), arguments + set_arguments(overrides)


def inputs_hash(job, version):
    """sha256 of what a job's result depends on: the scene's content, its settings, the
    extension's version."""
    digest = hashlib.sha256()
    with open(job["scene"], "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    spec = {key: job[key] for key in sorted(job) if key not in ("scene", "name")}
    digest.update(json.dumps([spec, version], sort_keys=True).encode())
    return digest.hexdigest()


def read_manifest(folder):
    """The manifest's jobs ({} when there is none or it is unreadable)."""
    try:
        with open(os.path.join(folder, MANIFEST), encoding="utf-8") as stream:
            return json.load(stream).get("jobs", {})
    except (OSError, ValueError, AttributeError):
        return {}


def write_manifest(folder, jobs):
    path = os.path.join(folder, MANIFEST)
    with OutputFiles([path], "batch") as files:
        def write(temporary):
            with open(temporary, "w", encoding="utf-8") as stream:
                stream.write(strict_json({"version": REPORT_VERSION, "jobs": jobs}, indent=1))
        files.write(path, write)
        files.commit()


def job_outputs(folder, name, swept, count):
    """(blend, summary or report, [variant reports]) of a job under ``folder``."""
    blend = os.path.join(folder, name, f"{name}.blend")
    if not swept:
        return blend, os.path.join(folder, name, f"{name}.json"), []
    summary, reports = output_paths(blend, None, count)
    return blend, summary, reports


def output_list(outputs):
    """Every path of a job's ``job_outputs``."""
    blend, report, variant_reports = outputs
    return [blend, report] + variant_reports


class PlannedJob:
    """A job to bake: its place in the jobs file, its variants, its outputs and the variant
    results that came in so far."""

    def __init__(self, index, job, variants, swept, common, outputs, digest):
        self.index, self.job, self.variants, self.swept = index, job, variants, swept
        self.common, self.outputs, self.digest = common, outputs, digest
        self.results = [None] * len(variants)
        self.remaining = len(variants)

    def tasks(self):
        """The (scene, bake arguments) of each variant."""
        return [(self.job["scene"], self.common + set_arguments(values))
                for values in self.variants]


def run_batch(options):
    """Run ``batch`` (``options``: a BatchOptions); returns the exit status: 0 when every job
    succeeded or was skipped, else 1. SIGINT and SIGTERM (KeyboardInterrupt or the CLI's
    Terminated) stop the bakes and go on up, the jobs finished so far kept in
    ``options.out`` and its manifest."""
    jobs = read_jobs(options.jobs_file)
    if options.jobs is not None and options.jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {options.jobs}")
    folder = options.out
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise UsageError(f"--out '{folder}' is a file: give a folder")
    version = extension_version()
    manifest = read_manifest(folder)
    outcome, planned = [None] * len(jobs), []
    written = [("the manifest", os.path.join(folder, MANIFEST))]
    for index, job in enumerate(jobs):
        try:
            variants, swept, common = plan_job(job, options.yes)
            digest = inputs_hash(job, version)
        except RagdollError as error:
            outcome[index] = {"status": "failed", "error": str(error)}
            continue
        outputs = job_outputs(folder, job["name"], swept, len(variants))
        written += [(f"an output of job '{job['name']}'", path) for path in output_list(outputs)]
        previous = manifest.get(job["name"], {})
        if (previous.get("status") == "ok" and previous.get("inputs") == digest
                and all(os.path.isfile(path) for path in output_list(outputs))):
            outcome[index] = dict(previous, status="skipped")
            continue
        planned.append(PlannedJob(index, job, variants, swept, common, outputs, digest))

    refuse_inputs_as_outputs(options.jobs_file, jobs, written)
    refuse_outputs_outside(folder, written)
    os.makedirs(folder, exist_ok=True)
    for job, entry in zip(jobs, outcome):
        if entry is not None and entry["status"] == "failed" and isinstance(job.get("name"), str):
            manifest[job["name"]] = entry
    write_manifest(folder, manifest)
    skipped = sum(entry is not None and entry["status"] == "skipped" for entry in outcome)
    if skipped:
        print(f"batch: resuming from {os.path.join(folder, MANIFEST)}: {skipped} job(s) "
              "finished earlier with the same inputs, their files present, are skipped")
    try:
        bake_jobs(planned, folder, manifest, outcome, options)
    except BaseException:
        report_stopped(folder, outcome)
        raise
    return print_summary(jobs, outcome, folder)


def refuse_inputs_as_outputs(jobs_file, jobs, outputs):
    """UsageError, before anything bakes, when one of the ``(label, path)`` outputs is the
    jobs file, any job's scene (a scene kept under --out as NAME/NAME.blend would be baked
    over) or another output."""
    inputs = [("the jobs file", jobs_file)] + [
        (f"the scene of job '{job_label(index, job)}'", job["scene"])
        for index, job in enumerate(jobs) if isinstance(job.get("scene"), str)]
    clash = find_clash(inputs, outputs)
    if clash:
        (label, path), (other_label, other) = clash
        raise UsageError(f"{label} '{path}' is the same file as {other_label} '{other}': it "
                         "would be overwritten; choose another --out folder or job name")


def refuse_outputs_outside(folder, outputs):
    """UsageError, before anything bakes, when one of the ``(label, path)`` outputs resolves
    outside ``folder`` (a symbolic link under it that leads out)."""
    for label, path in outputs:
        if not inside_folder(path, folder):
            raise UsageError(outside_message(label, path, folder))


def outside_message(label, path, folder):
    return (f"{label} '{path}' leads to '{os.path.realpath(path)}', outside --out "
            f"'{folder}' (through a symbolic link): remove the link or choose another --out")


def bake_jobs(planned, folder, manifest, outcome, options):
    """Bake every variant of the ``planned`` jobs on one pool; each job is written into
    ``folder``, its entry put in ``outcome`` and the manifest rewritten as soon as its last
    variant is in."""
    owners = [(job, position) for job in planned for position in range(len(job.variants))]
    tasks = [task for job in planned for task in job.tasks()]
    with tempfile.TemporaryDirectory(prefix=f"{FOLDER_PREFIX}{os.getpid()}-batch-") as waiting:
        def done(index, result):
            job, position = owners[index]
            if not isinstance(result, Exception):
                keep_blend_in_file(result, os.path.join(waiting, f"variant{index + 1}.blend"))
            job.results[position] = result
            job.remaining -= 1
            if job.remaining == 0:
                outcome[job.index] = finish_job(job, folder)
                manifest[job.job["name"]] = outcome[job.index]
                write_manifest(folder, manifest)
        run_tasks(tasks, options, done)


def keep_blend_in_file(result, path):
    """Move a variant result's .blend bytes into the file ``path``: the result (the pool's
    own dict, changed in place so that no list keeps the bytes) then names it as
    ``result["blend_file"]``."""
    with open(path, "wb") as stream:
        stream.write(result.pop("blend"))
    result["blend_file"] = path


def finish_job(job, folder):
    """Write a job whose variants are all in (or name its failed variants); returns its
    manifest entry. The variants' kept .blend files are removed either way."""
    name = job.job["name"]
    labels = [label(values) for values in job.variants]
    try:
        errors = [f"{text or name}: {result}" for text, result in zip(labels, job.results)
                  if isinstance(result, Exception)]
        if errors:
            return {"status": "failed", "error": "; ".join(errors)}
        rows = write_job(job.job, job.variants, labels, job.swept, job.outputs, job.results,
                         folder)
    except (RagdollError, OSError) as error:
        return {"status": "failed", "error": str(error)}
    finally:
        for result in job.results:
            if isinstance(result, dict) and "blend_file" in result:
                os.remove(result["blend_file"])
        job.results = []
    return {"status": "ok", "inputs": job.digest, "scene": job.job["scene"],
            "outputs": [os.path.relpath(path, folder) for path in output_list(job.outputs)],
            "variants": rows, "finished": time.strftime("%Y-%m-%d %H:%M:%S")}


def run_tasks(tasks, options, on_done):
    """Run every task on the local pool or the cluster, ``on_done(index, result or error)``
    as each ends."""
    if not tasks:
        return
    jobs = options.jobs or default_jobs()
    progress = Progress(len(tasks), None if options.scheduler else jobs)

    def done(index, result):
        progress.done(index, result)
        on_done(index, result)
    if options.scheduler:
        from .cluster import run_on_cluster

        run_on_cluster(options.scheduler, tasks, done, progress.running)
    else:
        run_local(tasks, jobs, done)
    progress.finish()


def write_job(job, variants, labels, swept, outputs, results, folder):
    """Write one job's outputs (all or none) under ``folder``; returns its summary rows."""
    blend, report, variant_reports = outputs
    os.makedirs(os.path.dirname(blend), exist_ok=True)
    for path in output_list(outputs):
        if not inside_folder(path, folder):
            raise RagdollError(outside_message(f"an output of job '{job['name']}'", path, folder))
    with OutputFiles([blend, report] + variant_reports, "batch") as files:
        if swept:
            rows = write_sweep(job["scene"], files, blend, report, variant_reports, variants,
                               labels, results)
        else:
            rows = [write_single(files, blend, report, results[0])]
        files.commit()
    return rows


def write_single(files, blend, report_path, result):
    """Write a job without sweeps: the variant's .blend and report as they came."""
    files.write(blend, lambda temporary: shutil.copyfile(result["blend_file"], temporary))
    content = json.loads(result["report"])
    for report in content.get("characters") or [content]:
        report["output_blend"] = os.path.abspath(blend)

    def write_report(temporary):
        with open(temporary, "w", encoding="utf-8") as stream:
            stream.write(strict_json(content, indent=1))
    files.write(report_path, write_report)
    first = (content.get("characters") or [content])[0]
    load = first.get("load")
    return {"variant": "", "values": {}, "report": os.path.basename(report_path),
            "mean_joint_error_rad": first["tracking"]["mean_joint_error_rad"],
            "max_joint_error_rad": first["tracking"]["max_joint_error_rad"],
            "fell": bool(first["fell"]), "held_frames": load["held_frames"] if load else None,
            "time_s": round(result["seconds"], 3)}


def report_stopped(folder, outcome):
    """Say, on stderr, what an interrupted batch kept."""
    finished = sum(entry is not None and entry["status"] in ("ok", "skipped")
                   for entry in outcome)
    print(f"\nbatch: stopped; {finished} of {len(outcome)} jobs are finished in '{folder}' and "
          f"listed in {MANIFEST}: run the same command again to bake the rest",
          file=sys.stderr)


def print_summary(jobs, outcome, folder):
    """Print each job's outcome and the variants' table; returns the exit status."""
    end_progress_line()
    rows = []
    for index, (job, entry) in enumerate(zip(jobs, outcome)):
        name = job_label(index, job)
        count = f"{len(entry.get('variants', []))} variant(s)"
        detail = {"failed": entry.get("error", ""), "ok": count,
                  "skipped": f"finished earlier, inputs unchanged: {count}"}[entry["status"]]
        print(f"{name}: {entry['status']} ({detail})")
        if entry["status"] in ("ok", "skipped"):
            rows += [dict(row, variant=f"{name} {row['variant']}".strip())
                     for row in entry["variants"]]
    if rows:
        print_table(rows)
    counts = {status: sum(entry["status"] == status for entry in outcome)
              for status in ("ok", "skipped", "failed")}
    print(f"batch: {counts['ok']} baked, {counts['skipped']} skipped, {counts['failed']} "
          f"failed; manifest {os.path.join(folder, MANIFEST)}")
    return 1 if counts["failed"] else 0
