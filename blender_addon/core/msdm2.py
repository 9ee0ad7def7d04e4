"""MSDM2, Lavoué's multiscale mesh distortion metric (SGP 2011), as spec §6 fixes it.

At three scales, the curvature of both meshes, matched point to surface,
compared through Gaussian-weighted statistics over local windows. By
default the windows, the matching and the statistics follow Lavoué's own
implementation, MEPP2 (:mod:`.mepp2_window`, in C :mod:`.native.mepp2`),
so that scores compare with published ones; ``window="full"`` keeps the
full windows of spec §1, whose sums go through the roughness's kernel
(:mod:`.window_sums`). Each mesh's topology is built once and serves all
the scales.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from . import msdm2_local, msdm2_mepp2
from .distance import TriangleBVH, referenced
from .frame import normalise
from .mesh import MeshTopology, validate_mesh
from .mesh import maxdim as bbox_maxdim
from .msdm2_local import MSDM2_RADII
from .window_sums import release_scratches, resolve_backend

__all__ = ["MSDM2Result", "MSDM2_RADII", "NEIGHBOURHOODS", "WINDOWS", "msdm2", "msdm2_directed"]

#: Neighbourhoods the MSDM2 statistics can be taken over (see :func:`msdm2`).
NEIGHBOURHOODS = ("window", "ball")
#: The window rules (see :func:`msdm2`): MEPP2's walk (the default), or the full windows of spec §1.
WINDOWS = ("mepp2", "full")
#: ``maxdim`` may differ from the sampled mesh's own box side by this factor either way; beyond,
#: the windows hold every vertex or none, and the squared radii leave the floating-point range.
MAXDIM_RANGE = 1e6


@dataclass(frozen=True)
class MSDM2Result:
    """MSDM2 both ways (spec §6).

    ``value`` is the symmetric global score, the mean of ``dist_to_ref``
    (each distorted vertex matched to the reference surface) and
    ``ref_to_dist``. ``local_dist`` (N_dist,) and ``local_ref`` (N_ref,) are
    the per-vertex local scores (mean over the scales) of the two
    directions; vertices referenced by no triangle take no part and get 0.
    ``maxdim`` is the ``D`` the radii of ``dist_to_ref`` were scaled by (with
    ``window="full"``, of both directions; with ``"mepp2"``, ``ref_to_dist``
    takes the reference's own unless the caller fixed ``maxdim``).
    """

    value: float
    dist_to_ref: float
    ref_to_dist: float
    local_dist: np.ndarray
    local_ref: np.ndarray
    maxdim: float


class _Mesh:
    """One side of the comparison: its arrays, its topology (built once) and its BVH."""

    def __init__(self, v, f, backend="numpy"):
        self.v, self.f = v, f
        self.topology = MeshTopology.build(len(v), f, backend=backend)
        self.used = self.topology.referenced
        self.edge_t = None
        self.maxdim = bbox_maxdim(v, self.used)
        self._bvh = None
        self._vertex_faces = None

    def vertex_faces(self):
        """CSR of the faces around each vertex: ``(starts, faces)``, the faces ascending."""
        if self._vertex_faces is None:
            corners = self.f.reshape(-1)
            order = np.argsort(corners, kind="stable")
            self._vertex_faces = (np.searchsorted(corners[order], np.arange(len(self.v) + 1)), order // 3)
        return self._vertex_faces

    @property
    def bvh(self):
        if self._bvh is None:
            self._bvh = TriangleBVH(self.v, self.f)
        return self._bvh


def _directed(samp, samp_curv, tgt, tgt_curv, d, neighbourhood, backend, threads):
    """One direction: every vertex of the sampled mesh against the target surface."""
    used = samp.used
    y = np.zeros_like(samp_curv)
    # Barycentric interpolation of the target's curvature, every scale at once.
    y[:, used] = (
        tgt.bvh.closest(samp.v[used], backend=backend, threads=threads).interpolate(tgt.bvh.faces, tgt_curv.T).T
    )
    windows = [msdm2_local.MSDM2_WINDOW * r * d for r in MSDM2_RADII]
    if neighbourhood == "window":
        sums = msdm2_local.window_moments(samp.topology, samp.v, samp_curv, y, windows, backend, threads)[:, :, used]
    else:
        sums = msdm2_local.ball_moments(samp.v[used], samp_curv[:, used], y[:, used], windows)
    local = np.zeros(len(samp.v))
    local[used] = msdm2_local.local_scores(sums, samp_curv[:, used], y[:, used])
    return msdm2_local.pool(local[used]), local


def _resolve_maxdim(dist_v, dist_f, maxdim):
    own = bbox_maxdim(dist_v, referenced(len(dist_v), dist_f))
    if maxdim is None:
        d = own
        if not (np.isfinite(d) and d > 0):
            raise ValueError(f"maxdim must be positive and finite, got {d}")
        return d
    try:
        d = float(maxdim)
    except (TypeError, ValueError):
        raise ValueError(f"maxdim must be a number, got {maxdim!r}") from None
    if not (np.isfinite(d) and d > 0):
        raise ValueError(f"maxdim must be positive and finite, got {d}")
    if own > 0 and not (own / MAXDIM_RANGE <= d <= own * MAXDIM_RANGE):
        raise ValueError(
            f"maxdim = {d:g} is out of range for this mesh: its bounding box's largest side is {own:g}, and "
            f"maxdim must lie within a factor of {MAXDIM_RANGE:g} of it ({own / MAXDIM_RANGE:g} to "
            f"{own * MAXDIM_RANGE:g}); MSDM2's radii are 0.002 to 0.02 maxdim"
        )
    return d


def _in_frame(ref_v, dist_v, dist_f, maxdim):
    """Both meshes in the frame of the distorted one (see :func:`.frame.normalise`), and ``maxdim`` in it.

    MSDM2 does not change under a common translation and scale, but far from
    a box of side ~1 its squared lengths overflow or go subnormal (x 1e155
    gave 0.0, x 1e-160 a LinAlgError): it is computed in the frame instead.
    """
    local, frame = normalise(dist_v, dist_f)
    if frame is None:
        return ref_v, dist_v, maxdim
    ref_local = np.ldexp(ref_v - frame.centre, -frame.exponent)
    if not np.isfinite(ref_local).all():
        raise ValueError("the reference mesh lies so far from the distorted one that their distance overflows")
    if maxdim is not None:
        maxdim = float(np.ldexp(float(maxdim), -frame.exponent))
    return ref_local, local, maxdim


def _check_options(neighbourhood, window):
    if neighbourhood not in NEIGHBOURHOODS:
        raise ValueError(f"neighbourhood must be one of {NEIGHBOURHOODS}, got {neighbourhood!r}")
    if window not in WINDOWS:
        raise ValueError(f"window must be one of {WINDOWS}, got {window!r}")


def _prepare(ref_v, ref_f, dist_v, dist_f, maxdim, neighbourhood, window, backend, both=True):
    _check_options(neighbourhood, window)
    ref_v, ref_f = validate_mesh(ref_v, ref_f)
    dist_v, dist_f = validate_mesh(dist_v, dist_f)
    _resolve_maxdim(dist_v, dist_f, maxdim)  # the caller's value checked in the caller's units
    if both and window == "mepp2" and maxdim is not None:
        _resolve_maxdim(ref_v, ref_f, maxdim)  # it serves the reverse direction, sampling the reference
    ref_v, dist_v, maxdim = _in_frame(ref_v, dist_v, dist_f, maxdim)
    backend = resolve_backend(backend)
    ref, dist = _Mesh(ref_v, ref_f, backend), _Mesh(dist_v, dist_f, backend)
    return ref, dist, maxdim, backend


def _own_maxdim(mesh, maxdim):
    """``D`` of a direction by MEPP2's rule: the sampled mesh's own box side, unless the caller fixed it."""
    return _resolve_maxdim(mesh.v, mesh.f, maxdim)


def msdm2_directed(
    ref_v,
    ref_f,
    dist_v,
    dist_f,
    *,
    maxdim: Optional[float] = None,
    window: str = "mepp2",
    neighbourhood: str = "window",
    curvature_fn: Optional[Callable] = None,
    backend: str = "auto",
    threads: Optional[int] = None,
):
    """MSDM2 of one direction: each vertex of the distorted mesh matched to the reference.

    Returns ``(global, local)``, the global score and the (N_dist,) local
    map; see :func:`msdm2` for the definition and the parameters.
    """
    ref, dist, maxdim, backend = _prepare(
        ref_v, ref_f, dist_v, dist_f, maxdim, neighbourhood, window, backend, both=False
    )
    d = _own_maxdim(dist, maxdim)
    try:
        if window == "mepp2":
            walk = msdm2_mepp2.walk_backend(backend)
            curvatures = msdm2_mepp2.Mepp2Curvatures(curvature_fn, backend, walk, threads)
            return msdm2_mepp2.directed_mepp2(dist, ref, d, curvatures, neighbourhood, backend, walk, threads)
        return _directed(
            dist,
            msdm2_local.scale_curvatures(dist, d, curvature_fn, backend, threads),
            ref,
            msdm2_local.scale_curvatures(ref, d, curvature_fn, backend, threads),
            d,
            neighbourhood,
            backend,
            threads,
        )
    finally:
        release_scratches()


def msdm2(
    ref_v,
    ref_f,
    dist_v,
    dist_f,
    return_local: bool = False,
    *,
    maxdim: Optional[float] = None,
    window: str = "mepp2",
    neighbourhood: str = "window",
    curvature_fn: Optional[Callable] = None,
    backend: str = "auto",
    threads: Optional[int] = None,
):
    """Symmetric MSDM2 (Lavoué, SGP 2011), by default as Lavoué's MEPP2 computes it (spec §6); 0 for identical meshes.

    At each scale ``i = 0, 1, 2``: the curvature ``C`` with radius
    ``rho_i = (0.002 + 0.001 i) D`` on both meshes; every vertex ``x`` of one
    mesh is matched to its closest point on the other surface, where the
    other mesh's curvature is interpolated; around ``x``, within
    ``h_i = 5 rho_i``, weights ``exp(-d^2 / (2 sigma^2))``, ``sigma = h_i / 2``,
    give the means, deviations and covariance of the two curvatures, and

        L = |mu_X - mu_Y| / (max(mu_X, mu_Y) + 1)
        C = |s_X - s_Y| / (max(s_X, s_Y) + 1)
        S = |s_X s_Y - s_XY| / (s_X s_Y + 1)
        local_i = (L + C + 0.5 S) / 2.5

    The local score is the mean of ``local_i`` over the scales, the global
    score of a direction ``(mean local^3)^(1/3)``, and the result the mean of
    the two directions.

    ``window`` says which rules fill in those steps:

    - ``"mepp2"`` (default): MEPP2's, so that the scores compare with the
      published ones (spec §6, "MEPP2 window", and :mod:`.mepp2_window`).
      Both the curvature and the statistics walk from the centre over the
      edges that point away from it; the matched curvature weighs the closest
      triangle's corners by the Heron areas they make with ``x`` itself; the
      matched side of the statistics weighs by the distances between matched
      points, and the covariance divides by the sampled side's weights. ``D``
      is ``maxdim`` of the mesh whose vertices are sampled, in each direction
      (MEPP2 takes the box of its "degraded" mesh).
    - ``"full"``: the rules before MEPP2's were followed: the full windows
      of spec §1 (every edge with an end in the window, for the curvature of
      spec §2 and the statistics), barycentric interpolation at the closest
      point, one weight set; ``D`` is ``maxdim`` of the distorted mesh for
      both directions. It reads up to about 18% below MEPP2 on dense meshes,
      where the full windows count the edges that MEPP2 skips.

    ``neighbourhood="ball"`` (a study variant) takes the statistics over the
    vertices within Euclidean distance ``h`` instead (a grid hash, one weight
    set), with the curvature of ``window``; on meshes whose edges are about
    as long as ``h`` (Bimba) it holds little more than the centre and reads
    some 15% lower.

    Pass ``maxdim`` to fix ``D`` for every direction and mesh (e.g. for exact
    invariance under a general rotation, which changes the bounding box); it
    must lie within a factor :data:`MAXDIM_RANGE` of each sampled mesh's own
    box side. Vertices referenced by no triangle take no part.
    ``curvature_fn(v, f, radius, maxdim=)`` replaces the curvature (default:
    ``window``'s). ``backend`` and ``threads`` are those of
    :func:`~.roughness.compute_roughness`. Meshes far from a box of side
    about 1 at the origin are computed in a translated and rescaled frame
    (exact powers of two), as :func:`~.roughness.compute_roughness` does;
    ``curvature_fn`` then receives the positions and radii of that frame.

    Returns the global score, or with ``return_local`` an
    :class:`MSDM2Result` holding both directions and their local maps.
    """
    ref, dist, maxdim, backend = _prepare(ref_v, ref_f, dist_v, dist_f, maxdim, neighbourhood, window, backend)
    try:
        if window == "mepp2":
            walk = msdm2_mepp2.walk_backend(backend)
            curvatures = msdm2_mepp2.Mepp2Curvatures(curvature_fn, backend, walk, threads)
            d, d_ref = _own_maxdim(dist, maxdim), _own_maxdim(ref, maxdim)
            for mesh in (dist, ref):
                curvatures.prepare(mesh, [d, d_ref])
            g_dr, l_dr = msdm2_mepp2.directed_mepp2(dist, ref, d, curvatures, neighbourhood, backend, walk, threads)
            g_rd, l_rd = msdm2_mepp2.directed_mepp2(ref, dist, d_ref, curvatures, neighbourhood, backend, walk, threads)
        else:
            d = _own_maxdim(dist, maxdim)
            c_ref = msdm2_local.scale_curvatures(ref, d, curvature_fn, backend, threads)
            c_dist = msdm2_local.scale_curvatures(dist, d, curvature_fn, backend, threads)
            g_dr, l_dr = _directed(dist, c_dist, ref, c_ref, d, neighbourhood, backend, threads)
            g_rd, l_rd = _directed(ref, c_ref, dist, c_dist, d, neighbourhood, backend, threads)
    finally:
        release_scratches()
    value = 0.5 * (g_dr + g_rd)
    if not return_local:
        return value
    return MSDM2Result(value, g_dr, g_rd, l_dr, l_rd, d)
