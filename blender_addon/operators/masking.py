"""Masking Noise: ``mesh.roughness_masking_noise`` (paper §6, spec §5-6).

The user's "noise on the rough cluster": the vertices of one cluster of the
active object move by seeded uniform noise, and the distortion is measured
against the original.

- **Cluster**: rough (default), smooth, or all the vertices.
- **Amplitude**: a percentage of the largest side ``D`` of the bounding box
  of the base mesh (default 0.15%, the paper's): each component of each
  moved vertex is drawn uniformly in ``[-a, a]``, ``a = amplitude * D``.
  The draw is :func:`..core.masking_noise`'s: vertex ``i`` gets the same
  vector whichever cluster is noised, so two runs with the same seed differ
  only in where the noise is.
- **Vertices**: the whole cluster (the paper's experiment), or an equal count
  (spec §5): as many vertices as the smaller cluster has, drawn at random
  from the target cluster by :func:`..core.equal_count_masks` with the seed.
- **Output**: a new object beside the original, named ``<name>_noise_<cluster>``
  (``_equal`` appended for the equal count; a rerun replaces the copy it made
  before), or the object itself, in place (one undo step restores it).
- **Measures**: the Hausdorff mean distance (both ways, the larger; relative
  to ``D``) and MSDM2 against the original, reported in the status bar,
  stored in the Scene's settings for the panel, and as custom properties of
  the noisy object.

The roughness is computed first if missing or stale (see
:mod:`.classify`).  Everything works on the base mesh: with modifiers, the
noise goes under the modifier stack (a copy keeps the modifiers); with shape
keys, a copy drops them (it is the noisy basis) and in place the same
displacement goes on every key, so each key keeps its offset from the basis.
"""

import time
from dataclasses import dataclass, field
from typing import List, Optional

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty

from .. import bridge
from ..core.distance import surface_distance
from ..core.msdm2 import msdm2
from ..core.masking import equal_count_masks, masking_noise
from ..core.mesh import maxdim as bbox_maxdim
from ..properties import MASKING_OUTPUTS, MASKING_SELECTIONS, MASKING_TARGETS
from . import classify, compute

#: Custom properties of a noisy copy.
SOURCE_PROPERTY = "roughness_masking_source"


def noise_mask(classes, target, selection='CLUSTER', seed=0):
    """(N,) bool: the vertices the noise moves.

    ``target`` 'ROUGH', 'SMOOTH' or 'ALL' (every vertex a triangle uses);
    ``selection`` 'CLUSTER' (the whole cluster) or 'EQUAL_COUNT' (as many
    vertices as the smaller cluster has, drawn with ``seed``; ignored for
    'ALL')."""
    if target == 'ALL':
        return classes.valid.copy()
    if target not in {'ROUGH', 'SMOOTH'}:
        raise ValueError("unknown target %r" % (target,))
    if selection == 'CLUSTER':
        return (classes.rough if target == 'ROUGH' else classes.smooth).copy()
    if selection != 'EQUAL_COUNT':
        raise ValueError("unknown selection %r" % (selection,))
    rough_pick, smooth_pick = equal_count_masks(classes.rough, classes.valid, seed=seed)
    return rough_pick if target == 'ROUGH' else smooth_pick


@dataclass
class Distortion:
    """The distortion of a noisy mesh against the original (spec §6)."""

    hausdorff: float            # model units, the larger of the two mean distances
    hausdorff_relative: float   # over D
    hausdorff_max_relative: float
    msdm2: float
    seconds: float

    def as_dict(self):
        return {"hausdorff_mean": self.hausdorff_relative,
                "hausdorff_mean_model_units": self.hausdorff,
                "hausdorff_max": self.hausdorff_max_relative,
                "msdm2": self.msdm2, "seconds": self.seconds}


def measure(vertices, faces, noisy, noisy_faces=None):
    """Hausdorff mean distance and MSDM2 of ``noisy`` against ``vertices``."""
    noisy_faces = faces if noisy_faces is None else noisy_faces
    t0 = time.perf_counter()
    sd = surface_distance(vertices, faces, noisy, noisy_faces)
    value = float(msdm2(vertices, faces, noisy, noisy_faces))
    return Distortion(float(sd.mean), float(sd.mean_relative), float(sd.max_relative), value,
                      time.perf_counter() - t0)


