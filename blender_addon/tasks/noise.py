"""Noising an object's cluster (paper §6, spec §5-6): what Masking Noise does,
without the operator.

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

The roughness is computed first if missing or stale (see :mod:`.clusters`).
The noise and the measures are the core's masking experiment
(:mod:`..core.experiment`), so the numbers match the demo's and the batch's.
Everything works on the base mesh: with modifiers, the noise goes under the
modifier stack (a copy keeps the modifiers); with shape keys, a copy drops
them (it is the noisy basis) and in place the same
displacement goes on every key, so each key keeps its offset from the basis.
"""

import time
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import bpy
import numpy as np

from .. import bridge
from ..core.experiment import NoisedMesh, noised_mesh
from ..core.masking import equal_count_masks
from ..core.mesh import maxdim as bbox_maxdim
from . import clusters, writeback

#: Custom properties of a noisy copy.
SOURCE_PROPERTY = "roughness_masking_source"


def noise_mask(classes, target, selection="CLUSTER", seed=0):
    """(N,) bool: the vertices the noise moves.

    ``target`` 'ROUGH', 'SMOOTH' or 'ALL' (every vertex a triangle uses);
    ``selection`` 'CLUSTER' (the whole cluster) or 'EQUAL_COUNT' (as many
    vertices as the smaller cluster has, drawn with ``seed``; ignored for
    'ALL')."""
    if target == "ALL":
        return classes.valid.copy()
    if target not in {"ROUGH", "SMOOTH"}:
        raise ValueError("unknown target %r" % (target,))
    if selection == "CLUSTER":
        return (classes.rough if target == "ROUGH" else classes.smooth).copy()
    if selection != "EQUAL_COUNT":
        raise ValueError("unknown selection %r" % (selection,))
    rough_pick, smooth_pick = equal_count_masks(classes.rough, classes.valid, seed=seed)
    return rough_pick if target == "ROUGH" else smooth_pick


#: Each option of :class:`NoiseOptions` (and property of the Masking Noise
#: operator) and the Scene setting it defaults to.
MASKING_SETTINGS = (
    ("target", "masking_target"),
    ("amplitude_percent", "masking_amplitude_percent"),
    ("seed", "masking_seed"),
    ("selection", "masking_selection"),
    ("output", "masking_output"),
    ("measure", "masking_measure"),
)


@dataclass
class NoiseOptions:
    """How :func:`apply_masking_noise` noises an object; the Scene's masking
    settings give the defaults (:meth:`from_settings`)."""

    target: str = "ROUGH"  # 'ROUGH', 'SMOOTH' or 'ALL'
    amplitude_percent: float = 0.15  # of the bounding box's largest side
    seed: int = 0
    selection: str = "CLUSTER"  # or 'EQUAL_COUNT'
    output: str = "NEW_OBJECT"  # or 'IN_PLACE'
    measure: bool = True  # Hausdorff mean and MSDM2 against the original
    # NEW_OBJECT only: the copy's name (default: copy_name()), where it goes
    # (default: the original's collections) and whether it keeps the modifiers.
    name: Optional[str] = None
    collections: Optional[Sequence] = None
    keep_modifiers: bool = True

    @classmethod
    def from_settings(cls, settings, **overrides):
        values = {name: getattr(settings, setting) for name, setting in MASKING_SETTINGS}
        values.update(overrides)
        return cls(**values)


@dataclass
class NoiseResult:
    """What :func:`apply_masking_noise` did."""

    source_name: str
    object_name: str  # the noisy object: the copy, or the source in place
    target: str
    selection: str
    output: str
    seed: int
    amplitude_percent: float
    amplitude: float  # model units
    maxdim: float
    moved: int
    n_rough: int
    n_smooth: int
    computed_roughness: bool
    noisy: Optional[NoisedMesh] = None  # its as_dict() is the experiment's schema
    seconds: float = 0.0
    notes: List[str] = field(default_factory=list)

    def message(self):
        what = {"ROUGH": "rough cluster", "SMOOTH": "smooth cluster", "ALL": "all vertices"}[self.target]
        msg = "Noise on the %s of %s (%s vertices, %s%.3g%% of the box)" % (
            what,
            self.source_name,
            format(self.moved, ","),
            "\u00b1",
            self.amplitude_percent,
        )
        if self.measured:
            msg += ": Hausdorff mean %.3g of the box, MSDM2 %.3f" % (self.noisy.hausdorff_mean, self.noisy.msdm2)
        if self.output == "NEW_OBJECT":
            msg += ", in %s" % self.object_name
        return msg

    @property
    def measured(self):
        return self.noisy is not None and self.noisy.measured

    def as_dict(self):
        out = {
            "object": self.object_name,
            "source": self.source_name,
            "target": self.target,
            "selection": self.selection,
            "output": self.output,
            "seed": self.seed,
            "amplitude_percent": self.amplitude_percent,
            "amplitude_model_units": self.amplitude,
            "maxdim": self.maxdim,
            "seconds": self.seconds,
        }
        if self.noisy is not None:
            out.update(self.noisy.as_dict())
        out["seconds"] = self.seconds
        return out


