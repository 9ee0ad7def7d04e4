"""Blender mesh <-> numpy arrays.

Everything here moves data with ``foreach_get``/``foreach_set`` into and out
of preallocated arrays: no Python loop ever runs over the vertices.  Nothing
here computes geometry; that is the core's job.

Edit mode
    While a mesh is in Edit mode its geometry lives in an edit BMesh, and the
    Mesh's own attribute arrays are empty.  Reading calls
    ``Object.update_from_editmode()`` first, so the arrays hold the current
    edit mesh.  Writing needs Object mode: :func:`object_mode` leaves Edit
    mode around the writes and enters it again, so the edit mesh is rebuilt
    from the mesh, with its selection and the new attributes, and the result
    is still there after leaving Edit mode.  (Reloading the edit BMesh in
    place with ``bm.clear(); bm.from_mesh(...)`` also works, but makes
    Blender 3.4 crash on exit after an undo in Edit mode.)

Modifiers
    With ``use_modifiers`` the arrays come from the evaluated mesh.  The map
    is written on the original vertices, which is only meaningful when the
    modifiers keep the vertex count (and order): otherwise
    :class:`BridgeError` says so.
"""

import contextlib

import bpy
import numpy as np

__all__ = [
    "BridgeError",
    "ROUGHNESS_ATTRIBUTE",
    "COLOR_ATTRIBUTE",
    "is_editable",
    "mesh_arrays",
    "read_vertices",
    "read_triangles",
    "read_point_float",
    "read_point_color",
    "write_roughness",
    "write_vertex_group",
    "write_point_color",
    "write_positions",
    "new_mesh_object",
    "set_shading",
]

#: Name of the float POINT attribute holding the raw roughness values.
ROUGHNESS_ATTRIBUTE = "roughness"
#: Name of the FLOAT_COLOR POINT attribute holding the colour map.
COLOR_ATTRIBUTE = "roughness_color"


class BridgeError(ValueError):
    """A mesh that cannot be read or written as asked, with a message for
    the user."""


def is_editable(obj):
    """Whether the add-on may write to ``obj``'s mesh: neither the object nor
    its mesh is linked from a library (library overrides of the mesh cannot
    take new attributes either)."""
    me = obj.data
    for id_ in (obj, me):
        if id_ is None or id_.library is not None:
            return False
        # ID.is_editable exists from Blender 3.5 on.
        if not getattr(id_, "is_editable", True):
            return False
    if getattr(me, "override_library", None) is not None:
        return False
    return True


def read_vertices(me):
    """Vertex positions of ``me`` (object space) as an (N, 3) float64 array."""
    n = len(me.vertices)
    co = np.empty(n * 3, dtype=np.float32)
    me.vertices.foreach_get("co", co)
    return co.reshape(n, 3).astype(np.float64)


def read_triangles(me):
    """The loop triangles of ``me`` as an (M, 3) int64 array of vertex
    indices.  Quads and n-gons are triangulated by Blender, the way it draws
    them."""
    me.calc_loop_triangles()
    m = len(me.loop_triangles)
    tris = np.empty(m * 3, dtype=np.int32)
    me.loop_triangles.foreach_get("vertices", tris)
    return tris.reshape(m, 3).astype(np.int64)


