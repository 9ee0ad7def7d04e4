"""Computing the roughness of objects (what Compute Roughness does, without the operator).

For every target mesh object, the mesh is read into numpy, the core computes
the roughness map, and the map is written as a float POINT attribute
``roughness`` and a FLOAT_COLOR POINT attribute ``roughness_color`` (made the
active colour), with a fingerprint of what was computed in the mesh's custom
property ``roughness_fingerprint`` (see :func:`.writeback.fingerprint`), so
that Classify and Masking Noise reuse a fresh map instead of computing again.

The work is split in three steps so that cancelling is clean:

1. :func:`prepare_tasks`, on the main thread: choose the objects, read their
   arrays.  Nothing is written.
2. :class:`RoughnessJob`: run the core on the arrays, in a background thread
   (interactive use) or directly (``--background``, scripts, small meshes),
   and prepare the maps (:func:`.writeback.prepare_map`).  It never touches
   ``bpy``.  A cancel stops it; nothing is written.
3. :func:`apply_results`, on the main thread: write all the maps at once
   (:mod:`.writeback`, as Live writes its maps), only after every object
   succeeded or failed on its own.

:func:`start_job` does the first step and starts the second (in a thread
for large meshes, the operator's ``invoke``); :func:`compute_objects` chains
the three synchronously: it is what ``execute()`` and the tests call.
"""

import threading
import time
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import bpy
import numpy as np

from .. import bridge
from ..core import ComputationCancelled, RoughnessError, RoughnessParams, cancels, compute_roughness
from ..core.coarse import coarse_warning, sparse_box_warning
from . import writeback

# ---------------------------------------------------------------------------
# Step 1: targets and arrays


@dataclass(frozen=True)
class ComputeOptions:
    """A run of Compute Roughness: the measure's parameters, the mesh it reads
    and the colours it writes."""

    measure: RoughnessParams = field(default_factory=RoughnessParams)
    use_modifiers: bool = False
    range_mode: str = "AUTO"
    color_min: float = 0.0
    color_max: float = 1.0

    @classmethod
    def from_settings(cls, settings):
        """The Scene's settings (``scene.roughness``) as options."""
        return cls(
            measure=settings.params(),
            use_modifiers=settings.use_modifiers,
            range_mode=settings.color_range_mode,
            color_min=settings.color_min,
            color_max=settings.color_max,
        )

    def color_range(self, values):
        return writeback.color_range(values, self.range_mode, self.color_min, self.color_max)


@dataclass
class Task:
    object_name: str
    vertices: np.ndarray
    faces: np.ndarray
    result: object = None
    error: Optional[str] = None

    @property
    def n_vertices(self):
        return len(self.vertices)


@dataclass
class Summary:
    done: List[str] = field(default_factory=list)
    skipped: List[Tuple[str, str]] = field(default_factory=list)  # (name, reason)
    failed: List[Tuple[str, str]] = field(default_factory=list)  # (name, message)
    warnings: List[str] = field(default_factory=list)
    cancelled: bool = False
    vertices: int = 0
    seconds: float = 0.0
    value_range: Tuple[float, float] = (0.0, 0.0)
    color_range: Tuple[float, float] = (0.0, 0.0)
    rough_share: float = -1.0
    backends: set = field(default_factory=set)
    threads: int = 0

    def message(self):
        if self.cancelled:
            return "Roughness cancelled: no mesh was changed"
        if not self.done:
            return "Roughness: nothing computed"
        lo, hi = self.value_range
        msg = "Roughness: %d object%s, %s vertices, %.2f s, range %.4g - %.4g" % (
            len(self.done),
            "" if len(self.done) == 1 else "s",
            format(self.vertices, ","),
            self.seconds,
            lo,
            hi,
        )
        n_bad = len(self.skipped) + len(self.failed)
        if n_bad:
            msg += " (%d skipped, see the Info log)" % n_bad
        return msg


def target_objects(context):
    """The objects the operator acts on: the objects in Edit mode when in
    Edit mode, else the selected objects."""
    if context.mode == "EDIT_MESH":
        objs = list(getattr(context, "objects_in_mode", None) or [])
        if not objs and context.edit_object is not None:
            objs = [context.edit_object]
        return objs
    return list(getattr(context, "selected_objects", None) or [])


