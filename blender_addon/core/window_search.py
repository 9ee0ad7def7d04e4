"""The search for the local windows: a bounded BFS from many sources at once (paper §3, spec §1).

:func:`search` expands, one BFS level at a time, the (source, vertex) pairs
of a chunk of sources whose balls all lie in one box, and tells what it
meets to reducers (:mod:`.windows` holds them, one per kind of output):
the vertices entering a window, the edge points where an expansion leaves
the ball (:class:`EdgePoints`, :func:`sphere_crossing`) and the inside
edges. Pairs are deduplicated with a stamp matrix of shape (chunk, box)
rather than by sorting, which is what keeps it linear. :class:`GridIndex`
finds the box's vertices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The least t of an edge point: t lies in (0, 1] (spec §1), even where rounding gives 0.
_TINY = np.finfo(np.float64).tiny


class GridIndex:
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

    def _cell_of(self, value, axis):
        """:meth:`_coord` of one value, in Python ints (np.clip costs microseconds on a scalar)."""
        q = int(np.floor((np.float64(value) - self.lo[axis]) / self.cell))
        return min(max(q, 0), int(self.dims[axis]) - 1)

    def _cells(self, xyz):
        cx, cy, cz = (self._coord(c, a) for a, c in enumerate(xyz))
        return (cx * self.dims[1] + cy) * self.dims[2] + cz

    def box(self, src, r):
        """Indices of the vertices in the bounding box of ``src`` grown by ``r``."""
        lo = [c[src].min() - r for c in self.xyz]
        hi = [c[src].max() + r for c in self.xyz]
        ranges = [np.arange(self._cell_of(lo[a], a), self._cell_of(hi[a], a) + 1) for a in range(3)]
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


@dataclass
class Graph:
    """The mesh as the search reads it: one array per axis and the CSR adjacency."""

    xyz: tuple
    indptr: np.ndarray
    indices: np.ndarray
    degree: np.ndarray


def search(graph, src, box, r, scratch, reducers):
    """The windows ``W(v, r)`` of the sources ``src``, whose balls all lie in ``box``, told to ``reducers``.

    One BFS level at a time over (source, vertex) pairs: each frontier pair
    ``(v, a)`` expands to every half-edge ``(a, b)`` of its vertex. Onto a
    ``b`` already in the window of ``v`` the half-edge is an inside edge; onto
    a ``b`` with ``|p_b - p_v| >= r`` it gives an edge point; onto a new ``b``
    in the ball it adds ``b`` to the window, once, whichever pair reached it.
    Each reducer hears, level by level, the events it subscribes to
    (:class:`~.windows._Reducer`); the sources themselves it is given when built.
    """
    # Array methods (x.nonzero(), x.repeat()) rather than np.flatnonzero and
    # np.repeat: they skip numpy's Python wrappers, microseconds a call that
    # count on small windows, where a level is some tens of microseconds.
    r2 = r * r
    inside_edges = [red.inside_edges for red in reducers if "inside_edges" in red.events]
    edge_points = [red.edge_points for red in reducers if "edge_points" in red.events]
    members = [red.members for red in reducers if "members" in red.events]
    parts = set().union(*(red.edge_parts for red in reducers))
    # Every window vertex lies in the ball, so in the sources' box grown by r:
    # the matrices need a column for those vertices only. Column 0 stands for
    # every vertex outside the box (never in a ball, never written).
    cols = len(box) + 1
    local = scratch.local
    local[box] = np.arange(1, cols)
    seen, claim = scratch.matrices(len(src) * cols)

    x, y, z = graph.xyz
    origin = x.take(src), y.take(src), z.take(src)  # p_v of each source
    fr_s = np.arange(len(src), dtype=np.int64)
    fr_v = src
    fr_u = (np.zeros(len(src)), np.zeros(len(src)), np.zeros(len(src)))  # p_a - p_v of each frontier pair
    fr_d2 = np.zeros(len(src))  # |p_a - p_v|^2
    keys = [fr_s * cols + local.take(src)]
    seen[keys[0]] = 1
    first = True
    while len(fr_v):
        step = _expand(graph, fr_v)
        if step is None:
            break
        rep, he, b = step
        s = fr_s.take(rep)
        key = s * cols
        key += local.take(b)
        # On the first level (the one-ring of each source: distinct vertices,
        # none of them seen yet) nothing is known.
        if not first:
            known = seen.take(key).view(bool)
            if inside_edges:
                ks, khe = s[known], he[known]
                for listen in inside_edges:
                    listen(ks, khe)
            new = (~known).nonzero()[0]
            rep, s, b, he, key = rep.take(new), s.take(new), b.take(new), he.take(new), key.take(new)
        (dx, dy, dz), d2 = _offsets(graph.xyz, origin, s, b)
        inside = d2 < r2

        out = (~inside).nonzero()[0]
        if len(out) and edge_points:
            points = EdgePoints(parts, s, b, he, (dx, dy, dz), out, rep, fr_v, fr_u, fr_d2, r2)
            for listen in edge_points:
                listen(points)

        ins = inside.nonzero()[0]
        if inside_edges:
            ks, khe = s.take(ins), he.take(ins)
            for listen in inside_edges:
                listen(ks, khe)
        key = key.take(ins)
        if not first:
            win = _claim(claim, key)
            ins = ins.take(win)
            key = key.take(win)
        seen[key] = 1
        keys.append(key)
        fr_s, fr_v = s.take(ins), b.take(ins)
        fr_u = (dx.take(ins), dy.take(ins), dz.take(ins))
        fr_d2 = d2.take(ins)
        for listen in members:
            listen(fr_s, fr_v)
        first = False

    # ``claim`` needs no clearing: an entry is only read right after the same
    # level wrote it.
    seen[np.concatenate(keys)] = 0
    local[box] = 0


def _offsets(xyz, origin, s, b):
    """``p_b - p_v`` per axis and ``|p_b - p_v|^2`` for the pairs ``(v, b)``, ``v`` the source ``s``."""
    (x, y, z), (ox, oy, oz) = xyz, origin
    dx = x.take(b)
    dx -= ox.take(s)
    dy = y.take(b)
    dy -= oy.take(s)
    dz = z.take(b)
    dz -= oz.take(s)
    d2 = dx * dx
    d2 += dy * dy
    d2 += dz * dz
    return (dx, dy, dz), d2


def _expand(graph, fr_v):
    """Every half-edge ``(a, b)`` of the frontier vertices ``a``: ``(pair, half-edge, b)``, or None if none."""
    deg = graph.degree.take(fr_v)
    ends = deg.cumsum()
    total = int(ends[-1])
    if total == 0:
        return None
    rep = np.arange(len(fr_v)).repeat(deg)
    he = (graph.indptr.take(fr_v) - ends + deg).repeat(deg)
    he += np.arange(total, dtype=np.int64)
    return rep, he, graph.indices.take(he)


def _claim(claim, key):
    """Of the pairs that reach the same new (source, vertex) ``key``, the one that enters the frontier.

    The last write wins the claim; the winners' positions in ``key`` are returned.
    """
    ids = np.arange(1, len(key) + 1, dtype=np.int32)
    claim[key] = ids
    return (claim.take(key) == ids).nonzero()[0]


class EdgePoints:
    """The edge points met at one BFS level: the parts that some reducer reads, the others None.

    The expansion ``k`` leaves the ball of source ``src[k]`` along the mesh
    edge ``(a, b)``: with ``u = p_a - p_v`` and ``w = p_b - p_a`` the edge
    point is ``e = p_v + u + t w`` (:func:`sphere_crossing`); ``vectors`` is
    ``e - p_v`` per axis, ``halfedge`` the CSR half-edge ``(a, b)``. ``parts``
    names the optional ones to compute (``a``, ``b``, ``halfedge``,
    ``vectors``); ``src`` and ``t`` are always there.
    """

    __slots__ = ("src", "t", "a", "b", "halfedge", "vectors")

    def __init__(self, parts, s, b, he, d, out, rep, fr_v, fr_u, fr_d2, r2):
        self.src = s.take(out)
        pair = rep.take(out)  # the frontier pair each one expands
        ux, uy, uz = fr_u[0].take(pair), fr_u[1].take(pair), fr_u[2].take(pair)
        # w = (p_b - p_v) - (p_a - p_v), written over fresh gathers.
        wx, wy, wz = d[0].take(out), d[1].take(out), d[2].take(out)
        wx -= ux
        wy -= uy
        wz -= uz
        self.t = t = sphere_crossing((ux, uy, uz), (wx, wy, wz), fr_d2.take(pair), r2)
        self.a = fr_v.take(pair) if "a" in parts else None
        self.b = b.take(out) if "b" in parts else None
        self.halfedge = he.take(out) if "halfedge" in parts else None
        self.vectors = None
        if "vectors" in parts:
            # u + t w over w, which nothing reads once t is known.
            wx *= t
            wx += ux
            wy *= t
            wy += uy
            wz *= t
            wz += uz
            self.vectors = wx, wy, wz


def sphere_crossing(u, w, uu, r2):
    """Parameter ``t`` in (0, 1] where ``u + t w`` meets the sphere of radius ``r`` (spec §1).

    The positive root of ``(w.w) t^2 + 2 (u.w) t + (u.u - r^2) = 0``, with
    ``|u| < r <= |u + w|``; ``u``, ``w`` are per-axis arrays and ``uu = u.u``.
    """
    (ux, uy, uz), (wx, wy, wz) = u, w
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
    # np.clip's Python wrappers cost more than the arithmetic on small levels.
    np.maximum(t, _TINY, out=t)
    return np.minimum(t, 1.0, out=t)
