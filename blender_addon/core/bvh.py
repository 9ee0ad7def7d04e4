"""Closest points on a triangle mesh: a bounding-volume hierarchy over its triangles (spec §6).

:class:`TriangleBVH` groups the triangles in leaves of a few in Morton
order under an implicit binary tree. It answers exact closest-point queries
for many points at once: an upper bound from the point's Morton neighbours,
then a level-by-level traversal of (point, node) pairs that prunes every box
farther than it, then bounding-sphere tests before the exact point-triangle
distances (:func:`closest_point_on_triangles`). The distances built on it
are in :mod:`.distance`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import native
from .mesh import validate_mesh
from .zorder import ZOrder, morton_order

__all__ = ["ClosestPoints", "TriangleBVH", "closest_point_on_triangles"]

# Work arrays are sized by these many (point, triangle) candidates; ~2M keeps
# every temporary under a few tens of MB.
_CANDIDATE_BUDGET = 1 << 21
_QUERY_CHUNK = 1 << 15
# Tighten the traversal's bound when the frontier exceeds this many nodes per query.
_WIDE_FRONTIER = 24


def _dot(x, y):
    return np.einsum("ij,ij->i", x, y)


def _dot3(x):
    """Squared norm along the last axis."""
    return np.einsum("...i,...i->...", x, x)


# ---------------------------------------------------------------------------
# Point-triangle closest point
# ---------------------------------------------------------------------------


def closest_point_on_triangles(p, a, b, c):
    """Closest point of each ``p[k]`` on triangle ``(a[k], b[k], c[k])``.

    Voronoi-region classification of the point against the triangle's
    vertices, edges and face (Ericson, *Real-Time Collision Detection*,
    §5.1.5), written for arrays. Returns ``(bary, d2)``: the barycentric
    coordinates (K, 3) of the closest point ``bary[:,0] a + bary[:,1] b +
    bary[:,2] c``, and the squared distance (K,). At a vertex region the
    coordinates are exactly ``(1, 0, 0)`` (or a permutation), so a value
    interpolated there equals the vertex value bit for bit.

    Zero-area triangles (collinear or coincident corners) are handled as the
    union of their three edges.
    """
    p = np.asarray(p, dtype=np.float64)
    ab = b - a
    ac = c - a
    ap = p - a
    bp = p - b
    cp = p - c
    d1 = _dot(ab, ap)
    d2 = _dot(ac, ap)
    d3 = _dot(ab, bp)
    d4 = _dot(ac, bp)
    d5 = _dot(ab, cp)
    d6 = _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    k = len(p)
    bary = np.empty((k, 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        # Face region first; every later region overrides it, in the
        # reverse of Ericson's order so that his first test wins.
        denom = va + vb + vc
        v = vb / denom
        w = vc / denom
        bary[:, 0] = 1.0 - v - w
        bary[:, 1] = v
        bary[:, 2] = w
        e43 = d4 - d3
        e56 = d5 - d6
        m = (va <= 0) & (e43 >= 0) & (e56 >= 0)
        t = e43[m] / (e43[m] + e56[m])
        bary[m] = np.stack([np.zeros_like(t), 1.0 - t, t], axis=1)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t = d2[m] / (d2[m] - d6[m])
        bary[m] = np.stack([1.0 - t, np.zeros_like(t), t], axis=1)
        m = (d6 >= 0) & (d5 <= d6)
        bary[m] = (0.0, 0.0, 1.0)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t = d1[m] / (d1[m] - d3[m])
        bary[m] = np.stack([1.0 - t, t, np.zeros_like(t)], axis=1)
        m = (d3 >= 0) & (d4 <= d3)
        bary[m] = (0.0, 1.0, 0.0)
        m = (d1 <= 0) & (d2 <= 0)
        bary[m] = (1.0, 0.0, 0.0)
    # A (near) zero-area triangle makes the divisions above meaningless;
    # |ab x ac|^2 against the squared edge lengths tells which ones.
    ab2 = _dot(ab, ab)
    ac2 = _dot(ac, ac)
    degenerate = ~(denom > 1e-12 * ab2 * ac2) | ~np.isfinite(bary).all(axis=1)
    if degenerate.any():
        bary[degenerate] = _closest_on_edges(p[degenerate], a[degenerate], b[degenerate], c[degenerate])
    q = bary[:, 0:1] * a + bary[:, 1:2] * b + bary[:, 2:3] * c
    diff = p - q
    return bary, _dot(diff, diff)


def _closest_on_edges(p, a, b, c):
    """Barycentric coordinates of the closest point on the three edges (degenerate triangles)."""
    best = np.full(len(p), np.inf)
    bary = np.zeros((len(p), 3))
    for i, j, x, y in ((0, 1, a, b), (1, 2, b, c), (2, 0, c, a)):
        e = y - x
        e2 = _dot(e, e)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(e2 > 0, _dot(p - x, e) / e2, 0.0)
        t = np.clip(t, 0.0, 1.0)
        diff = p - (x + t[:, None] * e)
        d2 = _dot(diff, diff)
        better = d2 < best
        best[better] = d2[better]
        row = np.zeros((int(better.sum()), 3))
        row[:, i] = 1.0 - t[better]
        row[:, j] = t[better]
        bary[better] = row
    return bary


# ---------------------------------------------------------------------------
# Bounding-volume hierarchy
# ---------------------------------------------------------------------------


def _box_dist2(p, lo, hi):
    """Squared distance from points to axis-aligned boxes (0 inside)."""
    g = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return _dot(g, g)


@dataclass(frozen=True)
class ClosestPoints:
    """Closest points of query points on a triangle mesh.

    ``distance`` (Q,), ``face`` (Q,) the index of the closest triangle in the
    mesh's face array, ``bary`` (Q, 3) barycentric coordinates on that
    triangle, ``points`` (Q, 3) the closest points themselves.
    """

    distance: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    points: np.ndarray

    def interpolate(self, faces, values):
        """Barycentric interpolation of per-vertex ``values`` at the closest points."""
        values = np.asarray(values, dtype=np.float64)
        tri = np.asarray(faces)[self.face]
        return np.einsum("qk,qk...->q...", self.bary, values[tri])


class TriangleBVH:
    """Bounding-volume hierarchy over a triangle mesh, for closest-point queries.

    Triangles are sorted by the Morton code of their centroids and grouped
    ``leaf_size`` at a time; node ``j`` of a level covers nodes ``2j`` and
    ``2j + 1`` of the level below, up to a single root. The tree is implicit:
    each level is a pair of (n, 3) box arrays. Queries are exact (the
    closest triangle, ties to the first found); see :meth:`_query_chunk`
    for the search.
    """

    def __init__(self, vertices, faces, leaf_size: int = 8):
        v, f = validate_mesh(vertices, faces)
        self.vertices = v
        self.faces = f
        centroids = v[f].mean(axis=1)
        self._morton = ZOrder(centroids)
        codes = self._morton.codes(centroids)
        order = np.argsort(codes, kind="stable")
        self._codes = codes[order]
        m = len(order)
        self.leaf_size = int(leaf_size)
        n_leaves = -(-m // self.leaf_size)
        # Pad with copies of the last triangle so that every leaf is full;
        # a copy gives the same distance and maps to the same face.
        pad = n_leaves * self.leaf_size - m
        order = np.concatenate([order, np.full(pad, order[-1])])
        self._face_of_slot = order
        corners = v[f[order]]  # (slots, 3, 3)
        self._a = np.ascontiguousarray(corners[:, 0])
        self._b = np.ascontiguousarray(corners[:, 1])
        self._c = np.ascontiguousarray(corners[:, 2])
        # Bounding spheres (centroid, farthest corner): a cheap lower bound
        # on the distance that spares most exact evaluations.
        self._centre = corners.mean(axis=1)
        self._radius = np.sqrt(_dot3(corners - self._centre[:, None, :]).max(axis=1))
        lo = corners.min(axis=1).reshape(n_leaves, self.leaf_size, 3).min(axis=1)
        hi = corners.max(axis=1).reshape(n_leaves, self.leaf_size, 3).max(axis=1)
        levels = [(lo, hi)]
        while len(lo) > 1:
            if len(lo) % 2:
                lo = np.concatenate([lo, lo[-1:]])
                hi = np.concatenate([hi, hi[-1:]])
            lo = np.minimum(lo[0::2], lo[1::2])
            hi = np.maximum(hi[0::2], hi[1::2])
            levels.append((lo, hi))
        # Root first; level l has n_l nodes, the padding repeats the last
        # child so that children 2j and 2j + 1 always exist.
        self._levels = levels[::-1]
        self._sizes = [len(lv[0]) for lv in self._levels]

    def _children(self, level, node):
        n_child = self._sizes[level + 1]
        child = np.stack([2 * node, np.minimum(2 * node + 1, n_child - 1)], axis=1)
        return child

    def _query_chunk(self, p):
        """Exact closest triangle of each point: ``(d2, slot, bary)``.

        1. An upper bound: among the triangles next to the point in Morton
           order, the one whose bounding sphere is nearest, evaluated exactly.
        2. A level-by-level descent keeps the (point, node) pairs whose box
           is no farther than the bound (:meth:`_descend`).
        3. In the surviving leaves, the triangles whose bounding sphere is no
           farther than the bound are evaluated exactly (:meth:`_search_leaves`).

        Pruning only drops what is provably farther than a triangle already
        found, so the answer is exact; the relative slack of 1e-9 absorbs
        rounding in the distances compared.
        """
        best = self._morton_guess(p)
        bound = best[0] * (1.0 + 1e-9)
        leaves = self._descend(p, bound)
        if leaves is None:
            # Too many pairs for one pass: halve the queries.
            half = len(p) // 2
            parts = [self._query_chunk(p[:half]), self._query_chunk(p[half:])]
            return tuple(np.concatenate([a, b]) for a, b in zip(*parts))
        self._search_leaves(p, *leaves, bound, *best)
        return best

    def _descend(self, p, bound):
        """The (point, leaf) pairs ``(q, node)`` whose box is within ``bound``, sorted by point.

        ``bound`` (squared distances) may tighten on the way. None when the
        pairs exceed the candidate budget and the points can be halved.
        """
        nq = len(p)
        q = np.arange(nq)
        node = np.zeros(nq, dtype=np.int64)
        for level in range(len(self._levels) - 1):
            lo, hi = self._levels[level + 1]
            # Pairs stay sorted by query: children are interleaved per parent.
            q = np.repeat(q, 2)
            child = self._children(level, node).ravel()
            pq, blo, bhi = p[q], lo[child], hi[child]
            keep = _box_dist2(pq, blo, bhi) <= bound[q]
            # Where a level has an odd count, the last parent's second child
            # is a copy of its first.
            keep[1::2] &= child[1::2] != child[0::2]
            q, node = q[keep], child[keep]
            if len(q) > _WIDE_FRONTIER * nq:
                # The Morton guess was poor (points far from the surface):
                # every box holds a triangle corner, so its farthest point
                # bounds the distance too, and that bound tightens as the
                # boxes shrink.
                far = np.maximum(np.abs(pq[keep] - blo[keep]), np.abs(pq[keep] - bhi[keep]))
                first = np.flatnonzero(np.r_[True, q[1:] != q[:-1]])
                tight = np.minimum.reduceat(_dot(far, far), first) * (1.0 + 1e-9)
                bound[q[first]] = np.minimum(bound[q[first]], tight)
            if len(q) > _CANDIDATE_BUDGET and nq > 1:
                return None
        return q, node

    def _search_leaves(self, p, q, node, bound, best_d2, best_slot, best_bary):
        """Evaluate the triangles of the leaves ``node`` near the points ``q``, keeping the best in ``best_*``."""
        b = self.leaf_size
        step = max(1, _CANDIDATE_BUDGET // b)
        for start in range(0, len(q), step):
            qq = np.repeat(q[start : start + step], b)
            slot = (node[start : start + step, None] * b + np.arange(b)).ravel()
            gap = np.sqrt(_dot3(p[qq] - self._centre[slot])) - self._radius[slot]
            near = (gap <= 0) | (gap * gap <= bound[qq])
            qq, slot = qq[near], slot[near]
            if len(qq) == 0:
                continue
            bary, d2 = closest_point_on_triangles(p[qq], self._a[slot], self._b[slot], self._c[slot])
            # Per query (qq is sorted), the first candidate of least distance.
            starts = np.flatnonzero(np.r_[True, qq[1:] != qq[:-1]])
            seg_min = np.minimum.reduceat(d2, starts)
            hit = np.flatnonzero(d2 == np.repeat(seg_min, np.diff(np.r_[starts, len(qq)])))
            hit = hit[np.r_[True, qq[hit][1:] != qq[hit][:-1]]]
            better = hit[d2[hit] < best_d2[qq[hit]]]
            qb = qq[better]
            best_d2[qb] = d2[better]
            best_slot[qb] = slot[better]
            best_bary[qb] = bary[better]

    def _morton_guess(self, p, window: int = 8):
        """A near triangle for each point, found among its neighbours in Morton order.

        Near the surface, triangles whose centroid codes neighbour the
        point's code are near it. Of those, the one with the nearest
        bounding sphere is evaluated exactly: its distance bounds the
        search from the root down.
        """
        nq = len(p)
        pos = np.searchsorted(self._codes, self._morton.codes(p))
        slot = np.clip(pos[:, None] + np.arange(-window, window), 0, len(self._codes) - 1)
        gap = np.sqrt(_dot3(p[:, None, :] - self._centre[slot])) - self._radius[slot]
        slot = slot[np.arange(nq), np.argmin(gap, axis=1)]
        bary, d2 = closest_point_on_triangles(p, self._a[slot], self._b[slot], self._c[slot])
        return d2, slot, bary

    def _native_tree(self):
        if getattr(self, "_checked_tree", None) is None:
            self._checked_tree = native.CheckedTree(
                self._levels, self.leaf_size, self._a, self._b, self._c, self._centre, self._radius
            )
        return self._checked_tree

    def _query_chunk_native(self, p, threads):
        """:meth:`_query_chunk` in C: from the same Morton guess, a depth-first descent per point."""
        best_d2, best_slot, best_bary = self._morton_guess(p)
        best_d2, best_bary = np.ascontiguousarray(best_d2), np.ascontiguousarray(best_bary)
        best_slot = np.ascontiguousarray(best_slot, dtype=np.int64)
        native.closest_triangles(self._native_tree(), p, best_d2, best_slot, best_bary, threads)
        return best_d2, best_slot, best_bary

    def closest(
        self, points, chunk: int = _QUERY_CHUNK, backend: str = "numpy", threads: Optional[int] = None
    ) -> ClosestPoints:
        """Closest point on the mesh of every query point, vectorised in chunks of queries.

        ``backend="native"`` searches the tree in C (the same triangles, ties
        to the first found, on ``threads``).
        """
        from .window_sums import resolve_backend, resolve_threads

        use_c = resolve_backend(backend, warn=False) == "native"
        n_threads = resolve_threads(threads) if use_c else 1
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        if not np.isfinite(pts).all():
            raise ValueError("query points must be finite")
        nq = len(pts)
        d2 = np.empty(nq)
        slot = np.empty(nq, dtype=np.int64)
        bary = np.empty((nq, 3))
        # Morton-sorted queries make neighbouring queries share nodes and
        # cache lines; the answers go back to the caller's order.
        order = morton_order(pts) if nq > 1 else np.arange(nq)
        for start in range(0, nq, chunk):
            idx = order[start : start + chunk]
            if use_c:
                d2[idx], slot[idx], bary[idx] = self._query_chunk_native(pts[idx], n_threads)
            else:
                d2[idx], slot[idx], bary[idx] = self._query_chunk(pts[idx])
        face = self._face_of_slot[slot]
        tri = self.vertices[self.faces[face]]
        closest = np.einsum("qk,qkj->qj", bary, tri)
        return ClosestPoints(np.sqrt(d2), face, bary, closest)
