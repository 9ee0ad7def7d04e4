"""The batch from start to end: checks, files, scheduling, summary.

Everything that can be checked is checked before the first file is read
(options, ``ROUGHNESS_THREADS``, the output folder, the input folders), and
fails with one line and exit code 2.  Past that point the summary is always
written, and says what happened to each file: ok, skipped, failed (with the
reason) or not run (interrupted).
"""

from __future__ import annotations

import datetime
import os
import signal
import sys
import time
from dataclasses import replace
from typing import Dict, List

from .inputs import discover, is_blend
from .options import (
    BLENDER_FORMATS,
    EXIT_FAILED,
    EXIT_OK,
    EXIT_SIGINT,
    EXIT_SIGTERM,
    BatchUsageError,
    Interrupted,
    Options,
    check_environment,
    check_output_dir,
    check_values,
    show_path,
)
from .outputs import remove_temporaries
from .pipeline import skip_whole_file
from .reading import have_bpy
from .schedulers import clean_for_json, run_serial, run_workers, signals_raise
from .summary import Progress, _fmt_seconds, environment_info, format_table, write_summary


def prepare(inputs, opts: Options, recursive=False):
    """The checks, then the files: ``(opts, jobs, problem rows)``; raises
    :class:`BatchUsageError` before anything is computed or written."""
    check_environment()
    check_values(opts)
    blender_formats = [f for f in opts.formats if f in BLENDER_FORMATS]
    bpy_here = have_bpy()
    if blender_formats and not bpy_here:
        from ..cli import needs_blender_message  # the command line's own path names the command

        raise BatchUsageError("--formats %s %s" % (",".join(blender_formats), needs_blender_message()))
    check_output_dir(opts.output_dir)
    jobs, problems = discover(inputs, recursive, opts.output_dir)
    use_blender = bpy_here and bool(blender_formats or any(is_blend(j.path) for j in jobs))
    return replace(opts, use_blender=use_blender), jobs, problems


def _mode(n, opts):
    if n == 1:
        return "in this process"
    return "%d %s" % (n, "Blender processes" if opts.use_blender else "processes")


def run_batch(
    inputs,
    opts: Options,
    recursive=False,
    jobs=1,
    quiet=False,
    argv=None,
    stream=None,
    executor="local",
    scheduler=None,
) -> int:
    """Run the batch and write the summary; return the exit code (0 all
    succeeded, 1 some failed, 130/143 interrupted by SIGINT/SIGTERM).
    ``executor="dask"`` runs each file as a task of a Dask cluster, at
    ``scheduler`` (or ``DASK_SCHEDULER_ADDRESS``), else a local one."""
    stream = stream or sys.stdout
    t0 = time.perf_counter()
    started = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    if executor not in ("local", "dask"):
        raise BatchUsageError("--executor must be local or dask, got %r" % (executor,))
    if executor == "dask":
        from .dask_executor import check_usable

        check_usable()
    opts, file_jobs, problems = prepare(inputs, opts, recursive)
    remove_temporaries(opts.output_dir)  # what a killed earlier run left
    cluster = None
    if executor == "dask":
        from .dask_executor import DaskExecutor

        cluster = DaskExecutor(scheduler, max(1, min(int(jobs), len(file_jobs))))
    try:
        return _run(opts, file_jobs, problems, jobs, quiet, argv, stream, t0, started, cluster)
    finally:
        if cluster is not None:
            cluster.close()