def prepare_tasks(context, objects, options, summary):
    """Read the arrays of the usable mesh objects among ``objects``.

    Non-mesh objects, linked objects and meshes already taken by another
    selected object go to ``summary.skipped``; unreadable ones (modifiers
    that change the vertex count) to ``summary.failed``.
    """
    tasks = []
    seen_meshes = {}
    depsgraph = context.evaluated_depsgraph_get() if options.use_modifiers else None
    for obj in objects:
        if obj.type != "MESH":
            summary.skipped.append((obj.name, "not a mesh (%s)" % obj.type.lower()))
            continue
        if not bridge.is_editable(obj):
            summary.skipped.append((obj.name, "linked from a library, cannot be edited"))
            continue
        key = obj.data.name_full
        if key in seen_meshes:
            summary.skipped.append((obj.name, "shares its mesh with %s, done once" % seen_meshes[key]))
            continue
        seen_meshes[key] = obj.name
        try:
            vertices, faces = bridge.mesh_arrays(obj, depsgraph, options.use_modifiers)
        except bridge.BridgeError as exc:
            summary.failed.append((obj.name, str(exc)))
            continue
        if len(vertices) == 0 or len(faces) == 0:
            summary.failed.append((obj.name, "%s has no faces" % obj.name))
            continue
        tasks.append(Task(obj.name, vertices, faces))
    return tasks


# ---------------------------------------------------------------------------
# Step 2: the computation, on arrays only


class RoughnessJob:
    """Runs the core on a list of tasks, synchronously (:meth:`run`) or in a
    thread (:meth:`start`), then prepares their maps (``maps``, one
    :class:`.writeback.PreparedMap` per computed task, and ``color_range``,
    shared by the run).  Touches no ``bpy`` data, so it is thread safe.

    ``progress(fraction, stage)`` may be given; a falsy answer other than
    ``None`` (:func:`..core.cancels`) cancels, like :meth:`cancel`.
    """

    def __init__(self, tasks, options, progress=None):
        self.tasks = tasks
        self.options = options
        self.external_progress = progress
        self.fraction = 0.0
        self.stage = ""
        self.current = ""
        self.cancelled = False
        self.finished = False
        self.seconds = 0.0
        self.maps = []
        self.color_range = (0.0, 0.0)
        self.exception = None  # unexpected errors, re-raised on the main thread
        self._cancel_requested = False
        self._thread = None
        total = sum(t.n_vertices for t in tasks) or 1
        self._weights = [t.n_vertices / total for t in tasks]

    @property
    def cancelling(self):
        return self._cancel_requested

    def cancel(self):
        self._cancel_requested = True

    def _make_progress(self, index):
        offset = sum(self._weights[:index])
        weight = self._weights[index]

        def progress(fraction, stage):
            self.fraction = min(1.0, offset + weight * float(fraction))
            self.stage = stage
            if self.external_progress is not None and cancels(self.external_progress(self.fraction, stage)):
                self._cancel_requested = True
            return not self._cancel_requested

        return progress

    def run(self):
        t0 = time.perf_counter()
        try:
            for i, task in enumerate(self.tasks):
                if self._cancel_requested:
                    raise ComputationCancelled("cancelled between objects")
                self.current = task.object_name
                try:
                    task.result = compute_roughness(
                        task.vertices,
                        task.faces,
                        **self.options.measure.as_kwargs(),
                        absolute=False,
                        progress=self._make_progress(i),
                    )
                except RoughnessError as exc:
                    task.error = str(exc)
            self._prepare_maps()
            self.fraction = 1.0
        except ComputationCancelled:
            self.cancelled = True
        except Exception as exc:  # handed to the main thread
            self.exception = exc
        finally:
            self.seconds = time.perf_counter() - t0
            self.finished = True

    def _prepare_maps(self):
        good = [t for t in self.tasks if t.error is None and t.result is not None]
        if not good:
            return
        # One colour range for the whole run, so that the objects compare.
        self.color_range = self.options.color_range(np.concatenate([t.result.roughness for t in good]))
        measure = self.options.measure
        self.maps = [
            writeback.prepare_map(t.object_name, t.vertices, t.faces, t.result, measure, self.color_range) for t in good
        ]

    def start(self):
        self._thread = threading.Thread(target=self.run, name="roughness", daemon=True)
        self._thread.start()

    def join(self, timeout=None):
        if self._thread is not None:
            self._thread.join(timeout)


