"""Throughput of the batch command line on the real meshes of ../shared/meshes.

For each way of starting it that is there (plain Python, the bpy module,
the ``blender --background`` binary) and for ``--jobs 1`` and ``--jobs 2``,
runs one batch and reports files/s and vertices/s of the wall time, and
where the time goes:

- start-up: an empty run of the same interpreter (``blender -b
  --python-expr`` / ``python -c "import bpy"`` / ``python -c "import numpy"``),
  timed separately;
- import (reading the file), roughness and writing: the per-file figures of
  summary.json (seconds of work, summed over the files, so with two jobs they
  add up to more than the wall time);
- the rest of the wall time: scheduling, worker start-up with --jobs 2,
  the summary.

    python benchmarks/bench_batch.py                    # bimba, fandisk, armadillo
    python benchmarks/bench_batch.py --all              # and the 437K dragon (minutes)
    python benchmarks/bench_batch.py --modes blender --formats ply,npz
    python benchmarks/bench_batch.py --dask             # only: local --jobs 2 against Dask

Set ``ROUGHNESS_BPY_PYTHON`` to a Python with the bpy module, ``BLENDER`` to
the binary, when they are not found by themselves.  Not a test: it prints a
table (and writes it as JSON with --json).
"""

import argparse
import importlib.util
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CLI = os.path.join(ROOT, "blender_addon", "cli.py")
MESHES = os.path.normpath(os.path.join(ROOT, "..", "shared", "meshes"))
SMALL = ["bimba_original.off", "fandisk.obj", "armadillo.obj"]
ALL = SMALL + ["dragon_vrip.ply"]


def blender_env():
    """Debian's Blender takes its Python home from the first python3.X on
    the PATH: keep pyenv / venv interpreters off it."""
    env = dict(os.environ, PYTHONPATH=ROOT)
    env.pop("PYTHONHOME", None)
    prefixes = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix)} - {"/usr"}
    keep = [
        d
        for d in env.get("PATH", "").split(os.pathsep)
        if d
        and not any(os.path.realpath(d).startswith(p + os.sep) for p in prefixes)
        and "/.pyenv/" not in os.path.realpath(d)
        and not os.path.isfile(os.path.join(os.path.dirname(os.path.realpath(d)), "pyvenv.cfg"))
    ]
    env["PATH"] = os.pathsep.join(keep)
    return env


def modes():
    """{name: (command prefix for the cli, start-up command, env)}"""
    out = {}
    env = dict(os.environ, PYTHONPATH=ROOT)
    out["python"] = (
        [sys.executable, "-m", "blender_addon.cli"],
        [sys.executable, "-c", "import numpy, blender_addon.core"],
        env,
        [],
    )
    bpy_python = (
        sys.executable if importlib.util.find_spec("bpy") is not None else os.environ.get("ROUGHNESS_BPY_PYTHON")
    )
    if bpy_python:
        out["bpy-module"] = (
            [bpy_python, "-m", "blender_addon.cli"],
            [bpy_python, "-c", "import bpy, numpy, blender_addon.core"],
            env,
            [],
        )
    blender = os.environ.get("BLENDER") or shutil.which("blender")
    if blender:
        benv = blender_env()
        out["blender"] = (
            [blender, "--background", "--factory-startup", "--python-exit-code", "1", "--python", CLI, "--"],
            [blender, "--background", "--factory-startup", "--python-expr", "import numpy, sys; sys.exit(0)"],
            benv,
            [],
        )
    return out


def _children_cpu():
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def timed(cmd, env, repeat=1):
    """Best wall time of ``repeat`` runs; the CPU time (user + system, all
    the descendants the command waited for) of the last one is in
    ``timed.cpu``."""
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        c0 = _children_cpu()
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        dt = time.perf_counter() - t0
        timed.cpu = _children_cpu() - c0
        if proc.returncode != 0:
            raise RuntimeError("%s failed:\n%s\n%s" % (cmd, proc.stdout[-2000:], proc.stderr[-2000:]))
        best = dt if best is None else min(best, dt)
    return best, proc


def run_batch(prefix, env, extra, files, jobs, formats, out):
    cmd = prefix + ["roughness", *files, "-o", out, "--formats", formats, "--jobs", str(jobs), "-q", *extra]
    wall, proc = timed(cmd, env)
    cpu = timed.cpu
    with open(os.path.join(out, "summary.json")) as f:
        doc = json.load(f)
    return wall, cpu, doc


