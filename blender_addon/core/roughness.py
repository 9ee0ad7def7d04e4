"""The roughness measure (paper §5, spec §4).

1. Smooth a copy of the mesh at the scale epsilon (adaptive smoothing).
2. Compute the curvature ``C`` on both meshes with the same radius rho.
3. Average ``C`` over the windows ``W(v, 2 epsilon)`` of each mesh.
4. ``R(v) = AC(v) - AC_s(v)`` where positive, else 0.

The asymmetric difference keeps the noise that the smoothing removed and
drops the salient edges, which survive the smoothing.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field, fields, replace
from typing import Callable, Dict, Optional

import numpy as np

from .averaging import average_curvature
from .cache import GeometryCache
from .curvature import normal_cycle_curvature
from .frame import Frame, normalise
from .mesh import MeshError, MeshTopology, mean_edge_length, validate_mesh
from .mesh import maxdim as bbox_maxdim
from .native import NativeUnavailable
from .params import (
    CURVATURE_RADIUS,
    DEFAULT_DIHEDRAL,
    DEFAULT_FOLD_GUARD,
    EPSILON,
    ITERATIONS,
    ParameterError,
    check_dihedral,
    check_iterations,
    check_radius,
)
from .smoothing import TAUBIN_LAMBDA, TAUBIN_MU, adaptive_smoothing
from .stages import ComputationCancelled, Stages, cancels
from .window_sums import release_scratches, resolve_backend, resolve_threads, window_seconds
from .zorder import morton_order, renumbered_faces

__all__ = ["ComputationCancelled", "RoughnessError", "RoughnessResult", "cancels", "compute_roughness"]


class RoughnessError(MeshError):
    """Bad input for the roughness: the message says what and why."""


@dataclass
class RoughnessResult:
    """The roughness map and what it was computed from.

    ``roughness``, ``curvature`` and ``curvature_smoothed`` are per vertex of
    the input; ``epsilon`` and ``curvature_radius`` are in model units,
    ``mean_edge_length`` is a fraction of ``maxdim``. ``curvature_scale`` is
    the length ``C`` is multiplied by: ``maxdim`` with relative radii, one
    scene unit with absolute ones.
    """

    roughness: np.ndarray
    curvature: np.ndarray
    curvature_smoothed: np.ndarray
    average_curvature: np.ndarray
    average_curvature_smoothed: np.ndarray
    smoothed_vertices: np.ndarray
    maxdim: float
    curvature_scale: float
    epsilon: float
    curvature_radius: float
    iterations: int
    mean_edge_length: float
    # Seconds per stage; "windows" is the part of them spent searching windows.
    timings: Dict[str, float] = field(default_factory=dict)
    # Which backend ran the window sums ("native" or "numpy") and on how many threads.
    backend: str = "numpy"
    threads: int = 1

    @property
    def coarse(self) -> bool:
        """True where the mean edge is longer than epsilon (spec, Coarse meshes)."""
        return self.mean_edge_length * self.maxdim > self.epsilon


def _check_radius(name: str, value, d: float, absolute: bool, limits) -> float:
    """The radius in model units; the limits are on its fraction of ``d``."""
    try:
        if not absolute:
            return check_radius(name, value, limits) * d
        if isinstance(value, (bool, str, bytes)) or not isinstance(value, numbers.Real):
            raise ParameterError(f"{name} must be a number, got {value!r}")
        value = float(value)
        if not np.isfinite(value) or value <= 0:
            raise ParameterError(f"{name} must be positive, got {value}")
        check_radius(name, value / d, limits, given=f"{value:g} scene units = {value / d:.3g}")
        return value
    except ParameterError as exc:
        raise RoughnessError(str(exc)) from None


def _checked(check, value):
    try:
        return check(value)
    except ParameterError as exc:
        raise RoughnessError(str(exc)) from None


#: The per-vertex arrays of a result: its first six fields, the curvatures
#: (per unit length) and then the smoothed positions.
_PER_VERTEX = tuple(f.name for f in fields(RoughnessResult))[:6]
_CURVATURES = _PER_VERTEX[:-1]


def _in_caller_frame(result: RoughnessResult, frame: Frame, absolute: bool) -> RoughnessResult:
    """The result of the computation in the frame, in the caller's units and positions."""
    per_length = {}
    if absolute:
        # C and R are per scene unit: a curvature scales as one over a length.
        per_length = {name: np.ldexp(getattr(result, name), -frame.exponent) for name in _CURVATURES}
    return replace(
        result,
        smoothed_vertices=np.ldexp(result.smoothed_vertices, frame.exponent) + frame.centre,
        maxdim=frame.length(result.maxdim),
        curvature_scale=result.curvature_scale if absolute else frame.length(result.curvature_scale),
        epsilon=frame.length(result.epsilon),
        curvature_radius=frame.length(result.curvature_radius),
        **per_length,
    )


