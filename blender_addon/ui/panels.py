"""The "Roughness" tab of the 3D view's sidebar (N panel).

Drawing only reads settings and the figures the operator stored: it never
computes anything, so it stays cheap on any mesh.
"""

import sys

import bpy
from bpy.types import Panel

from ..operators.classify import MESH_OT_roughness_classify
from ..operators.compute import MESH_OT_roughness_compute
from ..operators.demo import MESH_OT_roughness_masking_demo, format_hausdorff
from ..operators.masking import MESH_OT_roughness_masking_noise


class RoughnessPanelMixin:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Roughness"

    @classmethod
    def poll(cls, context):
        return context.mode in {'OBJECT', 'EDIT_MESH'}


def _length_text(context, value):
    """``value`` (scene units) as Blender would show a length."""
    unit = context.scene.unit_settings
    try:
        if unit.system != 'NONE':
            return bpy.utils.units.to_string(
                unit.system, 'LENGTH', value * unit.scale_length, precision=3)
    except (AttributeError, TypeError, ValueError):
        pass
    return "%.4g" % value


class VIEW3D_PT_roughness(RoughnessPanelMixin, Panel):
    bl_label = "Roughness"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.roughness

        col = layout.column()
        col.prop(settings, "epsilon_percent", text="Epsilon")
        obj = context.active_object
        if obj is not None and obj.type == 'MESH':
            # obj.dimensions is the bounding box Blender already keeps: cheap.
            side = max(obj.dimensions)
            row = col.row()
            row.alignment = 'RIGHT'
            row.label(text="= %s on %s" % (
                _length_text(context, side * settings.epsilon_percent / 100.0), obj.name))
        col.prop(settings, "use_modifiers")

        layout.separator()
        layout.operator(MESH_OT_roughness_compute.bl_idname, icon='MOD_NOISE')

        if not settings.has_result:
            return
        box = layout.box()
        col = box.column(align=True)
        # Short lines: the sidebar is narrow by default and cuts long labels.
        col.label(text="%d object%s, %s vertices" % (
            settings.last_objects, "" if settings.last_objects == 1 else "s",
            format(settings.last_vertices, ",")))
        col.label(text="Time: %.2f s" % settings.last_seconds)
        col.label(text="Range: %.4g - %.4g" % (settings.last_min, settings.last_max))
        if settings.last_rough_share >= 0.0:
            col.label(text="Rough cluster: %.1f%%" % (100.0 * settings.last_rough_share))
        else:
            col.label(text="Rough cluster: not available")
        col.label(text="Mean edge: %.2f%%" % settings.last_mean_edge_percent)
        if settings.last_mean_edge_percent > settings.last_epsilon_percent > 0.0:
            row = col.row()
            row.alert = True
            row.label(text="Edges longer than ε", icon='ERROR')
            row = col.row()
            row.alert = True
            row.label(text="Subdivide, or raise ε")


class VIEW3D_PT_roughness_advanced(RoughnessPanelMixin, Panel):
    bl_label = "Advanced"
    bl_parent_id = "VIEW3D_PT_roughness"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.roughness

        col = layout.column()
        col.prop(settings, "curvature_radius_percent", text="Curvature Radius")
        col.prop(settings, "iterations", text="Iterations")
        if sys.platform.startswith("linux"):
            col.prop(settings, "use_workers", text="Worker Processes")

        layout.separator()
        col = layout.column()
        col.prop(settings, "color_range_mode", text="Colour Range")
        sub = col.column(align=True)
        sub.enabled = settings.color_range_mode == 'FIXED'
        sub.prop(settings, "color_min", text="Min")
        sub.prop(settings, "color_max", text="Max")
        if settings.has_result:
            row = col.row()
            row.alignment = 'RIGHT'
            row.label(text="Last colours: %.4g - %.4g"
                      % (settings.last_color_min, settings.last_color_max))


_TARGET_TEXT = {"ROUGH": "rough cluster", "SMOOTH": "smooth cluster", "ALL": "all vertices"}


class VIEW3D_PT_roughness_masking(RoughnessPanelMixin, Panel):
    """Paper §6: classify, put noise on one cluster, compare (Figure 7)."""

    bl_label = "Visual Masking"
    bl_parent_id = "VIEW3D_PT_roughness"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.roughness

        layout.operator(MESH_OT_roughness_classify.bl_idname, icon='GROUP_VERTEX')
        if settings.has_classes:
            n = max(settings.last_rough_count + settings.last_smooth_count, 1)
            col = layout.box().column(align=True)
            col.label(text=settings.last_classes_object)
            col.label(text="Rough: %s (%.1f%%)" % (
                format(settings.last_rough_count, ","), 100.0 * settings.last_rough_count / n))
            col.label(text="Smooth: %s" % format(settings.last_smooth_count, ","))

        layout.separator()
        col = layout.column()
        col.prop(settings, "masking_target", text="Cluster")
        col.prop(settings, "masking_amplitude_percent", text="Amplitude")
        col.prop(settings, "masking_seed", text="Seed")
        col.prop(settings, "masking_selection", text="Vertices")
        col.prop(settings, "masking_output", text="Output")
        col.prop(settings, "masking_measure", text="Measure Distortion")
        layout.operator(MESH_OT_roughness_masking_noise.bl_idname, icon='RNDCURVE')

        if settings.has_masking:
            box = layout.box()
            col = box.column(align=True)
            col.label(text="%s: noise on the %s" % (
                settings.last_masking_object,
                _TARGET_TEXT.get(settings.last_masking_target, settings.last_masking_target)))
            col.label(text="%s vertices moved" % format(settings.last_masking_moved, ","))
            col.label(text="Noise %s%.3g%%, %.2f s" % (
                "\u00b1", settings.last_masking_amplitude_percent, settings.last_masking_seconds))
            if settings.last_masking_measured:
                col.label(text="Hausdorff mean / box: %s" % format_hausdorff(settings.last_hausdorff_relative))
                col.label(text="MSDM2: %.3f" % settings.last_msdm2)
            else:
                col.label(text="Distortion not measured")

        layout.separator()
        col = layout.column()
        col.prop(settings, "demo_variant", text="Demo")
        layout.operator(MESH_OT_roughness_masking_demo.bl_idname, icon='SCENE_DATA')
        if settings.has_demo:
            box = layout.box()
            col = box.column(align=True)
            col.label(text="Scene: %s" % settings.last_demo_scene)
            col.label(text="Noise on smooth:")
            col.label(text="  Hausdorff %s, MSDM2 %.3f" % (
                format_hausdorff(settings.last_demo_hausdorff_smooth), settings.last_demo_msdm2_smooth))
            col.label(text="Noise on rough:")
            col.label(text="  Hausdorff %s, MSDM2 %.3f" % (
                format_hausdorff(settings.last_demo_hausdorff_rough), settings.last_demo_msdm2_rough))


classes = (VIEW3D_PT_roughness, VIEW3D_PT_roughness_advanced, VIEW3D_PT_roughness_masking)
