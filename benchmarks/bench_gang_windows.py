"""CPU seconds of the gangs' window sums (gang_windows.c), one mode at a time, on one thread.

    python3 benchmarks/bench_gang_windows.py --mesh sphere-1M --mode umbrella --passes 3
    python3 benchmarks/bench_gang_windows.py --mesh sphere-400K --mode values --check /tmp/rows.npy

The mesh (bench_roughness.py's generated spheres, or a file there) is cached
as an .npz under --cache, renumbered along the Z-order curve as the pipeline
does, its topology built by the kernel. The windows are those of the whole
pipeline at epsilon = 2.2 %, rho = 1.1 % of the box's largest side (the 5M
sphere's windows in mean edges at ε 1 %, on the 1M sphere): UMBRELLA at ε,
VALUES (one random value) at 2ε, TENSORS (random (E, 6) data) at ρ. Prints
one line of JSON: the CPU seconds of each pass. --check saves the rows of
the last pass (or, if the file exists, compares them bit for bit).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def mesh(name, cache):
    path = Path(cache) / f"gangs-{name}.npz"
    if path.exists():
        z = np.load(path)
        return z["v"], z["f"]
    import bench_roughness

    v, f = bench_roughness.load(name)
    np.savez(path, v=v, f=f)
    return v, f


def main():
    from blender_addon.core import MeshTopology, window_sums
    from blender_addon.core.native import TENSORS, UMBRELLA, VALUES
    from blender_addon.core.zorder import morton_order

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mesh", default="sphere-400K")
    ap.add_argument("--mode", choices=["umbrella", "values", "tensors"], default="umbrella")
    ap.add_argument("--epsilon", type=float, default=0.022)
    ap.add_argument("--rho", type=float, default=0.011)
    ap.add_argument("--passes", type=int, default=1)
    ap.add_argument("--cache", default="/tmp")
    ap.add_argument("--check", default=None)
    a = ap.parse_args()

    v, f = mesh(a.mesh, a.cache)
    order = morton_order(v)
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    v, f = np.ascontiguousarray(v[order]), inverse[f]
    topo = MeshTopology.build(len(v), f, backend="native")
    d = float((v.max(axis=0) - v.min(axis=0)).max())
    rng = np.random.default_rng(7)
    mode, radius, data = {
        "umbrella": (UMBRELLA, a.epsilon * d, None),
        "values": (VALUES, 2 * a.epsilon * d, rng.normal(size=len(v))),
        "tensors": (TENSORS, a.rho * d, rng.normal(size=(len(topo.edges), 6))),
    }[a.mode]
    seconds = []
    for _ in range(a.passes):
        c0 = time.process_time()
        rows = window_sums.window_rows(mode, topo, v, radius, data, backend="native", threads=1, zordered=True)
        seconds.append(round(time.process_time() - c0, 4))
    if a.check:
        p = Path(a.check)
        if p.exists():
            want = np.load(p)
            same = bool(np.array_equal(rows, want))
            rel = float(np.max(np.abs(rows - want)) / max(np.max(np.abs(want)), 1e-300))
            print(json.dumps({"same_bits": same, "max_rel": rel}))
        else:
            np.save(p, rows)
    print(json.dumps({"mesh": a.mesh, "mode": a.mode, "n": len(v), "cpu": seconds}))


if __name__ == "__main__":
    main()
