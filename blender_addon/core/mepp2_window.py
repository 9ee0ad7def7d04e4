"""MSDM2's windows as Lavoué's MEPP2 walks them (spec §6, "MEPP2 window"): the numpy reference.

MEPP2 (``curvature.hpp`` and ``msdm2.h``) gathers a window by a depth-first
walk from the centre ``o``. From a visited vertex ``a`` it follows the edge
``a -> b`` only if ``a`` is the centre or ``(p_b - p_a) . (p_a - o) > 0``:
the edge points away from the centre. The edge is clipped at the sphere of
radius ``r`` about ``o``; ``b`` is visited (once, a visited set) only when
the edge stays inside. Which edges are used depends on nothing but the
visited set and the geometry, and the visited set is the closure of that
rule from ``o``: so the window does not depend on the walk's order, and
this module finds it level by level for a block of centres at once, where
MEPP2 pops a stack. The C kernel (:mod:`.native.mepp2`) walks it as MEPP2
does; both give the same sets.

Two clipping rules, as MEPP2 has two functions:

- ``CURVATURE`` (``sphere_clip_vector``): a zero-length edge is "inside"
  (MEPP2: ``|v|^2 < DBL_EPSILON``; here exactly zero, so that the result
  does not depend on the model's units); no real root keeps the whole edge
  as crossing; a crossing parameter ``t1 >= 1`` is inside; any other ``t1``
  (even a negative one, as MEPP2) scales the edge.
- ``STATISTICS`` (``sphere_clip_vector_msdm2``): a zero-length edge crosses
  and takes the far vertex's values; no real root or ``t1 < 0`` keeps the
  whole edge; ``t1 >= 1`` is inside; ``t1 < 1e-16`` reads 0.01.

An edge between two window vertices is used at most once: the direction
test cannot hold from both ends, since the two dot products sum to
``-|p_b - p_a|^2``.

The matching (spec §6, "Matching") is here too: :func:`closest_faces`, with
its rule for ties, and :func:`heron_match`, MEPP2's interpolation weights.
"""

from __future__ import annotations

from typing import Iterator, NamedTuple

import numpy as np

from .bvh import closest_point_on_triangles

CURVATURE, STATISTICS = 0, 1
#: Centres walked at once by the numpy reference: bounds its memory.
BLOCK = 2048


class Walk(NamedTuple):
    """The windows of a block of centres ``sources``.

    ``vert_src``, ``vert``: every visited vertex but the centre, with the
    index (into ``sources``) of its window. ``edge_src``, ``edge_slot``,
    ``edge_t``, ``edge_inside``, ``edge_zero``: every used half-edge (a CSR
    slot ``a -> b``), its clipping parameter (1 where the edge is inside or
    kept whole), whether it stays inside, and whether it has zero length.
    """

    sources: np.ndarray
    vert_src: np.ndarray
    vert: np.ndarray
    edge_src: np.ndarray
    edge_slot: np.ndarray
    edge_t: np.ndarray
    edge_inside: np.ndarray
    edge_zero: np.ndarray


def _dot(x, y):
    # Left to right, as the C kernel and MEPP2's vector products sum.
    return x[:, 0] * y[:, 0] + x[:, 1] * y[:, 1] + x[:, 2] * y[:, 2]


def clip(vec, w, radius: float, rule: int):
    """``(t, inside, zero)`` of edges ``vec`` starting at ``p`` with ``w = p - o`` (see the module docstring)."""
    a = _dot(vec, vec)
    b = 2.0 * _dot(vec, w)
    c = _dot(w, w) - radius * radius
    delta = b * b - 4.0 * a * c
    zero = a == 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-b + np.sqrt(np.where(delta < 0.0, 0.0, delta))) / (2.0 * a)
    no_root = delta < 0.0
    t = np.ones(len(a))
    if rule == CURVATURE:
        inside = zero | (~no_root & (t1 >= 1.0))
        scaled = ~zero & ~no_root & ~inside
        t[scaled] = t1[scaled]
    else:
        whole = zero | no_root | (t1 < 0.0)
        inside = ~whole & (t1 >= 1.0)
        scaled = ~whole & ~inside
        t[scaled] = np.where(t1[scaled] < 1e-16, 0.01, t1[scaled])
    return t, inside, zero


