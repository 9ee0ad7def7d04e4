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
from functools import cached_property

import numpy as np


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
    r2 = r * r
    inside_edges = [red.inside_edges for red in reducers if "inside_edges" in red.events]
    edge_points = [red.edge_points for red in reducers if "edge_points" in red.events]
    members = [red.members for red in reducers if "members" in red.events]
    # Every window vertex lies in the ball, so in the sources' box grown by r:
    # the matrices need a column for those vertices only. Column 0 stands for
    # every vertex outside the box (never in a ball, never written).
    cols = len(box) + 1
    local = scratch.local
    local[box] = np.arange(1, cols)
    seen, claim = scratch.matrices(len(src) * cols)

    origin = tuple(c.take(src) for c in graph.xyz)  # p_v of each source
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
                _tell(inside_edges, s[known], he[known])
            new = np.flatnonzero(~known)
            rep, s, b, he, key = rep.take(new), s.take(new), b.take(new), he.take(new), key.take(new)
        (dx, dy, dz), d2 = _offsets(graph.xyz, origin, s, b)
        inside = d2 < r2

        out = np.flatnonzero(~inside)
        if len(out) and edge_points:
            _tell(edge_points, EdgePoints(s, b, he, (dx, dy, dz), out, rep, fr_v, fr_u, fr_d2, r2))

        ins = np.flatnonzero(inside)
        if inside_edges:
            _tell(inside_edges, s.take(ins), he.take(ins))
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
        _tell(members, fr_s, fr_v)
        first = False

    # ``claim`` needs no clearing: an entry is only read right after the same
    # level wrote it.
    seen[np.concatenate(keys)] = 0
    local[box] = 0


def _tell(listeners, *event):
    for listen in listeners:
        listen(*event)


def _offsets(xyz, origin, s, b):
    """``p_b - p_v`` per axis and ``|p_b - p_v|^2`` for the pairs ``(v, b)``, ``v`` the source ``s``."""
    d = []
    for c, o in zip(xyz, origin):
        dc = c.take(b)
        dc -= o.take(s)
        d.append(dc)
    dx, dy, dz = d
    d2 = dx * dx
    d2 += dy * dy
    d2 += dz * dz
    return d, d2


def _expand(graph, fr_v):
    """Every half-edge ``(a, b)`` of the frontier vertices ``a``: ``(pair, half-edge, b)``, or None if none."""
    deg = graph.degree.take(fr_v)
    ends = np.cumsum(deg)
    total = int(ends[-1])
    if total == 0:
        return None
    rep = np.repeat(np.arange(len(fr_v)), deg)
    he = np.repeat(graph.indptr.take(fr_v) - ends + deg, deg)
    he += np.arange(total, dtype=np.int64)
    return rep, he, graph.indices.take(he)


def _claim(claim, key):
    """Of the pairs that reach the same new (source, vertex) ``key``, the one that enters the frontier.

    The last write wins the claim; the winners' positions in ``key`` are returned.
    """
    ids = np.arange(1, len(key) + 1, dtype=np.int32)
    claim[key] = ids
    return np.flatnonzero(claim.take(key) == ids)


class EdgePoints:
    """The edge points met at one BFS level, each part computed the first time a reducer asks.

    The expansion ``k`` leaves the ball of source ``src[k]`` along the mesh
    edge ``(a, b)``: with ``u = p_a - p_v`` and ``w = p_b - p_a`` the edge
    point is ``e = p_v + u + t w`` (:func:`sphere_crossing`).
    """

    def __init__(self, s, b, he, d, out, rep, fr_v, fr_u, fr_d2, r2):
        self._b, self._he, self._out, self._fr_v = b, he, out, fr_v
        self.src = s.take(out)
        self._pair = rep.take(out)  # the frontier pair each one expands
        self._u = tuple(c.take(self._pair) for c in fr_u)
        self._w = tuple(_minus(dc.take(out), uc) for dc, uc in zip(d, self._u))  # (p_b - p_v) - (p_a - p_v)
        self.t = sphere_crossing(self._u, self._w, fr_d2.take(self._pair), r2)

    @cached_property
    def a(self):
        """The inside end of each edge, in the window."""
        return self._fr_v.take(self._pair)

    @cached_property
    def b(self):
        """The outside end of each edge."""
        return self._b.take(self._out)

    @cached_property
    def halfedge(self):
        """The CSR half-edge ``(a, b)`` of each edge."""
        return self._he.take(self._out)

    @cached_property
    def vectors(self):
        """``e - p_v = u + t w`` per axis.

        Written over ``w``, which nothing reads once ``t`` is known: these
        arrays are as long as the level's edge points.
        """
        w, self._w = self._w, None
        for uc, wc in zip(self._u, w):
            wc *= self.t
            wc += uc
        return w


def _minus(x, y):
    """``x - y`` written over ``x`` (a fresh gather): one array less per level."""
    x -= y
    return x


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
    return np.clip(t, np.finfo(np.float64).tiny, 1.0, out=t)
