"""Menu entries, so that the operator is found by F3 search (which, since
Blender 4.0, only lists operators that are in a menu)."""

import bpy

from ..operators.classify import MESH_OT_roughness_classify
from ..operators.compute import MESH_OT_roughness_compute
from ..operators.figure7 import MESH_OT_roughness_masking_demo
from ..operators.masking import MESH_OT_roughness_masking_noise

_MENUS = ("VIEW3D_MT_object", "VIEW3D_MT_edit_mesh")


def draw_compute_entry(self, context):
    layout = self.layout
    layout.separator()
    layout.operator(MESH_OT_roughness_compute.bl_idname, icon="MOD_NOISE")
    layout.operator(MESH_OT_roughness_classify.bl_idname, icon="GROUP_VERTEX")
    if context.mode == "OBJECT":
        layout.operator(MESH_OT_roughness_masking_noise.bl_idname, icon="RNDCURVE")
        layout.operator(MESH_OT_roughness_masking_demo.bl_idname, icon="SCENE_DATA")


def register():
    for name in _MENUS:
        menu = getattr(bpy.types, name, None)
        if menu is not None:
            menu.append(draw_compute_entry)


def unregister():
    for name in _MENUS:
        menu = getattr(bpy.types, name, None)
        if menu is not None:
            menu.remove(draw_compute_entry)
