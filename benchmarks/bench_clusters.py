"""The cluster search (issue 18.1) against the gangs and the one-source search, on the pipeline's window sets.

    python benchmarks/bench_clusters.py                         # the dragon, epsilon 1%
    python benchmarks/bench_clusters.py --mesh armadillo.obj --epsilon 0.01 --rounds 3
    python benchmarks/bench_clusters.py --sphere 1000000        # a generated bumpy sphere

Each search runs on the same rows one thread, interleaved (A B C A B C ...,
so that a shared machine's drift slows them alike); each figure is the least
CPU time of the rounds, with its wall time, and the rows are checked equal
(counts exactly, sums to 1e-12).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "meshes"
sys.path.insert(0, str(ROOT))

from blender_addon.core import load_mesh, native, shapes, window_sums  # noqa: E402
from blender_addon.core.mesh import MeshTopology  # noqa: E402
from blender_addon.core.native import UMBRELLA, VALUES  # noqa: E402
from blender_addon.core.zorder import morton_order  # noqa: E402


def _mesh(args):
    if args.sphere:
        sub = max(2, int(round(np.sqrt(args.sphere / 6.0))))
        v, f = shapes.cube_sphere(sub)
        v = shapes.displace(v, f, np.ones(len(v), bool), amplitude=0.02, wavelength=0.3, seed=1)
        return f"bumpy sphere {len(v)}", v, f
    path = Path(args.mesh)
    if not path.is_file():
        path = SHARED / args.mesh
    v, f = load_mesh(str(path))[:2]
    return path.name, np.asarray(v, float), np.asarray(f)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mesh", default="dragon_vrip.ply")
    ap.add_argument("--sphere", type=int, default=0, help="a generated bumpy sphere of about this many vertices")
    ap.add_argument("--epsilon", type=float, default=0.01, help="fraction of the box's largest side")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cells", default="0.333", help="finest cluster cell sides in radii, comma separated")
    ap.add_argument("--levels", default="1", help="cluster levels, comma separated (each pairs with every cell)")
    ap.add_argument("--k", type=int, default=2, help="values averaged at once (VALUES)")
    args = ap.parse_args()
    name, v, f = _mesh(args)
    order = morton_order(v)
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    v, f = v[order], inv[f]
    topo = MeshTopology.build(len(v), f)
    side = float((v.max(0) - v.min(0)).max())
    edge = native.kernel_mesh(topo).mean_edge_length(v)
    vals = np.random.default_rng(0).random((len(v), args.k))
    sets = [
        ("smoothing eps", UMBRELLA, args.epsilon * side, None),
        ("average 2 eps", VALUES, 2 * args.epsilon * side, vals),
    ]
    searches = [("one source", np.inf, np.inf, None), ("gangs", np.inf, 0.0, None)]
    searches += [
        (f"clusters {c} x{lv}", 0.0, np.inf, (float(c), int(lv)))
        for c in args.cells.split(",")
        for lv in args.levels.split(",")
    ]
    print(f"{name}: {len(v)} vertices, mean edge {edge:.4g}, load {os.getloadavg()[0]:.2f}")
    for label, mode, r, data in sets:
        best = {s[0]: (np.inf, np.inf) for s in searches}
        rows = {}
        for _ in range(args.rounds):
            for sname, cr, gr, cell in searches:
                native.CLUSTER_RADIUS, native.GANG_RADIUS = cr, gr
                if cell is not None:
                    native.CLUSTER_CELL, native.CLUSTER_LEVELS = cell
                c0, w0 = time.process_time(), time.perf_counter()
                out = window_sums.window_rows(mode, topo, v, r, data, backend="native", threads=1, zordered=True)
                c1, w1 = time.process_time(), time.perf_counter()
                best[sname] = min(best[sname], (c1 - c0, w1 - w0))
                rows[sname] = out
        ref = rows["one source"]
        print(f"  {label} (r = {r / edge:.2f} mean edges, {ref[:, -1].mean():.0f} members and edge points a row):")
        for sname, _, _, _ in searches:
            cpu, wall = best[sname]
            same = np.array_equal(rows[sname][:, -1], ref[:, -1])
            err = float(np.abs(rows[sname] - ref).max() / max(np.abs(ref).max(), 1e-300))
            print(f"    {sname:18s} {cpu:8.3f} s CPU ({wall:.3f} wall)  counts equal: {same}  max rel diff {err:.1e}")
    print(f"load at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
