"""The "Roughness" tab of the 3D view's sidebar (N panel).

Drawing only reads settings and the figures the operator stored: it never
computes anything, so it stays cheap on any mesh.
"""

import time

import bpy
from bpy.types import Panel

from ..core.coarse import panel_lines
from ..operators.classify import MESH_OT_roughness_classify
from ..operators.compute import MESH_OT_roughness_compute
from ..operators.figure7 import MESH_OT_roughness_masking_demo
from ..operators.masking import MESH_OT_roughness_masking_noise
from ..tasks.figure import format_hausdorff
from ..tasks.writeback import stale_reason


class RoughnessPanelMixin:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Roughness"

    @classmethod
    def poll(cls, context):
        return context.mode in {"OBJECT", "EDIT_MESH"}


def _settings_layout(layout, context):
    """``layout`` set for settings (labels left, no keyframe dots), and the Scene's settings."""
    layout.use_property_split = True
    layout.use_property_decorate = False
    return layout, context.scene.roughness


def _length_text(context, value):
    """``value`` (scene units) as Blender would show a length."""
    unit = context.scene.unit_settings
    try:
        if unit.system != "NONE":
            return bpy.utils.units.to_string(unit.system, "LENGTH", value * unit.scale_length, precision=3)
    except (AttributeError, TypeError, ValueError):
        pass
    return "%.4g" % value


class VIEW3D_PT_roughness(RoughnessPanelMixin, Panel):
    bl_label = "Roughness"

    def draw(self, context):
        layout, settings = _settings_layout(self.layout, context)

        col = layout.column()
        col.prop(settings, "epsilon_percent", text="Epsilon")
        obj = context.active_object
        if obj is not None and obj.type == "MESH":
            # obj.dimensions is the bounding box Blender already keeps: cheap.
            side = max(obj.dimensions)
            row = col.row()
            row.alignment = "RIGHT"
            text = "= %s on %s" % (_length_text(context, side * settings.epsilon_percent / 100.0), obj.name)
            if len(text) > 24:  # a long object name goes on a line of its own, uncut
                row.label(text=text[: text.index(" on ")])
                row = col.row()
                row.alignment = "RIGHT"
                text = text[text.index(" on ") + 1 :]
            row.label(text=text)
        col.prop(settings, "use_modifiers")

        layout.separator()
        layout.operator(MESH_OT_roughness_compute.bl_idname, icon="MOD_NOISE")
        draw_live(layout, settings, obj)

        result = settings.compute_result
        if not result.done:
            return
        box = layout.box()
        col = box.column(align=True)
        if draw_stale(col, result.maps, "Compute"):
            return
        # Short lines: the sidebar is narrow by default and cuts long labels.
        col.label(
            text="%d object%s, %s vertices"
            % (result.objects, "" if result.objects == 1 else "s", format(result.vertices, ","))
        )
        col.label(text="Time: %.2f s" % result.seconds)
        if result.backend:
            col.label(
                text="Backend: %s, %d thread%s" % (result.backend, result.threads, "" if result.threads == 1 else "s")
            )
            if result.backend == "numpy":
                col.label(text="No native kernel: slower")
        col.label(text="Range: %.4g - %.4g" % (result.min, result.max))
        if result.rough_share >= 0.0:
            col.label(text="Rough cluster: %.1f%%" % (100.0 * result.rough_share))
        else:
            col.label(text="Rough cluster: not available")
        col.label(text="Mean edge: %.2f%%" % result.mean_edge_percent)
        draw_coarse_warning(col, result.mean_edge_percent, result.epsilon_percent, result.bulk_percent)


def draw_stale(col, record, tool):
    """Say that a stored result no longer describes the current maps (its
    object gone, its map recomputed), in place of its figures; False while
    it still does."""
    reason = stale_reason(record)
    if reason is None:
        return False
    # Short lines: the sidebar is narrow.
    col.label(text="Out of date:", icon="INFO")
    col.label(text=reason, icon="BLANK1")
    col.label(text="%s again to update" % tool, icon="BLANK1")
    return True


def draw_live(layout, settings, obj):
    """The Live toggle and what it is doing; reads the scheduler's status only."""
    from .. import live

    col = layout.column(align=True)
    col.prop(settings, "live", icon="PLAY" if not settings.live else "PAUSE")
    if not settings.live:
        return
    status = live.status
    if status.running:
        col.label(text="Computing… %.2f s" % (time.perf_counter() - status.started_at), icon="SORTTIME")
    elif status.last_seconds:
        col.label(text="Map: %.2f s, shown %.2f s" % (status.last_seconds, status.last_latency))
    if obj is not None and obj.type == "MESH" and len(obj.data.vertices) > live.LIVE_VERTEX_LIMIT:
        # Short lines: the sidebar is narrow.
        col.label(text="Over %s vertices:" % format(live.LIVE_VERTEX_LIMIT, ","), icon="INFO")
        col.label(text="computes on release", icon="BLANK1")
    if status.message:
        col.label(text=status.message, icon="ERROR")


