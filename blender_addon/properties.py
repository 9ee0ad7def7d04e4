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


#: Which cluster the masking noise goes on (operator and settings).
MASKING_TARGETS = (
    ('ROUGH', "Rough", "Noise on the rough cluster, where the paper says it is masked"),
    ('SMOOTH', "Smooth", "Noise on the smooth cluster, where it shows"),
    ('ALL', "All", "Noise on every vertex"),
)
#: Which vertices of the cluster are moved.
MASKING_SELECTIONS = (
    ('CLUSTER', "Whole Cluster",
     "Every vertex of the cluster: the paper's experiment (the clusters differ in size)"),
    ('EQUAL_COUNT', "Equal Count",
     "As many vertices as the smaller cluster has, drawn at random (seeded) from the "
     "target cluster: the fair comparison, the same number of vertices whichever cluster "
     "is noised"),
)
#: Where the noisy mesh goes.
MASKING_OUTPUTS = (
    ('NEW_OBJECT', "New Object",
     "A noisy copy beside the original, named after it and the cluster; the original "
     "is left as it is"),
    ('IN_PLACE', "In Place", "Move the vertices of the object itself (undo restores them)"),
)
#: Variants of the Figure-7 demo.
DEMO_VARIANTS = (
    ('CLUSTER', "Whole Clusters", "Noise on the whole rough and the whole smooth cluster, as in the paper"),
    ('EQUAL_COUNT', "Equal Count",
     "Noise on the same number of vertices drawn from each cluster (the fair comparison)"),
)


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
    use_workers: BoolProperty(
        name="Worker Processes",
        description=(
            "Share the computation among the CPU cores, in forked copies of "
            "Blender's process (Linux only). Faster when the cores are free "
            "(1.6 times on two cores, headless). Off: one process, the safe default"
        ),
        default=False,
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

    # -- Visual masking ---------------------------------------------------------
    masking_target: EnumProperty(name="Cluster", description="Which cluster the noise goes on",
                                 items=MASKING_TARGETS, default='ROUGH')
    masking_amplitude_percent: FloatProperty(
        name="Amplitude",
        description=(
            "Largest displacement along each axis, as a percentage of the largest side of "
            "the object's bounding box (the paper: 0.15%). Each component of each moved "
            "vertex is drawn uniformly in [-a, a]"
        ),
        default=0.15, min=0.0, max=10.0, soft_max=2.0, step=1, precision=3,
        subtype='PERCENTAGE',
    )
    masking_seed: IntProperty(name="Seed", description="Seed of the random noise (and draw)",
                              default=0, min=0)
    masking_selection: EnumProperty(name="Vertices", description="Which vertices of the cluster move",
                                    items=MASKING_SELECTIONS, default='CLUSTER')
    masking_output: EnumProperty(name="Output", description="Where the noisy mesh goes",
                                 items=MASKING_OUTPUTS, default='NEW_OBJECT')
    masking_measure: BoolProperty(
        name="Measure",
        description=(
            "Measure the distortion against the original (Hausdorff mean distance and "
            "MSDM2). Takes about as long as the roughness itself"
        ),
        default=True,
    )
    demo_variant: EnumProperty(name="Variant", description="Which vertices the demo's noise moves",
                               items=DEMO_VARIANTS, default='CLUSTER')

    # -- Results of the last classification / noise / demo (shown, not edited) --
    has_classes: BoolProperty(name="Has Classes", default=False)
    last_classes_object: StringProperty(name="Classified", default="")
    last_rough_count: IntProperty(name="Rough Vertices", default=0)
    last_smooth_count: IntProperty(name="Smooth Vertices", default=0)
    last_rough_threshold: FloatProperty(name="Threshold", default=0.0, precision=5)

    has_masking: BoolProperty(name="Has Masking Result", default=False)
    last_masking_source: StringProperty(name="Original", default="")
    last_masking_object: StringProperty(name="Noisy Object", default="")
    last_masking_target: StringProperty(name="Cluster", default="")
    last_masking_selection: StringProperty(name="Vertices", default="")
    last_masking_moved: IntProperty(name="Moved Vertices", default=0)
    last_masking_amplitude_percent: FloatProperty(name="Amplitude Used", default=0.0, precision=3)
    last_masking_measured: BoolProperty(name="Measured", default=False)
    last_hausdorff_relative: FloatProperty(
        name="Hausdorff Mean", description="Hausdorff mean distance over the bounding-box side",
        default=0.0, precision=6)
    last_hausdorff_max_relative: FloatProperty(name="Hausdorff Max", default=0.0, precision=6)
    last_msdm2: FloatProperty(name="MSDM2", default=0.0, precision=4)
    last_masking_seconds: FloatProperty(name="Seconds", default=0.0)

    has_demo: BoolProperty(name="Has Demo", default=False)
    last_demo_scene: StringProperty(name="Demo Scene", default="")
    last_demo_variant: StringProperty(name="Demo Variant", default="")
    last_demo_hausdorff_smooth: FloatProperty(name="Hausdorff (smooth)", default=0.0, precision=6)
    last_demo_hausdorff_rough: FloatProperty(name="Hausdorff (rough)", default=0.0, precision=6)
    last_demo_msdm2_smooth: FloatProperty(name="MSDM2 (smooth)", default=0.0, precision=4)
    last_demo_msdm2_rough: FloatProperty(name="MSDM2 (rough)", default=0.0, precision=4)


classes = (RoughnessSettings,)


def register_properties():
    bpy.types.Scene.roughness = PointerProperty(type=RoughnessSettings)


def unregister_properties():
    del bpy.types.Scene.roughness
