"""Mesh topology built once and shared by every stage of the roughness.

The positions change during the adaptive smoothing; the connectivity never
does. So the edge list, the CSR adjacency and the edge -> face map are built
here once, and every stage takes a :class:`MeshTopology` with the positions
it works on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class MeshError(ValueError):
    """The mesh cannot be processed; the message says why."""


def check_finite_vertices(v, why=""):
    """A :class:`MeshError` naming how many vertices have NaN or infinite
    coordinates, and the first of them; ``why`` says what needs them finite."""
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise MeshError(
            f"{int(bad.sum())} vertices have NaN or infinite coordinates "
            f"(the first is vertex {first}: {v[first].tolist()}){why}"
        )


def validate_mesh(vertices, faces):
    """Check and convert ``vertices`` (N, 3) and ``faces`` (M, 3).

    Returns float64 and int64 contiguous copies. Raises :class:`MeshError`
    for an empty mesh, non-finite coordinates, wrong shapes and face
    indices out of range.
    """
    try:
        v = np.ascontiguousarray(vertices, dtype=np.float64)
        raw = np.asarray(faces)
        if raw.size and raw.dtype.kind == "f":
            _check_float_indices(raw, len(v))
        f = np.ascontiguousarray(raw, dtype=np.int64)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, MeshError):
            raise
        raise MeshError(f"vertices and faces must be numeric arrays: {exc}") from None
    if v.size == 0:
        raise MeshError("the mesh is empty: it has no vertices")
    if f.size == 0:
        f = f.reshape(0, 3)
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"vertices must have shape (N, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshError(f"faces must be triangles of shape (M, 3), got {f.shape}")
    if len(v) == 0:
        raise MeshError("the mesh is empty: it has no vertices")
    if len(f) == 0:
        raise MeshError("the mesh has no faces: the roughness needs a surface")
    check_finite_vertices(v)
    out = (f < 0) | (f >= len(v))
    if out.any():
        row = int(np.flatnonzero(out.any(axis=1))[0])
        raise MeshError(f"face {row} has vertex indices {f[row].tolist()} out of range for {len(v)} vertices")
    return v, f


def _shown(values):
    """Float indices as a user wrote them: 2, not 2.0; inf and 1e+30 as they are."""
    return (
        "["
        + ", ".join(str(int(x)) if np.isfinite(x) and abs(x) < 2**53 and x == int(x) else repr(x) for x in values)
        + "]"
    )


def _check_float_indices(raw, n_vertices):
    """Float face indices: whole and finite, and within int64 before the cast,
    which would turn inf and 1e30 into -9223372036854775808."""
    if not np.isfinite(raw).all():
        flat = raw.reshape(len(raw), -1) if raw.ndim else raw.reshape(1, 1)
        row = int(np.flatnonzero(~np.isfinite(flat).all(axis=1))[0])
        raise MeshError(
            f"face {row} has vertex indices {_shown(flat[row].tolist())}: face indices must be finite whole numbers"
        )
    if not np.array_equal(raw, np.round(raw)):
        raise MeshError("face indices must be integers, got fractional values")
    if raw.ndim == 2:
        out = (raw < 0) | (raw >= n_vertices)
        if out.any():
            row = int(np.flatnonzero(out.any(axis=1))[0])
            raise MeshError(
                f"face {row} has vertex indices {_shown(raw[row].tolist())} out of range for {n_vertices} vertices"
            )


def referenced_vertices(n_vertices: int, faces) -> np.ndarray:
    """(N,) bool: the vertices that at least one face uses."""
    used = np.zeros(int(n_vertices), dtype=bool)
    used[np.asarray(faces).reshape(-1)] = True
    return used


def bounds(points):
    """``(lo, hi)``: the corners of the axis-aligned bounding box of (N >= 1, 3) points.

    Column by column: numpy reduces an (N, 3) array along its first axis
    some twenty times slower than three strided columns (1.7 ms against
    0.09 ms for 40K points), and the minimum and maximum are the same.
    """
    p = np.asarray(points)
    lo = np.array([p[:, c].min() for c in range(p.shape[1])])
    hi = np.array([p[:, c].max() for c in range(p.shape[1])])
    return lo, hi


def maxdim(vertices, mask=None) -> float:
    """``D``: the largest side of the axis-aligned bounding box (spec, Notation)."""
    v = vertices if mask is None or mask.all() else vertices[mask]
    if len(v) == 0:
        return 0.0
    lo, hi = bounds(v)
    return float((hi - lo).max())


@dataclass(frozen=True)
class MeshTopology:
    """Connectivity of a triangle mesh, independent of the positions.

    Attributes
    ----------
    n_vertices : int
    faces : (M, 3) int64
    edges : (E, 2) int64, undirected edges with ``edges[:, 0] < edges[:, 1]``
    indptr, indices : CSR adjacency; the neighbours of ``v`` are
        ``indices[indptr[v]:indptr[v + 1]]``. Each CSR slot is a half-edge.
    halfedge_edge : (2E,) int64, the undirected edge of each CSR slot
    halfedge_source : (2E,) int64, the vertex each CSR slot starts from
    edge_faces : (E, 2) int64, the two faces of a manifold interior edge,
        ``-1`` where the edge has one face (boundary) or more than two
        (non-manifold): both count ``beta = 0``.
    referenced : (N,) bool, vertices used by at least one face
    face_flip : (M,) bool, the faces whose winding disagrees with their
        neighbours': negating their normals orients every connected
        component consistently (spec §2, Orientation), the majority of each
        component keeping its own winding.
    """

    n_vertices: int
    faces: np.ndarray
    edges: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    halfedge_edge: np.ndarray
    halfedge_source: np.ndarray
    edge_faces: np.ndarray
    referenced: np.ndarray
    face_flip: np.ndarray

    @classmethod
    def build(cls, n_vertices: int, faces: np.ndarray, backend: str = "numpy", threads: int = 1) -> "MeshTopology":
        """The topology of ``faces`` on ``n_vertices``; ``backend`` "native" or "auto" builds the
        same arrays in C where the kernel loads, some ten times faster, on ``threads`` threads
        (the arrays do not depend on it)."""
        faces = np.asarray(faces, dtype=np.int64)
        n = int(n_vertices)
        m = len(faces)
        if backend != "numpy":
            from . import native  # numpy-only, as this module

            # Where the kernel does not load, numpy builds the same; the caller's
            # own use of the backend says why it is missing.
            if native.available()[0]:
                return cls._from_arrays(n, faces, native.topology_arrays(n, faces, threads))
        # Three directed sides per face; self-loops of collapsed faces carry no edge.
        a = faces.reshape(-1)
        b = faces[:, [1, 2, 0]].reshape(-1)
        face_of_side = np.repeat(np.arange(m, dtype=np.int64), 3)
        keep = a != b
        a, b, face_of_side = a[keep], b[keep], face_of_side[keep]
        lo = np.minimum(a, b)
        hi = np.maximum(a, b)
        key = lo * n + hi
        order = np.argsort(key, kind="stable")
        key_sorted = key[order]
        first = np.ones(len(key_sorted), dtype=bool)
        first[1:] = key_sorted[1:] != key_sorted[:-1]
        edge_id_sorted = np.cumsum(first) - 1
        n_edges = int(first.sum())
        edges = np.stack([lo[order][first], hi[order][first]], axis=1)

        # Edge -> faces: exactly two distinct faces make a manifold interior edge.
        side_edge = np.empty(len(key), dtype=np.int64)
        side_edge[order] = edge_id_sorted
        count = np.bincount(side_edge, minlength=n_edges)
        starts = np.concatenate([[0], np.cumsum(count)[:-1]])
        faces_sorted = face_of_side[order]
        edge_faces = np.full((n_edges, 2), -1, dtype=np.int64)
        two = count == 2
        f0 = faces_sorted[starts[two]]
        f1 = faces_sorted[starts[two] + 1]
        distinct = f0 != f1
        idx = np.flatnonzero(two)[distinct]
        edge_faces[idx, 0] = f0[distinct]
        edge_faces[idx, 1] = f1[distinct]
        # Consistently wound neighbours run their shared edge in opposite
        # directions; the same direction in both says one of them is flipped.
        forward = (a < b)[order]
        same_way = forward[starts[two]][distinct] == forward[starts[two] + 1][distinct]

        # CSR over both directions of every undirected edge.
        src = np.concatenate([edges[:, 0], edges[:, 1]])
        dst = np.concatenate([edges[:, 1], edges[:, 0]])
        eid = np.concatenate([np.arange(n_edges), np.arange(n_edges)])
        order = np.argsort(src, kind="stable")
        indices = dst[order]
        halfedge_edge = eid[order]
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])

        referenced = referenced_vertices(n, faces)
        return cls(
            n_vertices=n,
            faces=faces,
            edges=edges,
            indptr=indptr,
            indices=indices,
            halfedge_edge=halfedge_edge,
            halfedge_source=src[order],
            edge_faces=edge_faces,
            referenced=referenced,
            face_flip=_face_orientation(m, f0[distinct], f1[distinct], same_way),
        )

    @classmethod
    def _from_arrays(cls, n, faces, t):
        ef = t["edge_faces"]
        two = np.flatnonzero(ef[:, 0] >= 0)
        return cls(
            n_vertices=n,
            faces=faces,
            edges=t["edges"],
            indptr=t["indptr"],
            indices=t["indices"],
            halfedge_edge=t["halfedge_edge"],
            halfedge_source=t["halfedge_source"],
            edge_faces=ef,
            referenced=referenced_vertices(n, faces),
            face_flip=_face_orientation(len(faces), ef[two, 0], ef[two, 1], t["same_way"][two]),
        )

    @property
    def degree(self) -> np.ndarray:
        return np.diff(self.indptr)


def _face_orientation(n_faces, f0, f1, same_way):
    """Which faces to flip so that each connected component is consistently wound.

    A breadth-first search over the faces, through the manifold edges
    ``(f0, f1)``: a neighbour across an edge that runs the same way in both
    faces gets the opposite flip. Each component then keeps the winding of
    the majority of its faces, so a consistently oriented mesh flips nothing.
    A non-orientable component (a Moebius strip) keeps the search's answer.
    """
    flip = np.zeros(n_faces, dtype=bool)
    if not len(f0) or not same_way.any():
        return flip
    # Face adjacency as CSR, both directions of every manifold edge.
    src = np.concatenate([f0, f1])
    dst = np.concatenate([f1, f0])
    odd = np.concatenate([same_way, same_way])
    order = np.argsort(src, kind="stable")
    dst, odd = dst[order], odd[order]
    indptr = np.zeros(n_faces + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n_faces), out=indptr[1:])
    degree = np.diff(indptr)
    component = np.full(n_faces, -1, dtype=np.int64)
    component[degree == 0] = -2  # faces alone: nothing to agree with
    label = 0
    # One pass over the candidate seeds: rescanning the labels for the next
    # unseen face would cost a pass over all faces per component.
    for seed in np.flatnonzero(component == -1).tolist():
        if component[seed] != -1:
            continue
        component[seed] = label
        frontier = np.array([seed])
        while len(frontier):
            deg = degree[frontier]
            ends = np.cumsum(deg)
            slot = np.repeat(indptr[frontier] - ends + deg, deg) + np.arange(int(ends[-1]))
            parent = np.repeat(frontier, deg)
            nb = dst[slot]
            fresh = component[nb] == -1
            nb, parent, slot = nb[fresh], parent[fresh], slot[fresh]
            nb, first = np.unique(nb, return_index=True)
            flip[nb] = flip[parent[first]] ^ odd[slot[first]]
            component[nb] = label
            frontier = nb
        label += 1
    inside = component >= 0
    flipped = np.bincount(component[inside], weights=flip[inside], minlength=label)
    total = np.bincount(component[inside], minlength=label)
    minority = flipped * 2 > total
    flip[inside] ^= minority[component[inside]]
    return flip


def face_normals(positions, faces):
    """Unit face normals and the face areas; zero-area faces get a zero normal."""
    p0 = positions[faces[:, 0]]
    cross = np.cross(positions[faces[:, 1]] - p0, positions[faces[:, 2]] - p0)
    norm = np.linalg.norm(cross, axis=1)
    area = 0.5 * norm
    # The round-off of a cross product follows the size of the mesh itself
    # (the box of the vertices its faces use), not the distance from the
    # origin: a scan in survey coordinates (+5e6) is as well-conditioned as
    # the same scan at the origin, and a far loose vertex changes nothing.
    scale = maxdim(positions, referenced_vertices(len(positions), faces))
    # A face whose double area is at round-off level of the mesh's size has no normal.
    degenerate = norm <= 1e-12 * scale * scale
    degenerate |= ~np.isfinite(norm)
    safe = np.where(degenerate, 1.0, norm)
    normals = cross / safe[:, None]
    normals[degenerate] = 0.0
    return normals, area, degenerate


# A face of the smoothed mesh that turned this far from the input (cos 60°) is folded.
FOLD_COS = 0.5


DIHEDRAL_CONVENTIONS = ("angle", "mepp2")


def oriented_face_normals(topology: MeshTopology, positions):
    """:func:`face_normals` with the flipped faces' normals negated (spec §2, Orientation)."""
    normals, area, degenerate = face_normals(positions, topology.faces)
    normals[topology.face_flip] *= -1.0
    return normals, area, degenerate


