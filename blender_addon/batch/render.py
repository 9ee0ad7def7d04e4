"""The blend and png outputs: the colour map on Blender objects, a camera
that frames them standing up, an opaque background of one colour.

The camera follows the demo's rules: a front view, orthographic, framed on
the objects. All the objects of an image share one colour range, and the
png has a legend (the colour bar and its range) in a band under them.

Up axis.  Mesh files are Y-up by convention (OBJ, PLY, OFF and STL scans,
the Armadillo and Bimba among them), as the demo assumes; a .blend is Z-up.
A Y-up file's object is turned +90 degrees about x (its object transform;
the mesh data keep the file's coordinates), as Blender's importers and the
demo do.  The objects of a .blend are never moved: with ``--up y`` the
camera is turned instead.
"""

from __future__ import annotations

import math
from typing import Dict

import numpy as np

from .options import Options
from .outputs import Journal, atomic_output, file_outputs
from .reading import quiet_blender

#: The background of the png, linear RGB (a neutral grey; opaque in every
#: Blender version, where 5.0 would be transparent and 3.4 black).
BACKGROUND = (0.18, 0.18, 0.18)


def up_axis(opts: Options, blend_input: bool) -> str:
    if opts.up != "auto":
        return opts.up
    return "z" if blend_input else "y"


def new_scene(bpy):
    """An empty scene, with the factory UI (so that a written .blend opens
    with the standard screens)."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)


def add_mesh_object(bpy, item, up):
    """The mesh of a file as an object of the scene, Y-up files turned up."""
    from .. import bridge

    obj = bridge.new_mesh_object(item.name, item.vertices, item.faces, bpy.context.scene.collection)
    if up == "y":
        obj.rotation_mode = "XYZ"
        obj.rotation_euler = (math.pi / 2, 0.0, 0.0)
    item.object_name = obj.name
    return obj


def _shading(bpy, opts):
    scene = bpy.context.scene
    for screen in bpy.data.screens:
        for area in screen.areas:
            for space in area.spaces:
                if space.type == "VIEW_3D":
                    space.shading.type = "SOLID"
                    space.shading.color_type = "VERTEX"
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "VERTEX"
    scene.render.engine = "BLENDER_WORKBENCH"
    try:
        scene.view_settings.view_transform = "Standard"
    except TypeError:
        pass
    scene.render.film_transparent = False
    if scene.world is None:
        scene.world = bpy.data.worlds.new("Roughness Background")
    scene.world.color = BACKGROUND
    scene.render.resolution_x, scene.render.resolution_y = opts.png_size
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"


#: The demo's camera rules (``tasks/layout.py``): a front view, looking along
#: +y (the side a Y-up scan's face turns to), tilted down by this many degrees,
#: orthographic and framed on the objects.
ELEVATION_DEGREES = 12.0
#: Parts of the frame's height: the margin above the objects, and the band
#: under them that holds the legend.
TOP_MARGIN = 0.04
LEGEND_BAND = 0.17


def camera_axes(turn_camera):
    """(right, up, view) unit vectors of the camera in world space; the frame
    turned by -90 degrees about x when the scene's up is +Y."""
    e = math.radians(ELEVATION_DEGREES)
    right = np.array([1.0, 0.0, 0.0])
    view = np.array([0.0, math.cos(e), -math.sin(e)])
    up = np.array([0.0, math.sin(e), math.cos(e)])
    if turn_camera:
        turn = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # -90 degrees about x
        right, up, view = turn @ right, turn @ up, turn @ view
    return right, up, view


def world_vertices(obj):
    n = len(obj.data.vertices)
    co = np.empty(3 * n, np.float64)
    obj.data.vertices.foreach_get("co", co)
    m = np.array(obj.matrix_world, np.float64)
    return co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]


def _camera(bpy, objects, opts, turn_camera):
    """An orthographic camera that frames ``objects`` from the front, as the
    demo's figures do, leaving a band under them for the legend; returns the
    frame ``(centre, right, up, view, width, height, near)`` for the legend."""
    from mathutils import Matrix, Vector

    scene = bpy.context.scene
    right, up, view = camera_axes(turn_camera)
    points = [world_vertices(o) for o in objects if len(o.data.vertices)]
    points = np.concatenate(points) if points else np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    r, u, v = points @ right, points @ up, points @ view
    width, height = max(float(np.ptp(r)), 1e-9), max(float(np.ptp(u)), 1e-9)
    res_x, res_y = opts.png_size
    aspect = res_x / res_y
    # The objects fill 92% of the frame's width or the part of its height
    # that the margin and the legend band leave, whichever is reached first.
    free = 1.0 - TOP_MARGIN - LEGEND_BAND
    frame_h = max(height / free, width / (0.92 * aspect))
    frame_w = frame_h * aspect
    # The objects' centre sits in the middle of the free part, above the band.
    centre_u = 0.5 * (u.min() + u.max()) - 0.5 * (LEGEND_BAND - TOP_MARGIN) * frame_h
    centre = 0.5 * (r.min() + r.max()) * right + centre_u * up
    depth = max(float(np.ptp(v)), 1e-9)
    distance = 2.0 * depth + frame_h
    cam_data = bpy.data.cameras.new("Roughness Camera")
    cam_data.type = "ORTHO"
    cam_data.sensor_fit = "AUTO"  # ortho_scale spans the larger side of the frame
    cam_data.ortho_scale = max(frame_w, frame_h)
    cam_data.clip_start = distance * 1e-3
    cam_data.clip_end = distance + 2.0 * depth + frame_h
    cam = bpy.data.objects.new("Roughness Camera", cam_data)
    scene.collection.objects.link(cam)
    location = centre + (float(v.min()) - distance) * view
    # The camera looks along -z of its own frame, with y as the image's up.
    cam.matrix_world = (
        Matrix.Translation(Vector(location.tolist())) @ Matrix(np.stack([right, up, -view], axis=1).tolist()).to_4x4()
    )
    scene.camera = cam
    return {
        "centre": centre,
        "right": right,
        "up": up,
        "view": view,
        "width": frame_w,
        "height": frame_h,
        "near": float(v.min()) - 0.05 * depth,
    }


