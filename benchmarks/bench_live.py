"""Live roughness: the latency from the last change of epsilon to the written map.

    .venv/bin/python benchmarks/bench_live.py                     # Bimba, Armadillo, the dragon
    .venv/bin/python benchmarks/bench_live.py --only armadillo.obj --repeat 3

Runs in the bpy module (``pip install bpy``): each mesh is loaded into an
empty scene, Live is turned on (the first map builds the cache: "first
map"), then epsilon is dragged from 1 % to 2 % in six steps 50 ms apart,
while the script plays Blender's timer (the live poller, every 20 ms as in
Blender). "latency" is from the last change to the map written on the
mesh, as ``live.status.last_latency`` measures it; "compute" is the
worker's part of it; "core" is ``compute_roughness`` alone at 2 % without
the cache. The kernel runs on ``--threads`` threads (default 2). Meshes over
``live.LIVE_VERTEX_LIMIT`` vertices wait ``live.SETTLE_SECONDS`` for the value
to settle, which the latency includes.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "meshes"
sys.path.insert(0, str(ROOT))

MESHES = ("bimba_original.off", "armadillo.obj", "dragon_vrip.ply")
DRAG = (1.2, 1.4, 1.6, 1.8, 2.0)


def pump(live, until, timeout=900.0):
    deadline = time.perf_counter() + timeout
    while not until():
        if time.perf_counter() > deadline:
            raise RuntimeError("no map after %g s" % timeout)
        interval = live._poll()
        time.sleep(live.POLL_INTERVAL if interval is None else interval)


def run_mesh(name, repeat):
    import bpy
    import numpy as np

    from blender_addon import bridge, live
    from blender_addon.core import compute_roughness, load_mesh

    bpy.ops.wm.read_factory_settings(use_empty=True)
    live.status.writes.clear()
    live.status.longest_poll = 0.0
    v, f = load_mesh(SHARED / name)
    obj = bridge.new_mesh_object("Mesh", v, f, bpy.context.scene.collection)
    bpy.context.view_layer.objects.active = obj
    settings = bpy.context.scene.roughness
    settings.epsilon_percent = 1.0
    t0 = time.perf_counter()
    settings.live = True
    pump(live, lambda: len(live.status.writes) == 1)
    first = time.perf_counter() - t0
    latencies, computes = [], []
    for r in range(repeat):
        drag = DRAG if r % 2 == 0 else tuple(reversed((1.0,) + DRAG[:-1]))
        n = len(live.status.writes)
        for value in drag:
            settings.epsilon_percent = value
            end = time.perf_counter() + 0.05
            while time.perf_counter() < end:
                live._poll()
                time.sleep(0.005)
        pump(live, lambda n=n: len(live.status.writes) > n and not live.status.running and live._changed_at is None)
        written = live.status.writes[n:]
        assert written[-1][1] == np.float32(drag[-1]) / 100.0 or abs(written[-1][1] - drag[-1] / 100) < 1e-6
        latencies.append(live.status.last_latency)
        computes.append(live.status.last_seconds)
    me = obj.data
    vv, ff = bridge.read_vertices(me), bridge.read_triangles(me)
    t0 = time.perf_counter()
    compute_roughness(vv, ff, epsilon=0.02, curvature_radius=0.005, iterations=5)
    core = time.perf_counter() - t0
    live.clear()
    return dict(
        name=name,
        n=len(v),
        first=first,
        latency=min(latencies),
        latency_max=max(latencies),
        compute=min(computes),
        core=core,
        poll=live.status.longest_poll,
        settle=len(v) > live.LIVE_VERTEX_LIMIT,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    os.environ["ROUGHNESS_THREADS"] = str(args.threads)

    import blender_addon

    blender_addon.register()
    print(
        "| mesh | vertices | first map (s) | latency (s) | of which compute (s) | core, no cache (s) "
        "| longest poll (ms) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name in args.only or MESHES:
        r = run_mesh(name, args.repeat)
        print(
            "| %s%s | %s | %.3f | %.3f%s | %.3f | %.3f | %.1f |"
            % (
                r["name"],
                " (settles)" if r["settle"] else "",
                format(r["n"], ","),
                r["first"],
                r["latency"],
                "" if args.repeat == 1 else " - %.3f" % r["latency_max"],
                r["compute"],
                r["core"],
                1000 * r["poll"],
            ),
            flush=True,
        )
    blender_addon.unregister()


if __name__ == "__main__":
    main()