def mesh_arrays(obj, depsgraph=None, use_modifiers=False):
    """``(vertices, faces)`` of a mesh object, ready for the core.

    In Edit mode the current edit mesh is read.  With ``use_modifiers`` the
    evaluated mesh is read from ``depsgraph`` (the context's evaluated
    depsgraph if ``None``); :class:`BridgeError` is raised when its vertex
    count differs from the original mesh's.
    """
    if obj.type != "MESH":
        raise BridgeError("%s is not a mesh" % obj.name)
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    me = obj.data
    n_orig = len(me.vertices)
    if not use_modifiers or not _has_visible_modifiers(obj):
        return read_vertices(me), read_triangles(me)

    if depsgraph is None:
        depsgraph = bpy.context.evaluated_depsgraph_get()
    obj_eval = obj.evaluated_get(depsgraph)
    me_eval = obj_eval.to_mesh()
    try:
        n_eval = len(me_eval.vertices)
        if n_eval != n_orig:
            raise BridgeError(
                "%s: the modifiers change the vertex count (%d -> %d), so the map "
                "cannot be stored on the original vertices. Apply the modifiers, "
                "disable those that add or remove vertices (Subdivision, Mirror, "
                "Array, Decimate, ...), or turn off 'Use Modifiers'." % (obj.name, n_orig, n_eval)
            )
        return read_vertices(me_eval), read_triangles(me_eval)
    finally:
        obj_eval.to_mesh_clear()


def _has_visible_modifiers(obj):
    """Whether a modifier is shown in the viewport (in Edit mode: also in
    Edit mode), i.e. whether the evaluated mesh can differ from the mesh."""
    edit = obj.mode == "EDIT"
    return any(m.show_viewport and (m.show_in_editmode or not edit) for m in obj.modifiers)


def _point_attribute(me, name, data_type, collection):
    """The POINT attribute ``name`` of ``me`` with ``data_type``, kept if it
    has that type, else created (in ``collection``) or replaced, so that
    rerunning never piles up attributes."""
    attr = me.attributes.get(name)
    if attr is not None and (attr.data_type != data_type or attr.domain != "POINT"):
        me.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = collection.new(name, data_type, "POINT")
    return attr


def _float_attribute(me, name):
    """The float POINT attribute ``name`` of ``me`` (see :func:`_point_attribute`)."""
    return _point_attribute(me, name, "FLOAT", me.attributes)


def _color_attribute(me, name):
    """The colour POINT attribute ``name`` of ``me``, made through ``color_attributes``."""
    return _point_attribute(me, name, "FLOAT_COLOR", me.color_attributes)


def _write_attributes(me, roughness, colors, roughness_name, color_name):
    rough_attr = _float_attribute(me, roughness_name)
    # Fetch again: creating the colour attribute may reallocate the layers.
    color_attr = _color_attribute(me, color_name)
    rough_attr = me.attributes[roughness_name]
    rough_attr.data.foreach_set("value", roughness)
    color_attr.data.foreach_set("color", colors)


def _make_active_color(me, color_name):
    colors = me.color_attributes
    attr = colors.get(color_name)
    if attr is None:
        return
    colors.active_color = attr
    # The "render" colour is what Workbench renders and what the viewport
    # shows in Attribute colour mode in some versions.
    if hasattr(colors, "render_color_index"):
        for i, a in enumerate(colors):
            if a.name == color_name:
                colors.render_color_index = i
                break


@contextlib.contextmanager
def object_mode(context):
    """Leave mesh Edit mode for the duration of the block, then enter it
    again (mesh attribute arrays cannot be written in Edit mode).  Does
    nothing in Object mode.  All the objects in Edit mode leave it."""
    if context.mode != "EDIT_MESH":
        yield
        return
    bpy.ops.object.mode_set(mode="OBJECT")
    try:
        yield
    finally:
        bpy.ops.object.mode_set(mode="EDIT")


def write_roughness(obj, roughness, colors, roughness_name=ROUGHNESS_ATTRIBUTE, color_name=COLOR_ATTRIBUTE):
    """Write the roughness values (float POINT attribute) and their colours
    (FLOAT_COLOR POINT attribute, made the active and render colour) on
    ``obj``'s mesh, replacing earlier ones.  The object must be in Object
    mode (see :func:`object_mode`).

    ``roughness``: (N,) values; ``colors``: (N, 4) scene-linear RGBA.
    """
    if obj.mode == "EDIT":
        raise BridgeError("%s is in Edit mode: write inside bridge.object_mode()" % obj.name)
    me = obj.data
    roughness = np.ascontiguousarray(roughness, dtype=np.float32).ravel()
    colors = np.ascontiguousarray(colors, dtype=np.float32).ravel()
    n = len(me.vertices)
    if roughness.size != n or colors.size != 4 * n:
        raise BridgeError(
            "%s: the mesh has %d vertices but the result has %d values; "
            "was it edited during the computation?" % (obj.name, n, roughness.size)
        )
    _write_attributes(me, roughness, colors, roughness_name, color_name)
    _make_active_color(me, color_name)
    me.update()


