"""What the roughness of one mesh shares across values of epsilon.

Scrubbing epsilon (or the iterations) recomputes the whole map, but part of
the work depends only on the geometry: the Z-order renumbering, the
topology, and the curvature ``C`` of the original mesh, which depends on the
curvature radius rho and not on epsilon (paper §5: only the copy is
smoothed). :class:`GeometryCache` keeps them for the latest geometry it was
given; :func:`~.roughness.compute_roughness` takes it as ``cache=``.

The cache checks the geometry itself (a hash of the positions and the
triangles, a few milliseconds against the searches' tenths of a second):
a caller cannot get the curvature of another mesh by passing a stale cache.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from typing import Callable, Hashable, Optional, Tuple

import numpy as np

from .mesh import MeshTopology
from .zorder import morton_order, renumbered_faces

#: Curvatures kept per geometry: dragging rho fills them, the last few are what
#: a user goes back to.
MAX_CURVATURES = 4


def geometry_key(vertices: np.ndarray, faces: np.ndarray) -> Tuple[int, int, str]:
    """Vertex count, triangle count and a hash of both arrays' bytes."""
    h = hashlib.blake2b(digest_size=16)
    h.update(np.ascontiguousarray(vertices).tobytes())
    h.update(np.ascontiguousarray(faces).tobytes())
    return len(vertices), len(faces), h.hexdigest()


class GeometryCache:
    """Z-order, topology and original curvatures of the latest geometry.

    A new geometry drops everything kept for the previous one. Thread safe:
    one lock guards the entries (the live scheduler runs one computation per
    mesh at a time, but a script may share a cache between threads).
    """

    def __init__(self):
        self._lock = threading.Lock()
        self.key: Optional[Tuple[int, int, str]] = None
        self._order: Optional[np.ndarray] = None
        self._topology: Optional[MeshTopology] = None
        self._curvatures: "OrderedDict[Hashable, np.ndarray]" = OrderedDict()
        self._edge_length: Optional[float] = None
        # What was reused: the tests and the benchmark read these.
        self.geometry_hits = 0
        self.curvature_hits = 0

    def clear(self):
        with self._lock:
            self.key = None
            self._order = self._topology = None
            self._curvatures.clear()
            self._edge_length = None

    def geometry(self, vertices: np.ndarray, faces: np.ndarray, backend: str = "numpy", threads: int = 1):
        """``(key, order, topology)``: the geometry's key, the Z-order of
        ``vertices`` and the topology of the renumbered ``faces``, built
        (by ``backend`` on ``threads``, as :meth:`MeshTopology.build`) unless
        this geometry was seen last."""
        key = geometry_key(vertices, faces)
        with self._lock:
            if key == self.key:
                self.geometry_hits += 1
                return key, self._order, self._topology
        order = morton_order(vertices, backend)
        topology = MeshTopology.build(len(vertices), renumbered_faces(order, faces), backend=backend, threads=threads)
        with self._lock:
            self.key = key
            self._order, self._topology = order, topology
            self._curvatures.clear()
            self._edge_length = None
        return key, order, topology

    def mean_edge_length(self, geometry: Tuple[int, int, str], compute: Callable[[], float]) -> float:
        """The mean edge length of the original mesh ``geometry``, computed by ``compute()`` once."""
        with self._lock:
            if self.key == geometry and self._edge_length is not None:
                return self._edge_length
        value = compute()
        with self._lock:
            if self.key == geometry:
                self._edge_length = value
        return value

    def curvature(self, geometry: Tuple[int, int, str], key: Hashable, compute: Callable[[], np.ndarray]) -> np.ndarray:
        """The curvature of the original mesh ``geometry`` (a key from
        :meth:`geometry`) for ``key`` (rho, scale, convention, backend),
        computed by ``compute()`` when it is not kept."""
        key = (geometry, key)
        with self._lock:
            if key in self._curvatures:
                self._curvatures.move_to_end(key)
                self.curvature_hits += 1
                return self._curvatures[key]
        values = compute()
        with self._lock:
            if self.key == geometry:  # not replaced meanwhile by another mesh
                self._curvatures[key] = values
                while len(self._curvatures) > MAX_CURVATURES:
                    self._curvatures.popitem(last=False)
        return values
