"""Live's background computation: one thread per object, the newest request wins.

Nothing here touches ``bpy``: a :class:`Request` carries the arrays read on
the main thread, and an :class:`Outcome` carries the map prepared for
writing (:func:`..tasks.writeback.prepare_map`, the same as Compute
Roughness's), so that the main thread only copies it into the mesh.
"""

import os
import threading
import time
from dataclasses import dataclass
from typing import Optional

from ..core import ComputationCancelled, RoughnessError, compute_roughness
from ..core.cache import GeometryCache
from ..tasks import writeback
from ..tasks.compute import ComputeOptions


@dataclass
class Request:
    """One value to compute for one object: the arrays as read on the main
    thread, with everything the worker needs and nothing of ``bpy``."""

    object_name: str
    mesh_name: str
    vertices: object
    faces: object
    options: ComputeOptions
    stored_fingerprint: str
    requested_at: float
    generation: int = 0


@dataclass
class Outcome:
    """A finished computation: ``prepared`` is the map to write, made in
    the worker (on the dragon its colours and split take 0.4 s of numpy,
    which must not be a frame's)."""

    request: Request
    prepared: Optional[writeback.PreparedMap] = None
    error: Optional[str] = None
    fresh: bool = False  # the stored map already is this value's
    seconds: float = 0.0
    color_range: tuple = (0.0, 0.0)


#: Computations replaced while they ran, in every worker (the panel and tests read it).
cancelled_count = 0


def live_threads() -> int:
    """The kernel's threads for a live map: every core but one.

    While the slider moves, Blender's main thread redraws the viewport (and
    with software OpenGL its drawing threads need a core too); a computation
    on every core made those redraws wait for it. Compute Roughness, which
    the user waits for anyway, keeps every core.
    """
    return max(1, (os.cpu_count() or 1) - 1)


class Worker:
    """The background computation of one object: one thread, newest request wins.

    A newer request cancels the running one: the progress callback answers
    False as soon as the request is not the newest any more, which the kernel
    checks between blocks of sources. A result that is not the newest is
    dropped, never written. The :class:`~..core.cache.GeometryCache` keeps the
    topology, the Z-order and the original curvature once per geometry."""

    def __init__(self, object_name):
        self.object_name = object_name
        self.cache = GeometryCache()
        self._cond = threading.Condition()
        self._pending: Optional[Request] = None
        self._generation = 0
        self._stop = False
        self.running: Optional[Request] = None
        self.outcome: Optional[Outcome] = None
        self._thread = threading.Thread(target=self._loop, name="roughness-live", daemon=True)
        self._thread.start()

    @property
    def generation(self):
        return self._generation

    def submit(self, request):
        with self._cond:
            self._generation += 1
            request.generation = self._generation
            self._pending = request
            self._cond.notify()

    def cancel(self):
        """Make whatever runs or waits stale: it will not be written."""
        with self._cond:
            self._generation += 1
            self._pending = None
            self.outcome = None

    def stop(self):
        with self._cond:
            self._stop = True
            self._generation += 1
            self._pending = None
            self._cond.notify()

    def join(self, timeout=None):
        self._thread.join(timeout)

    def busy(self):
        with self._cond:
            return self._pending is not None or self.running is not None

    def take_outcome(self):
        """The finished outcome if it is the newest request's, else None (and it is dropped)."""
        with self._cond:
            outcome, self.outcome = self.outcome, None
            if outcome is None or outcome.request.generation != self._generation:
                return None
            return outcome

    def _is_current(self, request):
        return request.generation == self._generation and not self._stop

    def _loop(self):
        while True:
            with self._cond:
                while self._pending is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                request, self._pending = self._pending, None
                self.running = request
            outcome = self._run(request)
            with self._cond:
                self.running = None
                if outcome is not None and self._is_current(request):
                    self.outcome = outcome

    def _run(self, request):
        global cancelled_count
        t0 = time.perf_counter()
        outcome = Outcome(request)
        measure = request.options.measure
        fp = writeback.fingerprint(request.vertices, request.faces, measure)
        if fp == request.stored_fingerprint:
            outcome.fresh = True
            return outcome
        try:
            result = compute_roughness(
                request.vertices,
                request.faces,
                **measure.as_kwargs(),
                progress=lambda fraction, stage: self._is_current(request),
                cache=self.cache,
                threads=live_threads(),
            )
        except ComputationCancelled:
            cancelled_count += 1
            return None
        except RoughnessError as exc:
            outcome.error = str(exc)
        except Exception as exc:
            outcome.error = "%s: %s" % (type(exc).__name__, exc)
        else:
            outcome.color_range = request.options.color_range(result.roughness)
            outcome.prepared = writeback.prepare_map(
                request.object_name, request.vertices, request.faces, result, measure, outcome.color_range, fp
            )
        outcome.seconds = time.perf_counter() - t0
        return outcome
