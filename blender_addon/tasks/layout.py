"""The row of a figure: objects side by side, a text above and under each, an
orthographic camera that frames them, a sun and Workbench render settings.

Used by :mod:`.figure` for Figure 7 and the roughness view.
"""

import math
from dataclasses import dataclass

import bpy
import numpy as np

#: Custom property marking the objects a figure scene owns.
FIGURE_PROPERTY = "roughness_figure"
#: The camera looks along +y, tilted down by this many degrees.
ELEVATION_DEGREES = 12.0
DEFAULT_WIDTH = 1800


def own(obj, scene):
    """Link ``obj`` to ``scene`` and mark it as the figure's, so that a rerun removes it."""
    obj[FIGURE_PROPERTY] = scene.name
    if obj.name not in scene.collection.objects:
        scene.collection.objects.link(obj)
    return obj


def setup_render(scene, resolution):
    """Workbench with studio light and attribute colours, PNG output."""
    scene.render.engine = "BLENDER_WORKBENCH"
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "VERTEX"
    shading.studio_light = "Default"
    shading.show_specular_highlight = True
    # Cavity (ridges and valleys, world and screen space) is what makes a
    # noise of 0.15% of the box plain to see on a smooth surface.
    shading.show_cavity = True
    shading.cavity_type = "BOTH"
    shading.curvature_ridge_factor = 2.0
    shading.curvature_valley_factor = 2.0
    try:
        scene.view_settings.view_transform = "Standard"
    except TypeError:
        pass
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"


def camera_axes(elevation_degrees=ELEVATION_DEGREES):
    """(right, up, view) unit vectors of the figure's camera, world space."""
    e = math.radians(elevation_degrees)
    right = np.array([1.0, 0.0, 0.0])
    view = np.array([0.0, math.cos(e), -math.sin(e)])
    up = np.array([0.0, math.sin(e), math.cos(e)])  # right x up = -view
    return right, up, view


def world_points(obj, vertices):
    """``vertices`` (object space) through ``obj.matrix_world``."""
    m = np.array(obj.matrix_world, dtype=np.float64)
    return vertices @ m[:3, :3].T + m[:3, 3]


@dataclass
class Slot:
    """One object of the row: where it is and the text around it."""

    obj: object
    points: np.ndarray  # world positions of its vertices
    label: str
    caption: str = ""
    x: float = 0.0  # centre along the camera's right axis, after layout
    bottom: float = 0.0  # extent along the camera's up axis, after layout
    top: float = 0.0
    width: float = 0.0


def _text_object(scene, name, body, size, align_y, location, rotation):
    curve = bpy.data.curves.new(name, type="FONT")
    curve.body = body
    curve.size = size
    curve.align_x = "CENTER"
    curve.align_y = align_y
    obj = bpy.data.objects.new(name, curve)
    obj.location = location
    obj.rotation_euler = rotation
    return own(obj, scene)


def layout_row(scene, slots, name, resolution_width=DEFAULT_WIDTH, elevation_degrees=ELEVATION_DEGREES):
    """Put ``slots`` side by side along x (centred on the origin), a text
    above each (label) and under each (caption), a camera that frames them
    and a sun; set the render size to the row's aspect.  Returns the camera
    and the text objects."""
    from mathutils import Matrix, Vector

    right, up, view = camera_axes(elevation_degrees)
    heights = []
    depth = 0.0
    for s in slots:
        pr, pu = s.points @ right, s.points @ up
        s.width = float(pr.max() - pr.min())
        heights.append(float(pu.max() - pu.min()))
        depth = max(depth, float(np.ptp(s.points @ view)))
    h = max(heights + [1e-9])
    w = max([s.width for s in slots] + [1e-9])
    gap = 0.25 * max(w, 0.5 * h)
    slot_w = w + gap
    x = -0.5 * slot_w * (len(slots) - 1)
    for s in slots:
        # The centre of the box goes to (x, 0, 0) in camera coordinates.
        centre = 0.5 * (s.points.min(axis=0) + s.points.max(axis=0))
        shift = x * right - (centre @ right) * right - (centre @ up) * up - (centre @ view) * view
        s.obj.matrix_world = Matrix.Translation(Vector(shift.tolist())) @ s.obj.matrix_world
        s.points = s.points + shift
        pu = s.points @ up
        s.x, s.bottom, s.top = x, float(pu.min()), float(pu.max())
        x += slot_w

    rot = Matrix(np.stack([right, up, -view], axis=1).tolist()).to_euler()
    label_size = 0.07 * h
    caption_size = 0.06 * h
    texts = []
    top = max(s.top for s in slots)
    bottom = min(s.bottom for s in slots)
    toward = -view * (depth + 0.1 * h)  # in front of the copies
    hi, lo = top, bottom

    def fitted(base_size, bodies):
        # One size for the whole row, small enough for the longest line.
        longest = max([len(line) for b in bodies for line in b.split("\n")] + [1])
        return min(base_size, 0.95 * slot_w / (0.55 * longest))

    label_size = fitted(label_size, [s.label for s in slots])
    caption_size = fitted(caption_size, [s.caption for s in slots])
    for i, s in enumerate(slots):
        if s.label:
            level = top + 0.35 * label_size
            where = level * up + s.x * right + toward
            texts.append(
                _text_object(
                    scene, "%s label %d" % (name, i), s.label, label_size, "BOTTOM", Vector(where.tolist()), rot
                )
            )
            hi = max(hi, level + 1.3 * label_size * (s.label.count("\n") + 1))
        if s.caption:
            level = bottom - 0.45 * caption_size
            where = level * up + s.x * right + toward
            texts.append(
                _text_object(
                    scene, "%s caption %d" % (name, i), s.caption, caption_size, "TOP", Vector(where.tolist()), rot
                )
            )
            lo = min(lo, level - 1.3 * caption_size * (s.caption.count("\n") + 1))

    # Camera: orthographic, along `view`, framing [left, right] x [lo, hi].
    margin = 0.04 * h
    left_edge = slots[0].x - 0.5 * slot_w
    right_edge = slots[-1].x + 0.5 * slot_w
    frame_w = right_edge - left_edge
    frame_h = (hi - lo) + 2 * margin
    res_x = int(resolution_width)
    res_y = int(max(200, min(2 * res_x, round(res_x * frame_h / frame_w))))
    res_y += res_y % 2
    aspect = res_x / res_y
    # With the sensor fit AUTO, ortho_scale spans the larger side of the frame.
    scale = max(frame_w, frame_h * aspect) if res_x >= res_y else max(frame_h, frame_w / aspect)
    centre = 0.5 * (left_edge + right_edge) * right + 0.5 * (hi + lo) * up
    distance = 4.0 * (scale + depth)
    cam_data = bpy.data.cameras.new(name + " camera")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = scale
    cam_data.clip_start = distance * 1e-3
    cam_data.clip_end = distance * 4.0
    cam = own(bpy.data.objects.new(name + " camera", cam_data), scene)
    cam.location = Vector((centre - view * distance).tolist())
    cam.rotation_euler = Vector(view.tolist()).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam

    light_data = bpy.data.lights.new(name + " sun", type="SUN")
    light_data.energy = 3.0
    sun = own(bpy.data.objects.new(name + " sun", light_data), scene)
    sun_dir = Vector((view + 0.5 * right - 0.6 * up).tolist()).normalized()
    sun.rotation_euler = sun_dir.to_track_quat("-Z", "Y").to_euler()
    sun.location = Vector((centre - view * distance * 0.5).tolist())
    setup_render(scene, (res_x, res_y))
    return cam, texts
