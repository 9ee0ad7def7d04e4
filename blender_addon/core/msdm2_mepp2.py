"""MSDM2 by the rules of Lavoué's MEPP2 (spec §6, the default ``window="mepp2"``).

MEPP2's curvature windows and its walk over the matched points, so that
scores compare with published ones: the curvatures of both meshes at the
three scales for each ``D`` a comparison needs, computed once, and one
direction of the comparison. The walk runs in C (:mod:`.native.mepp2`)
where the library has it, else in numpy (:mod:`.mepp2_window`).
"""

from __future__ import annotations

import warnings

import numpy as np

from . import mepp2_window, msdm2_local, native
from .curvature import edge_tensors, principal_curvatures
from .msdm2_local import MSDM2_RADII, MSDM2_WINDOW
from .native import mepp2 as native_mepp2
from .window_sums import resolve_threads


def walk_backend(backend):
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


class Mepp2Curvatures:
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
                self._cache[(id(mesh), d)] = msdm2_local.scale_curvatures(
                    mesh, d, self.curvature_fn, self.backend, self.threads
                )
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


def directed_mepp2(samp, tgt, d, curvatures, neighbourhood, backend, walk, threads):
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
        sums = msdm2_local.ball_moments(samp.v[used], x[:, used], y[:, used], windows)
        local[used] = msdm2_local.local_scores(sums, x[:, used], y[:, used])
        return msdm2_local.pool(local[used]), local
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
    return msdm2_local.pool(local[used]), local
