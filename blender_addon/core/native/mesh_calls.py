"""The kernel's other calls: topology, edge tensors, curvature magnitudes, closest points.

Each checks what its C function reads (dtypes, shapes, index ranges,
finite values) and splits its items over threads in contiguous ranges.
"""

from __future__ import annotations

import numpy as np

from ..mesh import maxdim
from .loader import load
from .window_calls import KernelMesh, checked_positions, kernel_mesh
from .workers import run_blocks


def in_ranges(fn, total: int, threads: int) -> None:
    """``fn(begin, end)`` over ``[0, total)`` split in contiguous ranges, one per thread.

    For the kernel's per-item functions: each item's result is its own, so
    the split changes nothing in the output.
    """
    # Read from the package at each call, so that setting native._MIN_PER_THREAD reaches here.
    from . import _MIN_PER_THREAD

    if total <= 0:
        return
    parts = max(1, min(int(threads), total // _MIN_PER_THREAD))
    bounds = [total * i // parts for i in range(parts + 1)]
    run_blocks(lambda i, _: fn(bounds[i], bounds[i + 1]), parts, parts)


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


def _edges(km: KernelMesh) -> np.ndarray:
    """The edges of ``km``'s topology, checked once per topology."""
    edges = getattr(km, "_edges", None)
    if edges is None:
        edges = np.ascontiguousarray(km.topology.edges, dtype=np.int64)
        if edges.shape != (km.n_edges, 2) or (km.n_edges and (edges.min() < 0 or edges.max() >= km.n)):
            raise ValueError("the topology's edges are malformed or out of range")
        km._edges = edges
    return edges


def _face_arrays(km: KernelMesh):
    """The faces, flips, edges and edge faces of ``km``'s topology, checked once per topology."""
    arrays = getattr(km, "_faces", None)
    if arrays is None:
        topo = km.topology
        faces = np.ascontiguousarray(topo.faces, dtype=np.int64)
        m = len(faces)
        edges = _edges(km)
        ef = np.ascontiguousarray(topo.edge_faces, dtype=np.int64)
        flip = np.ascontiguousarray(topo.face_flip, dtype=np.uint8)
        if faces.ndim != 2 or faces.shape[1] != 3 or (m and (faces.min() < 0 or faces.max() >= km.n)):
            raise ValueError("the topology's faces are malformed or out of range")
        if ef.shape != (km.n_edges, 2) or (km.n_edges and (ef.min() < -1 or ef.max() >= m)):
            raise ValueError("the topology's edge faces are malformed or out of range")
        # The kernel reads edge_faces[:, 1] wherever edge_faces[:, 0] is a face.
        if np.any((ef[:, 0] >= 0) & (ef[:, 1] < 0)):
            raise ValueError("the topology's edge faces name a first face without a second")
        # rk_edge_tensors reads the far corner of an edge's second face as the face's
        # sum less the edge's two ends: where faces and edges disagree, that index
        # leaves the mesh (numpy raises IndexError there).
        inner = np.flatnonzero(ef[:, 0] >= 0)
        if len(inner):
            # Flat gathers: numpy's (K, 3) row gathers and sums along axis 1 were 7x slower.
            second, fl, el = ef[:, 1].take(inner), faces.reshape(-1), edges.reshape(-1)
            corners = fl.take(3 * second) + fl.take(3 * second + 1) + fl.take(3 * second + 2)
            far = corners - el.take(2 * inner) - el.take(2 * inner + 1)
            if far.min() < 0 or far.max() >= km.n:
                raise ValueError("the topology's edge faces do not hold their edges: faces and edges disagree")
        if flip.shape != (m,):
            raise ValueError("the topology's face flips do not match its faces")
        arrays = km._faces = (faces, flip, edges, ef)
    return arrays


def _tiny_double_area(topology, positions) -> float:
    """mesh.face_normals' threshold: 1e-12 D^2, D the box side of the faces' vertices."""
    scale = maxdim(positions, topology.referenced)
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


#: RK_LENGTH_CHUNK of roughness_kernel.h: edges per partial sum of rk_edge_length_sums.
LENGTH_CHUNK = 4096


def mean_edge_length(topology, positions, threads: int = 1) -> float:
    """:func:`~..mesh.mean_edge_length` in C: the lengths summed by fixed chunks of edges, the
    chunks' sums then added by numpy, so that the mean does not depend on ``threads``."""
    return edge_length_mean(kernel_mesh(topology), positions, threads)


def edge_length_mean(km: KernelMesh, positions, threads: int = 1) -> float:
    """:func:`mean_edge_length` of ``km``'s topology, for a :class:`KernelMesh` already checked."""
    if km.n_edges == 0:
        return 0.0
    edges = _edges(km)
    p = checked_positions(positions, km.n)
    chunks = -(-km.n_edges // LENGTH_CHUNK)
    sums = np.empty(chunks)
    fn = load().rk_edge_length_sums
    ne, pp, ed, out = km.n_edges, p.ctypes.data, edges.ctypes.data, sums.ctypes.data
    in_ranges(lambda b, e: fn(b, e, ne, pp, ed, out), chunks, threads)
    return float(sums.sum() / km.n_edges)


def umbrella_step(rows, factor: float, positions: np.ndarray, threads: int = 1) -> None:
    """``positions += factor * s`` in place, ``s`` the umbrella operator of the UMBRELLA ``rows``
    (sum / count, 0 without edge points): :func:`~..smoothing.adaptive_smoothing`'s numpy
    half-step, the same bits."""
    r = np.ascontiguousarray(rows, dtype=np.float64)
    n = len(positions)
    if r.shape != (n, 4):
        raise ValueError(f"umbrella rows must have shape ({n}, 4), got {r.shape}")
    if not (positions.dtype == np.float64 and positions.flags.c_contiguous and positions.shape == (n, 3)):
        raise ValueError("the positions must be a C-contiguous (N, 3) float64 array, updated in place")
    if not np.isfinite(factor):
        raise ValueError("the step factor must be finite")
    fn, rp, pp = load().rk_umbrella_step, r.ctypes.data, positions.ctypes.data
    in_ranges(lambda b, e: fn(b, e, rp, float(factor), pp), n, threads)


def morton_order(points, lo, scale: float, threads: int = 1) -> np.ndarray:
    """:func:`~..zorder.morton_order` in C, the same permutation: the codes of
    :class:`~..zorder.ZOrder` (``lo``, ``scale``) on the threads, then a stable radix sort."""
    p = checked_positions(points, len(points))
    lo = np.ascontiguousarray(lo, dtype=np.float64)
    if lo.shape != (3,) or not np.isfinite(lo).all() or not np.isfinite(scale):
        raise ValueError("the Z-order's corner and scale must be finite")
    n = len(p)
    lib = load()
    codes = np.empty(n, dtype=np.uint64)
    pp, lp, cp = p.ctypes.data, lo.ctypes.data, codes.ctypes.data
    in_ranges(lambda b, e: lib.rk_morton_codes(b, e, pp, lp, float(scale), cp), n, threads)
    order, order_tmp = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    keys, key_tmp = np.empty(n, dtype=np.uint64), np.empty(n, dtype=np.uint64)
    lib.rk_sort_codes(n, cp, keys.ctypes.data, key_tmp.ctypes.data, order.ctypes.data, order_tmp.ctypes.data)
    return order


def topology_arrays(n: int, faces: np.ndarray, threads: int = 1) -> dict:
    """The integer arrays of :meth:`~..mesh.MeshTopology.build` by the kernel, identical to numpy's
    whatever ``threads``.

    ``edges, edge_faces, same_way`` (E rows) and ``indptr, indices,
    halfedge_edge, halfedge_source``. The faces split in one contiguous range
    per thread for the bucketing of the sides, the vertices in ranges of
    about as many sides each for the edges and the CSR (topology.c).
    """
    from . import _MIN_PER_THREAD, _TOPOLOGY_FACES_PER_THREAD  # read at each call, as in_ranges does

    f = np.ascontiguousarray(faces, dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must have shape (M, 3), got {f.shape}")
    m = len(f)
    if m and (f.min() < 0 or f.max() >= n):
        raise ValueError("face indices out of range")
    if n < 0 or 3 * m >= 2**62:
        raise ValueError("the mesh is too large")
    parts = max(1, min(int(threads), m // max(_MIN_PER_THREAD, _TOPOLOGY_FACES_PER_THREAD)))
    cnt = np.empty((parts + 1, n), dtype=np.int64)
    side, tmp = np.empty(3 * m, dtype=np.int64), np.empty(3 * m, dtype=np.int64)
    indptr = np.empty(n + 1, dtype=np.int64)
    lib = load()
    fp, cp, sp, tp, ip = (a.ctypes.data for a in (f, cnt, side, tmp, indptr))
    row = [cp + 8 * n * r for r in range(parts + 1)]
    ends = row[parts]

    def each(fn):
        run_blocks(lambda r, _: fn(r), parts, parts)

    fb = [m * r // parts for r in range(parts + 1)]
    each(lambda t: lib.rk_topology_count(fb[t], fb[t + 1], n, fp, row[t + 1], sp, tp))
    lib.rk_topology_starts(n, parts, cp)
    each(lambda t: lib.rk_topology_scatter(fb[t], fb[t + 1], fp, row[t + 1], sp, tp))
    # Vertex ranges of about as many sides each: the sides' count is the work of all that follows.
    total = int(cnt[parts, -1]) if n else 0
    vb = [0, *np.searchsorted(cnt[parts], [total * r // parts for r in range(1, parts)], side="right").tolist(), n]
    counts = [0] * parts

    def sort(r):
        counts[r] = lib.rk_topology_sort(vb[r], vb[r + 1], n, ends, sp, tp, ip + 8, row[r])

    each(sort)
    eb = np.concatenate([[0], np.cumsum(counts)]).tolist()
    lib.rk_topology_offsets(n, parts, ip, cp)
    # The edge count is known from here: the outputs are allocated to size.
    ne = eb[-1]
    edges, edge_faces = np.empty((ne, 2), dtype=np.int64), np.empty((ne, 2), dtype=np.int64)
    same_way = np.empty(ne, dtype=bool)
    csr = [np.empty(2 * ne, dtype=np.int64) for _ in range(3)]
    ep, efp, swp = edges.ctypes.data, edge_faces.ctypes.data, same_way.ctypes.data
    hp = [a.ctypes.data for a in csr]

    def emit(r):
        lib.rk_topology_edges(vb[r], vb[r + 1], eb[r], ends, sp, tp, ep, efp, swp)
        lib.rk_topology_csr(eb[r], eb[r + 1], ep, ip, row[r], *hp)

    each(emit)
    indices, halfedge_edge, halfedge_source = csr
    return dict(
        edges=edges,
        edge_faces=edge_faces,
        same_way=same_way,
        indptr=indptr,
        indices=indices,
        halfedge_edge=halfedge_edge,
        halfedge_source=halfedge_source,
    )
