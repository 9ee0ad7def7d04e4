"""Masking Noise: ``mesh.roughness_masking_noise`` (paper §6, spec §5-6).

The work is :mod:`..tasks.noise`'s; the operator's properties default to the
Scene's masking settings when it is called from the panel or F3.
"""

import bpy

from .. import properties
from ..tasks import noise
from ..viewport import show_in_viewport
from .base import ActiveMeshOperator, FromSceneSettings


class MESH_OT_roughness_masking_noise(FromSceneSettings, ActiveMeshOperator, bpy.types.Operator):
    """Put uniform noise on the rough (or smooth) cluster of the active mesh and \
measure the distortion against the original (Hausdorff mean distance, MSDM2)"""

    bl_idname = "mesh.roughness_masking_noise"
    bl_label = "Masking Noise"

    # The Scene's masking settings, defined once in ..properties.
    target: properties.masking_target_property()
    amplitude_percent: properties.masking_amplitude_property()
    seed: properties.masking_seed_property()
    selection: properties.masking_selection_property()
    output: properties.masking_output_property()
    measure: properties.masking_measure_property()

    SETTINGS = noise.MASKING_SETTINGS

    def execute(self, context):
        settings = context.scene.roughness
        options = noise.NoiseOptions(**{name: getattr(self, name) for name, _ in self.SETTINGS})
        result = self.attempt(noise.apply_masking_noise, context, context.active_object, options, settings=settings)
        if result is None:
            return {"CANCELLED"}
        noise.store_result(settings, result)
        if result.output == "NEW_OBJECT":
            new = bpy.data.objects[result.object_name]
            # A rerun removed the earlier copy: until the view layer is
            # updated, its base is still listed, and touching it can crash.
            context.view_layer.update()
            for o in context.view_layer.objects:
                if o is not None:
                    o.select_set(False)
            if new.name in context.view_layer.objects:
                new.select_set(True)
                context.view_layer.objects.active = new
        show_in_viewport(context)
        self.report({"INFO"}, result.message())
        return {"FINISHED"}


classes = (MESH_OT_roughness_masking_noise,)
register, unregister = bpy.utils.register_classes_factory(classes)
