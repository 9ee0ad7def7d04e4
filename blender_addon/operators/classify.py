"""Classify Rough / Smooth: ``mesh.roughness_classify`` (paper §6, spec §5).

The work is :mod:`..tasks.clusters`'s: the roughness is reused when fresh
(its fingerprint matches), computed first when missing or stale; then the
vertex groups ``rough`` and ``smooth`` and the ``roughness_classes`` colours.
"""

import bpy

from .. import bridge
from ..tasks import clusters
from ..tasks.compute import target_objects
from ..viewport import show_in_viewport
from .base import RoughnessOperator


class MESH_OT_roughness_classify(RoughnessOperator, bpy.types.Operator):
    """Split the vertices into a rough and a smooth cluster (exact 2-means on the \
roughness, computed first if missing or stale): vertex groups 'rough' and 'smooth', \
colours green and blue"""

    bl_idname = "mesh.roughness_classify"
    bl_label = "Classify Rough / Smooth"

    def execute(self, context):
        settings = context.scene.roughness
        done = 0
        objects = [o for o in target_objects(context) if o.type == "MESH"]
        seen = set()
        last = None
        for obj in objects:
            if obj.data.name_full in seen:
                continue
            seen.add(obj.data.name_full)
            try:
                state, classes = clusters.classify_object(context, obj, settings=settings)
            except (clusters.MaskingError, bridge.BridgeError) as exc:
                self.report({"WARNING"} if len(objects) > 1 else {"ERROR"}, str(exc))
                continue
            for note in state.notes:
                self.report({"INFO"}, note)
            if not classes.split:
                self.report(
                    {"WARNING"},
                    "%s: the roughness is constant, so there is no rough cluster: every vertex is smooth" % obj.name,
                )
            clusters.store_classes(settings, obj, classes)
            last = (obj, classes, state.computed)
            done += 1
        if not done:
            return {"CANCELLED"}
        show_in_viewport(context)
        self.report(
            {"INFO"},
            "Classes: "
            + clusters.classes_message(*last)
            + ("" if done == 1 else " (and %d more objects)" % (done - 1)),
        )
        return {"FINISHED"}


classes = (MESH_OT_roughness_classify,)
register, unregister = bpy.utils.register_classes_factory(classes)
