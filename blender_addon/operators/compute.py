"""Compute Roughness: ``mesh.roughness_compute``.

For every selected mesh object (every object in Edit mode, in Edit mode), the
mesh is read into numpy, the core computes the roughness map, and the map is
written as a float POINT attribute ``roughness`` and a FLOAT_COLOR POINT
attribute ``roughness_color`` (made the active colour).

The work is split in three steps so that cancelling is clean:

1. :func:`prepare_tasks`, on the main thread: choose the objects, read their
   arrays.  Nothing is written.
2. :class:`RoughnessJob`: run the core on the arrays, in a background thread
   (interactive use) or directly (``--background``, scripts, small meshes).
   It never touches ``bpy``.  A cancel stops it; nothing is written.
3. :func:`apply_results`, on the main thread: write all the maps at once,
   only after every object succeeded or failed on its own.

:func:`compute_objects` chains the three synchronously; it is what
``execute()`` and the tests call.
"""

import os
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, List, Optional, Tuple

import bpy
import numpy as np

from .. import bridge
from ..core import ComputationCancelled, RoughnessError, compute_roughness
from ..core.colormap import auto_range, roughness_colors

try:  # the masking module lands separately; the share is optional until then
    from ..core import classify_rough
except ImportError:  # pragma: no cover - depends on the state of the core
    try:
        from ..core.masking import classify_rough
    except ImportError:
        classify_rough = None

#: Below this many vertices in total, invoke() computes synchronously.
SYNC_VERTEX_LIMIT = 20000
#: Seconds between two progress updates of the modal operator.
TIMER_INTERVAL = 0.1

#: The job the modal operator is running, None when idle (for scripts and
#: tests that watch a run from a timer).
active_job = None

#: Events that reach the viewport while the modal operator runs, so that the
#: user can still look around; all others are blocked (no edits, no undo).
_NAVIGATION_EVENTS = {
    'MIDDLEMOUSE', 'WHEELUPMOUSE', 'WHEELDOWNMOUSE', 'WHEELINMOUSE', 'WHEELOUTMOUSE',
    'MOUSEMOVE', 'INBETWEEN_MOUSEMOVE', 'TRACKPADPAN', 'TRACKPADZOOM', 'MOUSEROTATE',
    'MOUSESMARTZOOM', 'WINDOW_DEACTIVATE', 'TIMER_REPORT',
}


# ---------------------------------------------------------------------------
# Step 1: targets and arrays


@dataclass
class Params:
    epsilon: float = 0.01            # fraction of maxdim
    curvature_radius: float = 0.005  # fraction of maxdim
    iterations: int = 5
    use_modifiers: bool = False
    range_mode: str = 'AUTO'
    color_min: float = 0.0
    color_max: float = 1.0
    # Processes for the window searches; None lets the core decide (one
    # inside Blender's user interface, one per core in --background).
    workers: Optional[int] = None

    @classmethod
    def from_settings(cls, settings):
        return cls(
            epsilon=settings.epsilon_percent / 100.0,
            curvature_radius=settings.curvature_radius_percent / 100.0,
            iterations=settings.iterations,
            use_modifiers=settings.use_modifiers,
            range_mode=settings.color_range_mode,
            color_min=settings.color_min,
            color_max=settings.color_max,
            workers=worker_count(settings.use_workers),
        )


def worker_count(use_workers):
    """One process per core when the user asked for it on Linux, else the core's default."""
    if use_workers and sys.platform.startswith("linux"):
        return max(1, min(os.cpu_count() or 1, 8))
    return None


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
    skipped: List[Tuple[str, str]] = field(default_factory=list)   # (name, reason)
    failed: List[Tuple[str, str]] = field(default_factory=list)    # (name, message)
    warnings: List[str] = field(default_factory=list)
    cancelled: bool = False
    vertices: int = 0
    seconds: float = 0.0
    value_range: Tuple[float, float] = (0.0, 0.0)
    color_range: Tuple[float, float] = (0.0, 0.0)
    rough_share: float = -1.0

    def message(self):
        if self.cancelled:
            return "Roughness cancelled: no mesh was changed"
        if not self.done:
            return "Roughness: nothing computed"
        lo, hi = self.value_range
        msg = "Roughness: %d object%s, %s vertices, %.2f s, range %.4g - %.4g" % (
            len(self.done), "" if len(self.done) == 1 else "s",
            format(self.vertices, ","), self.seconds, lo, hi)
        n_bad = len(self.skipped) + len(self.failed)
        if n_bad:
            msg += " (%d skipped, see the Info log)" % n_bad
        return msg