def _remove_mesh(me):
    key = getattr(me, "shape_keys", None)
    bpy.data.meshes.remove(me)
    if key is not None and key.users == 0:
        try:
            bpy.data.shape_keys.remove(key)
        except (AttributeError, RuntimeError, ReferenceError):
            pass


def read_point_float(obj, name=ROUGHNESS_ATTRIBUTE):
    """The values of float POINT attribute ``name`` as (N,) float32, or
    ``None`` if it is missing (reads the edit mesh in Edit mode)."""
    with _readable_mesh(obj) as me:
        attr = me.attributes.get(name)
        if attr is None or attr.data_type != "FLOAT" or attr.domain != "POINT":
            return None
        out = np.empty(len(me.vertices), dtype=np.float32)
        attr.data.foreach_get("value", out)
        return out


def read_point_color(obj, name=COLOR_ATTRIBUTE):
    """The colours of FLOAT_COLOR POINT attribute ``name`` as (N, 4)
    float32 (scene-linear), or ``None`` if it is missing."""
    with _readable_mesh(obj) as me:
        attr = me.attributes.get(name)
        if attr is None or attr.data_type != "FLOAT_COLOR" or attr.domain != "POINT":
            return None
        out = np.empty(len(me.vertices) * 4, dtype=np.float32)
        attr.data.foreach_get("color", out)
        return out.reshape(-1, 4)


@contextlib.contextmanager
def _readable_mesh(obj):
    """The object's mesh with readable attribute arrays: the mesh itself in
    Object mode, a temporary copy of the edit mesh in Edit mode."""
    if obj.mode != "EDIT":
        yield obj.data
        return
    obj.update_from_editmode()
    tmp = obj.data.copy()
    try:
        yield tmp
    finally:
        _remove_mesh(tmp)


def write_vertex_group(obj, name, mask, weight=1.0):
    """Make vertex group ``name`` of ``obj`` hold exactly the vertices where
    ``mask`` (N,) is true, with ``weight``; an existing group of that name is
    emptied first.  The object must be in Object mode.  Returns the group.

    (``VertexGroup.add`` takes the index list in one call: no Python loop
    over the vertices.)"""
    if obj.mode == "EDIT":
        raise BridgeError("%s is in Edit mode: write inside bridge.object_mode()" % obj.name)
    mask = np.asarray(mask, dtype=bool).ravel()
    n = len(obj.data.vertices)
    if mask.size != n:
        raise BridgeError("%s: the mesh has %d vertices but the mask has %d values" % (obj.name, n, mask.size))
    group = obj.vertex_groups.get(name)
    if group is None:
        group = obj.vertex_groups.new(name=name)
    else:
        group.remove(list(range(n)))
    indices = np.flatnonzero(mask)
    if indices.size:
        group.add(indices.tolist(), float(weight), "REPLACE")
    return group


