"""The add-on's settings: a PropertyGroup on the Scene (``scene.roughness``).

Living on the Scene, the settings are saved in the .blend file and restored
by undo.  The ``last_*`` fields are written by the operator after a run and
only displayed by the panel; drawing never computes anything.
"""

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)
from bpy.types import PropertyGroup


class RoughnessSettings(PropertyGroup):
    # -- Parameters of the measure -------------------------------------------
    epsilon_percent: FloatProperty(
        name="Epsilon",
        description=(
            "Scale of the roughness to detect (the paper's epsilon), as a "
            "percentage of the largest side of the object's bounding box. The "
            "map follows the object when it is scaled or translated, but not "
            "under a general rotation, which changes the box"
        ),
        default=1.0,
        min=0.01,
        max=20.0,
        soft_min=0.1,
        soft_max=5.0,
        step=10,
        precision=2,
        subtype='PERCENTAGE',
    )
    curvature_radius_percent: FloatProperty(
        name="Curvature Radius",
        description=(
            "Radius of the geodesic ball over which the curvature tensor is "
            "averaged, as a percentage of the largest side of the bounding box"
        ),
        default=0.5,
        min=0.01,
        max=20.0,
        soft_min=0.1,
        soft_max=5.0,
        step=10,
        precision=2,
        subtype='PERCENTAGE',
    )
    iterations: IntProperty(
        name="Smoothing Iterations",
        description="Iterations of the epsilon-driven Taubin smoothing",
        default=5,
        min=1,
        max=100,
        soft_max=20,
    )
    use_modifiers: BoolProperty(
        name="Use Modifiers",
        description=(
            "Compute on the mesh with its modifiers applied. Only possible when "
            "the modifiers keep the vertex count (displace, smooth, shrinkwrap, "
            "...), since the map is stored on the original vertices"
        ),
        default=False,
    )

    # -- Colour map -----------------------------------------------------------
    color_range_mode: EnumProperty(
        name="Colour Range",
        description="Values mapped to dark blue and to red",
        items=(
            ('AUTO', "Automatic",
             "From the 1st to the 99th percentile of the values of all the "
             "objects of the run"),
            ('FIXED', "Fixed",
             "A fixed range, to compare objects or runs with each other"),
        ),
        default='AUTO',
    )
    color_min: FloatProperty(
        name="Min",
        description="Roughness shown in dark blue (and below)",
        default=0.0,
        min=0.0,
        soft_max=10.0,
        precision=4,
    )
    color_max: FloatProperty(
        name="Max",
        description="Roughness shown in red (and above)",
        default=1.0,
        min=0.0,
        soft_max=10.0,
        precision=4,
    )

    # -- Results of the last run (shown, not edited) --------------------------
    has_result: BoolProperty(name="Has Result", default=False)
    last_objects: IntProperty(name="Objects", default=0)
    last_vertices: IntProperty(name="Vertices", default=0)
    last_seconds: FloatProperty(name="Seconds", default=0.0)
    last_min: FloatProperty(name="Minimum", default=0.0, precision=5)
    last_max: FloatProperty(name="Maximum", default=0.0, precision=5)
    last_color_min: FloatProperty(name="Colour Min", default=0.0, precision=5)
    last_color_max: FloatProperty(name="Colour Max", default=0.0, precision=5)
    last_rough_share: FloatProperty(
        name="Rough Share",
        description="Share of the vertices in the rough cluster (-1: unknown)",
        default=-1.0,
    )
    last_mean_edge_percent: FloatProperty(
        name="Mean Edge",
        description="Largest mean edge length of the objects of the last run, "
                    "as a percentage of their bounding box",
        default=0.0,
    )
    last_epsilon_percent: FloatProperty(name="Epsilon Used", default=0.0)
    last_object_names: StringProperty(name="Objects Done", default="")


classes = (RoughnessSettings,)


def register_properties():
    bpy.types.Scene.roughness = PointerProperty(type=RoughnessSettings)


def unregister_properties():
    del bpy.types.Scene.roughness