def dihedral_angles(
    topology: MeshTopology, positions, convention: str = "mepp2", reference=None, fold_guard: bool = True
):
    """Signed dihedral angle ``beta(e)`` of every edge, positive where convex (spec §2).

    ``theta`` is the angle between the normals of the edge's two faces, the
    normals taken as if the faces were consistently oriented
    (``topology.face_flip``). ``convention="mepp2"`` (the default) gives
    ``beta = asin(sin theta)``, as Lavoué's MEPP2 does: a fold of nearly pi
    then counts as a nearly flat edge. ``convention="angle"`` gives
    ``theta`` itself, in [-pi, pi]. Boundary and non-manifold edges and edges
    next to a zero-area face get ``beta = 0``.

    ``reference`` (positions of the same topology: the input mesh, when
    ``positions`` is its smoothed copy) applies the fold guard: an edge
    counts ``beta = 0`` where either of its faces has turned by 60 degrees
    or more against the same face of the reference. ``fold_guard=False``
    ignores the reference.
    """
    if convention not in DIHEDRAL_CONVENTIONS:
        raise ValueError(f"dihedral convention must be one of {DIHEDRAL_CONVENTIONS}, got {convention!r}")
    normals, _, degenerate = oriented_face_normals(topology, positions)
    if reference is not None and fold_guard:
        ref_normals, _, _ = oriented_face_normals(topology, np.asarray(reference, dtype=np.float64))
        degenerate = degenerate | (np.einsum("ij,ij->i", normals, ref_normals) < FOLD_COS)
    ef = topology.edge_faces
    beta = np.zeros(len(topology.edges))
    ok = ef[:, 0] >= 0
    ok[ok] = ~(degenerate[ef[ok, 0]] | degenerate[ef[ok, 1]])
    e = np.flatnonzero(ok)
    f0, f1 = ef[e, 0], ef[e, 1]
    # Per component: gathers of one float each are much faster than of rows.
    n0 = [np.ascontiguousarray(normals[:, c]).take(f0) for c in range(3)]
    n1 = [np.ascontiguousarray(normals[:, c]).take(f1) for c in range(3)]
    cos = n0[0] * n1[0] + n0[1] * n1[1] + n0[2] * n1[2]
    cx = n0[1] * n1[2] - n0[2] * n1[1]
    cy = n0[2] * n1[0] - n0[0] * n1[2]
    cz = n0[0] * n1[1] - n0[1] * n1[0]
    angle = np.arctan2(np.sqrt(cx * cx + cy * cy + cz * cz), cos)
    # Convex where the far vertex of the second face lies below the plane of the first.
    a = topology.edges[e, 0]
    b = topology.edges[e, 1]
    far = topology.faces[f1].sum(axis=1) - a - b
    side = sum(n0[c] * (positions[far, c] - positions[a, c]) for c in range(3))
    beta[e] = np.where(side > 0, -angle, angle)
    if convention == "mepp2":
        beta = np.arcsin(np.sin(beta))
    return beta


def mean_edge_length(topology: MeshTopology, positions, backend: str = "numpy") -> float:
    """Mean length of the mesh edges, in model units; ``backend`` "native" sums them in C (some
    ten times faster: on a 5M mesh 0.7 s in numpy), equal to numpy's to round-off."""
    if len(topology.edges) == 0:
        return 0.0
    if backend == "native":
        from . import native  # numpy-only, as this module

        return native.mean_edge_length(topology, positions)
    # Per component: gathers of one float each are much faster than of rows.
    e0, e1 = topology.edges[:, 0], topology.edges[:, 1]
    p = np.asarray(positions, dtype=np.float64)
    d2 = np.zeros(len(e0))
    for c in range(3):
        col = np.ascontiguousarray(p[:, c])
        d = col.take(e1) - col.take(e0)
        d2 += d * d
    return float(np.sqrt(d2).mean())