def target_objects(context):
    """The objects the operator acts on: the objects in Edit mode when in
    Edit mode, else the selected objects."""
    if context.mode == 'EDIT_MESH':
        objs = list(getattr(context, "objects_in_mode", None) or [])
        if not objs and context.edit_object is not None:
            objs = [context.edit_object]
        return objs
    return list(getattr(context, "selected_objects", None) or [])


def prepare_tasks(context, objects, params, summary):
    """Read the arrays of the usable mesh objects among ``objects``.

    Non-mesh objects, linked objects and meshes already taken by another
    selected object go to ``summary.skipped``; unreadable ones (modifiers
    that change the vertex count) to ``summary.failed``.
    """
    tasks = []
    seen_meshes = {}
    depsgraph = context.evaluated_depsgraph_get() if params.use_modifiers else None
    for obj in objects:
        if obj.type != 'MESH':
            summary.skipped.append((obj.name, "not a mesh (%s)" % obj.type.lower()))
            continue
        if not bridge.is_editable(obj):
            summary.skipped.append((obj.name, "linked from a library, cannot be edited"))
            continue
        key = obj.data.name_full
        if key in seen_meshes:
            summary.skipped.append(
                (obj.name, "shares its mesh with %s, done once" % seen_meshes[key]))
            continue
        seen_meshes[key] = obj.name
        try:
            vertices, faces = bridge.mesh_arrays(obj, depsgraph, params.use_modifiers)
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
    thread (:meth:`start`).  Touches no ``bpy`` data, so it is thread safe.

    ``progress(fraction, stage)`` may be given; returning ``False`` from it
    cancels, like :meth:`cancel`.
    """

    def __init__(self, tasks, params, progress=None):
        self.tasks = tasks
        self.params = params
        self.external_progress = progress
        self.fraction = 0.0
        self.stage = ""
        self.current = ""
        self.cancelled = False
        self.finished = False
        self.seconds = 0.0
        self.exception = None  # unexpected errors, re-raised on the main thread
        self._cancel_requested = False
        self._thread = None
        total = sum(t.n_vertices for t in tasks) or 1
        self._weights = [t.n_vertices / total for t in tasks]

    def cancel(self):
        self._cancel_requested = True

    def _make_progress(self, index):
        offset = sum(self._weights[:index])
        weight = self._weights[index]

        def progress(fraction, stage):
            self.fraction = min(1.0, offset + weight * float(fraction))
            self.stage = stage
            if self.external_progress is not None:
                if self.external_progress(self.fraction, stage) is False:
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
                        task.vertices, task.faces,
                        epsilon=self.params.epsilon,
                        curvature_radius=self.params.curvature_radius,
                        iterations=self.params.iterations,
                        absolute=False,
                        progress=self._make_progress(i),
                        workers=self.params.workers,
                    )
                except RoughnessError as exc:
                    task.error = str(exc)
            self.fraction = 1.0
        except ComputationCancelled:
            self.cancelled = True
        except Exception as exc:  # noqa: BLE001 - handed to the main thread
            self.exception = exc
        finally:
            self.seconds = time.perf_counter() - t0
            self.finished = True

    def start(self):
        self._thread = threading.Thread(target=self.run, name="roughness", daemon=True)
        self._thread.start()

    def join(self, timeout=None):
        if self._thread is not None:
            self._thread.join(timeout)


# ---------------------------------------------------------------------------
# Step 3: writing


def _rough_share(values):
    if classify_rough is None:
        return None
    try:
        mask = np.asarray(classify_rough(values), dtype=bool)
    except Exception:  # noqa: BLE001 - the share is informative only
        return None
    return int(mask.sum())


def _write_all(good, params, color_range, summary):
    n_rough = 0
    share_known = True
    max_mean_edge = 0.0
    for task in good:
        obj = bpy.data.objects.get(task.object_name)
        if obj is None:
            summary.failed.append((task.object_name, "the object was deleted meanwhile"))
            continue
        values = task.result.roughness
        colors, _ = roughness_colors(values, color_range[0], color_range[1], linear=True)
        try:
            bridge.write_roughness(obj, values, colors)
        except bridge.BridgeError as exc:
            summary.failed.append((task.object_name, str(exc)))
            continue
        summary.done.append(task.object_name)
        summary.vertices += task.n_vertices
        k = _rough_share(values)
        if k is None:
            share_known = False
        else:
            n_rough += k
        res = task.result
        max_mean_edge = max(max_mean_edge, res.mean_edge_length)
        if res.mean_edge_length > params.epsilon:
            summary.warnings.append(
                "%s: the mean edge (%.2f%% of the box) is longer than epsilon (%.2f%%): "
                "the map measures the tessellation as much as the surface; raise "
                "epsilon or subdivide" % (task.object_name, 100 * res.mean_edge_length,
                                          100 * params.epsilon))
    return max_mean_edge, n_rough, share_known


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
    params = job.params
    good = []
    for task in job.tasks:
        if task.error is not None:
            summary.failed.append((task.object_name, task.error))
        elif task.result is not None:
            good.append(task)
    if not good:
        return summary

    all_values = np.concatenate([t.result.roughness for t in good])
    if params.range_mode == 'FIXED':
        color_range = (float(params.color_min), float(params.color_max))
    else:
        color_range = auto_range(all_values)

    with bridge.object_mode(context):
        max_mean_edge, n_rough, share_known = _write_all(good, params, color_range, summary)

    if summary.done:
        done_values = np.concatenate(
            [t.result.roughness for t in good if t.object_name in summary.done])
        summary.value_range = (float(done_values.min()), float(done_values.max()))
        summary.color_range = (float(color_range[0]), float(color_range[1]))
        if share_known and summary.vertices:
            summary.rough_share = n_rough / summary.vertices

    if settings is not None and summary.done:
        settings.has_result = True
        settings.last_objects = len(summary.done)
        settings.last_vertices = summary.vertices
        settings.last_seconds = summary.seconds
        settings.last_min, settings.last_max = summary.value_range
        settings.last_color_min, settings.last_color_max = summary.color_range
        settings.last_rough_share = summary.rough_share
        settings.last_mean_edge_percent = 100.0 * max_mean_edge
        settings.last_epsilon_percent = 100.0 * params.epsilon
        settings.last_object_names = ", ".join(summary.done)[:200]
    return summary


def compute_objects(context, objects=None, params=None, progress=None, settings=None):
    """Compute and write the roughness of ``objects`` (default: the
    operator's targets) synchronously; return a :class:`Summary`.

    ``params`` default to the Scene's settings, and the run's figures are
    stored there.  ``progress(fraction, stage)`` returning ``False`` cancels:
    then no mesh is changed.
    """
    if settings is None:
        settings = context.scene.roughness
    if params is None:
        params = Params.from_settings(settings)
    if objects is None:
        objects = target_objects(context)
    summary = Summary()
    t0 = time.perf_counter()
    tasks = prepare_tasks(context, objects, params, summary)
    summary.seconds = time.perf_counter() - t0
    job = RoughnessJob(tasks, params, progress)
    job.run()
    return apply_results(context, job, summary, settings)


# ---------------------------------------------------------------------------
# The viewport


def show_in_viewport(context, area=None):
    """Switch the 3D view the operator was called from (``area``, default
    the context's) to Solid shading in Attribute colour mode.  Does nothing
    in background mode."""
    if bpy.app.background:
        return
    if area is None:
        area = getattr(context, "area", None)
    try:
        if area is None or area.type != 'VIEW_3D':
            return
        shading = area.spaces.active.shading
        if shading.type != 'SOLID':
            shading.type = 'SOLID'
        shading.color_type = 'VERTEX'
        area.tag_redraw()
    except ReferenceError:  # the area was closed meanwhile
        pass


def _redraw_all(context):
    screen = getattr(context, "screen", None)
    if screen is None:
        return
    for area in screen.areas:
        if area.type in {'VIEW_3D', 'PROPERTIES'}:
            area.tag_redraw()


# ---------------------------------------------------------------------------
# The operator


class MESH_OT_roughness_compute(bpy.types.Operator):
    """Compute the perceptual roughness map (Lavoué 2007) of the selected meshes, \
store it as the 'roughness' attribute and show it as colours"""

    bl_idname = "mesh.roughness_compute"
    bl_label = "Compute Roughness"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if context.mode not in {'OBJECT', 'EDIT_MESH'}:
            cls.poll_message_set("Works in Object mode and in mesh Edit mode")
            return False
        if context.mode == 'OBJECT' and not context.selected_objects:
            cls.poll_message_set("Select one or more mesh objects")
            return False
        return True

    # -- the synchronous path ------------------------------------------------

    def execute(self, context):
        summary = compute_objects(context)
        return self._finish(context, summary)

    def _finish(self, context, summary):
        for name, reason in summary.skipped:
            self.report({'WARNING'}, "Skipped %s: %s" % (name, reason))
        for name, message in summary.failed:
            self.report({'ERROR'} if not summary.done else {'WARNING'}, message
                        if message.startswith(name) else "%s: %s" % (name, message))
        for warning in summary.warnings:
            self.report({'WARNING'}, warning)
        if summary.cancelled:
            self.report({'WARNING'}, summary.message())
            return {'CANCELLED'}
        if not summary.done:
            if not summary.failed:
                self.report({'ERROR'}, "No mesh object to compute: select mesh objects")
            return {'CANCELLED'}
        show_in_viewport(context, getattr(self, "_area", None))
        _redraw_all(context)
        self.report({'INFO'}, summary.message())
        return {'FINISHED'}

    # -- the interactive path ------------------------------------------------

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        settings = context.scene.roughness
        params = Params.from_settings(settings)
        summary = Summary()
        tasks = prepare_tasks(context, target_objects(context), params, summary)
        total = sum(t.n_vertices for t in tasks)
        job = RoughnessJob(tasks, params)
        if total < SYNC_VERTEX_LIMIT:
            job.run()
            return self._finish(context, apply_results(context, job, summary, settings))

        self._summary = summary
        self._job = job
        self._area = context.area
        wm = context.window_manager
        self._timer = wm.event_timer_add(TIMER_INTERVAL, window=context.window)
        wm.progress_begin(0, 1000)
        wm.modal_handler_add(self)
        global active_job
        active_job = job
        job.start()
        self._update_status(context)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        job = self._job
        if event.type == 'ESC' and event.value == 'PRESS':
            job.cancel()
        if job.finished:
            self._cleanup(context)
            return self._finish(
                context, apply_results(context, job, self._summary, context.scene.roughness))
        if event.type == 'TIMER':
            self._update_status(context)
        if event.type in _NAVIGATION_EVENTS:
            return {'PASS_THROUGH'}
        return {'RUNNING_MODAL'}

    def cancel(self, context):
        # Blender ends the operator (window closed, file loaded): stop the thread.
        job = getattr(self, "_job", None)
        if job is not None:
            job.cancel()
            job.join(5.0)
            self._cleanup(context)

    def _update_status(self, context):
        job = self._job
        context.window_manager.progress_update(int(1000 * job.fraction))
        text = "Roughness: %s, %s %d%%  (Esc to cancel)" % (
            job.current or "starting", job.stage.replace("_", " "), int(100 * job.fraction))
        if job._cancel_requested:
            text = "Roughness: cancelling..."
        workspace = getattr(context, "workspace", None)
        if workspace is not None:
            workspace.status_text_set(text)
        area = self._area
        try:
            if area is not None:
                area.header_text_set(text)
        except ReferenceError:
            self._area = None

    def _cleanup(self, context):
        global active_job
        active_job = None
        wm = context.window_manager
        if getattr(self, "_timer", None) is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        workspace = getattr(context, "workspace", None)
        if workspace is not None:
            workspace.status_text_set(None)
        try:
            if self._area is not None:
                self._area.header_text_set(None)
        except ReferenceError:
            pass


classes = (MESH_OT_roughness_compute,)
