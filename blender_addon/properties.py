"""The add-on's settings: a PropertyGroup on the Scene (``scene.roughness``).

Living on the Scene, the settings are saved in the .blend file and restored
by undo.  ``RoughnessSettings`` holds what the user sets; what the tools last
did goes to four nested result groups (``compute_result``,
``classes_result``, ``masking_result``, ``demo_result``), written by the
tasks after a run and only displayed by the panel: drawing never computes.

Files saved before the split kept the results as flat ``last_*``/``has_*``
values of ``scene.roughness``.  Blender keeps such values of properties that
are no longer defined, so :func:`migrate_on_load` moves them into the groups
once, when the file is opened.
"""

import bpy
import numpy as np
from bpy.app.handlers import persistent
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)
from bpy.types import PropertyGroup

from .core import params as measure_params

#: Which cluster the masking noise goes on (operator and settings).
MASKING_TARGETS = (
    ("ROUGH", "Rough", "Noise on the rough cluster, where the paper says it is masked"),
    ("SMOOTH", "Smooth", "Noise on the smooth cluster, where it shows"),
    ("ALL", "All", "Noise on every vertex"),
)
#: Which vertices of the cluster are moved.
MASKING_SELECTIONS = (
    ("CLUSTER", "Whole Cluster", "Every vertex of the cluster: the paper's experiment (the clusters differ in size)"),
    (
        "EQUAL_COUNT",
        "Equal Count",
        "As many vertices as the smaller cluster has, drawn at random (seeded) from the "
        "target cluster: the fair comparison, the same number of vertices whichever cluster "
        "is noised",
    ),
)
#: Where the noisy mesh goes.
MASKING_OUTPUTS = (
    (
        "NEW_OBJECT",
        "New Object",
        "A noisy copy beside the original, named after it and the cluster; the original is left as it is",
    ),
    ("IN_PLACE", "In Place", "Move the vertices of the object itself (undo restores them)"),
)
#: Variants of the Figure-7 demo.
DEMO_VARIANTS = (
    ("CLUSTER", "Whole Clusters", "Noise on the whole rough and the whole smooth cluster, as in the paper"),
    (
        "EQUAL_COUNT",
        "Equal Count",
        "Noise on the same number of vertices drawn from each cluster (the fair comparison)",
    ),
)


_MAPS_DESCRIPTION = (
    "The objects these figures describe and the fingerprints of their maps then "
    "(see tasks/writeback.py): the panel marks the figures stale when they differ"
)


# ---------------------------------------------------------------------------
# Properties that the Scene's settings and the operators share (one definition each)


def _percent_limits(limits):
    """The hard range of a percentage property for a radius of ``limits``:
    Blender keeps floats in single precision, so the bounds are the float32
    values just inside the core's (0.01% would round to 0.0099999998%)."""
    lo = float(np.nextafter(np.float32(100.0 * limits.minimum), np.float32(np.inf)))
    hi = float(np.float32(100.0 * limits.maximum))
    if hi > 100.0 * limits.maximum:
        hi = float(np.nextafter(np.float32(hi), np.float32(0.0)))
    return lo, hi


def radius_percent_property(name, description, limits, update=None):
    """A radius of the measure in percent of the bounding box, within the core's limits.

    A drag moves it step / 100 = 0.01% a pixel where Blender grabs the
    cursor, else the soft range in about 100 pixels (Blender 3.4 under Xvfb):
    0.1-2% keeps that under 0.02% a pixel (it was 0.1-5% with step 10: 70
    pixels went from 2% to the floor).  Typing reaches every value the core
    accepts, and Blender widens the soft range to a typed value."""
    lo, hi = _percent_limits(limits)
    return FloatProperty(
        name=name,
        description=description,
        default=100.0 * limits.default,
        min=lo,
        max=hi,
        soft_min=0.1,
        soft_max=2.0,
        step=1,
        precision=2,
        subtype="PERCENTAGE",
        update=update,
    )


def _color_bound_property(name, description, default):
    return FloatProperty(name=name, description=description, default=default, min=0.0, soft_max=10.0, precision=4)


