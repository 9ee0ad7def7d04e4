"""Masking Noise: ``mesh.roughness_masking_noise`` (paper §6, spec §5-6).

The work is :mod:`..tasks.noise`'s; the operator's properties default to the
Scene's masking settings when it is called from the panel or F3.
"""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty

from .. import bridge
from ..properties import MASKING_OUTPUTS, MASKING_SELECTIONS, MASKING_TARGETS
from ..tasks import noise as work
from ..tasks.classes import MaskingError
from ..tasks.compute import show_in_viewport
from .base import RoughnessOperator, fill_from_settings


class MESH_OT_roughness_masking_noise(RoughnessOperator, bpy.types.Operator):
    """Put uniform noise on the rough (or smooth) cluster of the active mesh and \
measure the distortion against the original (Hausdorff mean distance, MSDM2)"""

    bl_idname = "mesh.roughness_masking_noise"
    bl_label = "Masking Noise"
    poll_modes = {"OBJECT"}
    poll_target = "active"

    target: EnumProperty(
        name="Cluster", description="Which cluster the noise goes on", items=MASKING_TARGETS, default="ROUGH"
    )
    amplitude_percent: FloatProperty(
        name="Amplitude",
        description="Largest displacement along each axis, as a percentage of the largest "
        "side of the bounding box (the paper: 0.15%)",
        default=0.15,
        min=0.0,
        max=10.0,
        soft_max=2.0,
        step=1,
        precision=3,
        subtype="PERCENTAGE",
    )
    seed: IntProperty(name="Seed", description="Seed of the random noise (and draw)", default=0, min=0)
    selection: EnumProperty(
        name="Vertices", description="Which vertices of the cluster move", items=MASKING_SELECTIONS, default="CLUSTER"
    )
    output: EnumProperty(
        name="Output", description="Where the noisy mesh goes", items=MASKING_OUTPUTS, default="NEW_OBJECT"
    )
    measure: BoolProperty(
        name="Measure", description="Measure the Hausdorff mean distance and MSDM2 against the original", default=True
    )

    #: Operator property -> Scene setting, for :meth:`invoke`.
    SETTINGS = (
        ("target", "masking_target"),
        ("amplitude_percent", "masking_amplitude_percent"),
        ("seed", "masking_seed"),
        ("selection", "masking_selection"),
        ("output", "masking_output"),
        ("measure", "masking_measure"),
    )

    def invoke(self, context, event):
        # From the panel or F3 (a script's call runs execute() directly).
        fill_from_settings(self.properties, context.scene.roughness, self.SETTINGS)
        return self.execute(context)

    def execute(self, context):
        settings = context.scene.roughness
        obj = context.active_object
        options = work.NoiseOptions(
            self.target, self.amplitude_percent, self.seed, self.selection, self.output, self.measure
        )
        try:
            result = work.apply_masking_noise(context, obj, options, settings=settings)
        except (MaskingError, bridge.BridgeError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        for note in result.notes:
            self.report({"INFO"}, note)
        work.store_result(settings, result)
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