@dataclass
class NoiseResult:
    """What :func:`apply_masking_noise` did."""

    source_name: str
    object_name: str            # the noisy object: the copy, or the source in place
    target: str
    selection: str
    output: str
    seed: int
    amplitude_percent: float
    amplitude: float            # model units
    maxdim: float
    moved: int
    n_rough: int
    n_smooth: int
    computed_roughness: bool
    distortion: Optional[Distortion] = None
    seconds: float = 0.0
    notes: List[str] = field(default_factory=list)

    def message(self):
        what = {"ROUGH": "rough cluster", "SMOOTH": "smooth cluster", "ALL": "all vertices"}[self.target]
        msg = "Noise on the %s of %s (%s vertices, %s%.3g%% of the box)" % (
            what, self.source_name, format(self.moved, ","), "\u00b1", self.amplitude_percent)
        if self.distortion is not None:
            msg += ": Hausdorff mean %.3g of the box, MSDM2 %.3f" % (
                self.distortion.hausdorff_relative, self.distortion.msdm2)
        if self.output == 'NEW_OBJECT':
            msg += " \u2192 %s" % self.object_name
        return msg

    def as_dict(self):
        out = {"object": self.object_name, "source": self.source_name, "target": self.target,
               "selection": self.selection, "output": self.output, "seed": self.seed,
               "amplitude_percent": self.amplitude_percent, "amplitude_model_units": self.amplitude,
               "maxdim": self.maxdim, "moved_vertices": self.moved, "seconds": self.seconds}
        if self.distortion is not None:
            out.update(self.distortion.as_dict())
        return out


def poll_active_mesh(cls, context):
    """The operators that work on the active mesh object, in Object mode."""
    if context.mode != 'OBJECT':
        cls.poll_message_set("Works in Object mode")
        return False
    obj = context.active_object
    if obj is None or obj.type != 'MESH':
        cls.poll_message_set("Make a mesh object active")
        return False
    return True


def copy_name(source_name, target, selection):
    name = "%s_noise_%s" % (source_name, target.lower())
    if selection == 'EQUAL_COUNT' and target != 'ALL':
        name += "_equal"
    return name


def _remove_object(obj):
    me = obj.data
    bpy.data.objects.remove(obj)
    if me is not None and me.users == 0:
        bpy.data.meshes.remove(me)


def make_copy(obj, name, collections, keep_modifiers=True):
    """A full copy of ``obj`` (its own mesh) named ``name``, linked to
    ``collections``, without shape keys; an earlier copy of that name made
    by this operator from ``obj`` is removed first."""
    old = bpy.data.objects.get(name)
    if old is not None and old.get(SOURCE_PROPERTY) == obj.name and old is not obj:
        _remove_object(old)
    new = obj.copy()
    new.data = obj.data.copy()
    new.name = name
    new.data.name = name
    # animation data would drive the copy like the original
    if new.animation_data is not None:
        new.animation_data_clear()
    if new.data.shape_keys is not None:
        new.shape_key_clear()
    if not keep_modifiers:
        new.modifiers.clear()
    for coll in collections:
        coll.objects.link(new)
    new[SOURCE_PROPERTY] = obj.name
    return new


def apply_masking_noise(context, obj, target='ROUGH', amplitude_percent=0.15, seed=0,
                        selection='CLUSTER', output='NEW_OBJECT', measure_distortion=True,
                        params=None, settings=None, collections=None, name=None,
                        keep_modifiers=True, state=None, classes=None):
    """Put the masking noise on ``obj`` (see the module's docstring); return
    a :class:`NoiseResult`.

    ``collections`` (NEW_OBJECT): where the copy goes (default: the
    original's collections), placed beside the original along x unless the
    caller places it.  ``state``/``classes`` may be passed when the caller
    already has them (the demo), to classify once.
    """
    t0 = time.perf_counter()
    if output not in {'NEW_OBJECT', 'IN_PLACE'}:
        raise ValueError("unknown output %r" % (output,))
    if amplitude_percent < 0 or not np.isfinite(amplitude_percent):
        raise classify.MaskingError("The amplitude must be a non-negative percentage")
    if state is None:
        state = classify.ensure_roughness(context, obj, params, settings)
    if classes is None:
        classes = classify.classify_state(state)
    mask = noise_mask(classes, target, selection, seed)
    if not mask.any():
        raise classify.MaskingError(
            "%s: the %s cluster is empty (%s), nothing to noise" % (
                obj.name, target.lower(),
                "the roughness is constant" if not classes.split else "no vertex in it"))
    v, f = state.vertices, state.faces
    d = bbox_maxdim(v, state.valid)
    noisy = masking_noise(v, mask, amplitude=amplitude_percent / 100.0, seed=seed, maxdim=d)
    notes = list(state.notes)

    with bridge.object_mode(context):
        if output == 'NEW_OBJECT':
            if collections is None:
                collections = list(obj.users_collection) or [context.scene.collection]
            had_keys = obj.data.shape_keys is not None
            new = make_copy(obj, name or copy_name(obj.name, target, selection), collections,
                            keep_modifiers)
            if had_keys:
                notes.append("%s: the shape keys were not copied, the copy is the noisy basis"
                             % new.name)
            bridge.write_positions(new, noisy)
            new.matrix_world = obj.matrix_world @ _offset_matrix(obj)
            target_obj = new
        else:
            moved_keys = bridge.write_positions(obj, noisy)
            if moved_keys:
                notes.append("%s: the noise went on all %d shape keys, so each keeps its offset "
                             "from the basis" % (obj.name, moved_keys))
            target_obj = obj
    # The stored roughness no longer describes the moved vertices; the
    # fingerprint says so (positions hash), so the next run recomputes.
    distortion = measure(v, f, noisy) if measure_distortion else None
    result = NoiseResult(obj.name, target_obj.name, target, selection, output, int(seed),
                         float(amplitude_percent), float(amplitude_percent / 100.0 * d), d,
                         int(mask.sum()), classes.n_rough, classes.n_smooth, state.computed,
                         distortion, 0.0, notes)
    target_obj["masking_target"] = target
    target_obj["masking_selection"] = selection
    target_obj["masking_amplitude_percent"] = float(amplitude_percent)
    target_obj["masking_seed"] = int(seed)
    target_obj["masking_moved_vertices"] = int(mask.sum())
    if distortion is not None:
        target_obj["masking_hausdorff_mean"] = distortion.hausdorff_relative
        target_obj["masking_msdm2"] = distortion.msdm2
    result.seconds = time.perf_counter() - t0
    return result