def masking_amplitude_property():
    return FloatProperty(
        name="Amplitude",
        description=(
            "Largest displacement along each axis, as a percentage of the largest side of "
            "the object's bounding box (the paper: 0.15%). Each component of each moved "
            "vertex is drawn uniformly in [-a, a]"
        ),
        default=0.15,
        min=0.0,
        max=10.0,
        soft_max=2.0,
        step=1,
        precision=3,
        subtype="PERCENTAGE",
    )


def masking_seed_property():
    return IntProperty(name="Seed", description="Seed of the random noise (and draw)", default=0, min=0)


def masking_target_property():
    return EnumProperty(
        name="Cluster", description="Which cluster the noise goes on", items=MASKING_TARGETS, default="ROUGH"
    )


def masking_selection_property():
    return EnumProperty(
        name="Vertices", description="Which vertices of the cluster move", items=MASKING_SELECTIONS, default="CLUSTER"
    )


def masking_output_property():
    return EnumProperty(
        name="Output", description="Where the noisy mesh goes", items=MASKING_OUTPUTS, default="NEW_OBJECT"
    )


def masking_measure_property():
    return BoolProperty(
        name="Measure",
        description=(
            "Measure the distortion against the original (Hausdorff mean distance and "
            "MSDM2). Takes about as long as the roughness itself"
        ),
        default=True,
    )


def demo_variant_property():
    return EnumProperty(
        name="Variant", description="Which vertices the demo's noise moves", items=DEMO_VARIANTS, default="CLUSTER"
    )


class ComputeResult(PropertyGroup):
    """The figures of the last Compute Roughness."""

    done: BoolProperty(name="Has Result", default=False)
    objects: IntProperty(name="Objects", default=0)
    vertices: IntProperty(name="Vertices", default=0)
    seconds: FloatProperty(name="Seconds", default=0.0)
    min: FloatProperty(name="Minimum", default=0.0, precision=5)
    max: FloatProperty(name="Maximum", default=0.0, precision=5)
    color_min: FloatProperty(name="Colour Min", default=0.0, precision=5)
    color_max: FloatProperty(name="Colour Max", default=0.0, precision=5)
    rough_share: FloatProperty(
        name="Rough Share",
        description="Share of the vertices in the rough cluster (-1: unknown)",
        default=-1.0,
    )
    mean_edge_percent: FloatProperty(
        name="Mean Edge",
        description="Largest mean edge length of the objects of the last run, as a percentage of their bounding box",
        default=0.0,
    )
    epsilon_percent: FloatProperty(name="Epsilon Used", default=0.0)
    bulk_percent: FloatProperty(
        name="Bulk Side",
        description="Side of the box holding 98% of the vertices, as a percentage of the whole bounding box "
        "(small: a few outlying parts make the box mostly empty, and epsilon, relative to it, large)",
        default=100.0,
    )
    object_names: StringProperty(name="Objects Done", default="")
    backend: StringProperty(name="Backend", description="Which kernel ran the window searches", default="")
    threads: IntProperty(name="Threads", default=0)
    maps: StringProperty(name="Maps", description=_MAPS_DESCRIPTION, default="")


class ClassesResult(PropertyGroup):
    """The last rough / smooth classification."""

    done: BoolProperty(name="Has Classes", default=False)
    object: StringProperty(name="Classified", default="")
    rough_count: IntProperty(name="Rough Vertices", default=0)
    smooth_count: IntProperty(name="Smooth Vertices", default=0)
    threshold: FloatProperty(name="Threshold", default=0.0, precision=5)
    maps: StringProperty(name="Maps", description=_MAPS_DESCRIPTION, default="")


class MaskingResult(PropertyGroup):
    """The last Masking Noise."""

    done: BoolProperty(name="Has Masking Result", default=False)
    source: StringProperty(name="Original", default="")
    object: StringProperty(name="Noisy Object", default="")
    target: StringProperty(name="Cluster", default="")
    selection: StringProperty(name="Vertices", default="")
    moved: IntProperty(name="Moved Vertices", default=0)
    amplitude_percent: FloatProperty(name="Amplitude Used", default=0.0, precision=3)
    measured: BoolProperty(name="Measured", default=False)
    hausdorff_relative: FloatProperty(
        name="Hausdorff Mean",
        description="Hausdorff mean distance over the bounding-box side",
        default=0.0,
        precision=6,
    )
    hausdorff_max_relative: FloatProperty(name="Hausdorff Max", default=0.0, precision=6)
    msdm2: FloatProperty(name="MSDM2", default=0.0, precision=4)
    seconds: FloatProperty(name="Seconds", default=0.0)
    maps: StringProperty(name="Maps", description=_MAPS_DESCRIPTION, default="")


