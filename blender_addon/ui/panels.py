"""The "Roughness" tab of the 3D view's sidebar (N panel).

Drawing only reads settings and the figures the operator stored: it never
computes anything, so it stays cheap on any mesh.
"""

import bpy
from bpy.types import Panel

from ..operators.compute import MESH_OT_roughness_compute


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
        col.label(text="Last run: %d object%s, %s vertices, %.2f s" % (
            settings.last_objects, "" if settings.last_objects == 1 else "s",
            format(settings.last_vertices, ","), settings.last_seconds))
        col.label(text="Range: %.4g - %.4g" % (settings.last_min, settings.last_max))
        if settings.last_rough_share >= 0.0:
            col.label(text="Rough cluster: %.1f%% of the vertices"
                      % (100.0 * settings.last_rough_share))
        else:
            col.label(text="Rough cluster: not available")
        col.label(text="Mean edge: %.2f%% of the box" % settings.last_mean_edge_percent)
        if settings.last_mean_edge_percent > settings.last_epsilon_percent > 0.0:
            row = col.row()
            row.alert = True
            row.label(text="Edges longer than epsilon: coarse mesh", icon='ERROR')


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


classes = (VIEW3D_PT_roughness, VIEW3D_PT_roughness_advanced)
