"""Local windows W(v, r) and their edge points (paper §3, spec §1).

The window vertices ``V(v, r)`` are the vertices reached by a breadth-first
search from ``v`` over mesh edges that never leaves the open ball
``|x - p_v| < r``: the *connected* part of the ball. Every expansion that
would leave the ball gives an edge point instead, at the parameter ``t``
where the edge crosses the sphere.

:func:`iter_local_windows` runs the search (:mod:`.window_search`) for a
whole chunk of sources at once and hands each chunk's events to reducers,
one per output the caller asks for: the window vertices, the edge points
(their edges, their vectors), the inside edges, or, summed during the
search, the umbrella operator's edge-point vectors (§3) and the sums of a
value over the members (eq. 2, §4.3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator, Optional

import numpy as np

from .mesh import MeshTopology
from .window_search import Graph, GridIndex, search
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
    edge points, the sum of their ``e - p_v`` and their count per source
    (with or without ``edge_vectors``).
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
    index = GridIndex(xyz, r, size)
    graph = Graph(xyz, topology.indptr, topology.indices, np.diff(topology.indptr))
    total = len(sources)
    scratch = _take_scratch(n)
    for start in range(0, total, size):
        for src, box in _fit_chunks(index, sources[start : start + size], r):
            reducers = _reducers(src, edge_vectors, inside_edges, members, edge_ends, vector_sums, values)
            search(graph, src, box, r, scratch, reducers)
            yield _window_chunk(src, reducers)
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


# ---------------------------------------------------------------------------
# The reducers: what each mode keeps of the windows


class _Reducer:
    """Keeps what one mode needs of a chunk's windows, from the search's events.

    ``events`` names the methods the search calls: ``members(src, v)`` for
    the vertices entering the windows at a level, ``edge_points(points)``
    (an :class:`~.window_search.EdgePoints`) and ``inside_edges(src,
    halfedge)``; ``edge_parts`` the parts of the edge points it reads
    besides ``src`` and ``t``. :meth:`fields` gives the
    :class:`WindowChunk` fields it fills.
    """

    events = ()
    edge_parts = ()

    def fields(self):
        raise NotImplementedError


def _cat(parts, dtype):
    return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)


class _Pairs(_Reducer):
    """(source, item) pairs heard level by level, kept as the two fields ``names``."""

    names = ()

    def __init__(self):
        self.parts = ([], [])

    def _add(self, s, item):
        self.parts[0].append(s)
        self.parts[1].append(item)

    def fields(self):
        return {name: _cat(part, np.int64) for name, part in zip(self.names, self.parts)}


class _Members(_Pairs):
    """The window vertices ``V(v, r)``, each source first in its own window."""

    events = ("members",)
    names = ("vert_src", "vert")
    members = _Pairs._add

    def __init__(self, src):
        super().__init__()
        self._add(np.arange(len(src), dtype=np.int64), src)


class _EdgePointList(_Reducer):
    """The edge points' sources and, with ``ends``, their edges ``(a, b)``, half-edges and ``t``."""

    events = ("edge_points",)

    def __init__(self, ends):
        self.ends = ends
        self.edge_parts = ("a", "b", "halfedge") if ends else ()
        self.parts = {k: [] for k in ("src", "a", "b", "t", "halfedge")}

    def edge_points(self, points):
        p = self.parts
        p["src"].append(points.src)
        if self.ends:
            p["a"].append(points.a)
            p["b"].append(points.b)
            p["t"].append(points.t)
            p["halfedge"].append(points.halfedge)

    def fields(self):
        p = self.parts
        return {
            "ep_src": _cat(p["src"], np.int64),
            "ep_a": _cat(p["a"], np.int64),
            "ep_b": _cat(p["b"], np.int64),
            "ep_t": _cat(p["t"], np.float64),
            "ep_halfedge": _cat(p["halfedge"], np.int64),
        }