def write_point_color(obj, name, colors, make_active=True):
    """Write (N, 4) scene-linear RGBA ``colors`` as the FLOAT_COLOR POINT
    attribute ``name`` (replacing an attribute of that name and another
    type), made the active and render colour when ``make_active``.  The
    object must be in Object mode."""
    if obj.mode == "EDIT":
        raise BridgeError("%s is in Edit mode: write inside bridge.object_mode()" % obj.name)
    me = obj.data
    colors = np.ascontiguousarray(colors, dtype=np.float32).ravel()
    if colors.size != 4 * len(me.vertices):
        raise BridgeError(
            "%s: the mesh has %d vertices but %d colours were given" % (obj.name, len(me.vertices), colors.size // 4)
        )
    attr = _color_attribute(me, name)
    attr.data.foreach_set("color", colors)
    if make_active:
        _make_active_color(me, name)
    me.update()
    return attr


def write_positions(obj, vertices):
    """Move the vertices of ``obj``'s mesh to ``vertices`` (N, 3), in place.

    With shape keys, the same displacement is added to every key block (the
    basis and the keys), so that each key keeps its offset from the basis and
    the displayed shape moves by the displacement whatever the key values
    (writing the mesh alone would be hidden, or undone, by the keys).  The
    object must be in Object mode.  Returns the number of key blocks moved.
    """
    if obj.mode == "EDIT":
        raise BridgeError("%s is in Edit mode: write inside bridge.object_mode()" % obj.name)
    me = obj.data
    n = len(me.vertices)
    new = np.asarray(vertices, dtype=np.float64)
    if new.shape != (n, 3):
        raise BridgeError("%s: the mesh has %d vertices but %d positions were given" % (obj.name, n, len(new)))
    delta = new - read_vertices(me)
    me.vertices.foreach_set("co", np.ascontiguousarray(new, dtype=np.float32).ravel())
    moved = 0
    key = me.shape_keys
    if key is not None:
        co = np.empty(3 * n, dtype=np.float32)
        for block in key.key_blocks:
            block.data.foreach_get("co", co)
            block.data.foreach_set("co", (co.reshape(n, 3).astype(np.float64) + delta).astype(np.float32).ravel())
            moved += 1
    me.update()
    return moved


def new_mesh_object(name, vertices, faces, collection):
    """A new mesh object ``name`` holding the triangles ``faces`` (M, 3) on
    ``vertices`` (N, 3), linked to ``collection``; the vertex order is kept
    (Blender's ``validate`` never reorders or removes vertices)."""
    me = bpy.data.meshes.new(name)
    vertices = np.ascontiguousarray(vertices, dtype=np.float32)
    faces = np.ascontiguousarray(faces, dtype=np.int32)
    n, m = len(vertices), len(faces)
    me.vertices.add(n)
    me.vertices.foreach_set("co", vertices.ravel())
    me.loops.add(3 * m)
    me.loops.foreach_set("vertex_index", faces.ravel())
    me.polygons.add(m)
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * m, 3, dtype=np.int32))
    try:  # writable up to 3.x, derived from loop_start from 4.0 on
        me.polygons.foreach_set("loop_total", np.full(m, 3, dtype=np.int32))
    except (AttributeError, TypeError, RuntimeError):
        pass
    me.update(calc_edges=True)
    me.validate(clean_customdata=False)
    obj = bpy.data.objects.new(name, me)
    collection.objects.link(obj)
    return obj


def set_shading(me, smooth=True, sharp_angle=None):
    """Smooth or flat shading on every face of ``me``.  When smooth, edges
    whose faces meet at more than ``sharp_angle`` (radians) stay sharp (3.x:
    auto smooth; 4.1+: sharp edges from the angle)."""
    if not smooth:
        if hasattr(me, "shade_flat"):  # 4.1+
            me.shade_flat()
        else:
            me.polygons.foreach_set("use_smooth", np.zeros(len(me.polygons), dtype=bool))
    elif hasattr(me, "shade_smooth"):  # 4.1+
        me.shade_smooth()
        if sharp_angle is not None and hasattr(me, "set_sharp_from_angle"):
            me.set_sharp_from_angle(angle=sharp_angle)
    else:
        me.polygons.foreach_set("use_smooth", np.ones(len(me.polygons), dtype=bool))
        if sharp_angle is not None and hasattr(me, "use_auto_smooth"):
            me.use_auto_smooth = True
            me.auto_smooth_angle = sharp_angle
    me.update()
