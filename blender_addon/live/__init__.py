"""Live roughness: the map follows epsilon, the curvature radius and the
iterations while they change (the Roughness panel's Live toggle).

Three actors, so that the interface never waits for the computation:

- The settings' ``update=`` callbacks (:func:`settings_changed`) run at every
  step of a slider's drag. They only note the change and start the poller;
  they never read the mesh.
- The poller (:func:`_poll`, a ``bpy.app.timers`` function, main thread)
  reads the active object's arrays once per change, hands them to that
  object's worker, and writes the newest finished map through
  :mod:`..tasks.writeback`, as Compute Roughness does (the colours, the
  fingerprint and the rough count are made in the worker). That is all it
  does on the main thread.
- One worker thread per object (:mod:`.worker`) runs the core on the newest
  request; a newer request cancels the running one, and a result that is not
  the newest is dropped, never written.

Undo: the slider's change is the undo step Blender pushes for any property;
the writes here push none (a timer writing data pushes nothing). After an
undo or redo the map may belong to another value than the restored one: the
undo handlers ask for a live update, which compares the stored fingerprint
with the restored settings and recomputes only when they differ.

Above :data:`LIVE_VERTEX_LIMIT` vertices a map takes longer than a drag step,
so Live waits until the value has stopped changing for
:data:`SETTLE_SECONDS` (the slider released, or held still) and computes
once. Python sees no mouse release, so "stopped changing" stands for it.
"""

import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import bpy
from bpy.app.handlers import persistent

from .. import bridge, viewport
from ..tasks import writeback
from ..tasks.compute import ComputeOptions
from . import worker as workers
from .worker import Request, Worker

#: Above this many vertices Live computes once the value stops changing
#: (benchmarks/bench_live.py: Armadillo's 40K vertices take ~0.2 s from the
#: last change to the written map with the kernel on two threads, the
#: dragon's 438K several seconds; 150K is about a second).
LIVE_VERTEX_LIMIT = 150_000
#: Seconds without a change after which a large mesh is computed.
SETTLE_SECONDS = 0.3
#: Seconds between two polls while a request waits or a computation runs.
POLL_INTERVAL = 0.02
#: Seconds between two polls while Live waits for Edit mode to end.
PAUSED_INTERVAL = 0.25
#: Writes kept in ``status.writes`` (for tests and scripts).
WRITES_KEPT = 100


@dataclass
class Status:
    """What the panel shows; written on the main thread only."""

    running: bool = False
    object_name: str = ""
    started_at: float = 0.0
    last_seconds: float = 0.0  # compute time of the last written map
    last_latency: float = 0.0  # from the last change to the written map
    message: str = ""  # why Live waits or did not write
    cancelled: int = 0  # computations replaced while they ran
    longest_poll: float = 0.0  # the main thread's longest stay in the poller, seconds
    #: Every map written (object, epsilon, iterations, rho): the tests read it.
    writes: List[tuple] = field(default_factory=list)


status = Status()


_workers: Dict[str, Worker] = {}


#: When the settings last changed and nothing read them yet (None: nothing to do).
_changed_at: Optional[float] = None
_paused = False


# ---------------------------------------------------------------------------
# The main thread: changes, reads, writes


def settings_changed(settings=None, context=None):
    """The ``update=`` callback of the live settings: note the change, start the poller."""
    global _changed_at
    scene = bpy.context.scene if context is None else context.scene
    if scene is None or not scene.roughness.live:
        return
    _changed_at = time.perf_counter()
    _ensure_polling()


def live_toggled(settings, context):
    if settings.live:
        status.message = ""
        viewport.show_in_viewport(context)
        settings_changed(settings, context)
    else:
        cancel_all()


def _ensure_polling():
    if not bpy.app.timers.is_registered(_poll):
        bpy.app.timers.register(_poll, first_interval=0.0)


def _worker(name):
    worker = _workers.get(name)
    if worker is None:
        worker = _workers[name] = Worker(name)
    return worker


def _read_request(context, settings, now):
    """The request of the active object, or None with ``status.message`` saying why."""
    global _paused
    _paused = False
    obj = context.view_layer.objects.active if context.view_layer else None
    if obj is None or obj.type != "MESH":
        status.message = "Live: no active mesh"
        return None
    if not bridge.is_editable(obj):
        status.message = "Live: %s is linked, cannot be written" % obj.name
        return None
    if obj.mode == "EDIT":
        # Writing needs Object mode, and leaving Edit mode from a timer would
        # cut the user's edit undo history: wait for the user to leave it.
        _paused = True
        status.message = "Live paused in Edit mode"
        return None
    options = ComputeOptions.from_settings(settings)
    depsgraph = context.evaluated_depsgraph_get() if options.use_modifiers else None
    try:
        vertices, faces = bridge.mesh_arrays(obj, depsgraph, options.use_modifiers)
    except bridge.BridgeError as exc:
        status.message = str(exc)
        return None
    if len(faces) == 0:
        status.message = "Live: %s has no faces" % obj.name
        return None
    status.message = ""
    stored = str(obj.data.get(writeback.FINGERPRINT_PROPERTY, ""))
    return Request(obj.name, obj.data.name_full, vertices, faces, options, stored, now)