def _unpermute(values, order):
    out = np.empty_like(values)
    out[order] = values
    return out


@dataclass(frozen=True)
class _Run:
    """The arguments of :func:`compute_roughness` that the pipeline reads as given."""

    epsilon: object
    curvature_radius: object
    iterations: int
    absolute: bool
    progress: Optional[Callable[[float, str], object]]
    dihedral: str
    fold_guard: bool
    backend: str
    threads: Optional[int]


def compute_roughness(
    vertices,
    faces,
    epsilon: float = EPSILON.default,
    curvature_radius: float = CURVATURE_RADIUS.default,
    iterations: int = ITERATIONS.default,
    absolute: bool = False,
    progress: Optional[Callable[[float, str], object]] = None,
    topology: Optional[MeshTopology] = None,
    dihedral: str = DEFAULT_DIHEDRAL,
    fold_guard: bool = DEFAULT_FOLD_GUARD,
    backend: str = "auto",
    threads: Optional[int] = None,
    cache: Optional[GeometryCache] = None,
) -> RoughnessResult:
    """Roughness map ``R`` of a triangle mesh (paper §5).

    ``epsilon`` and ``curvature_radius`` are fractions of ``maxdim`` (the
    largest side of the axis-aligned bounding box), or scene units with
    ``absolute=True``; then ``C`` and ``R`` are per scene unit rather than
    per ``maxdim``, so that every rigid motion leaves them unchanged.  Their
    limits and the defaults are those of :mod:`.params`
    (``compute_roughness(v, f, **params.as_kwargs())`` takes a
    :class:`~.params.RoughnessParams`).
    ``progress(fraction, stage)`` is called often; when it returns a falsy
    value other than ``None`` (``False``, ``0``, ``np.False_``: see
    :func:`cancels`) the computation stops with :class:`ComputationCancelled`.
    ``dihedral`` is the convention of the
    dihedral angles (default ``"mepp2"``, ``asin(sin theta)`` as Lavoué's
    MEPP2; ``"angle"``, the angle itself, is the old rule); ``fold_guard``
    zeroes the dihedral angles of the smoothed mesh's folded faces (spec §2;
    ``False`` is the old rule). See :func:`~.mesh.dihedral_angles`.
    ``backend`` is ``"native"`` (the C kernel), ``"numpy"`` (the reference,
    in this thread) or ``"auto"``: the kernel where it loads, else numpy with
    a warning saying why. ``threads`` (default: ``ROUGHNESS_THREADS``, else
    the core count) run the kernel on blocks of sources; the result does
    not depend on it, bit for bit. ``cache`` (a :class:`~.cache.GeometryCache`)
    keeps the Z-order, the topology and the original mesh's curvature for
    the next call on the same geometry (live updates of epsilon); the
    result is the same, bit for bit. It cannot be combined with ``topology``.
    """
    try:
        v, f = validate_mesh(vertices, faces)
    except MeshError as exc:
        raise RoughnessError(str(exc)) from None
    iterations = _checked(check_iterations, iterations)
    dihedral = _checked(check_dihedral, dihedral)
    if cache is not None and topology is not None:
        raise RoughnessError("give a topology or a cache, not both: the cache renumbers the vertices")
    try:
        local, frame = normalise(v, f)
    except MeshError as exc:
        raise RoughnessError(str(exc)) from None
    if frame is not None and absolute:
        # Scene units shrink with the frame; a value that is no number goes
        # through as it is, to be refused with its own message.
        epsilon, curvature_radius = (
            float(np.ldexp(float(r), -frame.exponent)) if _is_number(r) else r for r in (epsilon, curvature_radius)
        )
    run = _Run(epsilon, curvature_radius, iterations, absolute, progress, dihedral, fold_guard, backend, threads)
    result = _pipeline(local, f, run, topology, cache)
    return result if frame is None else _in_caller_frame(result, frame, absolute)


def _is_number(value):
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _topology_threads(run: _Run) -> int:
    """The threads the topology is built on, before the mesh's own checks: the
    computation's, or 1 where they are refused (the refusal is raised in its
    place, after those checks, as always)."""
    if run.backend == "numpy":
        return 1
    try:
        return resolve_threads(run.threads)
    except ValueError:
        return 1


