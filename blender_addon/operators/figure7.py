"""Masking Demo: ``mesh.roughness_masking_demo``, the paper's Figure 7 in one click.

The scene is built by :mod:`..tasks.figure`: the classes, the same noise on
the smooth and on the rough cluster with their distortions, labels, camera
and light, in a scene of its own ("Figure 7 - NAME").
"""

import bpy

from .. import properties
from ..tasks import figure
from ..viewport import show_in_viewport
from .base import ActiveMeshOperator, FromSceneSettings


class MESH_OT_roughness_masking_demo(FromSceneSettings, ActiveMeshOperator, bpy.types.Operator):
    """Build the paper's Figure 7 from the active mesh in a scene of its own: the \
rough/smooth classes, the same noise on the smooth and on the rough cluster, their \
distortions (Hausdorff mean, MSDM2), labels, camera and light"""

    bl_idname = "mesh.roughness_masking_demo"
    bl_label = "Masking Demo (Figure 7)"

    # The Scene's settings, defined once in ..properties.
    amplitude_percent: properties.masking_amplitude_property()
    seed: properties.masking_seed_property()
    variant: properties.demo_variant_property()

    @classmethod
    def poll(cls, context):
        if not super().poll(context):
            return False
        if context.active_object.get(figure.FIGURE_PROPERTY):
            cls.poll_message_set("This object belongs to a figure: use the original")
            return False
        return True

    SETTINGS = (
        ("amplitude_percent", "masking_amplitude_percent"),
        ("seed", "masking_seed"),
        ("variant", "demo_variant"),
    )

    def execute(self, context):
        settings = context.scene.roughness
        fig = self.attempt(
            figure.build_figure7,
            context,
            context.active_object,
            self.amplitude_percent,
            self.seed,
            self.variant,
            settings=settings,
        )
        if fig is None:
            return {"CANCELLED"}
        figure.store_figure(settings, fig)
        scene = bpy.data.scenes[fig.scene_name]
        figure.store_figure(scene.roughness, fig)
        window = getattr(context, "window", None)
        if window is not None and not bpy.app.background:
            window.scene = scene
            show_in_viewport(context)
        self.report({"INFO"}, fig.message())
        return {"FINISHED"}


classes = (MESH_OT_roughness_masking_demo,)
register, unregister = bpy.utils.register_classes_factory(classes)
