"""Compute Roughness: ``mesh.roughness_compute``.

The work is :mod:`..tasks.compute`'s; the operator chooses the synchronous
path (``--background``, scripts, small meshes) or the modal one: a thread
runs the core while a timer shows the progress, Esc cancels and nothing is
written until every object is done.
"""

import bpy

from .. import viewport
from ..tasks import compute
from .base import RoughnessOperator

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
    "MIDDLEMOUSE",
    "WHEELUPMOUSE",
    "WHEELDOWNMOUSE",
    "WHEELINMOUSE",
    "WHEELOUTMOUSE",
    "MOUSEMOVE",
    "INBETWEEN_MOUSEMOVE",
    "TRACKPADPAN",
    "TRACKPADZOOM",
    "MOUSEROTATE",
    "MOUSESMARTZOOM",
    "WINDOW_DEACTIVATE",
    "TIMER_REPORT",
}


class MESH_OT_roughness_compute(RoughnessOperator, bpy.types.Operator):
    """Compute the perceptual roughness map (Lavoué 2007) of the selected meshes, \
store it as the 'roughness' attribute and show it as colours"""

    bl_idname = "mesh.roughness_compute"
    bl_label = "Compute Roughness"
    poll_target = "any"

    # -- the synchronous path ------------------------------------------------

    def execute(self, context):
        summary = compute.compute_objects(context)
        return self._finish(context, summary)

    def _finish(self, context, summary):
        for name, reason in summary.skipped:
            self.report({"WARNING"}, "Skipped %s: %s" % (name, reason))
        for name, message in summary.failed:
            self.report(
                {"ERROR"} if not summary.done else {"WARNING"},
                message if message.startswith(name) else "%s: %s" % (name, message),
            )
        for warning in summary.warnings:
            self.report({"WARNING"}, warning)
        if summary.cancelled:
            self.report({"WARNING"}, summary.message())
            return {"CANCELLED"}
        if not summary.done:
            if not summary.failed:
                self.report({"ERROR"}, "No mesh object to compute: select mesh objects")
            return {"CANCELLED"}
        viewport.show_in_viewport(context, getattr(self, "_area", None))
        viewport.redraw_all(context)
        self.report({"INFO"}, summary.message())
        return {"FINISHED"}

    # -- the interactive path ------------------------------------------------

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        settings = context.scene.roughness
        job, summary = compute.start_job(context, settings=settings, thread_from=SYNC_VERTEX_LIMIT)
        if job.finished:
            return self._finish(context, compute.apply_results(context, job, summary, settings))

        self._summary = summary
        self._job = job
        self._area = context.area
        wm = context.window_manager
        self._timer = wm.event_timer_add(TIMER_INTERVAL, window=context.window)
        wm.progress_begin(0, 1000)
        wm.modal_handler_add(self)
        global active_job
        active_job = job
        self._update_status(context)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel()
        if job.finished:
            self._cleanup(context)
            return self._finish(context, compute.apply_results(context, job, self._summary, context.scene.roughness))
        if event.type == "TIMER":
            self._update_status(context)
        if event.type in _NAVIGATION_EVENTS:
            return {"PASS_THROUGH"}
        return {"RUNNING_MODAL"}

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
            job.current or "starting",
            job.stage.replace("_", " "),
            int(100 * job.fraction),
        )
        if job.cancelling:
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
register, unregister = bpy.utils.register_classes_factory(classes)
