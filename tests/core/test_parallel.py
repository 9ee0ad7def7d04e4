"""The window searches shared among forked worker processes (core/parallel.py).

- The roughness is bit for bit the same with 1, 2 and 3 processes.
- A cancel from the progress callback stops every worker; none is left behind.
- A failure in a worker reaches the caller with the worker's traceback.
- The default count honours ROUGHNESS_WORKERS and stays 1 inside Blender's UI.
"""

import os
import sys
import types

import numpy as np
import pytest

from blender_addon.core import ComputationCancelled, MeshTopology, RoughnessError, compute_roughness, shapes
from blender_addon.core import parallel

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="worker processes need os.fork")


@pytest.fixture
def small_blocks(monkeypatch):
    # Small meshes, several blocks: the parallel path runs on a test-sized mesh.
    monkeypatch.setattr(parallel, "BLOCK_SOURCES", 300)


@pytest.fixture(scope="module")
def bumpy():
    v, f = shapes.cube_sphere(24)
    v = shapes.displace(v, f, v[:, 2] > 0.3, 0.01, 0.05, seed=3)
    return v, f


def _children():
    """Pids of this process's live children (from /proc)."""
    me = str(os.getpid())
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[1] == me and fields[0] != "Z":
            found.append(int(entry))
    return found


def test_results_do_not_depend_on_the_worker_count(bumpy, small_blocks):
    v, f = bumpy
    assert len(v) > 3 * parallel.BLOCK_SOURCES
    base = compute_roughness(v, f, epsilon=0.04, curvature_radius=0.02, iterations=2, workers=1)
    assert base.roughness.max() > 0
    for workers in (2, 3):
        other = compute_roughness(v, f, epsilon=0.04, curvature_radius=0.02, iterations=2, workers=workers)
        for name in ("roughness", "curvature", "curvature_smoothed", "average_curvature",
                     "average_curvature_smoothed", "smoothed_vertices"):
            assert np.array_equal(getattr(base, name), getattr(other, name)), (workers, name)
    assert _children() == []


def test_cancel_stops_every_worker(bumpy, small_blocks):
    v, f = bumpy
    calls = []

    def progress(fraction, stage):
        calls.append(stage)
        return stage != "curvature"

    with pytest.raises(ComputationCancelled):
        compute_roughness(v, f, epsilon=0.04, curvature_radius=0.02, iterations=1, progress=progress, workers=2)
    assert "smoothing" in calls
    assert _children() == []


def _fails_in_children(topology, sources, out, report, parent):
    if os.getpid() != parent:
        raise ValueError("boom in a worker")
    out[sources] = 1.0


def _rows(topology, sources, out, report, value):
    out[sources, 0] = value
    out[sources, 1] = sources


def test_worker_failure_reaches_the_caller(bumpy, small_blocks):
    v, f = bumpy
    topo = MeshTopology.build(len(v), f)
    with parallel.WorkerPool(topo, v, 2) as pool:
        with pytest.raises(parallel.WorkerError, match="boom in a worker"):
            pool.map(_fails_in_children, 1, parent=os.getpid())
        with pytest.raises(parallel.WorkerError, match="closed"):
            pool.map(_rows, 2, value=1.0)
    assert _children() == []


def test_a_pool_serves_many_tasks_and_covers_every_vertex(bumpy, small_blocks):
    v, f = bumpy
    topo = MeshTopology.build(len(v), f)
    with parallel.WorkerPool(topo, v, 3) as pool:
        assert len(_children()) == 2
        parts = np.concatenate(pool.parts)
        assert np.array_equal(np.sort(parts), np.arange(len(v)))
        for value in (1.0, 2.5):
            rows = pool.map(_rows, 2, value=value)
            assert np.all(rows[:, 0] == value)
            assert np.array_equal(rows[:, 1], np.arange(len(v)))
    assert _children() == []


def test_default_worker_count(monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setenv("ROUGHNESS_WORKERS", "3")
    assert parallel.default_workers() == 3
    assert parallel.resolve_workers(None, 100) == 1  # too small to be worth a fork
    assert parallel.resolve_workers(None, 100 * parallel.BLOCK_SOURCES) == 3
    monkeypatch.setenv("ROUGHNESS_WORKERS", "many")
    with pytest.raises(ValueError, match="ROUGHNESS_WORKERS"):
        parallel.default_workers()
    monkeypatch.delenv("ROUGHNESS_WORKERS")
    assert parallel.default_workers() == max(1, min(os.cpu_count() or 1, 8))
    # Inside Blender's user interface: never fork; in --background: may.
    fake = types.SimpleNamespace(app=types.SimpleNamespace(background=False))
    monkeypatch.setitem(sys.modules, "bpy", fake)
    assert parallel.default_workers() == 1
    fake.app.background = True
    assert parallel.default_workers() == max(1, min(os.cpu_count() or 1, 8))
    # macOS: no fork unless asked for.
    monkeypatch.setattr(sys, "platform", "darwin")
    assert parallel.default_workers() == 1
    monkeypatch.setenv("ROUGHNESS_WORKERS", "2")
    assert parallel.default_workers() == 2


def test_bad_worker_count_is_a_clear_error(bumpy):
    v, f = bumpy
    for bad in (0, -2, "two"):
        with pytest.raises(RoughnessError, match="workers"):
            compute_roughness(v, f, workers=bad)
