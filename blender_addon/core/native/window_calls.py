"""The window sums' side of the boundary: the checked mesh, the scratch and the block calls.

Everything ``rk_windows`` and ``rk_gang_windows`` read is checked here
first (dtypes, contiguity, shapes, index ranges, finite coordinates): the
kernel trusts its inputs.
"""

from __future__ import annotations

import ctypes
import threading
from typing import Tuple

import numpy as np

from .loader import RKClusters, RKScratch

UMBRELLA, VALUES, TENSORS, MOMENTS = 0, 1, 2, 3
#: Or'ed into UMBRELLA, VALUES or TENSORS: 64 sources searched at once (``rk_gang_windows``).
GANGS = 16
#: Or'ed into UMBRELLA or VALUES: clusters wholly inside the ball taken at once (``rk_cluster_windows``).
CLUSTERS = 32
#: Output columns of each mode (VALUES: k values + the count).
_WIDTH = {UMBRELLA: 4, TENSORS: 6, MOMENTS: 6}
MAX_VALUES = 7
MAX_CLUSTER_LEVELS = 8  # RK_CLUSTER_LEVELS
_QUEUE_FULL = 1  # RK_QUEUE_FULL


def _gang_radius() -> float:
    # Read from the package at each call, so that setting native.GANG_RADIUS
    # (the tests force either search with it) reaches this module.
    from . import GANG_RADIUS

    return GANG_RADIUS


def _cluster_radius() -> float:
    from . import CLUSTER_RADIUS

    return CLUSTER_RADIUS


def _cluster_cell() -> float:
    from . import CLUSTER_CELL

    return CLUSTER_CELL


def _cluster_levels() -> int:
    from . import CLUSTER_LEVELS

    return CLUSTER_LEVELS


class KernelMesh:
    """The arrays of one topology as the kernel reads them, checked once.

    int32 CSR indices and half-edge edges halve the memory traffic of the
    searches; ``indptr`` stays int64.
    """

    def __init__(self, topology):
        n = int(topology.n_vertices)
        indptr = np.ascontiguousarray(topology.indptr, dtype=np.int64)
        indices = np.asarray(topology.indices)
        hedge = np.asarray(topology.halfedge_edge)
        if n < 1 or indptr.shape != (n + 1,) or indptr[0] != 0 or np.any(np.diff(indptr) < 0):
            raise ValueError("the topology's CSR offsets are malformed")
        m = int(indptr[-1])
        if indices.shape != (m,) or hedge.shape != (m,):
            raise ValueError("the topology's CSR arrays do not match its offsets")
        self.n_edges = int(len(topology.edges))
        if m != 2 * self.n_edges:
            raise ValueError(f"the topology's CSR holds {m} half-edges for {self.n_edges} edges, not two each")
        if n >= 2**31 - 1 or m >= 2**31 - 1:
            raise ValueError("the mesh is too large for the native kernel's int32 indices")
        if m and (indices.min() < 0 or indices.max() >= n):
            raise ValueError("the topology's neighbour indices are out of range")
        if m and (hedge.min() < 0 or hedge.max() >= self.n_edges):
            raise ValueError("the topology's half-edge edges are out of range")
        self.n = n
        self.topology = topology
        self.indptr = indptr
        self.indices = np.ascontiguousarray(indices, dtype=np.int32)
        self.hedge = np.ascontiguousarray(hedge, dtype=np.int32)
        self._edge_length = None

    def mean_edge_length(self, positions) -> float:
        """The mean edge length, of the first positions it is asked with (the smoothing barely moves it)."""
        if self._edge_length is None:
            from .mesh_calls import edge_length_mean  # that module builds on this one

            self._edge_length = edge_length_mean(self, positions)
        return self._edge_length

    def mode_for(self, mode: int, positions, radius: float) -> int:
        """``mode``, with :data:`CLUSTERS` or :data:`GANGS` where the windows are wide enough for it to pay."""
        if mode not in (UMBRELLA, VALUES, TENSORS):
            return mode
        edge = self.mean_edge_length(positions)
        if mode != TENSORS and radius >= _cluster_radius() * edge:  # the clusters have no TENSORS
            return mode | CLUSTERS
        if radius >= _gang_radius() * edge:
            return mode | GANGS
        return mode


