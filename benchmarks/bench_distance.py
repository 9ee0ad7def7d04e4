"""Time of the distortion metrics (Hausdorff mean, MSDM2) on pairs of meshes; prints a table.

    python3 benchmarks/bench_distance.py                  # generated pairs, and the real meshes
    python3 benchmarks/bench_distance.py --only armadillo
    python3 benchmarks/bench_distance.py --neighbourhood ball
    python3 benchmarks/bench_distance.py --only armadillo --window full   # the rules before MEPP2's
    python3 benchmarks/bench_distance.py --only armadillo --backend native numpy

Each pair runs in a fresh subprocess so that its peak resident memory
(ru_maxrss) is its own. The distorted mesh is the reference with the
masking noise of spec §5 on every vertex (a = 0.0015 D, seed 0), except
the "remeshed" pair, which compares two tessellations of one sphere.
MSDM2's time includes its curvature maps (three scales, two meshes; by
MEPP2's rules, the default, each direction takes D from its sampled mesh,
so twice that where the two boxes differ); the columns after it split it
into curvature, closest points and the local statistics.
"""

from __future__ import annotations

import argparse
import importlib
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

# name: (reference, distorted); cube_sphere(n) has 6 n^2 + 2 vertices.
GENERATED = {
    "sphere-10K": ("cube_sphere:41", "noise"),
    "sphere-40K": ("cube_sphere:82", "noise"),
    "sphere-160K": ("cube_sphere:163", "noise"),
    "remeshed-40K": ("icosphere:6", "cube_sphere:82"),
}
REAL = {
    "armadillo": ("armadillo.obj", "noise"),
    "dragon": ("dragon_vrip.ply", "noise"),
}


def load(spec):
    from blender_addon.core.io import load_mesh
    from blender_addon.core.shapes import cube_sphere, displace, icosphere

    if ":" in spec:
        kind, n = spec.split(":")
        v, f = {"cube_sphere": cube_sphere, "icosphere": icosphere}[kind](int(n))
        # A bumpy cap, so that the curvature is not constant.
        return displace(v, f, v[:, 2] > 0.5, 0.005, 0.02, seed=0), f
    return load_mesh(SHARED / spec)


class _Clock:
    """Accumulates the time spent in some functions of a module (or class)."""

    def __init__(self, module, names):
        self.total = dict.fromkeys(names, 0.0)
        for name in names:
            setattr(module, name, self._wrap(name, getattr(module, name)))

    def _wrap(self, name, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.total[name] += time.perf_counter() - t0

        return timed


def run_one(name, neighbourhood, backend, window):
    from blender_addon.core import distance
    from blender_addon.core.masking import masking_noise

    # The module, not the function of the same name that blender_addon.core exports.
    msdm2 = importlib.import_module("blender_addon.core.msdm2")
    msdm2_local = importlib.import_module("blender_addon.core.msdm2_local")
    msdm2_mepp2 = importlib.import_module("blender_addon.core.msdm2_mepp2")
    from blender_addon.core import mepp2_window
    from blender_addon.core.native import mepp2 as native_mepp2

    ref_spec, dist_spec = {**GENERATED, **REAL}[name]
    v, f = load(ref_spec)
    if dist_spec == "noise":
        w, g = masking_noise(v, None, 0.0015, seed=0), f
    else:
        w, g = load(dist_spec)
    t0 = time.perf_counter()
    h = distance.surface_distance(v, f, w, g, backend=backend)
    t_h = time.perf_counter() - t0
    clock = _Clock(msdm2_local, ["scale_curvatures", "window_moments", "ball_moments"])
    walk_curvature = _Clock(msdm2_mepp2.Mepp2Curvatures, ["prepare"])
    walk_stats = [_Clock(native_mepp2, ["local_scores"]), _Clock(mepp2_window, ["local_scores"])]
    closest = distance.TriangleBVH.closest
    spent = [0.0]

    def timed_closest(self, points, *a, **k):
        t = time.perf_counter()
        try:
            return closest(self, points, *a, **k)
        finally:
            spent[0] += time.perf_counter() - t

    distance.TriangleBVH.closest = timed_closest
    t0, c0 = time.perf_counter(), time.process_time()
    m = msdm2.msdm2(v, f, w, g, neighbourhood=neighbourhood, window=window, backend=backend)
    t_m, cpu_m = time.perf_counter() - t0, time.process_time() - c0
    c = clock.total
    print(
        json.dumps(
            {
                "pair": name,
                "backend": backend,
                "window": window,
                "ref": len(v),
                "dist": len(w),
                "hausdorff_s": t_h,
                "msdm2_s": t_m,
                "msdm2_cpu_s": cpu_m,
                "curvature_s": c["scale_curvatures"] + walk_curvature.total["prepare"],
                "closest_s": spent[0],
                "stats_s": c["window_moments"] + c["ball_moments"] + sum(k.total["local_scores"] for k in walk_stats),
                "hausdorff_rel": h.mean_relative,
                "msdm2": m,
                "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            }
        )
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="pair names (default: all)")
    ap.add_argument("--neighbourhood", default="window", choices=("window", "ball"))
    ap.add_argument("--window", default="mepp2", choices=("mepp2", "full"), help="MSDM2's rules (default: MEPP2's)")
    ap.add_argument(
        "--backend",
        nargs="*",
        default=["native"],
        choices=("native", "numpy"),
        help="the window sums' backends to run, side by side (default: native)",
    )
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        run_one(args.one, args.neighbourhood, args.backend[0], args.window)
        return
    names = list(GENERATED)
    if SHARED.is_dir():
        names += list(REAL)
    else:
        print(f"# {SHARED} is absent: generated pairs only")
    if args.only:
        names = [n for n in names if n in args.only]
    head = (
        "pair",
        "backend",
        "ref",
        "dist",
        "hausdorff s",
        "msdm2 s",
        "msdm2 CPU s",
        "curv s",
        "closest s",
        "stats s",
        "hausdorff/D",
        "msdm2",
        "peak MB",
    )
    print(
        f"# {time.strftime('%Y-%m-%d %H:%M')}, load average {os.getloadavg()[0]:.1f}; "
        f"MSDM2 rules: {args.window}, neighbourhood: {args.neighbourhood}; times in seconds"
    )
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for name in names:
        for backend in args.backend:
            out = subprocess.run(
                [
                    sys.executable,
                    __file__,
                    "--one",
                    name,
                    "--neighbourhood",
                    args.neighbourhood,
                    "--window",
                    args.window,
                    "--backend",
                    backend,
                ],
                capture_output=True,
                text=True,
            )
            if out.returncode:
                print(f"| {name} | {backend} | failed: {out.stderr.strip().splitlines()[-1]} |")
                continue
            r = json.loads(out.stdout.strip().splitlines()[-1])
            print(
                f"| {r['pair']} | {r['backend']} | {r['ref']:,} | {r['dist']:,} | {r['hausdorff_s']:.2f} "
                f"| {r['msdm2_s']:.2f} | {r['msdm2_cpu_s']:.2f} | {r['curvature_s']:.2f} "
                f"| {r['closest_s']:.2f} | {r['stats_s']:.2f} "
                f"| {r['hausdorff_rel']:.3e} | {r['msdm2']:.4f} | {r['peak_mb']:.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