def walk(topology, positions, radius: float, sources, rule: int) -> Walk:
    """The MEPP2 windows of radius ``radius`` about ``sources`` (see :class:`Walk`)."""
    n = int(topology.n_vertices)
    indptr, indices = topology.indptr, topology.indices
    src = np.asarray(sources, dtype=np.int64)
    k = len(src)
    o = positions[src]
    visited = np.arange(k, dtype=np.int64) * n + src  # sorted: the keys (window, vertex)
    fs, fv = np.arange(k, dtype=np.int64), src
    parts = {name: [] for name in Walk._fields[1:]}
    while len(fs):
        start = indptr[fv]
        deg = indptr[fv + 1] - start
        total = int(deg.sum())
        if total == 0:
            break
        rs = np.repeat(fs, deg)
        ra = np.repeat(fv, deg)
        first = np.cumsum(deg) - deg
        slot = np.repeat(start - first, deg) + np.arange(total)
        rb = indices[slot]
        pa = positions[ra]
        vec = positions[rb] - pa
        w = pa - o[rs]
        use = (ra == src[rs]) | (_dot(vec, w) > 0.0)
        rs, slot, rb, vec, w = rs[use], slot[use], rb[use], vec[use], w[use]
        t, inside, zero = clip(vec, w, radius, rule)
        parts["edge_src"].append(rs)
        parts["edge_slot"].append(slot)
        parts["edge_t"].append(t)
        parts["edge_inside"].append(inside)
        parts["edge_zero"].append(zero)
        cand = np.unique(rs[inside] * n + rb[inside])
        pos = np.minimum(np.searchsorted(visited, cand), len(visited) - 1)
        new = cand[visited[pos] != cand]
        visited = np.union1d(visited, new)
        fs, fv = new // n, new % n
        parts["vert_src"].append(fs)
        parts["vert"].append(fv)
    dtypes = {"edge_t": np.float64, "edge_inside": bool, "edge_zero": bool}
    out = {name: np.concatenate(p) if p else np.zeros(0, dtype=dtypes.get(name, np.int64)) for name, p in parts.items()}
    return Walk(src, **out)


def blocks(sources, size: int = BLOCK) -> Iterator[np.ndarray]:
    sources = np.asarray(sources, dtype=np.int64)
    for start in range(0, len(sources), size):
        yield sources[start : start + size]


def curvature_tensors(topology, positions, radius: float, edge_t) -> np.ndarray:
    """(N, 6) sums ``t * edge_t`` over each vertex's MEPP2 window, before the division by ``pi rho^2``.

    ``edge_t`` holds ``beta / |e| * e e^T`` per edge (:func:`.curvature.edge_tensors`, 0 on border,
    non-manifold and zero-length edges); the clipped vector ``c = t e`` adds
    ``beta * c c^T / |c| = t * edge_t``, whatever the sign of ``t``.
    """
    n = int(topology.n_vertices)
    out = np.zeros((n, 6))
    hedge = topology.halfedge_edge
    for src in blocks(np.arange(n)):
        wk = walk(topology, positions, radius, src, CURVATURE)
        contrib = wk.edge_t[:, None] * edge_t[hedge[wk.edge_slot]]
        for c in range(6):
            out[src, c] = np.bincount(wk.edge_src, weights=contrib[:, c], minlength=len(src))
    return out


def statistics_members(topology, positions, matched, x, y, wk: Walk):
    """The members of the statistics windows: ``(window, x1, p1, x2, p2)`` per member.

    ``x`` the sampled curvature, ``y`` the matched one, ``matched`` the
    closest points. Members: the centre, every other visited vertex, and one
    point per crossing edge, where both curvatures and the matched point are
    interpolated with the edge's parameter (MEPP2's ratio of lengths,
    ``|t e| / |e| = t``); a zero-length edge gives its far vertex's values.
    """
    src = wk.sources
    k = len(src)
    cross = ~wk.edge_inside
    es = wk.edge_src[cross]
    slot = wk.edge_slot[cross]
    t = wk.edge_t[cross]
    zero = wk.edge_zero[cross]
    a = topology.halfedge_source[slot]
    b = topology.indices[slot]
    tt = t[:, None]
    ex1 = (1.0 - t) * x[a] + t * x[b]
    ex2 = (1.0 - t) * y[a] + t * y[b]
    ep1 = positions[a] + tt * (positions[b] - positions[a])
    ep2 = matched[a] + tt * (matched[b] - matched[a])
    ex1[zero], ex2[zero] = x[b[zero]], y[b[zero]]
    ep1[zero], ep2[zero] = positions[b[zero]], matched[b[zero]]
    v = wk.vert
    win = np.concatenate([np.arange(k), wk.vert_src, es])
    x1 = np.concatenate([x[src], x[v], ex1])
    x2 = np.concatenate([y[src], y[v], ex2])
    p1 = np.concatenate([positions[src], positions[v], ep1])
    p2 = np.concatenate([matched[src], matched[v], ep2])
    return win, x1, p1, x2, p2


