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

import warnings
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from . import mepp2_window, native
from .curvature import edge_tensors, normal_cycle_curvature, principal_curvatures
from .distance import TriangleBVH, radius_chunks, referenced
from .frame import normalise
from .mesh import MeshTopology, validate_mesh
from .mesh import maxdim as bbox_maxdim
from .native import MOMENTS
from .native import mepp2 as native_mepp2
from .window_sums import release_scratches, resolve_backend, resolve_threads, window_rows

__all__ = ["MSDM2Result", "MSDM2_RADII", "NEIGHBOURHOODS", "WINDOWS", "msdm2", "msdm2_directed"]

#: Curvature radii of the three MSDM2 scales, as fractions of D (spec §6).
MSDM2_RADII = (0.002, 0.003, 0.004)
#: Window radius over curvature radius.
MSDM2_WINDOW = 5.0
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


def _sorted_moments(n, loc, w, dx, dy):
    """The moments of :func:`.window_sums.moments` where ``loc`` is sorted and holds every source (one reduceat)."""
    terms = np.empty((6, len(w)))
    terms[0] = w
    np.multiply(w, dx, out=terms[1])
    np.multiply(w, dy, out=terms[2])
    np.multiply(terms[1], dx, out=terms[3])
    np.multiply(terms[2], dy, out=terms[4])
    np.multiply(terms[1], dy, out=terms[5])
    starts = np.flatnonzero(np.r_[True, loc[1:] != loc[:-1]])
    return np.add.reduceat(terms, starts, axis=1)


def _ball_moments(points, x_curv, y_curv, windows):
    """Sums over the sampled vertices within ``h`` of each vertex (Euclidean ball)."""
    n = len(points)
    sums = np.zeros((len(windows), 6, n))
    for sources, i_local, j, d2 in radius_chunks(points, max(windows)):
        for s, h in enumerate(windows):
            m = d2 <= h * h
            loc = i_local[m]  # still sorted, and each source has itself
            jm = j[m]
            w = np.exp(d2[m] * (-2.0 / (h * h)))
            dx = x_curv[s, jm]
            dx -= x_curv[s, sources][loc]
            dy = y_curv[s, jm]
            dy -= y_curv[s, sources][loc]
            sums[s][:, sources] = _sorted_moments(len(sources), loc, w, dx, dy)
    return sums


def _window_moments(topology, points, x_curv, y_curv, windows, backend, threads):
    """Sums over the members of the local windows ``W(x, h)`` of spec §1.

    The members are the window vertices (the connected part of the ball)
    and the edge points where the mesh edges leave the sphere, with both
    curvatures interpolated there as in the paper's eq. (2). Edge points lie
    on the sphere, at distance ``h``.
    """
    sums = np.zeros((len(windows), 6, len(points)))
    for s, h in enumerate(windows):
        curv = np.stack([x_curv[s], y_curv[s]], axis=1)
        sums[s] = window_rows(MOMENTS, topology, points, h, curv, backend=backend, threads=threads).T
    return sums


def _local_scores(sums, x_curv, y_curv):
    """Local MSDM2 of each vertex from its weighted sums, mean over the scales (spec §6).

    ``L = |mu_X - mu_Y| / (max(mu_X, mu_Y) + 1)``,
    ``C = |s_X - s_Y| / (max(s_X, s_Y) + 1)``,
    ``S = |s_X s_Y - s_XY| / (s_X s_Y + 1)``, local = ``(L + C + 0.5 S) / 2.5``.

    The sums are of deviations from the centre vertex's own values: that
    keeps the one-pass variance accurate, and X == Y gives bit-identical
    sigma_X, sigma_Y and sigma_XY, hence 0.
    """
    wsum, sx_, sy_, sxx, syy, sxy = (sums[:, k] for k in range(6))
    mx = sx_ / wsum
    my = sy_ / wsum
    sig_x = np.sqrt(np.maximum(sxx / wsum - mx * mx, 0.0))
    sig_y = np.sqrt(np.maximum(syy / wsum - my * my, 0.0))
    cov = sxy / wsum - mx * my
    mu_x = mx + x_curv
    mu_y = my + y_curv
    lum = np.abs(mu_x - mu_y) / (np.maximum(mu_x, mu_y) + 1.0)
    con = np.abs(sig_x - sig_y) / (np.maximum(sig_x, sig_y) + 1.0)
    struct = np.abs(sig_x * sig_y - cov) / (sig_x * sig_y + 1.0)
    return ((lum + con + 0.5 * struct) / 2.5).mean(axis=0)


