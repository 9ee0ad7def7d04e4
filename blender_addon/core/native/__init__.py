"""The native window kernel: the C library, loaded with ctypes, and its thin wrapper.

Not a Python extension module: one library per platform serves every
Python version Blender ships. ``ctypes`` releases the GIL during the call,
so Python threads run it on blocks of sources in parallel.

The library is found, in order: ``ROUGHNESS_NATIVE_LIB`` (exactly that
file), else ``platforms.library_path()``; in a source checkout (the C
source is beside this file) that one is built with ``cc`` when it is missing
or older than its source, unless ``lib/build-info.json`` records it as the
build of this very source (an installed add-on, which carries its source). A library whose ``rk_version()`` differs from
:data:`KERNEL_VERSION` is refused, never called.

Everything the C code reads is checked here first (dtypes, contiguity,
shapes, index ranges, finite coordinates): the kernel trusts its inputs.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Tuple

import numpy as np

from . import platforms

#: Must equal the library's ``rk_version()``.
KERNEL_VERSION = 4

UMBRELLA, VALUES, TENSORS, MOMENTS = 0, 1, 2, 3
#: Or'ed into UMBRELLA or VALUES: 64 sources searched at once (the kernel's gang_rows).
GANGS = 16
#: Gangs where the window radius is at least this many mean edge lengths:
#: below it, the 64 windows of a gang overlap too little to share the work
#: (one pass, CPU: 3.7x slower at 0.5 mean edges, 1.1x slower at 2.7 on
#: Armadillo, 1.1x faster at 2 on a regular sphere, 2.6x faster at 4.5 on the dragon).
GANG_RADIUS = 3.0
#: Output columns of each mode (VALUES: k values + the count).
_WIDTH = {UMBRELLA: 4, TENSORS: 6, MOMENTS: 6}
MAX_VALUES = 7
_QUEUE_FULL, _BAD_MODE = 1, 2

CFLAGS = ("-O2", "-shared", "-fPIC", "-ffp-contract=off", "-std=c99")


class NativeUnavailable(RuntimeError):
    """The kernel cannot be used here; the message says why."""


_lock = threading.Lock()
_state = {"lib": None, "error": None}


def _build(target: str) -> None:
    """Build the host library from the source with ``cc``, atomically (tests import in parallel)."""
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None:
        raise NativeUnavailable("no library for this platform and no C compiler (cc) to build one")
    os.makedirs(os.path.dirname(target), exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(target), suffix=".tmp")
    os.close(fd)
    try:
        run = subprocess.run([cc, *CFLAGS, "-o", tmp, platforms.SOURCE, "-lm"], capture_output=True, text=True)
        if run.returncode != 0:
            raise NativeUnavailable(f"building the kernel with {cc} failed: {run.stderr.strip()[:400]}")
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _is_recorded_build(path: str) -> bool:
    """True when ``lib/build-info.json`` names ``path`` as the build of the current source."""
    tag = platforms.host_tag()
    if tag is None or os.path.basename(path) != platforms.library_name(tag):
        return False
    return platforms.recorded_build(tag, lib_dir=os.path.dirname(path)) is not None


def _library_file() -> str:
    forced = os.environ.get("ROUGHNESS_NATIVE_LIB", "").strip()
    if forced:
        if not os.path.isfile(forced):
            raise NativeUnavailable(f"ROUGHNESS_NATIVE_LIB={forced} is not a file")
        return forced
    path = platforms.library_path()
    if path is None:
        raise NativeUnavailable("no build of the kernel exists for this platform")
    source = platforms.SOURCE
    stale = os.path.isfile(source) and (not os.path.isfile(path) or os.path.getmtime(path) < os.path.getmtime(source))
    if stale and os.path.isfile(path) and _is_recorded_build(path):
        # An installed add-on ships the source beside its zig builds: the
        # record says this file is the build of this very source, whatever
        # times the unpacking gave them, so a host cc must not replace it.
        stale = False
    if stale:
        try:
            _build(path)
        except NativeUnavailable:
            # An installed add-on whose files' times were reset, on a machine
            # without cc: the shipped library is still good if its version is.
            if not os.path.isfile(path):
                raise
    if not os.path.isfile(path):
        raise NativeUnavailable(f"the kernel library {os.path.basename(path)} is missing")
    return path


def _open(path: str):
    try:
        lib = ctypes.CDLL(path)
    except OSError as exc:
        raise NativeUnavailable(f"cannot load {path}: {exc}") from None
    try:
        version = lib.rk_version
    except AttributeError:
        raise NativeUnavailable(f"{path} exports no rk_version(): not the roughness kernel") from None
    version.restype = ctypes.c_int32
    version.argtypes = []
    found = int(version())
    if found != KERNEL_VERSION:
        raise NativeUnavailable(
            f"{os.path.basename(path)} is kernel version {found}, this add-on needs {KERNEL_VERSION}: "
            "rebuild it (scripts/build_native.py) or reinstall the add-on"
        )
    p = ctypes.c_void_p
    i64 = ctypes.c_int64
    lib.rk_windows.restype = ctypes.c_int32
    lib.rk_windows.argtypes = [
        ctypes.c_int32,
        i64,
        p,
        p,
        p,
        p,
        p,
        i64,
        ctypes.c_double,
        p,
        i64,
        p,
        i64,
        p,
        p,
        p,
        p,
        p,
        p,
        p,
        p,
        p,
        p,
        i64,
    ]
    lib.rk_curvature_magnitudes.restype = None
    lib.rk_curvature_magnitudes.argtypes = [i64, i64, p, p]
    lib.rk_face_normals.restype = None
    lib.rk_face_normals.argtypes = [i64, i64, p, p, p, p, ctypes.c_double, ctypes.c_double, p, p]
    lib.rk_edge_tensors.restype = None
    lib.rk_edge_tensors.argtypes = [i64, i64, p, p, p, p, p, p, ctypes.c_int32, p]
    lib.rk_topology.restype = i64
    lib.rk_topology.argtypes = [i64, i64] + [p] * 11
    lib.rk_closest.restype = ctypes.c_int32
    lib.rk_closest.argtypes = [i64, i64, p, i64, p, p, p, i64, p, p, p, p, p, p, p, p]
    return lib


def load():
    """The loaded library (cached), or :class:`NativeUnavailable` saying why not.

    A failure is cached too: a failing build is not retried on every call.
    """
    with _lock:
        if _state["lib"] is None and _state["error"] is not None:
            raise NativeUnavailable(_state["error"])
        if _state["lib"] is None:
            try:
                _state["lib"] = _open(_library_file())
            except NativeUnavailable as exc:
                _state["error"] = str(exc)
                raise
        return _state["lib"]


def available() -> Tuple[bool, str]:
    """``(True, path-ish reason)`` where the kernel loads, else ``(False, why)``."""
    try:
        load()
    except NativeUnavailable as exc:
        return False, str(exc)
    return True, "the native kernel is loaded"


def _reset_for_tests():
    with _lock:
        _state["lib"] = None
        _state["error"] = None


# ---------------------------------------------------------------------------
# Checked inputs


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
        if n >= 2**31 - 1 or m >= 2**31 - 1 or len(topology.edges) >= 2**31 - 1:
            raise ValueError("the mesh is too large for the native kernel's int32 indices")
        if m and (indices.min() < 0 or indices.max() >= n):
            raise ValueError("the topology's neighbour indices are out of range")
        self.n_edges = int(len(topology.edges))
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
            e = self.topology.edges
            d = positions[e[:, 1]] - positions[e[:, 0]] if len(e) else np.zeros((1, 3))
            self._edge_length = float(np.sqrt(np.einsum("ij,ij->i", d, d)).mean())
        return self._edge_length

    def mode_for(self, mode: int, positions, radius: float) -> int:
        """``mode``, with :data:`GANGS` where the windows are wide enough for it to pay."""
        if mode in (UMBRELLA, VALUES) and radius >= GANG_RADIUS * self.mean_edge_length(positions):
            return mode | GANGS
        return mode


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
    """One thread's buffers: the stamps (never cleared between sources) and the queue."""

    def __init__(self, n: int, capacity: int = 4096):
        self.n = n
        self.stamp = np.zeros(n, dtype=np.int32)
        self.cstamp = np.zeros(n, dtype=np.int32)  # the candidates of a level (the umbrella's order)
        self.cpos = np.zeros(n, dtype=np.int32)
        self.generation = np.zeros(2, dtype=np.int64)
        self._grow(max(capacity, 16))

    def _grow(self, capacity):
        self.capacity = int(capacity)
        self.queue = np.empty(self.capacity, dtype=np.int32)
        self.qinfo = np.empty(4 * self.capacity, dtype=np.float64)
        self.cand = np.empty(self.capacity + 1, dtype=np.int32)  # and a dummy slot
        self.cinfo = np.empty(4 * self.capacity, dtype=np.float64)
        # The edge points' (queue slot, half-edge) and the inside half-edges of a search.
        self.epbuf = np.empty(3 * self.capacity, dtype=np.int32)
        # The smoothing's gangs: two 64-bit masks per vertex met.
        self.mbuf = np.empty(2 * self.capacity, dtype=np.uint64)
        self._pointers = tuple(
            a.ctypes.data
            for a in (
                self.stamp,
                self.cstamp,
                self.cpos,
                self.generation,
                self.queue,
                self.qinfo,
                self.cand,
                self.cinfo,
                self.epbuf,
                self.mbuf,
            )
        ) + (self.capacity,)

    def pointers(self):
        """The arguments of ``rk_windows`` from ``stamp`` on (the buffers are kept alive by self)."""
        return self._pointers