_lock = threading.Lock()
_mesh_cache = []


def kernel_mesh(topology) -> KernelMesh:
    """:class:`KernelMesh` of ``topology``, kept for the last topology (every stage reuses it)."""
    with _lock:
        for km in _mesh_cache:
            if km.topology is topology:
                return km
    km = KernelMesh(topology)
    with _lock:
        _mesh_cache[:] = [km]
    return km


def checked_positions(positions, n: int) -> np.ndarray:
    p = np.ascontiguousarray(positions, dtype=np.float64)
    if p.shape != (n, 3):
        raise ValueError(f"positions must have shape ({n}, 3), got {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("positions must be finite")
    return p


def checked_data(mode: int, data, km: KernelMesh) -> Tuple[np.ndarray, int]:
    """The per-mode input array, with the ``k`` of VALUES."""
    if mode == UMBRELLA:
        return np.zeros(1), 0
    d = np.ascontiguousarray(data, dtype=np.float64)
    if mode == VALUES:
        if d.ndim == 1:
            d = d[:, None]
        if d.ndim != 2 or d.shape[0] != km.n or not 1 <= d.shape[1] <= MAX_VALUES:
            raise ValueError(f"values must have shape ({km.n},) or ({km.n}, k <= {MAX_VALUES}), got {d.shape}")
        return np.ascontiguousarray(d), d.shape[1]
    rows = km.n_edges if mode == TENSORS else km.n
    cols = 6 if mode == TENSORS else 2
    if d.shape != (rows, cols):
        raise ValueError(f"mode {mode} needs data of shape ({rows}, {cols}), got {d.shape}")
    return d, 0


def width(mode: int, k: int) -> int:
    return k + 1 if mode == VALUES else _WIDTH[mode]


class Scratch:
    """One thread's ``struct rk_scratch``: the stamps (never cleared between sources), the queue, the counters."""

    def __init__(self, n: int, capacity: int = 4096):
        self.n = n
        self.stamp = np.zeros(n, dtype=np.int32)
        self.cpos = np.zeros(n, dtype=np.int32)  # the last expansion that found a vertex (the umbrella's order)
        self.struct = RKScratch()
        self.struct.stamp = self.stamp.ctypes.data
        self.struct.cpos = self.cpos.ctypes.data
        # The address, taken once: ctypes.byref on every call costs as much as a small block.
        self.address = ctypes.addressof(self.struct)
        self._grow(max(capacity, 16))

    @property
    def capacity(self) -> int:
        return int(self.struct.capacity)

    def _grow(self, capacity):
        self.queue = np.empty(capacity, dtype=np.int32)
        self.qinfo = np.empty(4 * capacity, dtype=np.float64)
        self.cand = np.empty(capacity, dtype=np.int32)
        # The edge points' (queue slot, half-edge) and the inside half-edges of a search.
        self.epbuf = np.empty(3 * capacity, dtype=np.int32)
        # The gangs: two 64-bit masks per vertex met.
        self.mbuf = np.empty(2 * capacity, dtype=np.uint64)
        s = self.struct
        for name in ("queue", "qinfo", "cand", "epbuf", "mbuf"):
            setattr(s, name, getattr(self, name).ctypes.data)
        s.capacity = int(capacity)


class ClusterLevel:
    """One partition's arrays, as ``struct rk_clusters`` points to them: connected pieces of cells of side
    ``cell * 2**shift``."""

    def __init__(self, lib, km: KernelMesh, positions, data, k: int, cell: float, shift: int = 0):
        n = km.n
        self.label = np.empty(n, dtype=np.int32)
        nb = ctypes.c_int64(0)
        mesh = (n, positions.ctypes.data, km.indptr.ctypes.data, km.indices.ctypes.data)
        self.count = int(
            lib.rk_cluster_labels(*mesh, float(cell), int(shift), self.label.ctypes.data, ctypes.addressof(nb))
        )
        self.centre = np.empty(3 * self.count)
        self.radius = np.empty(self.count)
        self.size = np.empty(self.count, dtype=np.int32)
        self.sums = np.empty(max(k, 1) * self.count)
        self.bptr = np.empty(self.count + 1, dtype=np.int64)
        self.bslot = np.empty(2 * max(int(nb.value), 1), dtype=np.int32)
        self.struct = RKClusters()
        self.struct.count = self.count
        for name in ("label", "centre", "radius", "size", "sums", "bptr", "bslot"):
            setattr(self.struct, name, getattr(self, name).ctypes.data)
        lib.rk_cluster_fill(*mesh, data.ctypes.data, k, ctypes.addressof(self.struct))


class Clusters:
    """The cluster levels of one call, cells of ``cell``, ``2 cell``, ... (each a union of the one below).

    Built from these very positions and values (linear work), then read by
    every thread; each block's marks are a fresh zeroed array.
    """

    def __init__(self, lib, km: KernelMesh, positions, data, k: int, cell: float, levels: int = 1):
        if not 1 <= levels <= MAX_CLUSTER_LEVELS:
            raise ValueError(f"cluster levels must be 1 to {MAX_CLUSTER_LEVELS}, got {levels!r}")
        # The coarser cells' indices are the finest ones' halved (in C): the levels nest exactly.
        self.levels = [ClusterLevel(lib, km, positions, data, k, cell, i) for i in range(levels)]
        self.array = (RKClusters * levels)(*[lv.struct for lv in self.levels])
        self.address = ctypes.addressof(self.array)
        self.n_marks = sum(lv.count for lv in self.levels)


class BlockCall:
    """One mode's kernel call with the pointers of its arrays taken once, for every block.

    ``ctypes``' ``.ctypes.data`` costs about a microsecond an array: twenty of
    them per block were a tenth of Armadillo's search time. The caller keeps
    the arrays alive while the calls run.
    """

    def __init__(self, lib, mode: int, km: KernelMesh, positions, data, k: int, radius: float, out):
        self.km = km
        chosen = km.mode_for(mode, positions, radius)
        self.fn = lib.rk_gang_windows if chosen & GANGS else lib.rk_windows
        self.clusters = None
        if chosen & CLUSTERS:
            self.fn = lib.rk_cluster_windows
            self.clusters = Clusters(
                lib, km, positions, data, k if mode == VALUES else 0, _cluster_cell() * radius, _cluster_levels()
            )
        self.head = (
            chosen & ~(GANGS | CLUSTERS),
            km.n,
            positions.ctypes.data,
            km.indptr.ctypes.data,
            km.indices.ctypes.data,
            km.hedge.ctypes.data,
            data.ctypes.data,
            k,
            radius,
        )
        self.out = (out.ctypes.data, out.shape[1])

    def __call__(self, sources: np.ndarray, scratch: Scratch) -> None:
        tail = ()
        if self.clusters is not None:
            # Zeroed pages from calloc: cheaper than keeping marks per thread and clearing them.
            marks = np.zeros(max(self.clusters.n_marks, 1), dtype=np.int32)
            tail = (self.clusters.address, len(self.clusters.levels), marks.ctypes.data)
        while True:
            status = self.fn(*self.head, sources.ctypes.data, len(sources), *self.out, scratch.address, *tail)
            if status == 0:
                return
            # A window holds at most n vertices, a level's new vertices and edge points at most one per half-edge.
            if status == _QUEUE_FULL and scratch.capacity <= self.km.n + len(self.km.indices):
                scratch._grow(2 * scratch.capacity)
                continue
            raise RuntimeError(f"the native kernel failed with status {status}")