def _large(context):
    obj = context.view_layer.objects.active if context.view_layer else None
    return obj is not None and obj.type == "MESH" and len(obj.data.vertices) > LIVE_VERTEX_LIMIT


def _write(context, outcome):
    request = outcome.request
    obj = bpy.data.objects.get(request.object_name)
    if obj is None or obj.type != "MESH" or obj.data.name_full != request.mesh_name:
        status.message = "Live: %s was deleted meanwhile, nothing written" % request.object_name
        return
    if obj.mode == "EDIT":
        status.message = "Live paused in Edit mode"
        return
    if outcome.fresh:
        return
    if outcome.error is not None:
        status.message = "%s: %s" % (request.object_name, outcome.error)
        return
    prepared = outcome.prepared
    try:
        writeback.write_map(obj, prepared)
    except bridge.BridgeError as exc:  # the vertex count changed meanwhile
        status.message = str(exc)
        return
    measure = request.options.measure
    writeback.store_figures(context.scene.roughness, [prepared], outcome.seconds, outcome.color_range, measure)
    status.writes.append((request.object_name, measure.epsilon, measure.iterations, measure.curvature_radius))
    del status.writes[:-WRITES_KEPT]  # a session of scrubbing must not grow it forever
    status.last_seconds = outcome.seconds
    status.last_latency = time.perf_counter() - request.requested_at


def _poll():
    """The timer: submit the newest change, write the newest finished map."""
    t0 = time.perf_counter()
    try:
        return _poll_once()
    finally:
        status.longest_poll = max(status.longest_poll, time.perf_counter() - t0)


def _poll_once():
    global _changed_at
    context = bpy.context
    scene = context.scene
    try:
        settings = scene.roughness
    except AttributeError:  # unregistered meanwhile
        return None
    now = time.perf_counter()
    if not settings.live:
        cancel_all()
        _changed_at = None
        return None
    if _paused and _changed_at is None:
        obj = context.view_layer.objects.active if context.view_layer else None
        if obj is None or obj.mode != "EDIT":
            _changed_at = now  # Edit mode is over: the map is read again
    if _changed_at is not None and (now - _changed_at >= SETTLE_SECONDS or not _large(context)):
        # A change (or several since the last poll) is read once, as the newest.
        changed_at, _changed_at = _changed_at, None
        request = _read_request(context, settings, changed_at)
        for name, worker in _workers.items():
            if request is None or name != request.object_name:
                worker.cancel()  # Live follows the active object only
        if request is not None:
            _worker(request.object_name).submit(request)
    elif _changed_at is not None and _large(context):
        status.message = "Large mesh: computes when the value stops changing"

    for name, worker in list(_workers.items()):
        outcome = worker.take_outcome()
        if outcome is not None:
            _write(context, outcome)
        elif name not in bpy.data.objects and not worker.busy():
            worker.stop()  # the object is gone, and so is what its cache kept
            del _workers[name]

    running = next((w for w in _workers.values() if w.busy()), None)
    was_running = status.running
    status.running = running is not None
    status.cancelled = workers.cancelled_count
    if running is not None:
        if not was_running or status.object_name != running.object_name:
            status.started_at = now
        status.object_name = running.object_name
    if status.running or was_running:
        _redraw(context, force=status.running != was_running)
    if status.running or _changed_at is not None or any(w.outcome is not None for w in _workers.values()):
        return POLL_INTERVAL
    if _paused:
        return PAUSED_INTERVAL
    return None


#: Seconds between two redraws of the sidebar's "computing" time.
REDRAW_INTERVAL = 0.1
_redrawn_at = 0.0


def _redraw(context, force=False):
    """Redraw the panel, at most every :data:`REDRAW_INTERVAL` unless ``force``."""
    global _redrawn_at
    now = time.perf_counter()
    if not force and now - _redrawn_at < REDRAW_INTERVAL:
        return
    _redrawn_at = now
    viewport.redraw_sidebars(context)


def cancel_all():
    for worker in _workers.values():
        worker.cancel()


def clear():
    """Stop every worker and drop their caches (file loaded, add-on disabled)."""
    global _changed_at, _paused
    for worker in _workers.values():
        worker.stop()
    _workers.clear()
    _changed_at = None
    _paused = False
    status.running = False
    status.message = ""


def wait_idle(timeout=60.0):
    """Join what runs (tests and scripts; the interface never calls it)."""
    deadline = time.perf_counter() + timeout
    while any(w.busy() for w in _workers.values()) and time.perf_counter() < deadline:
        time.sleep(0.005)


@persistent
def _on_load(*_args):
    clear()


@persistent
def _on_undo(*_args):
    # The restored map may be another value's: compare and recompute if so.
    cancel_all()
    scene = bpy.context.scene
    if scene is not None and getattr(scene, "roughness", None) is not None and scene.roughness.live:
        settings_changed()


_HANDLERS = (("load_pre", _on_load), ("load_post", _on_load), ("undo_post", _on_undo), ("redo_post", _on_undo))


def register():
    for name, fn in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if fn not in handlers:
            handlers.append(fn)


def unregister():
    for name, fn in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if fn in handlers:
            handlers.remove(fn)
    if bpy.app.timers.is_registered(_poll):
        bpy.app.timers.unregister(_poll)
    clear()
