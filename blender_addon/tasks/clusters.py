"""Classifying objects' vertices into rough and smooth (paper §6, spec §5),
what Classify Rough / Smooth does, without the operator.

The vertices are split into a rough and a smooth cluster by the exact 1-D
2-means of the core (:func:`..core.classify_rough`) on the ``roughness``
attribute.  The operator writes:

- two vertex groups, ``rough`` and ``smooth`` (weight 1), so that a Displace,
  Smooth or Decimate modifier can be limited to one cluster;
- a two-colour FLOAT_COLOR POINT attribute ``roughness_classes``, green for
  rough and blue for smooth as in the paper's Figure 7 (grey for vertices no
  face uses, which belong to neither cluster), made the active colour.

The roughness is computed first when the mesh has none, or when it is stale.
"Stale" is decided by the fingerprint Compute Roughness stores with the map
(:func:`.writeback.fingerprint`: the version and parameters of the measure,
the vertex and triangle counts and a hash of the positions and triangles).  A map written by
another tool, without a fingerprint, is recomputed once, then reused.

Everything here works on the base mesh, before the modifiers: the masking
tools move the base vertices, so they classify them.
"""

from dataclasses import dataclass, field, replace
from typing import List

import numpy as np

from .. import bridge
from ..core.colormap import srgb_to_linear
from ..core.masking import two_means_1d
from ..core.mesh import referenced_vertices
from . import compute, writeback
from .writeback import FINGERPRINT_PROPERTY, fingerprint

#: Name of the two-colour attribute.
CLASSES_ATTRIBUTE = "roughness_classes"
#: Vertex group names.
ROUGH_GROUP = "rough"
SMOOTH_GROUP = "smooth"
#: sRGB colours of Figure 7: green rough, blue smooth; grey for no cluster.
ROUGH_COLOR = (0.10, 0.75, 0.15)
SMOOTH_COLOR = (0.15, 0.35, 0.95)
NONE_COLOR = (0.5, 0.5, 0.5)


class MaskingError(ValueError):
    """A mesh the masking tools cannot work on, with a message for the user."""


def masking_options(settings):
    """Compute Roughness's options from the Scene's settings, on the base mesh."""
    return replace(compute.ComputeOptions.from_settings(settings), use_modifiers=False)


@dataclass
class RoughnessState:
    """The base mesh of an object with an up-to-date roughness map."""

    object_name: str
    vertices: np.ndarray  # (N, 3) float64, object space
    faces: np.ndarray  # (M, 3) int64
    roughness: np.ndarray  # (N,) float64, as stored in the attribute
    valid: np.ndarray  # (N,) bool, referenced by a triangle
    computed: bool  # computed now (missing or stale) rather than reused
    notes: List[str] = field(default_factory=list)


def check_object(obj):
    """Raise :class:`MaskingError` unless the masking tools can write to ``obj``."""
    if obj is None:
        raise MaskingError("No active object: select a mesh object")
    if obj.type != "MESH":
        raise MaskingError("%s is not a mesh (%s)" % (obj.name, obj.type.lower()))
    if not bridge.is_editable(obj):
        raise MaskingError("%s is linked from a library and cannot be edited" % obj.name)


def base_notes(obj):
    """What the user should know about the object's shape keys and modifiers."""
    notes = []
    if any(m.show_viewport for m in obj.modifiers):
        notes.append("%s has modifiers: the masking tools work on the base mesh, under the modifier stack" % obj.name)
    if obj.data.shape_keys is not None:
        notes.append("%s has shape keys: the masking tools work on the base mesh (the basis)" % obj.name)
    return notes