def _pipeline(v, f, run: _Run, topology, cache) -> RoughnessResult:
    """The measure on a mesh in the computation's frame (positions of order 1)."""
    order = None
    geometry = None
    build_threads = _topology_threads(run)
    if cache is not None:
        geometry, order, topology = cache.geometry(v, f, run.backend, build_threads)
        v = v[order]
    elif topology is None:
        # Vertices renumbered along a Z-order curve: neighbours in space get
        # near indices, so every gather of the searches stays in cache and a
        # chunk of sources is a run of indices. The results are put back in
        # the caller's order at the end.
        order = morton_order(v, run.backend)
        v, f = v[order], renumbered_faces(order, f)
    topo = topology or MeshTopology.build(len(v), f, backend=run.backend, threads=build_threads)
    d = bbox_maxdim(v, topo.referenced)
    if d <= 0:
        raise RoughnessError("the mesh is flat to a point: its bounding box has no extent")
    eps = _check_radius("epsilon", run.epsilon, d, run.absolute, EPSILON)
    rho = _check_radius("curvature_radius", run.curvature_radius, d, run.absolute, CURVATURE_RADIUS)
    try:
        which = resolve_backend(run.backend)
        n_threads = resolve_threads(run.threads) if which == "native" else 1
    except (ValueError, NativeUnavailable) as exc:
        raise RoughnessError(str(exc)) from None
    # Our own renumbering is along a Z-order curve: the sources go in index order.
    kernel = dict(backend=which, threads=n_threads, zordered=order is not None)
    # C is made dimensionless with D; with absolute radii D would make it
    # depend on the orientation (the axis-aligned box turns), so it is then
    # measured against one scene unit instead and every rigid motion keeps it.
    scale = 1.0 if run.absolute else d
    dihedral = run.dihedral

    def smoothing(st):
        return st.timed(
            "smoothing",
            lambda p: adaptive_smoothing(topo, v, eps, run.iterations, TAUBIN_LAMBDA, TAUBIN_MU, p, **kernel),
        )

    def smoothed_curvature(st, smooth):
        return st.timed(
            "curvature_smoothed",
            lambda p: normal_cycle_curvature(
                topo, smooth, rho, scale, p, dihedral, reference=v, fold_guard=run.fold_guard, **kernel
            ),
        )

    def original_curvature(st):
        def compute(p):
            return normal_cycle_curvature(topo, v, rho, scale, p, dihedral, **kernel)

        if cache is None:
            return st.timed("curvature", compute)
        # C of the original mesh does not depend on epsilon nor on the iterations.
        return st.timed(
            "curvature", lambda p: cache.curvature(geometry, (rho, scale, dihedral, which), lambda: compute(p))
        )

    def average(st, name, positions, curvature):
        return st.timed(name, lambda p: average_curvature(topo, positions, curvature, 2 * eps, p, **kernel))

    searched = window_seconds()
    try:
        # One stage after the other, each on all the threads. The input
        # mesh's curvature and average once ran on a thread of their own
        # beside the smoothing's chain; measured on 2026-12-24 that gave
        # nothing: two threads 1.72x one on Armadillo against 1.82x without
        # (medians of 25 interleaved rounds), the same on the dragon and the
        # 1M sphere, and some 100 MB more (both chains' arrays at once).
        stages = Stages(run.progress)
        smooth = smoothing(stages)
        curv = original_curvature(stages)
        curv_s = smoothed_curvature(stages, smooth)
        ac = average(stages, "average", v, curv)
        ac_s = average(stages, "average_smoothed", smooth, curv_s)
    finally:
        # The scratches served the 14 searches; a host like Blender keeps running after.
        release_scratches()

    stages.timings["windows"] = window_seconds() - searched
    rough = np.maximum(ac - ac_s, 0.0)
    rough[~topo.referenced] = 0.0
    stages.done()
    arrays = dict(zip(_PER_VERTEX, (rough, curv, curv_s, ac, ac_s, smooth)))
    if order is not None:
        arrays = {name: _unpermute(a, order) for name, a in arrays.items()}
    lengths = dict(maxdim=d, curvature_scale=scale, epsilon=eps, curvature_radius=rho)
    run_info = dict(iterations=run.iterations, timings=stages.timings, backend=which, threads=n_threads)
    edge = (
        mean_edge_length(topo, v, which)
        if cache is None
        else cache.mean_edge_length(geometry, lambda: mean_edge_length(topo, v, which))
    )
    return RoughnessResult(**arrays, **lengths, **run_info, mean_edge_length=edge / d)