def local_scores(topology, positions, matched, x, y, radius: float, sources) -> np.ndarray:
    """MSDM2's local score at one scale of each source, over its MEPP2 statistics window of radius ``radius``.

    Weights ``exp(-d^2 / (2 sigma^2))``, ``sigma = radius / 2``: ``w1`` from
    the distances of the members to the centre, ``w2`` from those of their
    matched points to the centre's. ``mu``, ``sigma`` of ``x`` with ``w1``,
    of ``y`` with ``w2``; the covariance sums ``w2 (x - mu_x)(y - mu_y)``
    and divides by ``sum w1``, as MEPP2.
    """
    sources = np.asarray(sources, dtype=np.int64)
    out = np.zeros(len(sources))
    sigma = 0.5 * float(radius)
    inv = 0.5 / (sigma * sigma)
    done = 0
    for src in blocks(sources):
        wk = walk(topology, positions, radius, src, STATISTICS)
        win, x1, p1, x2, p2 = statistics_members(topology, positions, matched, x, y, wk)
        d1 = p1 - positions[src][win]
        d2 = p2 - matched[src][win]
        w1 = np.exp(-_dot(d1, d1) * inv)
        w2 = np.exp(-_dot(d2, d2) * inv)
        out[done : done + len(src)] = local_from_members(len(src), win, x1, x2, w1, w2)
        done += len(src)
    return out


def local_from_members(k, win, x1, x2, w1, w2):
    """The three terms of MSDM2 from the weighted members of ``k`` windows (two passes, as MEPP2).

    The covariance's terms are ``w2 * (dx * dy)`` where MEPP2 writes
    ``(w2 * dx) * dy``: the same to rounding, and like the variances'
    ``w * (d * d)``, so that one mesh against itself gives ``cov = var``
    exactly.
    """
    s1 = np.bincount(win, weights=w1, minlength=k)
    s2 = np.bincount(win, weights=w2, minlength=k)
    mu1 = np.bincount(win, weights=x1 * w1, minlength=k) / s1
    mu2 = np.bincount(win, weights=x2 * w2, minlength=k) / s2
    dx = x1 - mu1[win]
    dy = x2 - mu2[win]
    var1 = np.bincount(win, weights=w1 * (dx * dx), minlength=k) / s1
    var2 = np.bincount(win, weights=w2 * (dy * dy), minlength=k) / s2
    cov = np.bincount(win, weights=w2 * (dx * dy), minlength=k) / s1
    return combine(mu1, mu2, var1, var2, cov)


def combine(mu1, mu2, var1, var2, cov):
    """``(L + C + 0.5 S) / 2.5`` from the window statistics.

    ``sigma_x sigma_y`` is taken as ``sqrt(var_x var_y)``, equal to MEPP2's
    ``sqrt(var_x) sqrt(var_y)`` to rounding: where the two meshes are one,
    ``var_x = var_y = cov`` exactly and ``sqrt(v * v) = v`` in binary floating
    point, so S is exactly 0 (MEPP2 reads 6e-16 there).
    """
    sig1 = np.sqrt(var1)
    sig2 = np.sqrt(var2)
    prod = np.sqrt(var1 * var2)
    lum = np.abs(mu1 - mu2) / (np.maximum(mu1, mu2) + 1.0)
    con = np.abs(sig1 - sig2) / (np.maximum(sig1, sig2) + 1.0)
    struct = np.abs(prod - cov) / (prod + 1.0)
    return (lum + con + 0.5 * struct) / 2.5


