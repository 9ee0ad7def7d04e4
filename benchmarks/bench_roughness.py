"""Time and peak memory of the roughness, stage by stage, on both backends; prints a table.

    python3 benchmarks/bench_roughness.py                  # generated 10K..1M, the real meshes
    python3 benchmarks/bench_roughness.py --only armadillo.obj dragon_vrip.ply
    python3 benchmarks/bench_roughness.py --threads 1 2    # the kernel on 1 and on 2 threads
    python3 benchmarks/bench_roughness.py --with-5m        # and a generated 5M mesh
    python3 benchmarks/bench_roughness.py --numpy-max 0    # the native backend only

Each run is a fresh subprocess, so that its peak resident memory (ru_maxrss)
is its own. epsilon = 1 %, curvature radius = 0.5 % of the bounding-box
side, 5 iterations, as in the paper. Every mesh runs on the native kernel
for each thread count, and on the numpy backend (one thread) where it has
at most --numpy-max vertices: numpy is some ten times slower, and minutes
long beyond that. "windows" is the time spent in the window sums; the
times are wall clock, but "CPU" (the process's CPU time of the computation,
all threads) is the figure to compare on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "meshes"
sys.path.insert(0, str(ROOT))

# cube_sphere(n) has 6 n^2 + 2 vertices.
GENERATED = {
    "sphere-10K": 41,
    "sphere-40K": 82,
    "sphere-160K": 163,
    "sphere-400K": 258,
    "sphere-1M": 408,
    "sphere-2.5M": 645,
    "sphere-5M": 913,
}
# The real meshes and their vertex counts (to choose the numpy runs before loading them).
REAL = {"bimba_original.off": 8_857, "armadillo.obj": 40_002, "fandisk.obj": 6_475, "dragon_vrip.ply": 437_645}


def load(name):
    from blender_addon.core import load_mesh
    from blender_addon.core.shapes import cube_sphere, displace

    if name in GENERATED:
        v, f = cube_sphere(GENERATED[name])
        # A bumpy cap, so that the map is not trivially zero.
        v = displace(v, f, v[:, 2] > 0.5, 0.005, 0.02, seed=0)
        return v, f
    return load_mesh(SHARED / name)


def _seconds(x):
    """Three digits under a second (Armadillo's 0.16 and 0.09 s said too little of two threads' gain), two above."""
    return f"{x:.3f} s" if x < 1.0 else f"{x:.2f} s"


def run_one(name, epsilon, radius, backend, threads):
    from blender_addon.core import compute_roughness

    t0 = time.perf_counter()
    v, f = load(name)
    t_load = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    r = compute_roughness(v, f, epsilon=epsilon, curvature_radius=radius, backend=backend, threads=threads)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    t = r.timings
    print(
        json.dumps(
            {
                "mesh": name,
                "vertices": len(v),
                "load": t_load,
                "backend": r.backend,
                "threads": r.threads,
                "windows": t["windows"],
                "curvature": t["curvature"] + t["curvature_smoothed"],
                "smoothing": t["smoothing"],
                "averages": t["average"] + t["average_smoothed"],
                "total": total,
                "cpu": cpu,
                "edge": r.mean_edge_length,
                "peak_mb": peak,
            }
        )
    )


def timed_library():
    """The library the native runs load, and how it was built (issue 18.5: users get the zig build)."""
    from blender_addon.core.native import loader, platforms

    try:
        path = loader._library_file()
    except loader.NativeUnavailable as exc:
        return f"no library ({exc})"
    record = platforms.recorded_build(lib_dir=os.path.dirname(path))
    how = f"{record['compiler']} {record.get('compiler_version', '')}, as recorded" if record else "the host cc build"
    return f"{path} ({how})"


def _vertices(name):
    return 6 * GENERATED[name] ** 2 + 2 if name in GENERATED else REAL.get(name)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--max-vertices", type=int, default=1_100_000)
    ap.add_argument("--only", nargs="*", help="mesh names (generated or files in ../shared/meshes)")
    ap.add_argument("--epsilon", type=float, default=0.01)
    ap.add_argument("--curvature-radius", type=float, default=0.005)
    ap.add_argument("--threads", type=int, nargs="*", default=[2], help="thread counts of the native runs (default: 2)")
    ap.add_argument(
        "--numpy-max",
        type=int,
        default=200_000,
        help="run the numpy backend too on meshes of at most this many vertices",
    )
    ap.add_argument("--with-5m", action="store_true", help="add the generated 5M-vertex mesh")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--backend", default="native", help=argparse.SUPPRESS)
    ap.add_argument("--run-threads", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        return run_one(args.one, args.epsilon, args.curvature_radius, args.backend, args.run_threads)

    names = args.only or [n for n, k in GENERATED.items() if 6 * k * k + 2 <= args.max_vertices]
    if args.with_5m and "sphere-5M" not in names:
        names.append("sphere-5M")
    if not args.only:
        if SHARED.is_dir():
            names += [n for n in REAL if (SHARED / n).exists()]
        else:
            print(f"({SHARED} is absent: generated meshes only)")
    cols = (
        "mesh",
        "vertices",
        "edge/D",
        "backend",
        "threads",
        "windows",
        "curvature",
        "smoothing",
        "averages",
        "total",
        "CPU",
        "peak MB",
    )
    print(f"# {time.strftime('%Y-%m-%d %H:%M')}, load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"# the native runs time {timed_library()}")
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for name in names:
        runs = [("native", t) for t in args.threads]
        n = _vertices(name)
        if args.numpy_max > 0 and (n is None or n <= args.numpy_max):
            runs.append(("numpy", 1))
        for backend, threads in runs:
            cmd = [
                sys.executable,
                __file__,
                "--one",
                name,
                "--epsilon",
                str(args.epsilon),
                "--curvature-radius",
                str(args.curvature_radius),
                "--backend",
                backend,
                "--run-threads",
                str(threads),
            ]
            out = subprocess.run(cmd, capture_output=True, text=True)
            if out.returncode:
                print(f"| {name} | failed: {out.stderr.strip().splitlines()[-1:]} |")
                continue
            row = json.loads(out.stdout.strip().splitlines()[-1])
            print(
                "| "
                + " | ".join(
                    [row["mesh"], f"{row['vertices']:,}", f"{row['edge']:.4f}", row["backend"], str(row["threads"])]
                    + [_seconds(row[k]) for k in ("windows", "curvature", "smoothing", "averages", "total", "cpu")]
                    + [f"{row['peak_mb']:.0f}"]
                )
                + " |",
                flush=True,
            )


if __name__ == "__main__":
    main()