def run_block(
    lib,
    mode: int,
    km: KernelMesh,
    positions: np.ndarray,
    data: np.ndarray,
    k: int,
    radius: float,
    sources: np.ndarray,
    out: np.ndarray,
    scratch: Scratch,
) -> None:
    """Rows of ``sources`` into ``out`` (N, width); arguments already checked by the caller."""
    BlockCall(lib, mode, km, positions, data, k, radius, out)(sources, scratch)


class BlockCall:
    """One mode's kernel call with the pointers of its arrays taken once, for every block.

    ``ctypes``' ``.ctypes.data`` costs about a microsecond an array: twenty of
    them per block were a tenth of Armadillo's search time. The caller keeps
    the arrays alive while the calls run.
    """

    def __init__(
        self,
        lib,
        mode: int,
        km: KernelMesh,
        positions: np.ndarray,
        data: np.ndarray,
        k: int,
        radius: float,
        out: np.ndarray,
    ):
        self.lib, self.km = lib, km
        self.head = (
            km.mode_for(mode, positions, radius),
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
        fn = self.lib.rk_windows
        while True:
            status = fn(*self.head, sources.ctypes.data, len(sources), *self.out, *scratch.pointers())
            if status == 0:
                return
            # A window holds at most n vertices, a level's candidates at most one per half-edge.
            if status == _QUEUE_FULL and scratch.capacity <= self.km.n + len(self.km.indices):
                scratch._grow(2 * scratch.capacity)
                continue
            raise RuntimeError(f"the native kernel failed with status {status}")


# Below this many items a second thread costs more than it saves.
_MIN_PER_THREAD = 4096


def in_ranges(fn, total: int, threads: int) -> None:
    """``fn(begin, end)`` over ``[0, total)`` split in contiguous ranges, one per thread.

    For the kernel's per-item functions: each item's result is its own, so
    the split changes nothing in the output.
    """
    parts = max(1, min(int(threads), total // _MIN_PER_THREAD))
    if parts == 1:
        if total:
            fn(0, total)
        return
    bounds = [total * i // parts for i in range(parts + 1)]
    with ThreadPoolExecutor(max_workers=parts) as pool:
        for fut in [pool.submit(fn, bounds[i], bounds[i + 1]) for i in range(parts)]:
            fut.result()


def curvature_magnitudes(tensors, threads: int = 1) -> np.ndarray:
    """``|k1| + |k2|`` of (N, 6) upper-triangle tensors: their two largest eigenvalue magnitudes."""
    t = np.ascontiguousarray(tensors, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] != 6:
        raise ValueError(f"tensors must have shape (N, 6), got {t.shape}")
    if not np.isfinite(t).all():
        raise ValueError("tensors must be finite")
    out = np.empty(len(t))
    fn = load().rk_curvature_magnitudes
    in_ranges(lambda b, e: fn(b, e, t.ctypes.data, out.ctypes.data), len(t), threads)
    return out


def _face_arrays(km: KernelMesh):
    """The faces, flips, edges and edge faces of ``km``'s topology, checked once per topology."""
    arrays = getattr(km, "_faces", None)
    if arrays is None:
        topo = km.topology
        faces = np.ascontiguousarray(topo.faces, dtype=np.int64)
        m = len(faces)
        edges = np.ascontiguousarray(topo.edges, dtype=np.int64)
        ef = np.ascontiguousarray(topo.edge_faces, dtype=np.int64)
        flip = np.ascontiguousarray(topo.face_flip, dtype=np.uint8)
        if faces.ndim != 2 or faces.shape[1] != 3 or (m and (faces.min() < 0 or faces.max() >= km.n)):
            raise ValueError("the topology's faces are malformed or out of range")
        if edges.shape != (km.n_edges, 2) or (km.n_edges and (edges.min() < 0 or edges.max() >= km.n)):
            raise ValueError("the topology's edges are malformed or out of range")
        if ef.shape != (km.n_edges, 2) or (km.n_edges and (ef.min() < -1 or ef.max() >= m)):
            raise ValueError("the topology's edge faces are malformed or out of range")
        # The kernel reads edge_faces[:, 1] wherever edge_faces[:, 0] is a face.
        if np.any((ef[:, 0] >= 0) & (ef[:, 1] < 0)):
            raise ValueError("the topology's edge faces name a first face without a second")
        if flip.shape != (m,):
            raise ValueError("the topology's face flips do not match its faces")
        arrays = km._faces = (faces, flip, edges, ef)
    return arrays


def _tiny_double_area(topology, positions) -> float:
    """mesh.face_normals' threshold: 1e-12 D^2, D the box side of the faces' vertices."""
    used = positions if topology.referenced.all() else positions[topology.referenced]
    scale = float((used.max(axis=0) - used.min(axis=0)).max()) if len(used) else 0.0
    return 1e-12 * scale * scale


def edge_tensors(topology, positions, convention: str, reference=None, threads: int = 1) -> np.ndarray:
    """:func:`~..curvature.edge_tensors` in C (``reference`` None: no fold guard)."""
    km = kernel_mesh(topology)
    faces, flip, edges, ef = _face_arrays(km)
    p = checked_positions(positions, km.n)
    ref = None if reference is None else checked_positions(reference, km.n)
    lib = load()
    out = np.empty((km.n_edges, 6))
    normals = np.empty((len(faces), 3))
    bad = np.empty(len(faces), dtype=np.uint8)
    tiny = _tiny_double_area(topology, p)
    ref_tiny = 0.0 if ref is None else _tiny_double_area(topology, ref)
    ref_ptr = None if ref is None else ref.ctypes.data
    fa, fl, ed, efp = faces.ctypes.data, flip.ctypes.data, edges.ctypes.data, ef.ctypes.data
    nrm, bd, pp = normals.ctypes.data, bad.ctypes.data, p.ctypes.data
    mepp2 = 1 if convention == "mepp2" else 0
    in_ranges(lambda b, e: lib.rk_face_normals(b, e, pp, ref_ptr, fa, fl, tiny, ref_tiny, nrm, bd), len(faces), threads)
    in_ranges(
        lambda b, e: lib.rk_edge_tensors(b, e, pp, fa, ed, efp, nrm, bd, mepp2, out.ctypes.data), km.n_edges, threads
    )
    return out


MAX_TREE_LEVELS = 62


class CheckedTree:
    """A :class:`~..distance.TriangleBVH`'s arrays as ``rk_closest`` reads them, checked once.

    ``levels``: (lo, hi) box arrays, root first; the last level's node j
    holds slots ``j * leaf_size ..`` of the corners ``a, b, c`` and their
    bounding spheres ``centre, radius``.
    """

    def __init__(self, levels, leaf_size, a, b, c, centre, radius):
        sizes = [len(lo) for lo, _ in levels]
        if not 1 <= len(levels) <= MAX_TREE_LEVELS or sizes[0] != 1:
            raise ValueError("the tree must have one root and at most 62 levels")
        for upper, lower in zip(sizes, sizes[1:]):
            # Node j's first child 2j must exist, its second is clipped to the last.
            if not 2 * upper - 1 <= lower <= 2 * upper:
                raise ValueError("a tree level does not have two children per node")
        self.leaf_size = int(leaf_size)
        n_slots = sizes[-1] * self.leaf_size
        cast = lambda x, shape: np.ascontiguousarray(x, dtype=np.float64).reshape(shape)  # noqa: E731
        self.lo = cast(np.concatenate([lo for lo, _ in levels]), (-1, 3))
        self.hi = cast(np.concatenate([hi for _, hi in levels]), (-1, 3))
        self.level_start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.corners = [cast(x, (-1, 3)) for x in (a, b, c, centre)]
        self.radius = cast(radius, (-1,))
        if self.leaf_size < 1 or any(len(x) != n_slots for x in self.corners) or len(self.radius) != n_slots:
            raise ValueError("the tree's leaves do not match its triangle slots")
        for x in (self.lo, self.hi, self.radius, *self.corners):
            if not np.isfinite(x).all():
                raise ValueError("the tree's boxes and triangles must be finite")
        self.n_slots = n_slots


def closest_triangles(tree: CheckedTree, points, best_d2, best_slot, best_bary, threads: int = 1) -> None:
    """Refine a first guess (``best_*``, updated in place) to the exact closest triangle slot."""
    p = checked_positions(points, len(points))
    nq = len(p)
    if (
        best_d2.shape != (nq,)
        or best_slot.shape != (nq,)
        or best_bary.shape != (nq, 3)
        or best_d2.dtype != np.float64
        or best_slot.dtype != np.int64
        or best_bary.dtype != np.float64
        or not all(x.flags.c_contiguous for x in (best_d2, best_slot, best_bary))
    ):
        raise ValueError("the guesses must be contiguous (Q,) float64, (Q,) int64 and (Q, 3) float64")
    if nq and (best_slot.min() < 0 or best_slot.max() >= tree.n_slots or np.isnan(best_d2).any()):
        raise ValueError("the guessed slots are out of range or their distances NaN")
    lib = load()
    a, b, c, centre = (x.ctypes.data for x in tree.corners)
    args = (
        p.ctypes.data,
        len(tree.level_start) - 1,
        tree.level_start.ctypes.data,
        tree.lo.ctypes.data,
        tree.hi.ctypes.data,
        tree.leaf_size,
        a,
        b,
        c,
        centre,
        tree.radius.ctypes.data,
        best_d2.ctypes.data,
        best_slot.ctypes.data,
        best_bary.ctypes.data,
    )

    def run(begin, end):
        if lib.rk_closest(begin, end, *args) != 0:
            raise RuntimeError("the native closest-point search refused its tree")

    in_ranges(run, nq, threads)


def topology_arrays(n: int, faces: np.ndarray) -> dict:
    """The integer arrays of :meth:`~..mesh.MeshTopology.build` by the kernel, identical to numpy's.

    ``edges, edge_faces, same_way`` (E rows) and ``indptr, indices,
    halfedge_edge, halfedge_source``.
    """
    f = np.ascontiguousarray(faces, dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must have shape (M, 3), got {f.shape}")
    m = len(f)
    if m and (f.min() < 0 or f.max() >= n):
        raise ValueError("face indices out of range")
    if n < 0 or 3 * m >= 2**62:
        raise ValueError("the mesh is too large")
    cnt = np.empty(n + 1, dtype=np.int64)
    side, tmp = np.empty(3 * m, dtype=np.int64), np.empty(3 * m, dtype=np.int64)
    edges = np.empty((3 * m, 2), dtype=np.int64)
    edge_faces = np.empty((3 * m, 2), dtype=np.int64)
    same_way = np.empty(3 * m, dtype=np.uint8)
    indptr = np.empty(n + 1, dtype=np.int64)
    csr = [np.empty(6 * m, dtype=np.int64) for _ in range(3)]
    ne = int(
        load().rk_topology(
            n,
            m,
            f.ctypes.data,
            cnt.ctypes.data,
            side.ctypes.data,
            tmp.ctypes.data,
            edges.ctypes.data,
            edge_faces.ctypes.data,
            same_way.ctypes.data,
            indptr.ctypes.data,
            *(a.ctypes.data for a in csr),
        )
    )
    del side, tmp, cnt
    # Views, not copies: the pages past the used rows were never touched, so
    # they cost no memory, and a copy of fresh pages is most of the time here.
    return dict(
        edges=edges[:ne],
        edge_faces=edge_faces[:ne],
        same_way=same_way[:ne].view(bool),
        indptr=indptr,
        indices=csr[0][: 2 * ne],
        halfedge_edge=csr[1][: 2 * ne],
        halfedge_source=csr[2][: 2 * ne],
    )
