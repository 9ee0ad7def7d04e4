"""Local windows W(v, r) and their edge points (paper §3, spec §1).

The window vertices ``V(v, r)`` are the vertices reached by a breadth-first
search from ``v`` over mesh edges that never leaves the open ball
``|x - p_v| < r``: the *connected* part of the ball. Every expansion that
would leave the ball gives an edge point instead, at the parameter ``t``
where the edge crosses the sphere.

The search runs for a whole chunk of sources at once, one BFS level at a
time, on (source, vertex) pairs. Pairs are deduplicated with a stamp matrix
of shape (chunk, N) rather than by sorting, which is what keeps it linear.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator, Optional

import numpy as np

from .mesh import MeshTopology
from .zorder import morton_order

# Entries of a chunk's (sources x box vertices) matrices: 4 MB of "seen" bytes
# and 16 MB of int32 claims, whatever the size of the mesh.
STAMP_BUDGET = 1 << 22
# Sources searched together: large enough that numpy's per-call cost vanishes,
# small enough that their box rarely needs splitting to fit STAMP_BUDGET.
CHUNK_SOURCES = 512


@dataclass
class WindowChunk:
    """The windows of a chunk of sources, as flat arrays of pairs.

    ``*_src`` are local indices into ``sources``. ``vert`` lists the window
    vertices (each source included). Edge points are given by the mesh edge
    ``(ep_a, ep_b)`` (``ep_a`` inside the window), its CSR half-edge and the
    crossing parameter ``ep_t`` in (0, 1]; ``ep_vec`` is ``e - p_v`` when
    asked for. ``in_src``/``in_halfedge`` are the directed edges whose two
    ends lie in the window: each undirected one appears twice. With
    ``vector_sums`` the edge points come only as ``ep_vec_sum`` and
    ``ep_count`` per source (the umbrella operator needs nothing else).
    With ``values``, ``value_sum`` and ``member_count`` sum a per-vertex value
    over all the members, interpolated at the edge points as in eq. (2).
    """

    sources: np.ndarray
    vert_src: np.ndarray
    vert: np.ndarray
    ep_src: np.ndarray
    ep_a: np.ndarray
    ep_b: np.ndarray
    ep_t: np.ndarray
    ep_halfedge: np.ndarray
    ep_vec: Optional[np.ndarray] = None
    in_src: Optional[np.ndarray] = None
    in_halfedge: Optional[np.ndarray] = None
    ep_vec_sum: Optional[np.ndarray] = None  # (sources, 3): the sum of ep_vec per source
    ep_count: Optional[np.ndarray] = None  # (sources,): edge points per source
    value_sum: Optional[np.ndarray] = None  # (sources,): sum of the values over all members
    member_count: Optional[np.ndarray] = None  # (sources,): window vertices + edge points


def split_axes(positions):
    """Positions as one contiguous float64 array per axis, for fast 1-D gathers."""
    p = np.asarray(positions, dtype=np.float64)
    return tuple(np.ascontiguousarray(p[:, c]) for c in range(3))


def sphere_crossing(ux, uy, uz, wx, wy, wz, r2):
    """Parameter ``t`` in (0, 1] where ``u + t w`` meets the sphere of radius ``r``.

    Solves ``|u + t w|^2 = r^2`` with ``|u| < r <= |u + w|``: the positive
    root of ``(w.w) t^2 + 2 (u.w) t + (u.u - r^2)``.
    """
    uu = ux * ux
    uu += uy * uy
    uu += uz * uz
    return _crossing(ux, uy, uz, wx, wy, wz, uu, r2)


def iter_local_windows(
    topology: MeshTopology,
    positions: np.ndarray,
    radius: float,
    sources: Optional[np.ndarray] = None,
    *,
    edge_vectors: bool = False,
    inside_edges: bool = False,
    members: bool = True,
    edge_ends: bool = True,
    vector_sums: bool = False,
    values: Optional[np.ndarray] = None,
    ordered: bool = False,
    chunk_size: Optional[int] = None,
    progress: Optional[Callable[[float], None]] = None,
) -> Iterator[WindowChunk]:
    """Yield the windows ``W(v, radius)`` of ``sources`` (default: all), chunk by chunk.

    Chunks follow a Z-order of the sources (or their given order, with
    ``ordered=True``); ``chunk.sources`` says which ones each chunk holds.
    ``members=False`` leaves out the window vertices and ``edge_ends=False``
    the edges of the edge points (their ``ep_a``, ``ep_b``, ``ep_t``,
    ``ep_halfedge`` are then empty): a caller that needs only the edge-point
    vectors saves their cost. ``vector_sums=True`` gives, instead of the
    edge points, the sum of their ``e - p_v`` and their count per source.
    ``values`` (one per vertex) gives their sum over the members of each
    window, and the member count (see :func:`window_sums`).
    """
    n = topology.n_vertices
    # One contiguous array per axis: 1-D gathers are several times faster than row gathers.
    xyz = split_axes(positions)
    if sources is None:
        sources = np.arange(n, dtype=np.int64)
    sources = np.asarray(sources, dtype=np.int64)
    if len(sources) > 1 and not ordered:
        # Consecutive sources in Z-order are close in space: a chunk of them
        # has a small box and touches few vertices.
        sources = sources[morton_order(np.stack([c[sources] for c in xyz], axis=1))]
    r = float(radius)
    if values is not None:
        values = np.ascontiguousarray(values, dtype=np.float64)
    size = chunk_size or CHUNK_SOURCES
    index = _GridIndex(xyz, r, size)
    degree = np.diff(topology.indptr)
    total = len(sources)
    scratch = _take_scratch(n)
    for start in range(0, total, size):
        for src, box in _fit_chunks(index, sources[start : start + size], r):
            yield _bfs_chunk(
                xyz,
                topology.indptr,
                topology.indices,
                degree,
                src,
                box,
                r,
                scratch,
                edge_vectors,
                inside_edges,
                members,
                edge_ends,
                vector_sums,
                values,
            )
        if progress is not None:
            progress(min(start + size, total) / max(total, 1))
    # Only a search that ran to its end leaves the scratch zero: after an
    # error or an abandoned generator it is dropped, never reused.
    _give_scratch(scratch)


_scratch_cache = []


def _take_scratch(n):
    """A zeroed scratch for ``n`` vertices, reused across searches when one is free."""
    for i, scratch in enumerate(_scratch_cache):
        if len(scratch.local) == n:
            return _scratch_cache.pop(i)
    return _Scratch(n)


def _give_scratch(scratch):
    # Kept for the next search: its pages are already mapped. Two at most.
    _scratch_cache.insert(0, scratch)
    del _scratch_cache[2:]


class _Scratch:
    """Per-thread buffers, reused between chunks (fresh ones would pay page faults).

    ``local`` maps a global vertex to its column in the chunk's box (from 1),
    or 0. ``seen`` (one byte) and ``claim`` (int32) are (sources x (box + 1))
    matrices; column 0 stands for every vertex outside the box, which is
    never inside a ball and so never written. ``local`` and ``seen`` are
    zero between chunks; ``claim`` is always written before it is read.
    """

    def __init__(self, n):
        self.local = np.zeros(n, dtype=np.int64)
        self.seen = np.zeros(STAMP_BUDGET + 1, dtype=np.uint8)
        self.claim = np.empty(STAMP_BUDGET + 1, dtype=np.int32)

    def matrices(self, size):
        if len(self.seen) < size:  # a single source whose box exceeds the budget
            return np.zeros(size, dtype=np.uint8), np.empty(size, dtype=np.int32)
        return self.seen, self.claim


class _GridIndex:
    """Vertices bucketed in a uniform grid, so that a box query reads only the cells it meets.

    The cells are about a quarter of a chunk's box (the chunk's extent plus
    ``2 r``), so a query reads some tens of cells and little beyond the box.
    """

    MAX_CELLS = 1 << 21

    def __init__(self, xyz, r, chunk):
        self.xyz = xyz
        self.lo = np.array([c.min() for c in xyz])
        span = np.array([c.max() for c in xyz]) - self.lo
        n = len(xyz[0])
        # A chunk of Z-ordered sources covers about chunk/n of the surface.
        extent = float(span.max()) * min(1.0, 2.0 * np.sqrt(chunk / max(n, 1)))
        cell = max((extent + 2.0 * r) / 4.0, np.finfo(np.float64).tiny)
        while np.prod(np.floor(span / cell) + 1) > self.MAX_CELLS:
            cell *= 1.5
        self.cell = cell
        self.dims = (np.floor(span / cell) + 1).astype(np.int64)
        ids = self._cells(xyz)
        self.order = np.argsort(ids, kind="stable")
        counts = np.bincount(ids, minlength=int(np.prod(self.dims)))
        self.start = np.concatenate([[0], np.cumsum(counts)])

    def _coord(self, values, axis):
        q = np.floor((values - self.lo[axis]) / self.cell).astype(np.int64)
        return np.clip(q, 0, self.dims[axis] - 1)

    def _cells(self, xyz):
        cx, cy, cz = (self._coord(c, a) for a, c in enumerate(xyz))
        return (cx * self.dims[1] + cy) * self.dims[2] + cz

    def box(self, src, r):
        """Indices of the vertices in the bounding box of ``src`` grown by ``r``."""
        lo = [c[src].min() - r for c in self.xyz]
        hi = [c[src].max() + r for c in self.xyz]
        ranges = [np.arange(self._coord(np.float64(lo[a]), a), self._coord(np.float64(hi[a]), a) + 1) for a in range(3)]
        cells = (
            (ranges[0][:, None, None] * self.dims[1] + ranges[1][None, :, None]) * self.dims[2]
            + ranges[2][None, None, :]
        ).ravel()
        first, last = self.start[cells], self.start[cells + 1]
        count = last - first
        ends = np.cumsum(count)
        cand = np.repeat(first - ends + count, count)
        cand += np.arange(int(ends[-1]), dtype=np.int64)
        cand = self.order[cand]
        x, y, z = (c[cand] for c in self.xyz)
        return cand[(x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])]


def _fit_chunks(index, src, r):
    """Split ``src`` until each part's matrices (sources x box vertices) fit the budget.

    Yields each part with its box.
    """
    box = index.box(src, r)
    if len(src) <= 1 or len(src) * (len(box) + 1) <= STAMP_BUDGET:
        yield src, box
        return
    half = len(src) // 2
    yield from _fit_chunks(index, src[:half], r)
    yield from _fit_chunks(index, src[half:], r)


def _bfs_chunk(
    xyz,
    indptr,
    indices,
    degree,
    src,
    box,
    r,
    scratch,
    edge_vectors,
    inside_edges,
    members=True,
    edge_ends=True,
    vector_sums=False,
    values=None,
):
    """The windows of the sources ``src``, whose balls all lie in ``box``.

    One BFS level at a time over (source, vertex) pairs: each frontier pair
    expands to all the half-edges of its vertex. An expansion onto a vertex
    already in that source's window is an inside edge; one onto a vertex out
    of the ball gives an edge point; one onto a new vertex in the ball adds it
    to the window, once, whichever frontier pair reached it.
    """
    x, y, z = xyz
    r2 = r * r
    s_count = len(src)
    # Every window vertex lies in the ball, so in the sources' box grown by r:
    # the matrices need a column for those vertices only. Column 0 stands for
    # every vertex outside the box (never in a ball, never written).
    cols = len(box) + 1
    local = scratch.local
    local[box] = np.arange(1, cols)
    seen, claim = scratch.matrices(s_count * cols)

    sx, sy, sz = x.take(src), y.take(src), z.take(src)
    fr_s = np.arange(s_count, dtype=np.int64)
    fr_v = src
    fr_u = (np.zeros(s_count), np.zeros(s_count), np.zeros(s_count))
    fr_d2 = np.zeros(s_count)
    keys = [fr_s * cols + local.take(src)]
    seen[keys[0]] = 1
    if vector_sums:
        vec_sum = np.zeros((s_count, 3))
        vec_count = np.zeros(s_count, dtype=np.int64)
    if values is not None:
        value_sum = values.take(src)  # each source is a member of its own window
        member_count = np.ones(s_count, dtype=np.int64)

    vert_src, vert = ([fr_s], [fr_v]) if members else ([], [])
    ep = {k: [] for k in ("src", "a", "b", "t", "he", "vx", "vy", "vz")}
    in_src, in_he = [], []
    first = True
    while len(fr_v):
        deg = degree.take(fr_v)
        ends = np.cumsum(deg)
        total = int(ends[-1])
        if total == 0:
            break
        rep = np.repeat(np.arange(len(fr_v)), deg)
        he = np.repeat(indptr.take(fr_v) - ends + deg, deg)
        he += np.arange(total, dtype=np.int64)
        b = indices.take(he)
        s = fr_s.take(rep)
        key = s * cols
        key += local.take(b)
        # On the first level (the one-ring of each source: distinct vertices,
        # none of them seen yet) nothing is known.
        if not first:
            known = seen.take(key).view(bool)
            if inside_edges:
                in_src.append(s[known])
                in_he.append(he[known])
            new = np.flatnonzero(~known)
            rep, s, b, he, key = rep.take(new), s.take(new), b.take(new), he.take(new), key.take(new)
        dx = x.take(b)
        dx -= sx.take(s)
        dy = y.take(b)
        dy -= sy.take(s)
        dz = z.take(b)
        dz -= sz.take(s)
        d2 = dx * dx
        d2 += dy * dy
        d2 += dz * dz
        inside = d2 < r2

        out = np.flatnonzero(~inside)
        if len(out):
            ro = rep.take(out)
            ux, uy, uz = fr_u[0].take(ro), fr_u[1].take(ro), fr_u[2].take(ro)
            wx = dx.take(out)
            wx -= ux
            wy = dy.take(out)
            wy -= uy
            wz = dz.take(out)
            wz -= uz
            t = _crossing(ux, uy, uz, wx, wy, wz, fr_d2.take(ro), r2)
            ep_s = s.take(out)
            if not vector_sums:
                ep["src"].append(ep_s)
            if values is not None or edge_ends:
                ep_a, ep_b = fr_v.take(ro), b.take(out)
            if values is not None:
                at_edge = interpolate_at_edges(values, ep_a, ep_b, t)
                value_sum += np.bincount(ep_s, weights=at_edge, minlength=s_count)
                member_count += np.bincount(ep_s, minlength=s_count)
            if edge_ends:
                ep["a"].append(ep_a)
                ep["b"].append(ep_b)
                ep["t"].append(t)
                ep["he"].append(he.take(out))
            if edge_vectors:
                wx *= t
                wx += ux
                wy *= t
                wy += uy
                wz *= t
                wz += uz
                if vector_sums:
                    for c, w in enumerate((wx, wy, wz)):
                        vec_sum[:, c] += np.bincount(ep_s, weights=w, minlength=s_count)
                    vec_count += np.bincount(ep_s, minlength=s_count)
                else:
                    ep["vx"].append(wx)
                    ep["vy"].append(wy)
                    ep["vz"].append(wz)

        ins = np.flatnonzero(inside)
        if inside_edges:
            in_src.append(s.take(ins))
            in_he.append(he.take(ins))
        key = key.take(ins)
        if not first:
            # Several frontier pairs may reach the same new vertex: the last
            # write wins the claim, and only the winner enters the frontier.
            ids = np.arange(1, len(key) + 1, dtype=np.int32)
            claim[key] = ids
            win = np.flatnonzero(claim.take(key) == ids)
            ins = ins.take(win)
            key = key.take(win)
        seen[key] = 1
        keys.append(key)
        fr_s, fr_v = s.take(ins), b.take(ins)
        fr_u = (dx.take(ins), dy.take(ins), dz.take(ins))
        fr_d2 = d2.take(ins)
        if members:
            vert_src.append(fr_s)
            vert.append(fr_v)
        if values is not None:
            value_sum += np.bincount(fr_s, weights=values.take(fr_v), minlength=s_count)
            member_count += np.bincount(fr_s, minlength=s_count)
        first = False

    keys = np.concatenate(keys)
    # ``claim`` needs no clearing: an entry is only read right after the same
    # level wrote it.
    seen[keys] = 0
    local[box] = 0

    def cat(parts, dtype):
        return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)

    ep_vec = None
    if edge_vectors and not vector_sums:
        ep_vec = np.stack([cat(ep[k], np.float64) for k in ("vx", "vy", "vz")], axis=1)
    return WindowChunk(
        sources=src,
        vert_src=cat(vert_src, np.int64),
        vert=cat(vert, np.int64),
        ep_src=cat(ep["src"], np.int64),
        ep_a=cat(ep["a"], np.int64),
        ep_b=cat(ep["b"], np.int64),
        ep_t=cat(ep["t"], np.float64),
        ep_halfedge=cat(ep["he"], np.int64),
        ep_vec=ep_vec,
        in_src=cat(in_src, np.int64) if inside_edges else None,
        in_halfedge=cat(in_he, np.int64) if inside_edges else None,
        ep_vec_sum=vec_sum if vector_sums else None,
        ep_count=vec_count if vector_sums else None,
        value_sum=value_sum if values is not None else None,
        member_count=member_count if values is not None else None,
    )


def _crossing(ux, uy, uz, wx, wy, wz, uu, r2):
    """:func:`sphere_crossing` with ``|u|^2`` already known (the frontier's own distance)."""
    # a > 0 (the two ends are on either side of the sphere) and c < 0, so the
    # root is real and positive; where b > 0 the subtraction loses relative
    # precision only when t is tiny, and t's absolute error stays at round-off.
    a = wx * wx
    a += wy * wy
    a += wz * wz
    b = ux * wx
    b += uy * wy
    b += uz * wz
    c = uu - r2
    disc = b * b
    disc -= a * c
    t = np.sqrt(disc, out=disc)
    t -= b
    t /= a
    return np.clip(t, np.finfo(np.float64).tiny, 1.0, out=t)


@dataclass
class LocalWindow:
    """The window ``W(v, r)`` of one vertex, for inspection and tests."""

    vertex: int
    radius: float
    vertices: np.ndarray  # window vertices V(v, r), v included, sorted
    edge_points: np.ndarray  # (k, 3) positions of the edge points
    edge_a: np.ndarray  # inside end of each edge point's edge
    edge_b: np.ndarray  # outside end
    edge_t: np.ndarray  # e = p_a + t (p_b - p_a)


def local_window(topology: MeshTopology, positions, vertex: int, radius: float) -> LocalWindow:
    """The local window of one vertex: its vertices and edge points (spec §1)."""
    chunk = next(iter_local_windows(topology, positions, radius, np.array([vertex]), edge_vectors=True))
    order = np.lexsort((chunk.ep_b, chunk.ep_a))
    pos = np.asarray(positions, dtype=np.float64)
    return LocalWindow(
        vertex=int(vertex),
        radius=float(radius),
        vertices=np.sort(chunk.vert),
        edge_points=pos[vertex] + chunk.ep_vec[order],
        edge_a=chunk.ep_a[order],
        edge_b=chunk.ep_b[order],
        edge_t=chunk.ep_t[order],
    )


def interpolate_at_edges(values: np.ndarray, a, b, t):
    """``values`` known at the vertices, at ``t`` along the edges ``(a, b)``.

    The paper's eq. (2): ``f(e) = (1 - t) f(a) + t f(b)``.
    """
    return (1.0 - t) * values[a] + t * values[b]


def edge_point_values(chunk: WindowChunk, values: np.ndarray):
    """``values`` known at the vertices, interpolated at the chunk's edge points (eq. 2)."""
    return interpolate_at_edges(values, chunk.ep_a, chunk.ep_b, chunk.ep_t)


def window_sums(chunk: WindowChunk, values: np.ndarray):
    """Sum and count of ``values`` over the members of the chunk's windows.

    Members are the window vertices and the edge points, whose value is
    interpolated along the edge (:func:`edge_point_values`).
    """
    s = len(chunk.sources)
    at_edge = edge_point_values(chunk, values)
    total = np.bincount(chunk.vert_src, weights=values[chunk.vert], minlength=s)
    total += np.bincount(chunk.ep_src, weights=at_edge, minlength=s)
    count = np.bincount(chunk.vert_src, minlength=s) + np.bincount(chunk.ep_src, minlength=s)
    return total, count