class _EdgeVectors(_Reducer):
    """The edge points as vectors ``e - p_v``, in the order of :class:`_EdgePointList`."""

    events = ("edge_points",)
    edge_parts = ("vectors",)

    def __init__(self):
        self.parts = ([], [], [])

    def edge_points(self, points):
        for part, c in zip(self.parts, points.vectors):
            part.append(c)

    def fields(self):
        return {"ep_vec": np.stack([_cat(part, np.float64) for part in self.parts], axis=1)}


class _InsideEdges(_Pairs):
    """The directed edges whose two ends lie in the window (each undirected one twice), as CSR half-edges."""

    events = ("inside_edges",)
    names = ("in_src", "in_halfedge")
    inside_edges = _Pairs._add


class _UmbrellaSums(_Reducer):
    """Per source, ``sum (e - p_v)`` over the edge points and their count: the umbrella operator's (§3)."""

    events = ("edge_points",)
    edge_parts = ("vectors",)

    def __init__(self, n_sources):
        self.total = np.zeros((n_sources, 3))
        self.count = np.zeros(n_sources, dtype=np.int64)

    def edge_points(self, points):
        n = len(self.count)
        for c, vec in enumerate(points.vectors):
            self.total[:, c] += np.bincount(points.src, weights=vec, minlength=n)
        self.count += np.bincount(points.src, minlength=n)

    def fields(self):
        return {"ep_vec_sum": self.total, "ep_count": self.count}


class _ValueSums(_Reducer):
    """Per source, the sum of per-vertex values over the members and their count (§4.3).

    Members are the window vertices and the edge points, whose value is
    eq. (2)'s ``(1 - t) f(a) + t f(b)``.
    """

    events = ("members", "edge_points")
    edge_parts = ("a", "b")

    def __init__(self, values, src):
        self.values = values
        self.total = values.take(src)  # each source is a member of its own window
        self.count = np.ones(len(src), dtype=np.int64)

    def members(self, s, v):
        n = len(self.count)
        self.total += np.bincount(s, weights=self.values.take(v), minlength=n)
        self.count += np.bincount(s, minlength=n)

    def edge_points(self, points):
        n = len(self.count)
        at_edge = interpolate_at_edges(self.values, points.a, points.b, points.t)
        self.total += np.bincount(points.src, weights=at_edge, minlength=n)
        self.count += np.bincount(points.src, minlength=n)

    def fields(self):
        return {"value_sum": self.total, "member_count": self.count}


def _reducers(src, edge_vectors, inside_edges, members, edge_ends, vector_sums, values):
    """The reducers that the flags of :func:`iter_local_windows` select.

    The modes of :mod:`.window_sums` ask for: UMBRELLA (smoothing)
    :class:`_UmbrellaSums`; VALUES (averages) :class:`_ValueSums` and the
    edge points' sources; TENSORS (curvature) the window vertices, the edge
    points and the inside edges; MOMENTS (MSDM2) the vertices and the edge
    points.
    """
    chosen = [_Members(src)] if members else []
    if vector_sums:
        chosen.append(_UmbrellaSums(len(src)))
    else:
        chosen.append(_EdgePointList(edge_ends))
        if edge_vectors:
            chosen.append(_EdgeVectors())
    if inside_edges:
        chosen.append(_InsideEdges())
    if values is not None:
        chosen.append(_ValueSums(values, src))
    return chosen


def _window_chunk(src, reducers):
    """The chunk's :class:`WindowChunk`: what the reducers kept, empty lists for the rest."""
    fields = {}
    for red in reducers:
        fields.update(red.fields())
    for k in _PAIR_FIELDS:
        if k not in fields:
            fields[k] = np.zeros(0, dtype=np.float64 if k == "ep_t" else np.int64)
    return WindowChunk(sources=src, **fields)


# The fields of WindowChunk that are never None, empty when no reducer fills them.
_PAIR_FIELDS = ("vert_src", "vert", "ep_src", "ep_a", "ep_b", "ep_t", "ep_halfedge")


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
