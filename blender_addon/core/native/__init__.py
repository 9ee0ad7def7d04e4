"""The native kernel: the C library (``roughness_kernel.h`` is its boundary), loaded with ctypes.

- :mod:`.loader`: finding, building and loading the library, its ctypes signatures;
- :mod:`.window_calls`: the window sums' checked mesh, scratch and block calls;
- :mod:`.mesh_calls`: topology, edge tensors, curvature magnitudes, closest points;
- :mod:`.platforms`: library names, sources and compiler flags per platform.

Everything the C code reads is checked by these wrappers first: the kernel
trusts its inputs.
"""

from __future__ import annotations

#: Gangs where the window radius is at least this many mean edge lengths:
#: below it, the 64 windows of a gang overlap too little to share the work.
#: One pass on Armadillo, one thread CPU, gangs against one source (zig build,
#: two-phase gangs): the averages 1.16x the time at 1.35 mean edges, 1.02x at
#: 1.75, 0.92x at 2, 0.76x at 2.7; the smoothing 0.88x at 1.35, 0.55x at 2.
#: Kept above the smoothing's 1.35 edges on Armadillo (epsilon 1%), which
#: stays numpy's bit for bit there.
GANG_RADIUS = 2.0
#: The cluster search (cluster_windows.c) where the radius is at least this many mean edge lengths
#: (before the gangs' test); infinite: off until measured faster.
CLUSTER_RADIUS = float("inf")
#: The side of the finest clusters' voxel cells, in window radii.
CLUSTER_CELL = 1.0 / 3.0
#: Levels of clusters: cells of CLUSTER_CELL, twice that, ... (each level a union of the one below).
CLUSTER_LEVELS = 1
#: Below this many items a second thread costs more than it saves (mesh_calls.in_ranges).
_MIN_PER_THREAD = 4096
#: The topology splits over the threads from this many faces a thread: the split wakes the
#: pool a few milliseconds before the smoothing's first pass, and after an idle second that
#: made Armadillo's whole computation some 10 ms slower on two threads (80K faces; the split
#: saves 1 ms there), where on the dragon (870K faces) it saves 30 ms, on the 5M sphere 0.25 s.
_TOPOLOGY_FACES_PER_THREAD = 200_000

from . import platforms  # noqa: E402  (the tunables above are read by the modules below)
from .loader import KERNEL_VERSION, NativeUnavailable, _reset_for_tests, available, load  # noqa: E402
from .mesh_calls import (  # noqa: E402
    MAX_TREE_LEVELS,
    CheckedTree,
    closest_triangles,
    curvature_magnitudes,
    edge_tensors,
    in_ranges,
    mean_edge_length,
    morton_order,
    topology_arrays,
    umbrella_step,
)
from .window_calls import (  # noqa: E402
    CLUSTERS,
    GANGS,
    MAX_VALUES,
    MOMENTS,
    TENSORS,
    UMBRELLA,
    VALUES,
    BlockCall,
    KernelMesh,
    Scratch,
    checked_data,
    checked_positions,
    kernel_mesh,
    width,
)

__all__ = [
    "CLUSTER_CELL",
    "CLUSTER_LEVELS",
    "CLUSTER_RADIUS",
    "CLUSTERS",
    "GANG_RADIUS",
    "GANGS",
    "KERNEL_VERSION",
    "MAX_TREE_LEVELS",
    "MAX_VALUES",
    "MOMENTS",
    "TENSORS",
    "UMBRELLA",
    "VALUES",
    "BlockCall",
    "CheckedTree",
    "KernelMesh",
    "NativeUnavailable",
    "Scratch",
    "available",
    "checked_data",
    "checked_positions",
    "closest_triangles",
    "curvature_magnitudes",
    "edge_tensors",
    "in_ranges",
    "mean_edge_length",
    "morton_order",
    "kernel_mesh",
    "load",
    "platforms",
    "topology_arrays",
    "umbrella_step",
    "width",
    "_reset_for_tests",
]
