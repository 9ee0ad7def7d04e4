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

# Entries of the (chunk x N) int32 stamp matrix; bounds its memory to 256 MB.
STAMP_BUDGET = 1 << 26


@dataclass
class WindowChunk:
    """The windows of a chunk of sources, as flat arrays of pairs.

    ``*_src`` are local indices into ``sources``. ``vert`` lists the window
    vertices (each source included). Edge points are given by the mesh edge
    ``(ep_a, ep_b)`` (``ep_a`` inside the window), its CSR half-edge and the
    crossing parameter ``ep_t`` in (0, 1]; ``ep_vec`` is ``e - p_v`` when
    asked for. ``in_src``/``in_halfedge`` are the directed edges whose two
    ends lie in the window: each undirected one appears twice.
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


def default_chunk_size(n_vertices: int) -> int:
    return int(max(8, min(n_vertices, STAMP_BUDGET // max(n_vertices, 1), 4096)))


def sphere_crossing(u, w, r2):
    """Parameter ``t`` in (0, 1] where ``u + t w`` meets the sphere of radius ``r``.

    Solves ``|u + t w|^2 = r^2`` with ``|u| < r <= |u + w|``: the positive
    root of ``(w.w) t^2 + 2 (u.w) t + (u.u - r^2)``, written in the form that
    does not cancel.
    """
    a = np.einsum("ij,ij->i", w, w)
    b = np.einsum("ij,ij->i", u, w)
    c = np.einsum("ij,ij->i", u, u) - r2
    sq = np.sqrt(np.maximum(b * b - a * c, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(b >= 0, -c / (b + sq), (sq - b) / a)
    t = np.where(np.isfinite(t), t, 1.0)
    return np.clip(t, np.finfo(np.float64).tiny, 1.0)


def iter_local_windows(
    topology: MeshTopology,
    positions: np.ndarray,
    radius: float,
    sources: Optional[np.ndarray] = None,
    *,
    edge_vectors: bool = False,
    inside_edges: bool = False,
    chunk_size: Optional[int] = None,
    progress: Optional[Callable[[float], None]] = None,
) -> Iterator[WindowChunk]:
    """Yield the windows ``W(v, radius)`` of ``sources`` (default: all), chunk by chunk."""
    n = topology.n_vertices
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    if sources is None:
        sources = np.arange(n, dtype=np.int64)
    sources = np.asarray(sources, dtype=np.int64)
    r2 = float(radius) ** 2
    size = chunk_size or default_chunk_size(n)
    indptr, indices = topology.indptr, topology.indices
    degree = np.diff(indptr)
    stamp = np.zeros(min(size, len(sources)) * n, dtype=np.int32)
    total = len(sources)
    for start in range(0, total, size):
        src = sources[start : start + size]
        chunk = _bfs_chunk(pos, indptr, indices, degree, src, r2, stamp, edge_vectors, inside_edges)
        yield chunk
        if progress is not None:
            progress(min(start + size, total) / max(total, 1))


def _bfs_chunk(pos, indptr, indices, degree, src, r2, stamp, edge_vectors, inside_edges):
    n = len(degree)
    s_count = len(src)
    ps = pos[src]
    fr_s = np.arange(s_count, dtype=np.int64)
    fr_v = src.copy()
    fr_u = np.zeros((s_count, 3))
    stamp[fr_s * n + fr_v] = 1

    vert_src, vert = [fr_s], [fr_v]
    ep_src, ep_a, ep_b, ep_t, ep_he, ep_vec = [], [], [], [], [], []
    in_src, in_he = [], []
    while len(fr_v):
        deg = degree[fr_v]
        ends = np.cumsum(deg)
        total = int(ends[-1]) if len(ends) else 0
        if total == 0:
            break
        rep = np.repeat(np.arange(len(fr_v)), deg)
        he = np.arange(total, dtype=np.int64) - np.repeat(ends - deg - indptr[fr_v], deg)
        s = fr_s[rep]
        b = indices[he]
        d = pos[b] - ps[s]
        inside = np.einsum("ij,ij->i", d, d) < r2

        out = np.flatnonzero(~inside)
        if len(out):
            u = fr_u[rep[out]]
            w = d[out] - u
            t = sphere_crossing(u, w, r2)
            ep_src.append(s[out])
            ep_a.append(fr_v[rep[out]])
            ep_b.append(b[out])
            ep_t.append(t)
            ep_he.append(he[out])
            if edge_vectors:
                ep_vec.append(u + t[:, None] * w)

        ins = np.flatnonzero(inside)
        if inside_edges:
            in_src.append(s[ins])
            in_he.append(he[ins])
        key = s[ins] * n + b[ins]
        fresh = stamp[key] == 0
        ins, key = ins[fresh], key[fresh]
        # Several frontier vertices may reach the same new vertex: the last
        # write wins the stamp, and only the winner enters the frontier.
        ids = np.arange(1, len(key) + 1, dtype=np.int32)
        stamp[key] = ids
        won = stamp[key] == ids
        ins = ins[won]
        fr_s, fr_v, fr_u = s[ins], b[ins], d[ins]
        vert_src.append(fr_s)
        vert.append(fr_v)

    vert_src = np.concatenate(vert_src)
    vert = np.concatenate(vert)
    stamp[vert_src * n + vert] = 0

    def cat(parts, dtype, width=None):
        if parts:
            return np.concatenate(parts)
        shape = (0,) if width is None else (0, width)
        return np.zeros(shape, dtype=dtype)

    return WindowChunk(
        sources=src,
        vert_src=vert_src,
        vert=vert,
        ep_src=cat(ep_src, np.int64),
        ep_a=cat(ep_a, np.int64),
        ep_b=cat(ep_b, np.int64),
        ep_t=cat(ep_t, np.float64),
        ep_halfedge=cat(ep_he, np.int64),
        ep_vec=cat(ep_vec, np.float64, 3) if edge_vectors else None,
        in_src=cat(in_src, np.int64) if inside_edges else None,
        in_halfedge=cat(in_he, np.int64) if inside_edges else None,
    )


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


def window_sums(chunk: WindowChunk, values: np.ndarray):
    """Sum and count of ``values`` over the window members of each source.

    Members are the window vertices and the edge points, whose value is
    interpolated along the edge as in the paper's eq. (2):
    ``f(e) = (1 - t) f(a) + t f(b)``.
    """
    s = len(chunk.sources)
    t = chunk.ep_t
    at_edge = (1.0 - t) * values[chunk.ep_a] + t * values[chunk.ep_b]
    total = np.bincount(chunk.vert_src, weights=values[chunk.vert], minlength=s)
    total += np.bincount(chunk.ep_src, weights=at_edge, minlength=s)
    count = np.bincount(chunk.vert_src, minlength=s) + np.bincount(chunk.ep_src, minlength=s)
    return total, count


def average_curvature(
    topology: MeshTopology,
    positions,
    curvature,
    radius: float,
    progress: Optional[Callable[[float], None]] = None,
):
    """``AC(v)``: the mean of ``C`` over all members of ``W(v, radius)`` (spec §4.3)."""
    values = np.asarray(curvature, dtype=np.float64)
    out = np.empty(topology.n_vertices)
    for chunk in iter_local_windows(topology, positions, radius, progress=progress):
        total, count = window_sums(chunk, values)
        out[chunk.sources] = total / count
    return out