def copy_name(source_name, target, selection):
    name = "%s_noise_%s" % (source_name, target.lower())
    if selection == "EQUAL_COUNT" and target != "ALL":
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


def apply_masking_noise(context, obj, options=None, settings=None, compute_options=None, state=None, classes=None):
    """Put the masking noise on ``obj`` as ``options`` (:class:`NoiseOptions`,
    default: the Scene's settings) say; return a :class:`NoiseResult`.

    ``compute_options`` (:class:`.compute.ComputeOptions`) for a roughness computed first;
    ``state``/``classes`` may be passed when the caller already has them (the
    demo), to classify once.  A new copy is placed beside the original along x.
    """
    t0 = time.perf_counter()
    if settings is None:
        settings = getattr(context.scene, "roughness", None)
    if options is None:
        options = NoiseOptions.from_settings(settings)
    if options.output not in {"NEW_OBJECT", "IN_PLACE"}:
        raise ValueError("unknown output %r" % (options.output,))
    amplitude_percent = float(options.amplitude_percent)
    if amplitude_percent < 0 or not np.isfinite(amplitude_percent):
        raise clusters.MaskingError("The amplitude must be a non-negative percentage")
    if state is None:
        state = clusters.ensure_roughness(context, obj, compute_options, settings)
    if classes is None:
        classes = clusters.classify_state(state)
    target, selection = options.target, options.selection
    mask = noise_mask(classes, target, selection, options.seed)
    if not mask.any():
        raise clusters.MaskingError(
            "%s: the %s cluster is empty (%s), nothing to noise"
            % (obj.name, target.lower(), "the roughness is constant" if not classes.split else "no vertex in it")
        )
    v, f = state.vertices, state.faces
    d = bbox_maxdim(v, state.valid)
    noisy = noised_mesh(
        v, f, mask, amplitude_percent / 100.0, options.seed, d, options.measure, target.lower(), selection.lower()
    )
    notes = list(state.notes)

    with bridge.object_mode(context):
        if options.output == "NEW_OBJECT":
            collections = options.collections
            if collections is None:
                collections = list(obj.users_collection) or [context.scene.collection]
            had_keys = obj.data.shape_keys is not None
            new = make_copy(
                obj, options.name or copy_name(obj.name, target, selection), collections, options.keep_modifiers
            )
            if had_keys:
                notes.append("%s: the shape keys were not copied, the copy is the noisy basis" % new.name)
            bridge.write_positions(new, noisy.vertices)
            new.matrix_world = beside(context, obj)
            target_obj = new
        else:
            moved_keys = bridge.write_positions(obj, noisy.vertices)
            if moved_keys:
                notes.append(
                    "%s: the noise went on all %d shape keys, so each keeps its offset "
                    "from the basis" % (obj.name, moved_keys)
                )
            target_obj = obj
    # The stored roughness no longer describes the moved vertices; the
    # fingerprint says so (positions hash), so the next run recomputes.
    result = NoiseResult(
        obj.name,
        target_obj.name,
        target,
        selection,
        options.output,
        int(options.seed),
        amplitude_percent,
        float(amplitude_percent / 100.0 * d),
        d,
        noisy.moved,
        classes.n_rough,
        classes.n_smooth,
        state.computed,
        noisy,
        0.0,
        notes,
    )
    target_obj["masking_target"] = target
    target_obj["masking_selection"] = selection
    target_obj["masking_amplitude_percent"] = amplitude_percent
    target_obj["masking_seed"] = int(options.seed)
    target_obj["masking_moved_vertices"] = noisy.moved
    if noisy.measured:
        target_obj["masking_hausdorff_mean"] = noisy.hausdorff_mean
        target_obj["masking_msdm2"] = noisy.msdm2
    result.seconds = time.perf_counter() - t0
    return result