def shared_range(done, opts: Options):
    """One colour range for every object of the image: ``--color-range``, or
    the automatic range of all their values together (so that a nearly flat
    object among rough ones comes out blue, not red on a range of its own)."""
    from ..core.colormap import auto_range

    if opts.color_range is not None:
        return tuple(opts.color_range)
    values = [result.roughness[valid] for _, result, valid in done if valid.any()]
    return auto_range(np.concatenate(values)) if values else (0.0, 0.0)


def _legend(bpy, frame, color_range):
    """The colour bar with its range, in the band under the objects, facing the camera."""
    from mathutils import Matrix, Vector

    from .. import bridge
    from ..core.colormap import roughness_colors

    lo, hi = color_range
    right, up, view = frame["right"], frame["up"], frame["view"]
    w, h = frame["width"], frame["height"]
    bar_w, bar_h = 0.5 * w, 0.045 * h
    # The band's middle, in front of every object.
    base = frame["centre"] + (-0.5 * h + 0.62 * LEGEND_BAND * h) * up + frame["near"] * view
    n = 64
    t = np.linspace(0.0, 1.0, n + 1)
    xs = (t - 0.5) * bar_w
    verts = np.concatenate([base + np.outer(xs, right), base + np.outer(xs, right) + bar_h * up])
    quads = [(i, i + 1, n + 2 + i) for i in range(n)] + [(i, n + 2 + i, n + 1 + i) for i in range(n)]
    bar = bridge.new_mesh_object("Roughness Legend", verts, np.array(quads), bpy.context.scene.collection)
    values = np.concatenate([lo + t * (hi - lo)] * 2)
    colors, _ = roughness_colors(values, lo, hi, linear=True)
    bridge.write_roughness(bar, values, colors)
    rotation = Matrix(np.stack([right, up, -view], axis=1).tolist()).to_euler()
    size = 0.05 * h

    def text(name, body, where, align_x, align_y):
        curve = bpy.data.curves.new(name, type="FONT")
        curve.body = body
        curve.size = size
        curve.align_x, curve.align_y = align_x, align_y
        obj = bpy.data.objects.new(name, curve)
        obj.location = Vector(where.tolist())
        obj.rotation_euler = rotation
        bpy.context.scene.collection.objects.link(obj)
        return obj

    middle = base + 0.5 * bar_h * up
    gap = 0.015 * w
    # Only characters that Blender 3.4's built-in font has (ASCII).
    return [
        bar,
        text("Roughness Legend min", "%.3g" % lo, middle - (0.5 * bar_w + gap) * right, "RIGHT", "CENTER"),
        text("Roughness Legend max", "%.3g" % hi, middle + (0.5 * bar_w + gap) * right, "LEFT", "CENTER"),
        text(
            "Roughness Legend title",
            "roughness: dark blue smooth, red rough",
            base - 0.3 * bar_h * up,
            "CENTER",
            "TOP",
        ),
    ]


def write_file_outputs(bpy, job, done, opts: Options, journal: Journal, blend_input: bool) -> Dict[str, str]:
    """Write the attributes on the objects of ``done`` (triples of item,
    result, valid), then the blend and png outputs of the file; return
    ``{format: path}``."""
    from .. import bridge
    from ..core.colormap import roughness_colors
    from .writers import colors

    paths = file_outputs(opts, job.base)
    if not paths:
        return {}
    objects = []
    color_range = shared_range(done, opts)
    with bridge.object_mode(bpy.context):
        for item, result, valid in done:
            obj = bpy.data.objects.get(item.object_name)
            if obj is None or not bridge.is_editable(obj):
                continue
            if len(done) == 1:
                rgba = colors(result.roughness, valid, opts, True)
            else:
                rgba, _ = roughness_colors(result.roughness, *color_range, linear=True)
            bridge.write_roughness(obj, result.roughness, rgba)
            objects.append(obj)
    _shading(bpy, opts)
    bpy.context.view_layer.update()
    frame = _camera(bpy, objects, opts, turn_camera=blend_input and up_axis(opts, True) == "y")
    written = {}
    if "blend" in paths:
        with atomic_output(paths["blend"], journal) as tmp:
            with quiet_blender():
                bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, check_existing=False)
        written["blend"] = paths["blend"]
    if "png" in paths:
        # The legend is the picture's, after the .blend was saved without it.
        _legend(bpy, frame, color_range)
        scene = bpy.context.scene
        with atomic_output(paths["png"], journal) as tmp:
            scene.render.filepath = tmp
            with quiet_blender():
                bpy.ops.render.render(write_still=True)
        written["png"] = paths["png"]
    return written
