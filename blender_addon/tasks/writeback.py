"""A roughness map back into Blender: the one path of Compute Roughness and Live.

A map is written in two halves so that the main thread does as little as
possible (on the dragon the colours and the split take 0.4 s of numpy):

1. :func:`prepare_map`, in any thread, on arrays only: the colours, the
   fingerprint and the rough count of one object's result;
2. :func:`write_map` and :func:`store_figures`, on the main thread: the
   attributes and the fingerprint into the mesh, the figures into the panel's
   ``compute_result``.

The fingerprint (:func:`fingerprint`) names what a map was computed from:
the measure's version and parameters, and the mesh.  Every result the panel
shows keeps the fingerprints of the maps it describes (:func:`map_record`),
so the panel can tell when they no longer describe the current maps
(:func:`stale_reason`): an object deleted, a map recomputed by Live or
Compute.
"""

import hashlib
from dataclasses import dataclass
from typing import Optional

import bpy
import numpy as np

from .. import bridge
from ..core import RoughnessParams, classify_rough
from ..core.coarse import bulk_side
from ..core.colormap import auto_range, roughness_colors
from ..core.mesh import referenced_vertices

#: Mesh custom property holding the fingerprint of the stored roughness.
FINGERPRINT_PROPERTY = "roughness_fingerprint"


def fingerprint(vertices, faces, measure: RoughnessParams):
    """A string that changes when the roughness of ``vertices``/``faces``
    with ``measure`` would: the measure's version and parameters
    (:meth:`~..core.params.RoughnessParams.fingerprint`), the vertex and
    triangle counts and a hash of the float32 positions and the triangles
    (a few milliseconds for a million vertices, against minutes for the map)."""
    h = hashlib.blake2b(digest_size=16)
    h.update(np.ascontiguousarray(vertices, dtype=np.float32).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    return "%s n=%d m=%d %s" % (measure.fingerprint(), len(vertices), len(faces), h.hexdigest())


def color_range(values, range_mode, color_min, color_max):
    """The values shown dark blue and red: the settings' fixed range, or the
    1st to 99th percentile of ``values`` (all the maps of a run together)."""
    if range_mode == "FIXED":
        return float(color_min), float(color_max)
    return auto_range(values)


@dataclass
class PreparedMap:
    """One object's map with everything the main thread writes already made."""

    object_name: str
    result: object  # a RoughnessResult
    colors: np.ndarray  # (N, 4) scene-linear RGBA
    fingerprint: str
    rough_count: int  # vertices in the rough cluster, as Classify and the batch split them
    bulk: float = 1.0  # core.coarse.bulk_side of the vertices: below MOSTLY_EMPTY the box is mostly empty

    @property
    def roughness(self):
        return self.result.roughness


def prepare_map(object_name, vertices, faces, result, measure, colors_between, known_fingerprint=None):
    """The :class:`PreparedMap` of ``result``; arrays only, so any thread may call it.

    The rough count is taken among the vertices a face uses, so an unused
    vertex (roughness 0) cannot pull the threshold down."""
    values = result.roughness
    colors, _ = roughness_colors(values, colors_between[0], colors_between[1], linear=True)
    valid = referenced_vertices(len(values), faces)
    return PreparedMap(
        object_name,
        result,
        colors,
        known_fingerprint or fingerprint(vertices, faces, measure),
        int(np.count_nonzero(classify_rough(values, valid))),
        bulk_side(vertices),
    )


def write_map(obj, prepared: PreparedMap):
    """The map's attributes and fingerprint into ``obj``'s mesh (Object mode;
    a :class:`~..bridge.BridgeError` when the vertex count no longer matches)."""
    bridge.write_roughness(obj, prepared.roughness, prepared.colors)
    obj.data[FINGERPRINT_PROPERTY] = prepared.fingerprint


def store_figures(settings, maps, seconds, colors_between, measure):
    """The panel's figures of the written ``maps`` (a run's, or Live's one)."""
    n = sum(len(m.roughness) for m in maps)
    out = settings.compute_result
    out.done = True
    out.objects = len(maps)
    out.vertices = n
    out.seconds = seconds
    out.min = float(min(m.roughness.min() for m in maps))
    out.max = float(max(m.roughness.max() for m in maps))
    out.color_min, out.color_max = float(colors_between[0]), float(colors_between[1])
    out.rough_share = sum(m.rough_count for m in maps) / n if n else -1.0
    out.mean_edge_percent = 100.0 * max(m.result.mean_edge_length for m in maps)
    out.epsilon_percent = 100.0 * measure.epsilon
    out.bulk_percent = 100.0 * min(m.bulk for m in maps)
    out.object_names = ", ".join(m.object_name for m in maps)[:200]
    out.backend = "/".join(sorted({getattr(m.result, "backend", "numpy") for m in maps}))
    out.threads = max(int(getattr(m.result, "threads", 1) or 1) for m in maps)
    out.maps = "\n".join("%s\t%s" % (m.object_name, m.fingerprint) for m in maps)


# ---------------------------------------------------------------------------
# Whether a stored result still describes the current maps

#: In a record: the object must exist; its map does not matter (a noisy copy).
ANY_MAP = "*"


def map_record(*objects, maps=True):
    """The record that :func:`stale_reason` checks: for each object its name
    and the fingerprint of its map (``maps=False``: only that it exists)."""
    lines = []
    for obj in objects:
        fp = str(obj.data.get(FINGERPRINT_PROPERTY, "")) if maps else ANY_MAP
        lines.append("%s\t%s" % (obj.name, fp))
    return "\n".join(lines)


def stale_reason(record) -> Optional[str]:
    """Why a result stored with ``record`` no longer describes the current
    maps (a short line for the sidebar), or None while it does.  An empty
    record (a result of an older file) cannot be checked and counts as current."""
    for line in record.splitlines():
        name, _, fp = line.partition("\t")
        obj = bpy.data.objects.get(name)
        if obj is None or obj.type != "MESH":
            return "%s is gone" % name
        if fp != ANY_MAP and str(obj.data.get(FINGERPRINT_PROPERTY, "")) != fp:
            return "%s's map changed" % name
    return None