def _pool(local):
    """Minkowski pooling of spec §6: ``(mean local^3)^(1/3)``."""
    return float(np.cbrt(np.mean(local**3))) if len(local) else 0.0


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


def _scale_curvatures(mesh, d, curvature_fn, backend, threads):
    if curvature_fn is not None:
        return np.stack(
            [np.asarray(curvature_fn(mesh.v, mesh.f, r * d, maxdim=d), dtype=np.float64) for r in MSDM2_RADII]
        )
    # The edge tensors do not depend on the radius: one computation for the three scales.
    edge_t = edge_tensors(mesh.topology, mesh.v, backend=backend, threads=threads)
    return np.stack(
        [
            normal_cycle_curvature(mesh.topology, mesh.v, r * d, d, backend=backend, threads=threads, edge_t=edge_t)
            for r in MSDM2_RADII
        ]
    )


def _walk_backend(backend):
    """The backend of MEPP2's walk: the kernel's where its library has the walk, else numpy, with a warning."""
    if backend != "native":
        return "numpy"
    ok, reason = native_mepp2.available()
    if ok:
        return "native"
    warnings.warn(
        f"roughness: MSDM2's MEPP2 windows use the slower numpy backend, because {reason}", RuntimeWarning, stacklevel=3
    )
    return "numpy"


class _Mepp2Curvatures:
    """MEPP2's curvature (spec §6) of both meshes at the three scales, per ``D`` (a direction's), computed once.

    :meth:`prepare` computes a mesh's maps for every ``D`` the comparison
    needs at once: the C walk then serves the six radii in one pass.
    """

    def __init__(self, curvature_fn, backend, walk, threads):
        self.curvature_fn, self.backend, self.walk, self.threads = curvature_fn, backend, walk, threads
        self._cache = {}

    def __call__(self, mesh, d):
        if (id(mesh), d) not in self._cache:
            self.prepare(mesh, [d])
        return self._cache[(id(mesh), d)]

    def prepare(self, mesh, ds):
        ds = sorted({float(d) for d in ds if (id(mesh), float(d)) not in self._cache})
        if not ds:
            return
        if self.curvature_fn is not None:
            for d in ds:
                self._cache[(id(mesh), d)] = _scale_curvatures(mesh, d, self.curvature_fn, self.backend, self.threads)
            return
        if mesh.edge_t is None:
            # beta / |e| * e e^T per edge (no fold guard: MSDM2 compares the meshes as given).
            mesh.edge_t = edge_tensors(mesh.topology, mesh.v, backend=self.backend, threads=self.threads)
        rhos = sorted((r * d, d, s) for d in ds for s, r in enumerate(MSDM2_RADII))
        if self.walk == "native":
            tensors = native_mepp2.curvature_tensors(
                mesh.topology, mesh.v, [rho for rho, _, _ in rhos], mesh.edge_t, resolve_threads(self.threads)
            )
        else:
            tensors = [mepp2_window.curvature_tensors(mesh.topology, mesh.v, rho, mesh.edge_t) for rho, _, _ in rhos]
        out = {d: np.empty((len(MSDM2_RADII), len(mesh.v))) for d in ds}
        for k, (rho, d, s) in enumerate(rhos):
            t = tensors[k] / (np.pi * rho * rho)
            if self.backend == "native":
                mag = native.curvature_magnitudes(t, resolve_threads(self.threads))
            else:
                k1, k2 = principal_curvatures(t)
                mag = np.abs(k1) + np.abs(k2)
            out[d][s] = mag * (0.5 * d)
        for d in ds:
            self._cache[(id(mesh), d)] = out[d]