def bench_dask(n_files=50, formats="ply,npz"):
    """Files per second on ``n_files`` generated meshes, native backend:
    ``--jobs 2`` against ``--executor dask`` with a local cluster of two
    workers (its start-up and shut-down included: the engine's overhead)."""
    if importlib.util.find_spec("distributed") is None:
        print("| dask | skipped: dask[distributed] is not installed |")
        return []
    sys.path.insert(0, ROOT)
    from blender_addon.core import shapes
    from blender_addon.core.io import save_off

    folder = tempfile.mkdtemp(prefix="bench-dask-in-")
    for k in range(n_files):
        v, f, _ = shapes.feature_shape(24 + k % 8, 0.02)
        save_off(os.path.join(folder, "m%02d.off" % k), v, f)
    prefix = [sys.executable, "-m", "blender_addon.cli"]
    env = dict(os.environ, PYTHONPATH=ROOT)
    results = []
    print(
        "%d generated meshes, --backend native, load average before: %.2f on %d CPUs"
        % (n_files, os.getloadavg()[0], os.cpu_count() or 1)
    )
    print("| executor | workers | files | vertices | wall s | files/s |")
    print("|---|---|---|---|---|---|")
    for name, extra in (
        ("local --jobs 2", ["--backend", "native"]),
        ("dask LocalCluster", ["--backend", "native", "--executor", "dask"]),
    ):
        out = tempfile.mkdtemp(prefix="bench-dask-")
        try:
            wall, cpu, doc = run_batch(prefix, env, extra, [folder], 2, formats, out)
        finally:
            shutil.rmtree(out, ignore_errors=True)
        rows = [r for r in doc["rows"] if r["status"] == "ok"]
        nv = sum(r["vertices"] for r in rows)
        results.append(
            dict(mode=name, jobs=2, files=len(rows), vertices=nv, wall=wall, cpu=cpu, files_per_s=len(rows) / wall)
        )
        print("| %s | 2 | %d | %s | %.2f | %.2f |" % (name, len(rows), format(nv, ","), wall, len(rows) / wall))
        sys.stdout.flush()
    shutil.rmtree(folder, ignore_errors=True)
    return results


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--all", action="store_true", help="include the 437K dragon (minutes)")
    ap.add_argument(
        "--modes", default="python,bpy-module,blender", help="comma-separated among python,bpy-module,blender"
    )
    ap.add_argument("--jobs", default="1,2", help="comma-separated job counts (default 1,2)")
    ap.add_argument("--formats", default="ply,npz", help="--formats of the batch (default ply,npz)")
    ap.add_argument(
        "--copies",
        type=int,
        default=3,
        help="each mesh this many times in the batch (copies with their own "
        "names), so that --jobs 2 has files to share (default 3)",
    )
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--dask", action="store_true", help="only the Dask row: 50 generated meshes, --jobs 2 against Dask")
    args = ap.parse_args(argv)
    if args.dask:
        results = bench_dask()
        if args.json:
            with open(args.json, "w") as f:
                json.dump(results, f, indent=2)
        return 0
    if not os.path.isdir(MESHES):
        print("no %s: nothing to measure" % MESHES)
        return 0
    files = [os.path.join(MESHES, n) for n in (ALL if args.all else SMALL) if os.path.isfile(os.path.join(MESHES, n))]
    links = tempfile.mkdtemp(prefix="bench-batch-in-")
    if args.copies > 1:
        linked = []
        for k in range(args.copies):
            for f in files:
                stem, ext = os.path.splitext(os.path.basename(f))
                dst = os.path.join(links, "%s_%d%s" % (stem, k, ext))
                shutil.copyfile(f, dst)
                linked.append(dst)
        files = linked
    available = modes()
    results = []
    print("batch: %d files: %s" % (len(files), ", ".join(os.path.basename(f) for f in files)))
    print(
        "load average before: %.2f (on %d CPUs): with other work on the machine, --jobs 2 "
        "cannot scale" % (os.getloadavg()[0], os.cpu_count() or 1)
    )
    print(
        "| mode | jobs | files | vertices | wall s | files/s | vertices/s | start-up s | "
        "import s | roughness s | writing s | other s | CPU s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for mode in args.modes.split(","):
        if mode not in available:
            print("| %s | - | skipped: not found here |" % mode)
            continue
        prefix, startup_cmd, env, extra = available[mode]
        startup, _ = timed(startup_cmd, env, repeat=3)
        for jobs in (int(j) for j in args.jobs.split(",")):
            out = tempfile.mkdtemp(prefix="bench-batch-")
            try:
                wall, cpu, doc = run_batch(prefix, env, extra, files, jobs, args.formats, out)
            finally:
                shutil.rmtree(out, ignore_errors=True)
            rows = [r for r in doc["rows"] if r["status"] == "ok"]
            nv = sum(r["vertices"] for r in rows)
            read = sum(r["read_seconds"] or 0 for r in rows)
            rough = sum(r["roughness_seconds"] or 0 for r in rows)
            write = sum(r["write_seconds"] or 0 for r in rows)
            # With several jobs the work overlaps: "other" is what the wall
            # time has beyond one start-up and the work shared by the jobs.
            other = wall - startup - (read + rough + write) / jobs
            res = dict(
                mode=mode,
                jobs=jobs,
                files=len(rows),
                vertices=nv,
                wall=wall,
                cpu=cpu,
                load=os.getloadavg()[0],
                files_per_s=len(rows) / wall,
                vertices_per_s=nv / wall,
                startup=startup,
                read=read,
                roughness=rough,
                write=write,
                other=other,
                blender=doc["environment"].get("blender"),
                per_file={
                    os.path.basename(r["file"]): {
                        k: r[k] for k in ("vertices", "read_seconds", "roughness_seconds", "write_seconds", "seconds")
                    }
                    for r in rows
                },
            )
            results.append(res)
            print(
                "| %s | %d | %d | %s | %.2f | %.2f | %s | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f |"
                % (
                    mode + (" %s" % res["blender"] if res["blender"] else ""),
                    jobs,
                    len(rows),
                    format(nv, ","),
                    wall,
                    res["files_per_s"],
                    format(int(res["vertices_per_s"]), ","),
                    startup,
                    read,
                    rough,
                    write,
                    other,
                    cpu,
                )
            )
            sys.stdout.flush()
    shutil.rmtree(links, ignore_errors=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
