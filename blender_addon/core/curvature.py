"""Curvature from the normal cycle over a geodesic ball (paper §2, spec §2).

Cohen-Steiner and Morvan's estimate, averaged over the window ``W(v, rho)``
as in Alliez et al. 2003:

    T(v) = 1 / (pi rho^2) * sum_e beta(e) * l(e) * e_hat e_hat^T

over the edges with at least one end in ``V(v, rho)``; ``l(e)`` is the
length of the edge inside the ball. The eigenvalue of smallest magnitude
belongs to the normal; the other two are the principal curvatures up to
sign, and ``C(v) = (|k1| + |k2|) / 2 * D``.
"""

from __future__ import annotations

import itertools
import os
from typing import Callable, Optional

import numpy as np

from .mesh import MeshTopology, dihedral_angles, maxdim as bbox_maxdim, validate_mesh
from .windows import map_windows

# Upper triangle of a symmetric 3x3 tensor, in the order the 6 columns are kept.
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def edge_tensors(topology: MeshTopology, positions, dihedral: str = "mepp2", reference=None,
                 fold_guard: bool = True):
    """``beta(e) * |e| * e_hat e_hat^T`` of every edge, as (E, 6) upper triangles.

    ``reference`` and ``fold_guard`` are those of :func:`~.mesh.dihedral_angles`.
    """
    vec = positions[topology.edges[:, 1]] - positions[topology.edges[:, 0]]
    length = np.linalg.norm(vec, axis=1)
    beta = dihedral_angles(topology, positions, dihedral, reference, fold_guard)
    # beta * l * e_hat e_hat^T == beta / l * vec vec^T; zero-length edges weigh nothing.
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(length > 0, beta / length, 0.0)
    return np.stack([scale * vec[:, i] * vec[:, j] for i, j in _UPPER], axis=1)


def curvature_tensors(
    topology: MeshTopology,
    positions,
    radius: float,
    progress: Optional[Callable[[float], None]] = None,
    dihedral: str = "mepp2",
    workers=None,
    reference=None,
    fold_guard: bool = True,
):
    """The normal-cycle tensor ``T(v)`` of every vertex, as (N, 6) upper triangles."""
    positions = np.asarray(positions, dtype=np.float64)
    return map_windows(topology, positions, radius, _window_tensor_rows, 6, progress, workers,
                       _tensor_arguments(positions, dihedral, radius, reference, fold_guard),
                       inside_edges=True)


# Each process computes the edge tensors of a call once, on its first chunk,
# rather than receiving them through a pipe.
_calls = itertools.count()
_edge_cache = {}


def _tensor_arguments(positions, dihedral, radius, reference=None, fold_guard=True):
    """What :func:`_window_tensor_rows` needs, with a token naming this call."""
    return ((next(_calls), os.getpid()), positions, (dihedral, reference, fold_guard), float(radius))


def _window_tensor_rows(chunk, topology, token, positions, dihedral, radius):
    """``T(v)`` of the chunk's sources; ``dihedral`` is (convention, reference, fold_guard)."""
    edge_t = _edge_cache.get(token)
    if edge_t is None:
        _edge_cache.clear()
        edge_t = _edge_cache[token] = edge_tensors(topology, positions, *dihedral)
    tensors = _tensor_rows(chunk, topology, edge_t)
    tensors /= np.pi * radius**2
    return tensors


def _tensor_rows(chunk, topology, edge_t):
    s = len(chunk.sources)
    hedge = topology.halfedge_edge
    # Whole edges are met twice (once from each end), clipped ones once.
    src = np.concatenate([chunk.in_src, chunk.ep_src])
    edge = hedge[np.concatenate([chunk.in_halfedge, chunk.ep_halfedge])]
    weight = np.concatenate([np.full(len(chunk.in_src), 0.5), chunk.ep_t])
    out = np.zeros((s, 6))
    for c in range(6):
        out[:, c] = np.bincount(src, weights=weight * edge_t[edge, c], minlength=s)
    return out


def principal_curvatures(tensors):
    """``(k_min, k_max)`` by magnitude, dropping the eigenvalue nearest zero (the normal's)."""
    full = np.empty((len(tensors), 3, 3))
    for c, (i, j) in enumerate(_UPPER):
        full[:, i, j] = tensors[:, c]
        full[:, j, i] = tensors[:, c]
    eig = np.linalg.eigvalsh(full)
    order = np.argsort(np.abs(eig), axis=1)
    eig = np.take_along_axis(eig, order, axis=1)
    return eig[:, 1], eig[:, 2]


def normal_cycle_curvature(
    topology: MeshTopology,
    positions,
    radius: float,
    maxdim: float,
    progress: Optional[Callable[[float], None]] = None,
    dihedral: str = "mepp2",
    workers=None,
    reference=None,
    fold_guard: bool = True,
):
    """``C(v) = (|k1| + |k2|) / 2 * D`` with the window radius ``radius`` in model units.

    ``dihedral`` is the convention of :func:`~.mesh.dihedral_angles`;
    ``reference`` (the input's positions, for its smoothed copy) turns on
    the fold guard, unless ``fold_guard=False``.
    """
    positions = np.asarray(positions, dtype=np.float64)
    return map_windows(topology, positions, radius, _curvature_rows, 1, progress, workers,
                       _tensor_arguments(positions, dihedral, radius, reference, fold_guard)
                       + (float(maxdim),),
                       inside_edges=True)[:, 0]


def _curvature_rows(chunk, topology, token, positions, dihedral, radius, maxdim):
    k1, k2 = principal_curvatures(_window_tensor_rows(chunk, topology, token, positions, dihedral, radius))
    return ((np.abs(k1) + np.abs(k2)) * (0.5 * maxdim))[:, None]


def mesh_curvature(vertices, faces, radius: float, maxdim: Optional[float] = None,
                   dihedral: str = "mepp2"):
    """``C`` of a mesh given as arrays, the radius in model units (spec §2)."""
    v, f = validate_mesh(vertices, faces)
    topo = MeshTopology.build(len(v), f)
    d = bbox_maxdim(v, topo.referenced) if maxdim is None else float(maxdim)
    return normal_cycle_curvature(topo, v, radius, d, dihedral=dihedral)