class DemoResult(PropertyGroup):
    """The last Masking Demo (Figure 7)."""

    done: BoolProperty(name="Has Demo", default=False)
    scene: StringProperty(name="Demo Scene", default="")
    variant: StringProperty(name="Demo Variant", default="")
    hausdorff_smooth: FloatProperty(name="Hausdorff (smooth)", default=0.0, precision=6)
    hausdorff_rough: FloatProperty(name="Hausdorff (rough)", default=0.0, precision=6)
    msdm2_smooth: FloatProperty(name="MSDM2 (smooth)", default=0.0, precision=4)
    msdm2_rough: FloatProperty(name="MSDM2 (rough)", default=0.0, precision=4)


def _live_changed(settings, context):
    # The live module imports the tasks; imported here, the settings load first.
    from . import live

    live.settings_changed(settings, context)


def _live_toggled(settings, context):
    from . import live

    live.live_toggled(settings, context)


class RoughnessSettings(PropertyGroup):
    # -- Parameters of the measure -------------------------------------------
    epsilon_percent: radius_percent_property(
        "Epsilon",
        "Scale of the roughness to detect (the paper's epsilon), as a "
        "percentage of the largest side of the object's bounding box. The "
        "map follows the object when it is scaled or translated, but not "
        "under a general rotation, which changes the box",
        measure_params.EPSILON,
        update=_live_changed,
    )
    curvature_radius_percent: radius_percent_property(
        "Curvature Radius",
        "Radius of the geodesic ball over which the curvature tensor is "
        "averaged, as a percentage of the largest side of the bounding box",
        measure_params.CURVATURE_RADIUS,
        update=_live_changed,
    )
    iterations: IntProperty(
        name="Smoothing Iterations",
        description="Iterations of the epsilon-driven Taubin smoothing (0: none, and so no roughness)",
        default=measure_params.ITERATIONS.default,
        min=measure_params.ITERATIONS.minimum,
        max=measure_params.ITERATIONS.maximum,
        soft_min=1,
        soft_max=20,
        update=_live_changed,
    )
    use_modifiers: BoolProperty(
        name="Use Modifiers",
        description=(
            "Compute on the mesh with its modifiers applied. Only possible when "
            "the modifiers keep the vertex count (displace, smooth, shrinkwrap, "
            "...), since the map is stored on the original vertices"
        ),
        default=False,
        update=_live_changed,
    )
    live: BoolProperty(
        name="Live",
        description=(
            "Recompute the active mesh's map in the background while Epsilon, the "
            "Curvature Radius or the Iterations change, and show the newest value's. "
            "Large meshes are computed when the value stops changing"
        ),
        default=False,
        update=_live_toggled,
    )

    # -- Colour map -----------------------------------------------------------
    color_range_mode: EnumProperty(
        name="Colour Range",
        description="Values mapped to dark blue and to red",
        items=(
            ("AUTO", "Automatic", "From the 1st to the 99th percentile of the values of all the objects of the run"),
            ("FIXED", "Fixed", "A fixed range, to compare objects or runs with each other"),
        ),
        default="AUTO",
    )
    color_min: _color_bound_property("Min", "Roughness shown in dark blue (and below)", 0.0)
    color_max: _color_bound_property("Max", "Roughness shown in red (and above)", 1.0)

    # -- Visual masking ---------------------------------------------------------
    masking_target: masking_target_property()
    masking_amplitude_percent: masking_amplitude_property()
    masking_seed: masking_seed_property()
    masking_selection: masking_selection_property()
    masking_output: masking_output_property()
    masking_measure: masking_measure_property()
    demo_variant: demo_variant_property()

    # -- What the tools last did (shown by the panel, not edited) ------------
    compute_result: PointerProperty(type=ComputeResult)
    classes_result: PointerProperty(type=ClassesResult)
    masking_result: PointerProperty(type=MaskingResult)
    demo_result: PointerProperty(type=DemoResult)

    def params(self):
        """The measure's parameters (:class:`~.core.params.RoughnessParams`) of these settings."""
        return measure_params.RoughnessParams.from_percent(
            epsilon_percent=self.epsilon_percent,
            curvature_radius_percent=self.curvature_radius_percent,
            iterations=self.iterations,
        )