def start_job(context, objects=None, options=None, progress=None, settings=None, thread_from=None):
    """Read the targets (step 1) and start their computation (step 2): in a
    thread when they have ``thread_from`` vertices or more (None: never),
    else here and now.  Returns ``(job, summary)``; ``job.finished`` says
    which.  ``objects`` default to the operator's targets, ``options`` to the
    Scene's settings (``settings``, default the context scene's)."""
    if options is None:
        options = ComputeOptions.from_settings(settings if settings is not None else context.scene.roughness)
    if objects is None:
        objects = target_objects(context)
    summary = Summary()
    t0 = time.perf_counter()
    tasks = prepare_tasks(context, objects, options, summary)
    summary.seconds = time.perf_counter() - t0
    job = RoughnessJob(tasks, options, progress)
    if thread_from is not None and sum(t.n_vertices for t in tasks) >= thread_from:
        job.start()
    else:
        job.run()
    return job, summary


# ---------------------------------------------------------------------------
# Step 3: writing


def apply_results(context, job, summary, settings=None):
    """Write the maps of the finished ``job`` (nothing if it was cancelled)
    and store the run's figures in ``settings`` (the Scene's roughness
    settings) when given."""
    if job.exception is not None:
        raise job.exception
    summary.seconds += job.seconds
    if job.cancelled:
        summary.cancelled = True
        return summary
    summary.failed.extend((t.object_name, t.error) for t in job.tasks if t.error is not None)
    if not job.maps:
        return summary
    epsilon = job.options.measure.epsilon
    written = []
    with bridge.object_mode(context):
        for prepared in job.maps:
            obj = bpy.data.objects.get(prepared.object_name)
            if obj is None:
                summary.failed.append((prepared.object_name, "the object was deleted meanwhile"))
                continue
            try:
                writeback.write_map(obj, prepared)
            except bridge.BridgeError as exc:
                summary.failed.append((prepared.object_name, str(exc)))
                continue
            written.append(prepared)
            res = prepared.result
            if res.mean_edge_length > epsilon:
                summary.warnings.append(coarse_warning(prepared.object_name, res.mean_edge_length, epsilon))
            sparse = sparse_box_warning(prepared.object_name, prepared.bulk, epsilon)
            if sparse:
                summary.warnings.append(sparse)
    if not written:
        return summary
    summary.done = [m.object_name for m in written]
    summary.vertices = sum(len(m.roughness) for m in written)
    summary.value_range = (
        float(min(m.roughness.min() for m in written)),
        float(max(m.roughness.max() for m in written)),
    )
    summary.color_range = (float(job.color_range[0]), float(job.color_range[1]))
    summary.rough_share = sum(m.rough_count for m in written) / summary.vertices
    summary.backends = {getattr(m.result, "backend", "numpy") for m in written}
    summary.threads = max(int(getattr(m.result, "threads", 1) or 1) for m in written)
    if settings is not None:
        writeback.store_figures(settings, written, summary.seconds, job.color_range, job.options.measure)
    return summary


def compute_objects(context, objects=None, options=None, progress=None, settings=None):
    """Compute and write the roughness of ``objects`` (default: the
    operator's targets) synchronously; return a :class:`Summary`.

    ``options`` default to the Scene's settings, and the run's figures are
    stored there.  ``progress(fraction, stage)`` returning a falsy value
    other than ``None`` cancels: then no mesh is changed.
    """
    if settings is None:
        settings = context.scene.roughness
    job, summary = start_job(context, objects, options, progress, settings)
    return apply_results(context, job, summary, settings)
