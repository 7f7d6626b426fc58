"""``batch JOBS.toml --out DIR``: many bakes (each job a scene, its settings and sweeps) on
one pool, outputs under DIR with a manifest, jobs whose inputs did not change skipped.

A job's inputs are the scene file's content hash, its settings (armatures, range, ``set``,
``sweep``) and the extension's version; a job that failed, or whose outputs are gone, runs
again. A job fails alone (a missing scene, a bad setting, a variant that failed twice) and
writes nothing; the others go on.
"""

import hashlib
import json
import os
import time
import tomllib

from ..physics import RagdollError
from ..physics.setting_tables import ALL_SETTINGS_BY_NAME
from .bake import REPORT_VERSION
from .command_base import UsageError, end_progress_line
from .report_json import strict_json
from .safe_output import OutputFiles, find_clash
from .sweep import Progress, output_paths, print_table, write_sweep
from .variants import (check_count, default_jobs, expand, label, parse_sweeps, run_local, set_arguments,
                       variant_count)

MANIFEST = "manifest.json"
JOB_KEYS = {"name", "scene", "armatures", "start", "end", "set", "sweep"}
PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def extension_version():
    """The version in blender_manifest.toml."""
    with open(os.path.join(PACKAGE_ROOT, "blender_manifest.toml"), "rb") as stream:
        return tomllib.load(stream)["version"]


def read_jobs(path):
    """[job dict] of the JOBS file; a file that is not a list of named jobs is a UsageError
    (a bad job itself fails alone later)."""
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
    names = []
    for index, job in enumerate(jobs):
        scene = job.get("scene")
        if not isinstance(scene, str) or not scene:
            raise UsageError(f"Job {index + 1} of '{path}' has no scene = \"SCENE.blend\"")
        job["scene"] = os.path.join(folder, scene)
        job.setdefault("name", os.path.splitext(os.path.basename(scene))[0])
        names.append(job["name"])
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise UsageError(f"Jobs file '{path}' has several jobs named {', '.join(twice)}: give "
                         "each job its own name = \"...\"")
    return jobs


def plan_job(job):
    """(variants, common bake arguments) of a job; RagdollError names what is wrong."""
    unknown = sorted(set(job) - JOB_KEYS)
    if unknown:
        raise RagdollError(f"unknown job key {', '.join(unknown)}; a job takes "
                           f"{', '.join(sorted(JOB_KEYS))}")
    if not os.path.isfile(job["scene"]):
        raise RagdollError(f"Scene file '{job['scene']}' does not exist")
    settings = job.get("set", {})
    sweep = job.get("sweep", {})
    if not isinstance(settings, dict) or not isinstance(sweep, dict):
        raise RagdollError("set and sweep are tables: [job.set] key = value, "
                           "[job.sweep] key = [values]")
    overrides = {}
    for key, value in settings.items():
        setting = ALL_SETTINGS_BY_NAME.get(key)
        if setting is None:
            raise RagdollError(f"unknown setting '{key}' in set: see docs/SETTINGS.md")
        overrides[key] = setting.check(value)
    both = sorted(set(overrides) & set(sweep))
    if both:
        raise RagdollError(f"{', '.join(both)} is in both set and sweep: use one")
    pairs = [f"{key}={','.join(map(repr, values if isinstance(values, list) else [values]))}"
             for key, values in sweep.items()]
    sweeps = parse_sweeps(pairs)
    check_count(variant_count(sweeps), confirmed=True)
    arguments = []
    armatures = job.get("armatures", [])
    if isinstance(armatures, str):
        armatures = [armatures]
    for name in armatures:
        arguments += ["--armature", str(name)]
    for key in ("start", "end"):
        if key in job:
            if not isinstance(job[key], int):
                raise RagdollError(f"{key} must be a frame number, got {job[key]!r}")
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


