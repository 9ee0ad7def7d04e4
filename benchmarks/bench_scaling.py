"""Seconds against vertices, log-log, with the fitted slopes (issue 18.7).

    python benchmarks/bench_scaling.py --out /tmp/scaling              # 10K..1M
    python benchmarks/bench_scaling.py --out /tmp/scaling --max-vertices 6000000   # to 5M: long
    python benchmarks/bench_scaling.py --replot /tmp/scaling/scaling.json --out /tmp/scaling2 --metric cpu

The generated bumpy spheres of bench_roughness.py (10K, 40K, 160K, 400K,
1M, 2.5M, 5M vertices) run the whole pipeline (epsilon 1%, rho 0.5%, 5
iterations), each run in a fresh process (bench_roughness.py --one): the
native kernel on 1 and 2 threads, numpy on one where the mesh has at most
--numpy-max vertices. The output folder gets scaling.json (every run, with
wall and CPU seconds, the peak memory, the machine's load before each run
and the library timed), scaling.png (wall seconds against vertices on
log-log axes, one line per series, the slope of a least-squares fit of
log t on log N in the legend) and scaling.md (the table); files are created,
never overwritten. A series' slope is 1 where the cost follows the vertex
count, 2 where each window grows with it (a fixed relative epsilon).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import bench_roughness  # noqa: E402  (beside this script)
import tiny_png  # noqa: E402

SERIES = (("native", 1), ("native", 2), ("numpy", 1))


def run(name, backend, threads, epsilon, radius):
    cmd = [sys.executable, str(HERE / "bench_roughness.py"), "--one", name, "--backend", backend]
    cmd += ["--run-threads", str(threads), "--epsilon", str(epsilon), "--curvature-radius", str(radius)]
    load = os.getloadavg()[0]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode:
        return {"mesh": name, "backend": backend, "threads": threads, "error": out.stderr.strip()[-300:]}
    row = json.loads(out.stdout.strip().splitlines()[-1])
    row.update(load_before=load, requested_threads=threads)
    return row


def slope(rows, metric="total"):
    """The least-squares slope of log(seconds) on log(vertices), or None under two points."""
    pts = [(r["vertices"], r[metric]) for r in rows if "total" in r and r[metric] > 0]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def label(backend, threads):
    return f"{backend}, {threads} thread" + ("s" if threads > 1 else "")


def write_new(path, data, binary=False):
    """Create ``path`` (refusing one that exists: a benchmark never overwrites a result)."""
    with open(path, "xb" if binary else "x") as fh:
        fh.write(data)


def report(rows, meta, out_dir, metric="total"):
    groups = {s: [r for r in rows if (r.get("backend"), r.get("requested_threads")) == s] for s in SERIES}
    series = []
    for (backend, threads), rs in groups.items():
        ok = sorted((r for r in rs if "total" in r), key=lambda r: r["vertices"])
        if ok:
            k = slope(ok, metric)
            name = label(backend, threads) + (f": slope {k:.2f}" if k is not None else "")
            series.append((name, [r["vertices"] for r in ok], [r[metric] for r in ok]))
    what = "wall" if metric == "total" else "cpu"
    title = f"roughness, {what} seconds against vertices, log-log ({meta['when']}, load {meta['load']:.1f})"
    png = tiny_png.loglog_png(series, title, "vertices", f"{what} seconds")
    lines = [
        f"# {meta['when']}, load {meta['load']:.1f} at the start, {meta['cores']} cores; library: {meta['library']}",
        "",
        "| mesh | vertices | backend | threads | wall s | CPU s | peak MB | load before |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (r.get("vertices", 0), r["backend"], r["requested_threads"])):
        if "total" not in r:
            lines.append(f"| {r['mesh']} | | {r['backend']} | {r['threads']} | failed: {r['error'][-80:]} | | | |")
            continue
        lines.append(
            f"| {r['mesh']} | {r['vertices']:,} | {r['backend']} | {r['threads']} | {r['total']:.2f} | "
            f"{r['cpu']:.2f} | {r['peak_mb']:.0f} | {r['load_before']:.1f} |"
        )
    lines += ["", f"Fitted slopes of log({what} s) on log(N): " + "; ".join(s[0] for s in series), ""]
    os.makedirs(out_dir, exist_ok=True)
    write_new(os.path.join(out_dir, "scaling.png"), png, binary=True)
    write_new(os.path.join(out_dir, "scaling.md"), "\n".join(lines))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="a folder for scaling.json, scaling.png and scaling.md (new files)")
    ap.add_argument("--max-vertices", type=int, default=1_100_000, help="largest mesh (5M: 6000000)")
    ap.add_argument("--numpy-max", type=int, default=170_000, help="numpy runs up to this many vertices")
    ap.add_argument("--epsilon", type=float, default=0.01)
    ap.add_argument("--curvature-radius", type=float, default=0.005)
    ap.add_argument("--replot", help="redraw from a scaling.json instead of running")
    ap.add_argument(
        "--metric",
        choices=("wall", "cpu"),
        default="wall",
        help="what the picture and the slopes show: wall seconds, or CPU seconds (all threads; on a loaded machine)",
    )
    args = ap.parse_args(argv)
    if args.replot:
        with open(args.replot) as fh:
            saved = json.load(fh)
        print(report(saved["runs"], saved["meta"], args.out, "total" if args.metric == "wall" else "cpu"))
        return
    names = [n for n in bench_roughness.GENERATED if bench_roughness._vertices(n) <= args.max_vertices]
    meta = {
        "when": time.strftime("%Y-%m-%d %H:%M"),
        "load": os.getloadavg()[0],
        "cores": os.cpu_count(),
        "library": bench_roughness.timed_library(),
        "epsilon": args.epsilon,
        "curvature_radius": args.curvature_radius,
    }
    os.makedirs(args.out, exist_ok=True)
    rows = []
    for name in names:
        for backend, threads in SERIES:
            if backend == "numpy" and bench_roughness._vertices(name) > args.numpy_max:
                continue
            row = run(name, backend, threads, args.epsilon, args.curvature_radius)
            rows.append(row)
            shown = f"{row['total']:.2f} s wall, {row['cpu']:.2f} s CPU" if "total" in row else row["error"]
            print(f"{name} {label(backend, threads)}: {shown} (load {os.getloadavg()[0]:.1f})", flush=True)
    write_new(os.path.join(args.out, "scaling.json"), json.dumps({"meta": meta, "runs": rows}, indent=1))
    print(report(rows, meta, args.out, "total" if args.metric == "wall" else "cpu"))


if __name__ == "__main__":
    main()