def _run(opts, file_jobs, problems, jobs, quiet, argv, stream, t0, started, cluster):

    def log(msg):
        if not quiet:
            stream.write(msg + "\n")
            stream.flush()

    n = max(1, min(int(jobs), len(file_jobs)))
    if n > 1 or cluster is not None:
        opts = replace(opts, threads=1)  # the cores already go to the files
    for row in problems:
        log("        %s: %s" % (row["file"], row["message"]))
    log(
        "roughness: %d file%s (%.1f MB) -> %s, %s, epsilon %g%%, curvature radius %g%%, "
        "%d iteration%s"
        % (
            len(file_jobs),
            "" if len(file_jobs) == 1 else "s",
            sum(j.size for j in file_jobs) / 1e6,
            opts.output_dir,
            cluster.describe() if cluster else _mode(n, opts),
            100 * opts.epsilon,
            100 * opts.curvature_radius,
            opts.iterations,
            "" if opts.iterations == 1 else "s",
        )
    )

    rows_by_path: Dict[str, List[dict]] = {}
    progress = Progress(file_jobs, stream, quiet)

    def on_done(job, rows):
        rows_by_path[job.path] = rows
        progress.file_done(job, rows)

    interrupted = None
    with signals_raise():
        try:
            todo = []
            for job in file_jobs:
                skipped = skip_whole_file(job, opts)
                if skipped is not None:
                    on_done(job, skipped)
                else:
                    todo.append(job)
            if cluster is not None:
                cluster.run(todo, opts, on_done)
            elif n > 1 and len(todo) > 1:
                run_workers(todo, opts, n, on_done)
            else:
                # A .blend is opened in a child process: a crash of Blender
                # there costs that file, never the batch.
                isolated = [j for j in todo if is_blend(j.path) and opts.use_blender]
                run_serial([j for j in todo if j not in isolated], opts, on_done)
                if isolated:
                    run_workers(isolated, opts, 1, on_done)
        except Interrupted as exc:
            interrupted = exc.signum
        except KeyboardInterrupt:
            interrupted = signal.SIGINT
        if interrupted is not None:
            log("interrupted (%s): the summary lists the files done so far" % signal.Signals(interrupted).name)

        rows = _all_rows(problems, file_jobs, rows_by_path)
        n_ok, n_skip, n_fail, n_not_run = _counts(rows)
        wall = time.perf_counter() - t0
        run = {"argv": argv, "started": started, "wall": wall, "jobs": n, "cluster": cluster}
        info = _summary_info(opts, file_jobs, rows, run, interrupted)
        # A second signal while the summary is written must not lose it.
        signal_names = {signal.SIGINT: EXIT_SIGINT, signal.SIGTERM: EXIT_SIGTERM}
        try:
            written = _write_summary_shielded(opts, rows, info)
            why = None
        except OSError as exc:  # a full disk: the table below is then all the user gets
            written = None
            why = summary_failure(exc, opts)
        stream.write("\n" + format_table(rows, opts.masking) + "\n\n")
        stream.write(
            "%d ok, %d skipped, %d failed, %d not run in %s; %s\n"
            % (
                n_ok,
                n_skip,
                n_fail,
                n_not_run,
                _fmt_seconds(wall),
                "summary: %s, %s" % written if written else "no summary file: see below",
            )
        )
        if why:
            stream.write(why + "\n")
        stream.flush()
    if interrupted is not None:
        return signal_names.get(interrupted, EXIT_SIGINT)
    return EXIT_OK if n_fail == 0 and written else EXIT_FAILED


def _all_rows(problems, file_jobs, rows_by_path):
    """The summary's rows in the inputs' order: the inputs refused up front,
    then each file's rows, or one "not run" row for a file the batch did not reach."""
    rows = list(problems)
    for job in file_jobs:
        if job.path in rows_by_path:
            rows.extend(rows_by_path[job.path])
        else:
            rows.append(
                {"file": job.display, "object": "", "status": "not run", "message": "the batch was interrupted"}
            )
    return clean_for_json(rows)


def _counts(rows):
    """(ok, skipped, failed, not run): every row that is none of the others failed."""
    n_ok = sum(r.get("status") == "ok" for r in rows)
    n_skip = sum(r.get("status") == "skipped" for r in rows)
    n_not_run = sum(r.get("status") == "not run" for r in rows)
    return n_ok, n_skip, len(rows) - n_ok - n_skip - n_not_run, n_not_run


def _summary_info(opts, file_jobs, rows, run, interrupted):
    """summary.json's header: the command, the environment, the settings and the totals."""
    n_ok, n_skip, n_fail, n_not_run = _counts(rows)
    return {
        "command": [os.fsdecode(a) for a in run["argv"]] if run["argv"] is not None else None,
        "started": run["started"],
        "wall_seconds": run["wall"],
        "environment": dict(
            environment_info(), jobs=run["jobs"], executor="dask" if run["cluster"] is not None else "local"
        ),
        "parameters": {
            "epsilon_percent": 100 * opts.epsilon,
            "curvature_radius_percent": 100 * opts.curvature_radius,
            "iterations": opts.iterations,
            "formats": list(opts.formats),
            "masking": opts.masking,
            "masking_amplitude_percent": 100 * opts.masking_amplitude,
            "seed": opts.seed,
            "up": opts.up,
            "backend": opts.backend,
            "color_range": list(opts.color_range) if opts.color_range else None,
            "timeout_seconds": opts.timeout,
        },
        "totals": {
            "files": len(file_jobs),
            "rows": len(rows),
            "ok": n_ok,
            "skipped": n_skip,
            "failed": n_fail,
            "not_run": n_not_run,
            "vertices": int(sum(r.get("vertices") or 0 for r in rows if r.get("status") == "ok")),
            "interrupted": interrupted is not None,
        },
    }


def summary_failure(exc, opts):
    """One line: which summary file could not be written, and why."""
    name = exc.filename if isinstance(exc.filename, str) else os.path.join(opts.output_dir, "summary.json")
    return "the summary could not be written to %s (%s): the table above is the only record of this run" % (
        show_path(name),
        exc.strerror or exc,
    )


def _write_summary_shielded(opts, rows, info):
    import threading

    if threading.current_thread() is not threading.main_thread():
        return write_summary(opts, rows, info)
    saved = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return write_summary(opts, rows, info)
    finally:
        for s, h in saved.items():
            signal.signal(s, signal.SIG_DFL if h is None else h)