def run_batch(args):
    """Run ``batch`` (``args.jobs_file``, ``args.out``, ``args.jobs``, ``args.scheduler``);
    returns the exit status: 0 when every job succeeded or was skipped, else 1."""
    jobs = read_jobs(args.jobs_file)
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {args.jobs}")
    folder = args.out
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise UsageError(f"--out '{folder}' is a file: give a folder")
    version = extension_version()
    manifest = read_manifest(folder)
    outcome, planned, tasks = {}, {}, []
    written = [("the manifest", os.path.join(folder, MANIFEST))]
    for job in jobs:
        name = job["name"]
        try:
            variants, swept, common = plan_job(job)
            digest = inputs_hash(job, version)
        except RagdollError as error:
            outcome[name] = {"status": "failed", "error": str(error)}
            continue
        outputs = job_outputs(folder, name, swept, len(variants))
        previous = manifest.get(name, {})
        paths = [outputs[0], outputs[1]] + outputs[2]
        written += [(f"an output of job '{name}'", path) for path in paths]
        if (previous.get("status") == "ok" and previous.get("inputs") == digest
                and all(os.path.isfile(path) for path in paths)):
            outcome[name] = dict(previous, status="skipped")
            continue
        first = len(tasks)
        tasks += [(job["scene"], common + set_arguments(values)) for values in variants]
        planned[name] = (job, variants, swept, outputs, digest, first)

    refuse_inputs_as_outputs(args.jobs_file, jobs, written)
    os.makedirs(folder, exist_ok=True)
    results = run_tasks(tasks, args)
    for name, (job, variants, swept, outputs, digest, first) in planned.items():
        found = results[first:first + len(variants)]
        labels = [label(values) for values in variants]
        errors = [f"{text or name}: {result}" for text, result in zip(labels, found)
                  if isinstance(result, Exception)]
        if errors:
            outcome[name] = {"status": "failed", "error": "; ".join(errors)}
            continue
        try:
            rows = write_job(job, variants, labels, swept, outputs, found)
        except RagdollError as error:
            outcome[name] = {"status": "failed", "error": str(error)}
            continue
        outcome[name] = {"status": "ok", "inputs": digest, "scene": job["scene"],
                         "outputs": [os.path.relpath(p, folder) for p in
                                     [outputs[0], outputs[1]] + outputs[2]],
                         "variants": rows, "finished": time.strftime("%Y-%m-%d %H:%M:%S")}
        manifest[name] = outcome[name]
        write_manifest(folder, manifest)
    manifest.update({name: entry for name, entry in outcome.items()
                     if entry["status"] == "failed"})
    write_manifest(folder, manifest)
    return print_summary(jobs, outcome, folder)


def refuse_inputs_as_outputs(jobs_file, jobs, outputs):
    """UsageError, before anything bakes, when one of the ``(label, path)`` outputs is the
    jobs file, any job's scene (a scene kept under --out as NAME/NAME.blend would be baked
    over) or another output."""
    inputs = [("the jobs file", jobs_file)] + [
        (f"the scene of job '{job['name']}'", job["scene"]) for job in jobs]
    clash = find_clash(inputs, outputs)
    if clash:
        (label, path), (other_label, other) = clash
        raise UsageError(f"{label} '{path}' is the same file as {other_label} '{other}': it "
                         "would be overwritten; choose another --out folder or job name")


def run_tasks(tasks, args):
    """Every task's result or error, in order, on the local pool or the cluster."""
    if not tasks:
        return []
    jobs = args.jobs or default_jobs()
    progress = Progress(len(tasks), None if args.scheduler else jobs)
    if args.scheduler:
        from .cluster import run_on_cluster

        results = run_on_cluster(args.scheduler, tasks, progress.done, progress.running)
    else:
        results = run_local(tasks, jobs, progress.done)
    progress.finish()
    return results


def write_job(job, variants, labels, swept, outputs, results):
    """Write one job's outputs (all or none); returns its summary rows."""
    blend, report, variant_reports = outputs
    os.makedirs(os.path.dirname(blend), exist_ok=True)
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
    def write_blend(temporary):
        with open(temporary, "wb") as stream:
            stream.write(result["blend"])
    files.write(blend, write_blend)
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


def print_summary(jobs, outcome, folder):
    """Print each job's outcome and the variants' table; returns the exit status."""
    end_progress_line()
    rows = []
    for job in jobs:
        entry = outcome[job["name"]]
        detail = entry.get("error", "") if entry["status"] == "failed" else \
            f"{len(entry.get('variants', []))} variant(s)"
        print(f"{job['name']}: {entry['status']} ({detail})")
        if entry["status"] in ("ok", "skipped"):
            rows += [dict(row, variant=f"{job['name']} {row['variant']}".strip())
                     for row in entry["variants"]]
    if rows:
        print_table(rows)
    failed = [name for name, entry in outcome.items() if entry["status"] == "failed"]
    counts = {status: sum(e["status"] == status for e in outcome.values())
              for status in ("ok", "skipped", "failed")}
    print(f"batch: {counts['ok']} baked, {counts['skipped']} skipped, {counts['failed']} "
          f"failed; manifest {os.path.join(folder, MANIFEST)}")
    return 1 if failed else 0