def _world_box(obj, matrix=None):
    """(lo, hi) of the world-space bounding box of ``obj``'s mesh vertices.

    From the vertices, not ``obj.bound_box``: a mesh written by a script in
    this same step has a bound box of zeros until the depsgraph is evaluated
    (the copy then landed 1 m away whatever the object's size)."""
    n = len(obj.data.vertices)
    co = np.empty(3 * n, np.float64)
    obj.data.vertices.foreach_get("co", co)
    m = np.array(matrix if matrix is not None else obj.matrix_world, np.float64)
    world = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
    return world.min(axis=0), world.max(axis=0)


def _view(context):
    """(area, region, region_data) of the 3D view the operator runs in, or Nones."""
    area = getattr(context, "area", None)
    rv3d = getattr(context, "region_data", None)
    if area is None or area.type != "VIEW_3D" or rv3d is None:
        return None, None, None
    region = next((r for r in area.regions if r.type == "WINDOW"), None)
    return area, region, rv3d


def beside(context, obj, gap=0.1):
    """The world matrix that puts a copy of ``obj`` beside it, at its own size.

    Moved by the width of the object's bounding box (plus ``gap`` of it)
    along the view's horizontal, to the left: the sidebar, where the button
    is, covers the right of the view. Without a 3D view (a script, the
    batch) along the world's -x. In a view, the view then takes in both
    objects when the copy would not be seen (:func:`frame_both`)."""
    from mathutils import Matrix, Vector

    _, _, rv3d = _view(context)
    left = Vector((-1.0, 0.0, 0.0))
    if rv3d is not None:
        left = rv3d.view_rotation @ Vector((-1.0, 0.0, 0.0))
    lo, hi = _world_box(obj)
    axis = np.array(left, np.float64)
    # The box's extent along the axis: the projection of its size vector on |axis|.
    width = float(np.abs(axis) @ (hi - lo))
    if not width > 0:
        width = float(np.max(hi - lo)) or 1.0
    matrix = Matrix.Translation(left * (width * (1.0 + gap))) @ obj.matrix_world
    if rv3d is not None:
        frame_both(context, lo, hi, matrix, obj)
    return matrix


def frame_both(context, lo, hi, copy_matrix, obj):
    """Move and widen the 3D view so that the original and its copy (world
    box ``lo``-``hi`` and the same box moved by ``copy_matrix``) are both in
    the part of the view that the sidebar leaves free; nothing changes when
    they already are."""
    from bpy_extras.view3d_utils import location_3d_to_region_2d
    from mathutils import Vector

    area, region, rv3d = _view(context)
    if region is None:
        return
    clo, chi = _world_box(obj, copy_matrix)
    lo, hi = np.minimum(lo, clo), np.maximum(hi, chi)
    ui = next((r for r in area.regions if r.type == "UI"), None)
    free_width = region.width - (ui.width if ui is not None and ui.width > 1 else 0)
    corners = [Vector((x, y, z)) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]

    def in_view():
        rv3d.update()  # the projection follows view_location and view_distance
        for c in corners:
            p = location_3d_to_region_2d(region, rv3d, c)
            if p is None or not (0 <= p.x <= free_width and 0 <= p.y <= region.height):
                return False
        return True

    if in_view():
        return
    rv3d.view_location = Vector(((lo + hi) / 2.0).tolist())
    rv3d.view_distance = max(rv3d.view_distance, float(np.linalg.norm(hi - lo)) / 2.0)
    for _ in range(40):  # widen by steps until every corner is inside
        if in_view():
            break
        rv3d.view_distance *= 1.25


def store_result(settings, result):
    out = settings.masking_result
    out.done = True
    out.source = result.source_name
    out.object = result.object_name
    out.target = result.target
    out.selection = result.selection
    out.moved = result.moved
    out.amplitude_percent = result.amplitude_percent
    out.seconds = result.seconds
    out.measured = result.measured
    # The source's map chose the cluster; the copy must still exist: the panel
    # marks these figures stale otherwise.
    source = bpy.data.objects.get(result.source_name)
    noisy = bpy.data.objects.get(result.object_name)
    lines = [writeback.map_record(source)] if source is not None else []
    if noisy is not None and noisy is not source:
        lines.append(writeback.map_record(noisy, maps=False))
    out.maps = "\n".join(lines)
    if result.measured:
        out.hausdorff_relative = result.noisy.hausdorff_mean
        out.hausdorff_max_relative = result.noisy.hausdorff_max
        out.msdm2 = result.noisy.msdm2