def heron_match(target_v, target_f, face, points, values):
    """The matched curvature of MEPP2: the closest triangle's corner values weighed by Heron areas.

    ``points`` are the sampled vertices ``P`` themselves (not their closest
    points): corner ``i`` weighs by the area of the triangle ``P`` makes
    with the opposite side. A product under 0 (rounding) reads area 0; all
    three 0 gives the plain mean. Where only one area is non-zero (``P`` is
    that corner), its value is returned as it is, which ``a c / a`` need not
    be. ``values`` (S, N_target) for S scales; returns (S, Q).
    """
    tri = target_f[face]
    x1, x2, x3 = (target_v[tri[:, i]] for i in range(3))

    def norm(d):
        return np.sqrt(_dot(d, d))

    l1, l2, l3 = norm(x3 - x2), norm(x1 - x3), norm(x1 - x2)
    t1, t2, t3 = norm(x1 - points), norm(x2 - points), norm(x3 - points)

    def area(p, a, b, c):
        q = p * (p - a) * (p - b) * (p - c)
        return np.where(q > 0.0, np.sqrt(np.where(q > 0.0, q, 0.0)), 0.0)

    p1 = (l1 + t2 + t3) / 2
    p2 = (t1 + l2 + t3) / 2
    p3 = (t1 + t2 + l3) / 2
    a1 = area(p1, l1, t3, t2)
    a2 = area(p2, l2, t3, t1)
    a3 = area(p3, l3, t1, t2)
    values = np.asarray(values, dtype=np.float64)
    c1, c2, c3 = (values[:, tri[:, i]] for i in range(3))
    den = a1 + a2 + a3
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(den > 0.0, (a1 * c1 + a2 * c2 + a3 * c3) / den, (c1 + c2 + c3) / 3)
    nonzero = (a1 > 0).astype(int) + (a2 > 0) + (a3 > 0)
    alone = nonzero == 1
    pick = np.where(a1 > 0, 0, np.where(a2 > 0, 1, 2))
    corners = np.stack([c1, c2, c3])  # (3, S, Q)
    q = np.flatnonzero(alone)
    out[:, q] = corners[pick[q], :, q].T
    return out


#: A closest point this close (in barycentric coordinates) to a side of its triangle may be as close to a
#: neighbouring triangle: those are compared again (see :func:`closest_faces`).
TIE_BARY = 1e-4
#: Triangles whose distances differ by less than this fraction of the target's box side are tied.
TIE_DISTANCE = 1e-12


def closest_faces(tgt, points, backend, threads):
    """The closest triangle of ``tgt`` and the closest point on it, for every point; ties to the lowest face index.

    With MEPP2's Heron weights the matched curvature jumps from one
    triangle to its neighbour where a point is equally close to both (its
    closest point on their shared side or corner), and which one a search
    finds first is the search's own affair (MEPP2: CGAL's AABB tree; the
    numpy and C trees here differ on some 0.4% of Bimba's vertices, at
    rounding-level distances). The lowest-index triangle among those tied
    makes the choice depend on the mesh alone. ``tgt``: MSDM2's mesh (its
    ``bvh``, ``vertex_faces()`` and ``maxdim``).
    """
    cp = tgt.bvh.closest(points, backend=backend, threads=threads)
    face, closest = cp.face.copy(), cp.points.copy()
    big = cp.bary > TIE_BARY
    near = np.flatnonzero(~big.all(axis=1))
    if not len(near):
        return face, closest
    v, f = tgt.bvh.vertices, tgt.bvh.faces
    starts, corner_face = tgt.vertex_faces()
    found = f[face[near]]
    # A tied triangle holds the shared closest point, so the corners the point is not near to:
    # gather the triangles around the nearest corner, keep those holding every such corner.
    anchor = found[np.arange(len(near)), np.argmax(cp.bary[near], axis=1)]
    deg = starts[anchor + 1] - starts[anchor]
    slots = np.repeat(starts[anchor] - (np.cumsum(deg) - deg), deg) + np.arange(int(deg.sum()))
    q = np.repeat(np.arange(len(near)), deg)
    cand = corner_face[slots]  # ascending face index within each query
    keep = np.ones(len(cand), dtype=bool)
    for c in range(3):
        need = np.repeat(np.where(big[near, c], found[:, c], -1), deg)
        keep &= (need < 0) | (f[cand] == need[:, None]).any(axis=1)
    q, cand = q[keep], cand[keep]
    tri = v[f[cand]]
    bary, d2 = closest_point_on_triangles(points[near[q]], tri[:, 0], tri[:, 1], tri[:, 2])
    dist = np.sqrt(d2)
    best = np.full(len(near), np.inf)
    np.minimum.at(best, q, dist)
    pick = np.flatnonzero(dist <= best[q] + TIE_DISTANCE * tgt.maxdim)
    pick = pick[np.r_[True, q[pick][1:] != q[pick][:-1]]]  # the lowest face index of each query
    face[near[q[pick]]] = cand[pick]
    closest[near[q[pick]]] = np.einsum("qk,qkj->qj", bary[pick], tri[pick])
    return face, closest