def _directed_mepp2(samp, tgt, d, curvatures, neighbourhood, backend, walk, threads):
    """One direction by MEPP2's rules: every vertex of ``samp`` against the surface of ``tgt``, ``D = d``."""
    used = samp.used
    idx = np.flatnonzero(used)
    x = curvatures(samp, d)
    face, closest = mepp2_window.closest_faces(tgt, samp.v[used], backend, threads)
    y = np.zeros_like(x)
    y[:, used] = mepp2_window.heron_match(tgt.bvh.vertices, tgt.bvh.faces, face, samp.v[used], curvatures(tgt, d))
    local = np.zeros(len(samp.v))
    if neighbourhood == "ball":
        windows = [MSDM2_WINDOW * r * d for r in MSDM2_RADII]
        sums = _ball_moments(samp.v[used], x[:, used], y[:, used], windows)
        local[used] = _local_scores(sums, x[:, used], y[:, used])
        return _pool(local[used]), local
    matched = samp.v.copy()
    matched[used] = closest
    windows = [r * MSDM2_WINDOW * d for r in MSDM2_RADII]
    if walk == "native":
        scores = native_mepp2.local_scores(samp.topology, samp.v, matched, x, y, windows, idx, resolve_threads(threads))
    else:
        scores = [
            mepp2_window.local_scores(samp.topology, samp.v, matched, x[s], y[s], h, idx) for s, h in enumerate(windows)
        ]
    total = np.zeros(len(idx))
    for s in range(len(windows)):
        total += scores[s]  # MEPP2 adds the scales one by one, then divides
    local[used] = total / len(MSDM2_RADII)
    return _pool(local[used]), local


def _directed(samp, samp_curv, tgt, tgt_curv, d, neighbourhood, backend, threads):
    """One direction: every vertex of the sampled mesh against the target surface."""
    used = samp.used
    y = np.zeros_like(samp_curv)
    # Barycentric interpolation of the target's curvature, every scale at once.
    y[:, used] = (
        tgt.bvh.closest(samp.v[used], backend=backend, threads=threads).interpolate(tgt.bvh.faces, tgt_curv.T).T
    )
    windows = [MSDM2_WINDOW * r * d for r in MSDM2_RADII]
    if neighbourhood == "window":
        sums = _window_moments(samp.topology, samp.v, samp_curv, y, windows, backend, threads)[:, :, used]
    else:
        sums = _ball_moments(samp.v[used], samp_curv[:, used], y[:, used], windows)
    local = np.zeros(len(samp.v))
    local[used] = _local_scores(sums, samp_curv[:, used], y[:, used])
    return _pool(local[used]), local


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
            walk = _walk_backend(backend)
            curvatures = _Mepp2Curvatures(curvature_fn, backend, walk, threads)
            return _directed_mepp2(dist, ref, d, curvatures, neighbourhood, backend, walk, threads)
        return _directed(
            dist,
            _scale_curvatures(dist, d, curvature_fn, backend, threads),
            ref,
            _scale_curvatures(ref, d, curvature_fn, backend, threads),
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
            walk = _walk_backend(backend)
            curvatures = _Mepp2Curvatures(curvature_fn, backend, walk, threads)
            d, d_ref = _own_maxdim(dist, maxdim), _own_maxdim(ref, maxdim)
            for mesh in (dist, ref):
                curvatures.prepare(mesh, [d, d_ref])
            g_dr, l_dr = _directed_mepp2(dist, ref, d, curvatures, neighbourhood, backend, walk, threads)
            g_rd, l_rd = _directed_mepp2(ref, dist, d_ref, curvatures, neighbourhood, backend, walk, threads)
        else:
            d = _own_maxdim(dist, maxdim)
            c_ref = _scale_curvatures(ref, d, curvature_fn, backend, threads)
            c_dist = _scale_curvatures(dist, d, curvature_fn, backend, threads)
            g_dr, l_dr = _directed(dist, c_dist, ref, c_ref, d, neighbourhood, backend, threads)
            g_rd, l_rd = _directed(ref, c_ref, dist, c_dist, d, neighbourhood, backend, threads)
    finally:
        release_scratches()
    value = 0.5 * (g_dr + g_rd)
    if not return_local:
        return value
    return MSDM2Result(value, g_dr, g_rd, l_dr, l_rd, d)
