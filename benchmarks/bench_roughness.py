"""Time and peak memory of the roughness, stage by stage; prints a table.

    python3 benchmarks/bench_roughness.py                 # generated 10K..1M, and the real meshes
    python3 benchmarks/bench_roughness.py --max-vertices 200000
    python3 benchmarks/bench_roughness.py --only armadillo.obj
    python3 benchmarks/bench_roughness.py --workers 1     # one process, no fork

Each mesh runs in a fresh subprocess so that its peak resident memory
(ru_maxrss, its own plus its worker processes') is its own. epsilon = 1 %,
curvature radius = 0.5 % of the bounding-box side, 5 iterations, as in the
paper. The window searches use one process per core by default
(core/parallel.py); "windows" is the search time of the main process.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "meshes"
sys.path.insert(0, str(ROOT))

# cube_sphere(n) has 6 n^2 + 2 vertices.
GENERATED = {"sphere-10K": 41, "sphere-40K": 82, "sphere-160K": 163, "sphere-400K": 258, "sphere-1M": 408}
REAL = ("bimba_original.off", "armadillo.obj", "fandisk.obj", "dragon_vrip.ply")


def load(name):
    from blender_addon.core import load_mesh
    from blender_addon.core.shapes import cube_sphere, displace

    if name in GENERATED:
        v, f = cube_sphere(GENERATED[name])
        # A bumpy cap, so that the map is not trivially zero.
        v = displace(v, f, v[:, 2] > 0.5, 0.005, 0.02, seed=0)
        return v, f
    return load_mesh(SHARED / name)


def run_one(name, epsilon, radius, workers):
    from blender_addon.core import compute_roughness
    from blender_addon.core.parallel import resolve_workers

    t0 = time.perf_counter()
    v, f = load(name)
    t_load = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = compute_roughness(v, f, epsilon=epsilon, curvature_radius=radius, workers=workers)
    total = time.perf_counter() - t0
    # The worker processes' peak adds to this one's (an upper bound: their
    # copy-on-write pages are counted twice).
    peak = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            + resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024.0
    t = r.timings
    print(json.dumps({
        "mesh": name, "vertices": len(v), "load": t_load,
        "windows": t["windows"], "curvature": t["curvature"] + t["curvature_smoothed"],
        "smoothing": t["smoothing"], "averages": t["average"] + t["average_smoothed"],
        "total": total, "edge": r.mean_edge_length, "peak_mb": peak,
        "workers": resolve_workers(workers, len(v)),
    }))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--max-vertices", type=int, default=1_100_000)
    ap.add_argument("--only", nargs="*", help="mesh names (generated or files in ../shared/meshes)")
    ap.add_argument("--epsilon", type=float, default=0.01)
    ap.add_argument("--curvature-radius", type=float, default=0.005)
    ap.add_argument("--workers", type=int, default=None,
                    help="processes per mesh (default: one per core, as compute_roughness does)")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        return run_one(args.one, args.epsilon, args.curvature_radius, args.workers)

    names = args.only or [n for n, k in GENERATED.items() if 6 * k * k + 2 <= args.max_vertices]
    if not args.only:
        if SHARED.is_dir():
            names += [n for n in REAL if (SHARED / n).exists()]
        else:
            print(f"({SHARED} is absent: generated meshes only)")
    cols = ("mesh", "vertices", "edge/D", "workers", "windows", "curvature", "smoothing", "averages", "total",
            "peak MB")
    print(" | ".join(cols))
    print(" | ".join("---" for _ in cols))
    for name in names:
        cmd = [sys.executable, __file__, "--one", name, "--epsilon", str(args.epsilon),
               "--curvature-radius", str(args.curvature_radius)]
        if args.workers is not None:
            cmd += ["--workers", str(args.workers)]
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode:
            print(f"{name} | failed: {out.stderr.strip().splitlines()[-1:]}")
            continue
        row = json.loads(out.stdout.strip().splitlines()[-1])
        print(" | ".join([row["mesh"], f"{row['vertices']:,}", f"{row['edge']:.4f}", str(row["workers"])]
                         + [f"{row[k]:.2f} s" for k in ("windows", "curvature", "smoothing", "averages", "total")]
                         + [f"{row['peak_mb']:.0f}"]), flush=True)


if __name__ == "__main__":
    main()
