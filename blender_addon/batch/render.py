"""The blend and png outputs: the colour map on Blender objects, a camera
that frames them standing up, an opaque background of one colour.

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


def _camera(bpy, objects, opts, turn_camera):
    """A camera framing ``objects`` from the front-right and a little above;
    ``turn_camera``: the scene's up is +Y (a Y-up .blend left as it is)."""
    from mathutils import Matrix, Vector

    scene = bpy.context.scene
    bpy.context.view_layer.update()
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for obj in objects:
        corners = np.array([tuple(obj.matrix_world @ Vector(c)) for c in obj.bound_box])
        lo = np.minimum(lo, corners.min(axis=0))
        hi = np.maximum(hi, corners.max(axis=0))
    if not np.isfinite(lo).all():
        lo, hi = np.zeros(3), np.ones(3)
    center = Vector(((lo + hi) / 2).tolist())
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    cam_data = bpy.data.cameras.new("Roughness Camera")
    cam_data.lens = 50.0
    cam = bpy.data.objects.new("Roughness Camera", cam_data)
    scene.collection.objects.link(cam)
    direction = Vector((0.55, -1.0, 0.45)).normalized()
    frame = Matrix.Rotation(-math.pi / 2, 3, "X") if turn_camera else Matrix.Identity(3)
    direction = frame @ direction
    fov = cam_data.angle * min(opts.png_size) / max(opts.png_size)
    distance = radius / math.sin(fov / 2) * 1.05
    cam.location = center + direction * distance
    up = frame @ Vector((0.0, 0.0, 1.0))
    # Look at the centre with the scene's up as the image's up.
    z = direction.normalized()
    x = up.cross(z).normalized()
    y = z.cross(x)
    cam.matrix_world = Matrix(
        (
            (x[0], y[0], z[0], cam.location[0]),
            (x[1], y[1], z[1], cam.location[1]),
            (x[2], y[2], z[2], cam.location[2]),
            (0.0, 0.0, 0.0, 1.0),
        )
    )
    cam_data.clip_start = distance / 1000
    cam_data.clip_end = distance * 10
    scene.camera = cam


def write_file_outputs(bpy, job, done, opts: Options, journal: Journal, blend_input: bool) -> Dict[str, str]:
    """Write the attributes on the objects of ``done`` (triples of item,
    result, valid), then the blend and png outputs of the file; return
    ``{format: path}``."""
    from .. import bridge
    from .writers import colors

    paths = file_outputs(opts, job.base)
    if not paths:
        return {}
    objects = []
    with bridge.object_mode(bpy.context):
        for item, result, valid in done:
            obj = bpy.data.objects.get(item.object_name)
            if obj is None or not bridge.is_editable(obj):
                continue
            bridge.write_roughness(obj, result.roughness, colors(result.roughness, valid, opts, True))
            objects.append(obj)
    _shading(bpy, opts)
    _camera(bpy, objects, opts, turn_camera=blend_input and up_axis(opts, True) == "y")
    written = {}
    if "blend" in paths:
        with atomic_output(paths["blend"], journal) as tmp:
            with quiet_blender():
                bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, check_existing=False)
        written["blend"] = paths["blend"]
    if "png" in paths:
        scene = bpy.context.scene
        with atomic_output(paths["png"], journal) as tmp:
            scene.render.filepath = tmp
            with quiet_blender():
                bpy.ops.render.render(write_still=True)
        written["png"] = paths["png"]
    return written