classes = (ComputeResult, ClassesResult, MaskingResult, DemoResult, RoughnessSettings)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.roughness = PointerProperty(type=RoughnessSettings)
    if migrate_on_load not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(migrate_on_load)


def unregister():
    if migrate_on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(migrate_on_load)
    del bpy.types.Scene.roughness
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)


#: Where the flat result values of files saved before the split go:
#: old name -> (result group, new name).
LEGACY_RESULTS = {
    "has_result": ("compute_result", "done"),
    "last_objects": ("compute_result", "objects"),
    "last_vertices": ("compute_result", "vertices"),
    "last_seconds": ("compute_result", "seconds"),
    "last_min": ("compute_result", "min"),
    "last_max": ("compute_result", "max"),
    "last_color_min": ("compute_result", "color_min"),
    "last_color_max": ("compute_result", "color_max"),
    "last_rough_share": ("compute_result", "rough_share"),
    "last_mean_edge_percent": ("compute_result", "mean_edge_percent"),
    "last_epsilon_percent": ("compute_result", "epsilon_percent"),
    "last_object_names": ("compute_result", "object_names"),
    "has_classes": ("classes_result", "done"),
    "last_classes_object": ("classes_result", "object"),
    "last_rough_count": ("classes_result", "rough_count"),
    "last_smooth_count": ("classes_result", "smooth_count"),
    "last_rough_threshold": ("classes_result", "threshold"),
    "has_masking": ("masking_result", "done"),
    "last_masking_source": ("masking_result", "source"),
    "last_masking_object": ("masking_result", "object"),
    "last_masking_target": ("masking_result", "target"),
    "last_masking_selection": ("masking_result", "selection"),
    "last_masking_moved": ("masking_result", "moved"),
    "last_masking_amplitude_percent": ("masking_result", "amplitude_percent"),
    "last_masking_measured": ("masking_result", "measured"),
    "last_hausdorff_relative": ("masking_result", "hausdorff_relative"),
    "last_hausdorff_max_relative": ("masking_result", "hausdorff_max_relative"),
    "last_msdm2": ("masking_result", "msdm2"),
    "last_masking_seconds": ("masking_result", "seconds"),
    "has_demo": ("demo_result", "done"),
    "last_demo_scene": ("demo_result", "scene"),
    "last_demo_variant": ("demo_result", "variant"),
    "last_demo_hausdorff_smooth": ("demo_result", "hausdorff_smooth"),
    "last_demo_hausdorff_rough": ("demo_result", "hausdorff_rough"),
    "last_demo_msdm2_smooth": ("demo_result", "msdm2_smooth"),
    "last_demo_msdm2_rough": ("demo_result", "msdm2_rough"),
}
#: Settings that are gone (the worker processes gave way to the native kernel's threads).
LEGACY_DROPPED = ("use_workers",)


def migrate_settings(settings):
    """Move the flat result values of an older file into the result groups,
    once (the old values are deleted); returns how many moved."""
    moved = 0
    keys = set(settings.keys())
    for old, (group, new) in LEGACY_RESULTS.items():
        if old not in keys:
            continue
        value = settings[old]
        try:
            setattr(getattr(settings, group), new, value)
            moved += 1
        except (TypeError, ValueError):
            pass  # a value of the wrong type is dropped, not half-migrated
        del settings[old]
    for old in LEGACY_DROPPED:
        if old in keys:
            del settings[old]
    return moved


@persistent
def migrate_on_load(*_args):
    for scene in bpy.data.scenes:
        if scene.library is None:
            migrate_settings(scene.roughness)
