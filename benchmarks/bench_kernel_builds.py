"""Builds of the kernel against each other, on the same windows, in one process, interleaved.

    python benchmarks/bench_kernel_builds.py                       # the package's library alone
    python benchmarks/bench_kernel_builds.py A.so B.so --mesh armadillo.obj
    python benchmarks/bench_kernel_builds.py --gcc --zig O2 O3 O2+fno-plt   # builds them first

Every library is loaded at once (ctypes loads two files of one name side by
side when their paths differ) and the window sums of each mode run on each
library in turn, A B C A B C ..., so that a machine whose speed drifts (a
shared one) slows them alike; each figure is the least CPU time of the
rounds, per call, and the table names the file and the flags it timed.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "meshes"
sys.path.insert(0, str(ROOT))

from blender_addon.core import load_mesh, shapes  # noqa: E402
from blender_addon.core.mesh import MeshTopology  # noqa: E402
from blender_addon.core.native import loader, platforms, window_calls  # noqa: E402
from blender_addon.core.zorder import morton_order  # noqa: E402

# (label, mode, radius as a fraction of the box side, gangs): the pipeline's window sets.
CASES = [
    ("smoothing eps", window_calls.UMBRELLA, 0.01, None),
    ("average 2 eps", window_calls.VALUES, 0.02, None),
    ("tensors rho", window_calls.TENSORS, 0.005, None),
    ("moments", window_calls.MOMENTS, 0.01, None),
    ("gangs 2 eps", window_calls.VALUES, 0.02, True),
]


def open_library(path):
    lib = ctypes.CDLL(os.path.abspath(path))
    for name, (restype, argtypes) in loader.SIGNATURES.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = restype, argtypes
    if lib.rk_version() != loader.KERNEL_VERSION:
        raise SystemExit(f"{path} is kernel version {lib.rk_version()}, not {loader.KERNEL_VERSION}")
    return lib


def build(out_dir, label, command):
    path = os.path.join(out_dir, label.replace(" ", "_") + ".so")
    subprocess.run(command + ["-o", path] + platforms.sources() + ["-lm"], check=True)
    return path


def mesh(name):
    if name.startswith("sphere-"):
        v, f = shapes.cube_sphere(int(name.split("-")[1]))
        return shapes.displace(v, f, v[:, 2] > 0.5, 0.005, 0.02, seed=0), f
    return load_mesh(SHARED / name)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("libraries", nargs="*", help="library files (default: the package's, as the loader finds it)")
    ap.add_argument(
        "--zig", nargs="*", default=[], help="zig builds of the host to add: flags without their dash, joined by +"
    )
    ap.add_argument("--gcc", action="store_true", help="add a cc build with platforms.CFLAGS (the loader's)")
    ap.add_argument("--mesh", default="armadillo.obj", help="a file of ../shared/meshes or sphere-N (cube_sphere)")
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args(argv)

    libs = [(p, "given") for p in args.libraries]
    tmp = tempfile.mkdtemp(prefix="bench_kernel_builds-")
    if args.gcc:
        cmd = [os.environ.get("CC", "cc"), *platforms.CFLAGS, *platforms.LINK_FLAGS, "-fPIC"]
        libs.append((build(tmp, "cc", cmd), " ".join(cmd[1:])))
    if args.zig:
        target = platforms.TARGETS[platforms.host_tag()][0]
        for i, spec in enumerate(args.zig):
            flags = " ".join("-" + word for word in spec.split("+"))
            cmd = [sys.executable, "-m", "ziglang", "cc", "-target", target, *flags.split()]
            cmd += ["-ffp-contract=off", "-std=c99", *platforms.LINK_FLAGS, "-s", "-fPIC"]
            libs.append((build(tmp, f"zig{i}", cmd), "zig " + flags))
    if not libs:
        libs.append((loader._library_file(), "the loader's"))
    opened = [open_library(p) for p, _ in libs]

    v, f = mesh(args.mesh)
    order = morton_order(v)
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    v = np.ascontiguousarray(v[order])
    topo = MeshTopology.build(len(v), inverse[f])
    km = window_calls.KernelMesh(topo)
    side = float((v.max(0) - v.min(0)).max())
    rng = np.random.default_rng(0)
    values = rng.normal(size=(len(v), 2))
    tensors = rng.normal(size=(km.n_edges, 6))
    sources = np.arange(len(v), dtype=np.int64)
    print(f"# {time.strftime('%Y-%m-%d %H:%M')}, load {os.getloadavg()[0]:.1f}, {args.mesh} ({len(v):,} vertices)")
    for i, (path, how) in enumerate(libs):
        print(f"# {chr(65 + i)}: {path} ({how})")
    print("| window set | " + " | ".join(chr(65 + i) for i in range(len(libs))) + " |")
    print("|---|" + "---|" * len(libs))
    for label, mode, fraction, gangs in CASES:
        data = {window_calls.UMBRELLA: None, window_calls.VALUES: values[:, :1], window_calls.TENSORS: tensors}.get(
            mode, values
        )
        checked, k = window_calls.checked_data(mode, data, km)
        out = np.zeros((len(v), window_calls.width(mode, k)))
        saved = window_calls._gang_radius
        window_calls._gang_radius = (lambda: 0.0) if gangs else (lambda: np.inf)
        try:
            calls = [window_calls.BlockCall(lib, mode, km, v, checked, k, fraction * side, out) for lib in opened]
        finally:
            window_calls._gang_radius = saved
        scratch = window_calls.Scratch(len(v))
        best = [np.inf] * len(calls)
        rows = []
        for _ in range(args.rounds):
            for j, call in enumerate(calls):
                t0 = time.process_time()
                call(sources, scratch)
                best[j] = min(best[j], time.process_time() - t0)
                rows.append(out.copy())
        same = all(np.array_equal(rows[j], rows[0]) for j in range(len(calls)))
        cells = [f"{b * 1000:.1f} ms" + ("" if j == 0 else f" ({b / best[0]:.2f})") for j, b in enumerate(best)]
        print(f"| {label} | " + " | ".join(cells) + " |" + ("" if same else " rows differ!"), flush=True)


if __name__ == "__main__":
    main()