def _offset_matrix(obj):
    """Object-space translation that puts a copy beside ``obj``: 1.2 times
    the bounding box's x size along its local x."""
    from mathutils import Matrix

    xs = [c[0] for c in obj.bound_box]
    width = (max(xs) - min(xs)) if xs else 0.0
    return Matrix.Translation((1.2 * width if width > 0 else 1.0, 0.0, 0.0))


def fill_from_settings(properties, settings, mapping):
    """Set each operator property of ``mapping`` (pairs of property and
    setting names) that the caller did not set from the Scene's settings."""
    for prop, setting in mapping:
        if not properties.is_property_set(prop):
            setattr(properties, prop, getattr(settings, setting))


def store_result(settings, result):
    settings.has_masking = True
    settings.last_masking_source = result.source_name
    settings.last_masking_object = result.object_name
    settings.last_masking_target = result.target
    settings.last_masking_selection = result.selection
    settings.last_masking_moved = result.moved
    settings.last_masking_amplitude_percent = result.amplitude_percent
    settings.last_masking_seconds = result.seconds
    settings.last_masking_measured = result.distortion is not None
    if result.distortion is not None:
        settings.last_hausdorff_relative = result.distortion.hausdorff_relative
        settings.last_hausdorff_max_relative = result.distortion.hausdorff_max_relative
        settings.last_msdm2 = result.distortion.msdm2


class MESH_OT_roughness_masking_noise(bpy.types.Operator):
    """Put uniform noise on the rough (or smooth) cluster of the active mesh and \
measure the distortion against the original (Hausdorff mean distance, MSDM2)"""

    bl_idname = "mesh.roughness_masking_noise"
    bl_label = "Masking Noise"
    bl_options = {'REGISTER', 'UNDO'}

    target: EnumProperty(name="Cluster", description="Which cluster the noise goes on",
                         items=MASKING_TARGETS, default='ROUGH')
    amplitude_percent: FloatProperty(
        name="Amplitude",
        description="Largest displacement along each axis, as a percentage of the largest "
                    "side of the bounding box (the paper: 0.15%)",
        default=0.15, min=0.0, max=10.0, soft_max=2.0, step=1, precision=3, subtype='PERCENTAGE')
    seed: IntProperty(name="Seed", description="Seed of the random noise (and draw)",
                      default=0, min=0)
    selection: EnumProperty(name="Vertices", description="Which vertices of the cluster move",
                            items=MASKING_SELECTIONS, default='CLUSTER')
    output: EnumProperty(name="Output", description="Where the noisy mesh goes",
                         items=MASKING_OUTPUTS, default='NEW_OBJECT')
    measure: BoolProperty(name="Measure", description="Measure the Hausdorff mean distance "
                          "and MSDM2 against the original", default=True)

    @classmethod
    def poll(cls, context):
        return poll_active_mesh(cls, context)

    #: Operator property -> Scene setting, for :meth:`invoke`.
    SETTINGS = (("target", "masking_target"), ("amplitude_percent", "masking_amplitude_percent"),
                ("seed", "masking_seed"), ("selection", "masking_selection"),
                ("output", "masking_output"), ("measure", "masking_measure"))

    def invoke(self, context, event):
        # From the panel or F3 (a script's call runs execute() directly).
        fill_from_settings(self.properties, context.scene.roughness, self.SETTINGS)
        return self.execute(context)

    def execute(self, context):
        settings = context.scene.roughness
        obj = context.active_object
        try:
            result = apply_masking_noise(
                context, obj, target=self.target, amplitude_percent=self.amplitude_percent,
                seed=self.seed, selection=self.selection, output=self.output,
                measure_distortion=self.measure, settings=settings)
        except (classify.MaskingError, bridge.BridgeError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        for note in result.notes:
            self.report({'INFO'}, note)
        store_result(settings, result)
        if result.output == 'NEW_OBJECT':
            new = bpy.data.objects[result.object_name]
            for o in context.view_layer.objects:
                if o is not None:  # a base of the replaced copy, until the next update
                    o.select_set(False)
            if new.name in context.view_layer.objects:
                new.select_set(True)
                context.view_layer.objects.active = new
        compute.show_in_viewport(context)
        self.report({'INFO'}, result.message())
        return {'FINISHED'}


classes = (MESH_OT_roughness_masking_noise,)