def ensure_roughness(context, obj, compute_options=None, settings=None):
    """The base mesh of ``obj`` and its roughness, computed first when missing
    or stale (see the module's docstring); returns a :class:`RoughnessState`.

    ``compute_options`` (:class:`.compute.ComputeOptions`) default to the
    Scene's settings (always on the base mesh);
    ``settings`` receive the figures of a computation, as Compute Roughness
    stores them.
    """
    check_object(obj)
    if settings is None:
        settings = getattr(context.scene, "roughness", None)
    if compute_options is None:
        compute_options = masking_options(settings)
    else:
        compute_options = replace(compute_options, use_modifiers=False)
    vertices, faces = bridge.mesh_arrays(obj, use_modifiers=False)
    if len(vertices) == 0 or len(faces) == 0:
        raise MaskingError("%s has no faces" % obj.name)
    fp = fingerprint(vertices, faces, compute_options.measure)
    values = bridge.read_point_float(obj, bridge.ROUGHNESS_ATTRIBUTE)
    computed = False
    if values is None or obj.data.get(FINGERPRINT_PROPERTY) != fp:
        summary = compute.compute_objects(context, objects=[obj], options=compute_options, settings=settings)
        if obj.name not in summary.done:
            reasons = [m for _, m in summary.failed] + [r for _, r in summary.skipped]
            raise MaskingError(
                "%s: the roughness could not be computed: %s" % (obj.name, "; ".join(reasons) or "unknown reason")
            )
        values = bridge.read_point_float(obj, bridge.ROUGHNESS_ATTRIBUTE)
        computed = True
    valid = referenced_vertices(len(vertices), faces)
    return RoughnessState(obj.name, vertices, faces, values.astype(np.float64), valid, computed, base_notes(obj))


@dataclass
class Classes:
    """The rough / smooth split of an object's vertices."""

    rough: np.ndarray  # (N,) bool
    smooth: np.ndarray  # (N,) bool: valid and not rough
    valid: np.ndarray  # (N,) bool
    threshold: float  # rough means roughness > threshold (NaN: no split)
    split: bool  # False when the roughness is constant

    @property
    def n_rough(self):
        return int(self.rough.sum())

    @property
    def n_smooth(self):
        return int(self.smooth.sum())


def classify_state(state):
    """Exact 1-D 2-means of the state's roughness (spec §5)."""
    tm = two_means_1d(state.roughness, state.valid)
    rough = tm.high & state.valid
    return Classes(rough, state.valid & ~rough, state.valid, float(tm.threshold), bool(tm.split))


def class_colors(classes):
    """(N, 4) scene-linear RGBA: green rough, blue smooth, grey neither."""
    n = len(classes.rough)
    colors = np.empty((n, 4), dtype=np.float32)
    colors[:, :3] = srgb_to_linear(NONE_COLOR)
    colors[classes.rough, :3] = srgb_to_linear(ROUGH_COLOR)
    colors[classes.smooth, :3] = srgb_to_linear(SMOOTH_COLOR)
    colors[:, 3] = 1.0
    return colors


def write_classes(obj, classes, make_active=True):
    """The ``rough`` and ``smooth`` vertex groups and the ``roughness_classes``
    colours on ``obj`` (in Object mode)."""
    bridge.write_vertex_group(obj, ROUGH_GROUP, classes.rough)
    bridge.write_vertex_group(obj, SMOOTH_GROUP, classes.smooth)
    bridge.write_point_color(obj, CLASSES_ATTRIBUTE, class_colors(classes), make_active)


def classify_object(context, obj, compute_options=None, settings=None, write=True):
    """Make the roughness of ``obj`` current, classify it and (``write``)
    write the groups and colours; returns ``(state, classes)``."""
    state = ensure_roughness(context, obj, compute_options, settings)
    classes = classify_state(state)
    if write:
        with bridge.object_mode(context):
            write_classes(obj, classes)
    return state, classes


def store_classes(settings, obj, classes):
    out = settings.classes_result
    out.done = True
    out.object = obj.name
    out.rough_count = classes.n_rough
    out.smooth_count = classes.n_smooth
    out.threshold = classes.threshold if classes.split else 0.0
    # The map these classes split: the panel marks them stale once it changes.
    out.maps = writeback.map_record(obj)


def classes_message(obj, classes, computed):
    n = max(int(classes.valid.sum()), 1)
    msg = "%s: %d rough (%.1f%%), %d smooth vertices" % (
        obj.name,
        classes.n_rough,
        100.0 * classes.n_rough / n,
        classes.n_smooth,
    )
    if classes.split:
        msg += ", roughness threshold %.4g" % classes.threshold
    if computed:
        msg += " (roughness computed first)"
    return msg
