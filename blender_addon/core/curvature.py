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

from typing import Callable, Optional

import numpy as np

from . import native
from .mesh import DIHEDRAL_CONVENTIONS, MeshTopology, dihedral_angles, validate_mesh
from .mesh import maxdim as bbox_maxdim
from .native import TENSORS
from .window_sums import resolve_backend, resolve_threads, window_rows

# Upper triangle of a symmetric 3x3 tensor, in the order the 6 columns are kept.
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def edge_tensors(
    topology: MeshTopology,
    positions,
    dihedral: str = "mepp2",
    reference=None,
    fold_guard: bool = True,
    backend: str = "numpy",
    threads: Optional[int] = None,
):
    """``beta(e) * |e| * e_hat e_hat^T`` of every edge, as (E, 6) upper triangles.

    ``reference`` and ``fold_guard`` are those of :func:`~.mesh.dihedral_angles`.
    ``backend="native"`` computes the same in C (equal to round-off): the
    numpy face normals and angles cost a third of Armadillo's pipeline.
    """
    if resolve_backend(backend, warn=False) == "native":
        if dihedral not in DIHEDRAL_CONVENTIONS:
            raise ValueError(f"dihedral convention must be one of {DIHEDRAL_CONVENTIONS}, got {dihedral!r}")
        return native.edge_tensors(
            topology, positions, dihedral, reference if fold_guard else None, resolve_threads(threads)
        )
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
    reference=None,
    fold_guard: bool = True,
    backend: str = "auto",
    threads: Optional[int] = None,
    zordered: bool = False,
    edge_t=None,
):
    """The normal-cycle tensor ``T(v)`` of every vertex, as (N, 6) upper triangles.

    ``backend`` and ``threads`` are those of :func:`~.window_sums.window_rows`.
    ``edge_t``, the :func:`edge_tensors` of these positions, saves their
    computation when several radii share them (they do not depend on it).
    """
    positions = np.asarray(positions, dtype=np.float64)
    # beta stays per edge in numpy; the window sums clip and weigh the edges.
    if edge_t is None:
        edge_t = edge_tensors(topology, positions, dihedral, reference, fold_guard, backend, threads)
    tensors = window_rows(
        TENSORS,
        topology,
        positions,
        radius,
        edge_t,
        backend=backend,
        threads=threads,
        progress=progress,
        zordered=zordered,
    )
    tensors /= np.pi * float(radius) ** 2
    return tensors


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
    reference=None,
    fold_guard: bool = True,
    backend: str = "auto",
    threads: Optional[int] = None,
    zordered: bool = False,
    edge_t=None,
):
    """``C(v) = (|k1| + |k2|) / 2 * D`` with the window radius ``radius`` in model units.

    ``dihedral`` is the convention of :func:`~.mesh.dihedral_angles`;
    ``reference`` (the input's positions, for its smoothed copy) turns on
    the fold guard, unless ``fold_guard=False``. ``edge_t``: see
    :func:`curvature_tensors`.
    """
    tensors = curvature_tensors(
        topology, positions, radius, progress, dihedral, reference, fold_guard, backend, threads, zordered, edge_t
    )
    if resolve_backend(backend, warn=False) == "native":
        # Jacobi in C: eigvalsh's per-matrix cost in numpy is some ten times the search's.
        return native.curvature_magnitudes(tensors, resolve_threads(threads)) * (0.5 * float(maxdim))
    k1, k2 = principal_curvatures(tensors)
    return (np.abs(k1) + np.abs(k2)) * (0.5 * float(maxdim))


def mesh_curvature(
    vertices,
    faces,
    radius: float,
    maxdim: Optional[float] = None,
    dihedral: str = "mepp2",
    backend: str = "auto",
    threads: Optional[int] = None,
    topology: Optional[MeshTopology] = None,
):
    """``C`` of a mesh given as arrays, the radius in model units (spec §2)."""
    v, f = validate_mesh(vertices, faces)
    topo = topology or MeshTopology.build(len(v), f, backend=backend)
    d = bbox_maxdim(v, topo.referenced) if maxdim is None else float(maxdim)
    return normal_cycle_curvature(topo, v, radius, d, dihedral=dihedral, backend=backend, threads=threads)
