"""Masking Demo: ``mesh.roughness_masking_demo``, the paper's Figure 7 in one click.

The scene is built by :mod:`..tasks.figure`: the classes, the same noise on
the smooth and on the rough cluster with their distortions, labels, camera
and light, in a scene of its own ("Figure 7 - NAME").
"""

import bpy

from .. import bridge, properties
from ..tasks import figure as work
from ..tasks.classes import MaskingError
from ..viewport import show_in_viewport
from .base import RoughnessOperator, fill_from_settings


class MESH_OT_roughness_masking_demo(RoughnessOperator, bpy.types.Operator):
    """Build the paper's Figure 7 from the active mesh in a scene of its own: the \
rough/smooth classes, the same noise on the smooth and on the rough cluster, their \
distortions (Hausdorff mean, MSDM2), labels, camera and light"""

    bl_idname = "mesh.roughness_masking_demo"
    bl_label = "Masking Demo (Figure 7)"
    poll_modes = {"OBJECT"}
    poll_target = "active"

    # The Scene's settings, defined once in ..properties.
    amplitude_percent: properties.masking_amplitude_property()
    seed: properties.masking_seed_property()
    variant: properties.demo_variant_property()

    @classmethod
    def poll(cls, context):
        if not super().poll(context):
            return False
        if context.active_object.get(work.FIGURE_PROPERTY):
            cls.poll_message_set("This object belongs to a figure: use the original")
            return False
        return True

    SETTINGS = (
        ("amplitude_percent", "masking_amplitude_percent"),
        ("seed", "masking_seed"),
        ("variant", "demo_variant"),
    )

    def invoke(self, context, event):
        fill_from_settings(self.properties, context.scene.roughness, self.SETTINGS)
        return self.execute(context)

    def execute(self, context):
        settings = context.scene.roughness
        obj = context.active_object
        try:
            fig = work.build_figure7(context, obj, self.amplitude_percent, self.seed, self.variant, settings=settings)
        except (MaskingError, bridge.BridgeError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        for note in fig.notes:
            self.report({"INFO"}, note)
        work.store_figure(settings, fig)
        scene = bpy.data.scenes[fig.scene_name]
        work.store_figure(scene.roughness, fig)
        window = getattr(context, "window", None)
        if window is not None and not bpy.app.background:
            window.scene = scene
            show_in_viewport(context)
        self.report({"INFO"}, fig.message())
        return {"FINISHED"}


classes = (MESH_OT_roughness_masking_demo,)
register, unregister = bpy.utils.register_classes_factory(classes)
