"""The kernel's arm64 build, run here under qemu-aarch64, writes the same bytes as this machine's.

The gangs test two sources at a time with SSE2 on x86-64, NEON on arm64
and plain C elsewhere (``RK_PLAIN_PAIRS`` forces it); each lane rounds as
the scalar code, so the three must agree bit for bit. Only x86 runs the
rest of the suite, so this is where the NEON code (Apple silicon, arm64
Linux and Windows) meets a test: ``tests/native_harness/rows_harness.c``
computes the rows of a bumpy sphere at several radii (the gangs' and the
one-source search's, every mode but MSDM2's), built for arm64 by
zig and run by qemu's user mode, against the host's two builds.
"""

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
import build_native  # noqa: E402  (standard library only)

sys.path.pop(0)
platforms = build_native.platforms
HARNESS = os.path.join(ROOT, "tests", "native_harness", "rows_harness.c")
QEMU = shutil.which("qemu-aarch64") or shutil.which("qemu-aarch64-static")
CC = shutil.which(os.environ.get("CC", "cc"))

pytestmark = [
    pytest.mark.skipif(not os.path.isfile(platforms.SOURCE), reason="the kernel's source is not in the package"),
    pytest.mark.skipif(platforms.host_tag() != "linux-x86_64", reason="compares with the x86-64 Linux build"),
    pytest.mark.skipif(QEMU is None, reason="no qemu-aarch64 (apt-get install qemu-user)"),
    pytest.mark.skipif(build_native.find_zig() is None, reason="no zig: pip install ziglang"),
    pytest.mark.skipif(CC is None, reason="no system cc"),
]


def _dump(folder):
    from blender_addon.core import shapes
    from blender_addon.core.mesh import MeshTopology
    from blender_addon.core.zorder import morton_order

    v, f = shapes.cube_sphere(24)
    v = shapes.displace(v, f, v[:, 2] > -0.3, amplitude=0.03, wavelength=0.25, seed=3)
    order = morton_order(v)
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    v, f = v[order], inverse[f]
    topo = MeshTopology.build(len(v), f)
    edge = float(np.linalg.norm(v[topo.edges[:, 1]] - v[topo.edges[:, 0]], axis=1).mean())
    values = np.random.default_rng(7).normal(size=(len(v), 3))
    arrays = {
        "head": np.array([len(v), len(topo.indices), values.shape[1]], dtype=np.int64),
        "pos": np.ascontiguousarray(v, dtype=np.float64),
        "indptr": topo.indptr.astype(np.int64),
        "indices": topo.indices.astype(np.int32),
        "hedge": topo.halfedge_edge.astype(np.int32),
        "values": values,
        "etens": np.random.default_rng(8).normal(size=(len(topo.edges), 6)),
        # Below, at and above GANG_RADIUS, and wide: every path of the gangs.
        "radii": np.array([0.7, 1.5, 2.5, 4.5, 9.0]) * edge,
    }
    for name, a in arrays.items():
        a.tofile(os.path.join(folder, name + ".bin"))


def _run(program, folder, *prefix):
    proc = subprocess.run([*prefix, program], cwd=folder, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    with open(os.path.join(folder, "out.bin"), "rb") as fh:
        return fh.read()


def test_the_arm64_build_writes_the_bytes_of_the_x86_build_and_of_plain_c(tmp_path):
    _dump(tmp_path)
    source_dir = platforms.SOURCE_DIR
    sources = platforms.sources()
    flags = [*platforms.CFLAGS, "-I", source_dir]
    host, plain, arm = (str(tmp_path / name) for name in ("host", "plain", "arm64"))
    for cmd in (
        [CC, *flags, "-o", host, HARNESS, *sources, "-lm"],
        [CC, *flags, "-DRK_PLAIN_PAIRS", "-o", plain, HARNESS, *sources, "-lm"],
        [*build_native.find_zig(), "cc", "-target", "aarch64-linux-musl", "-static", *flags, "-o", arm, HARNESS,
         *sources, "-lm"],
    ):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
    want = _run(host, tmp_path)
    assert len(want) > 1_000_000  # five radii of rows, not an empty file
    assert _run(plain, tmp_path) == want
    assert _run(arm, tmp_path, QEMU) == want