def draw_coarse_warning(col, mean_edge_percent, epsilon_percent, bulk_percent=100.0):
    """What a mean edge longer than epsilon, or a mostly empty box, means for
    the map, and the ways out (core.coarse.panel_lines: short lines, the
    sidebar is about 20 characters wide by default)."""
    for text in panel_lines(mean_edge_percent / 100.0, epsilon_percent / 100.0, bulk_percent / 100.0):
        row = col.row()
        row.alert = True
        # Each warning's first line ends with a colon: it carries the icon.
        row.label(text=text, icon="ERROR" if text.endswith(":") else "BLANK1")


class VIEW3D_PT_roughness_advanced(RoughnessPanelMixin, Panel):
    bl_label = "Advanced"
    bl_parent_id = "VIEW3D_PT_roughness"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout, settings = _settings_layout(self.layout, context)

        col = layout.column()
        col.prop(settings, "curvature_radius_percent", text="Curvature Radius")
        col.prop(settings, "iterations", text="Iterations")

        layout.separator()
        col = layout.column()
        col.prop(settings, "color_range_mode", text="Colour Range")
        sub = col.column(align=True)
        sub.enabled = settings.color_range_mode == "FIXED"
        sub.prop(settings, "color_min", text="Min")
        sub.prop(settings, "color_max", text="Max")
        result = settings.compute_result
        if result.done:
            row = col.row()
            row.alignment = "RIGHT"
            row.label(text="Last colours: %.4g - %.4g" % (result.color_min, result.color_max))


#: The masking settings in the panel, with their (short) labels.
_MASKING_FIELDS = (
    ("masking_target", "Cluster"),
    ("masking_amplitude_percent", "Amplitude"),
    ("masking_seed", "Seed"),
    ("masking_selection", "Vertices"),
    ("masking_output", "Output"),
    ("masking_measure", "Measure"),
)
_TARGET_TEXT = {"ROUGH": "rough cluster", "SMOOTH": "smooth cluster", "ALL": "all vertices"}


class VIEW3D_PT_roughness_masking(RoughnessPanelMixin, Panel):
    """Paper §6: classify, put noise on one cluster, compare (Figure 7)."""

    bl_label = "Visual Masking"
    bl_parent_id = "VIEW3D_PT_roughness"

    def draw(self, context):
        layout, settings = _settings_layout(self.layout, context)

        layout.operator(MESH_OT_roughness_classify.bl_idname, icon="GROUP_VERTEX")
        classes = settings.classes_result
        if classes.done:
            col = layout.box().column(align=True)
            col.label(text=classes.object)
            if not draw_stale(col, classes.maps, "Classify"):
                n = max(classes.rough_count + classes.smooth_count, 1)
                rough = "Rough: %s (%.1f%%)" % (format(classes.rough_count, ","), 100.0 * classes.rough_count / n)
                col.label(text=rough)
                col.label(text="Smooth: %s" % format(classes.smooth_count, ","))

        layout.separator()
        col = layout.column()
        for name, text in _MASKING_FIELDS:
            col.prop(settings, name, text=text)
        layout.operator(MESH_OT_roughness_masking_noise.bl_idname, icon="RNDCURVE")

        noise = settings.masking_result
        if noise.done:
            box = layout.box()
            col = box.column(align=True)
            # Lines of at most ~24 characters: what the default sidebar shows uncut.
            col.label(text=noise.object)
            col.label(text="Noise on %s" % _TARGET_TEXT.get(noise.target, noise.target))
        if noise.done and not draw_stale(col, noise.maps, "Masking Noise"):
            col.label(text="%s vertices moved" % format(noise.moved, ","))
            col.label(text="%s%.3g%%, %.2f s" % ("\u00b1", noise.amplitude_percent, noise.seconds))
            if noise.measured:
                col.label(text="Hausdorff/box: %s" % format_hausdorff(noise.hausdorff_relative))
                col.label(text="MSDM2: %.3f" % noise.msdm2)
            else:
                col.label(text="Distortion not measured")

        layout.separator()
        col = layout.column()
        col.prop(settings, "demo_variant", text="Demo")
        layout.operator(MESH_OT_roughness_masking_demo.bl_idname, icon="SCENE_DATA")
        demo = settings.demo_result
        if demo.done:
            box = layout.box()
            col = box.column(align=True)
            col.label(text=demo.scene, icon="SCENE_DATA")
            for cluster, hausdorff, msdm2 in (
                ("smooth", demo.hausdorff_smooth, demo.msdm2_smooth),
                ("rough", demo.hausdorff_rough, demo.msdm2_rough),
            ):
                col.label(text="Noise on %s:" % cluster)
                col.label(text="  Hausdorff/box: %s" % format_hausdorff(hausdorff))
                col.label(text="  MSDM2: %.3f" % msdm2)


classes = (VIEW3D_PT_roughness, VIEW3D_PT_roughness_advanced, VIEW3D_PT_roughness_masking)
register, unregister = bpy.utils.register_classes_factory(classes)
