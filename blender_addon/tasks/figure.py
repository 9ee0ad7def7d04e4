"""The paper's Figure 7 as a scene: what the Masking Demo builds, without the operator.

From the active mesh object it builds a scene of its own, "Figure 7 - NAME",
so that the user's scene, its objects and its render settings are left as
they are:

- three copies side by side: the rough/smooth classes (green/blue, the
  ``roughness_classes`` colours), the same noise on the smooth cluster, and on
  the rough cluster (the amplitude, seed and draw are the same for both, see
  :mod:`.masking`), the noisy copies in a neutral grey so that only the
  shading shows the noise;
- a text object above each copy saying what it is, and under each noisy copy
  its Hausdorff mean distance (relative to the bounding-box side) and MSDM2
  against the original; under the classes, the cluster sizes;
- an orthographic camera that frames them all from the front, slightly from
  above, a sun light, and Workbench render settings (studio light, attribute
  colours), so that F12, or :func:`render_scene` headless, gives the figure.

The copies have no modifiers and no shape keys: they are the base mesh that
was measured.  A rerun replaces the figure.  The Masking Demo operator and
``blender_addon.demo`` (the headless main job) call :func:`build_figure7` and
:func:`render_scene`.
"""

import math
import time
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import bpy
import numpy as np

from .. import bridge
from ..core.colormap import srgb_to_linear
from ..core.experiment import MaskingReport, masking_experiment
from . import classes as classify
from . import noise

#: Custom property marking the objects a figure scene owns.
FIGURE_PROPERTY = "roughness_figure"
#: Colour attribute of the noisy copies (neutral grey).
NEUTRAL_ATTRIBUTE = "masking_neutral"
NEUTRAL_COLOR = (0.80, 0.80, 0.80)   # sRGB
BACKGROUND_COLOR = (0.06, 0.06, 0.07)  # scene-linear (Workbench's world colour)
#: The camera looks along +y, tilted down by this many degrees.
ELEVATION_DEGREES = 12.0
#: The copies are flat shaded: each face's own normal shows a displacement
#: of a vertex fully, where smooth shading averages it away (with flat
#: shading the noise of the paper's amplitude is plain to see on a smooth
#: surface, and on the generated shape the fine detail of the smooth-noised
#: copy's smooth parts is 4 times that of the rough-noised copy's).
FLAT_SHADING = True
DEFAULT_WIDTH = 1800


def format_hausdorff(value):
    """A relative distance in the paper's notation, e.g. ``0.71e-3``."""
    return "%.3fe-3" % (1000.0 * value)


# ---------------------------------------------------------------------------
# The scene


def figure_scene(name):
    """The scene ``name``, emptied of the objects an earlier figure put in
    it, or a new one; its world is the figure's dark background."""
    scene = bpy.data.scenes.get(name)
    if scene is None:
        scene = bpy.data.scenes.new(name)
    else:
        for obj in list(scene.objects):
            if obj.get(FIGURE_PROPERTY) == name:
                remove_figure_object(obj)
    world = scene.world
    if world is None or world.get(FIGURE_PROPERTY) != name:
        world = bpy.data.worlds.new(name)
        world[FIGURE_PROPERTY] = name
        scene.world = world
    world.color = BACKGROUND_COLOR
    return scene


_DATA_COLLECTIONS = {'MESH': "meshes", 'FONT': "curves", 'CAMERA': "cameras", 'LIGHT': "lights"}


def remove_figure_object(obj):
    """Remove ``obj`` and its data when nothing else uses it."""
    data = obj.data
    kind = obj.type
    bpy.data.objects.remove(obj)
    coll = getattr(bpy.data, _DATA_COLLECTIONS.get(kind, ""), None)
    if data is not None and coll is not None and data.users == 0:
        coll.remove(data)


def _own(obj, scene):
    obj[FIGURE_PROPERTY] = scene.name
    if obj.name not in scene.collection.objects:
        scene.collection.objects.link(obj)
    return obj


def setup_render(scene, resolution):
    """Workbench with studio light and attribute colours, PNG output."""
    scene.render.engine = 'BLENDER_WORKBENCH'
    shading = scene.display.shading
    shading.light = 'STUDIO'
    shading.color_type = 'VERTEX'
    shading.studio_light = 'Default'
    shading.show_specular_highlight = True
    # Cavity (ridges and valleys, world and screen space) is what makes a
    # noise of 0.15% of the box plain to see on a smooth surface.
    shading.show_cavity = True
    shading.cavity_type = 'BOTH'
    shading.curvature_ridge_factor = 2.0
    shading.curvature_valley_factor = 2.0
    try:
        scene.view_settings.view_transform = 'Standard'
    except TypeError:
        pass
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.image_settings.file_format = 'PNG'
    scene.render.image_settings.color_mode = 'RGB'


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
    points: np.ndarray          # world positions of its vertices
    label: str
    caption: str = ""
    x: float = 0.0              # centre along the camera's right axis, after layout
    bottom: float = 0.0         # extent along the camera's up axis, after layout
    top: float = 0.0
    width: float = 0.0


def _text_object(scene, name, body, size, align_y, location, rotation):
    curve = bpy.data.curves.new(name, type='FONT')
    curve.body = body
    curve.size = size
    curve.align_x = 'CENTER'
    curve.align_y = align_y
    obj = bpy.data.objects.new(name, curve)
    obj.location = location
    obj.rotation_euler = rotation
    return _own(obj, scene)


def layout_row(scene, slots, name, resolution_width=DEFAULT_WIDTH,
               elevation_degrees=ELEVATION_DEGREES):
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
            texts.append(_text_object(scene, "%s label %d" % (name, i), s.label, label_size,
                                      'BOTTOM', Vector(where.tolist()), rot))
            hi = max(hi, level + 1.3 * label_size * (s.label.count("\n") + 1))
        if s.caption:
            level = bottom - 0.45 * caption_size
            where = level * up + s.x * right + toward
            texts.append(_text_object(scene, "%s caption %d" % (name, i), s.caption,
                                      caption_size, 'TOP', Vector(where.tolist()), rot))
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
    cam_data.type = 'ORTHO'
    cam_data.ortho_scale = scale
    cam_data.clip_start = distance * 1e-3
    cam_data.clip_end = distance * 4.0
    cam = _own(bpy.data.objects.new(name + " camera", cam_data), scene)
    cam.location = Vector((centre - view * distance).tolist())
    cam.rotation_euler = Vector(view.tolist()).to_track_quat('-Z', 'Y').to_euler()
    scene.camera = cam

    light_data = bpy.data.lights.new(name + " sun", type='SUN')
    light_data.energy = 3.0
    sun = _own(bpy.data.objects.new(name + " sun", light_data), scene)
    sun_dir = Vector((view + 0.5 * right - 0.6 * up).tolist()).normalized()
    sun.rotation_euler = sun_dir.to_track_quat('-Z', 'Y').to_euler()
    sun.location = Vector((centre - view * distance * 0.5).tolist())
    setup_render(scene, (res_x, res_y))
    return cam, texts


def _figure_copy(obj, scene, name):
    copy = noise.make_copy(obj, name, [scene.collection], keep_modifiers=False)
    copy.parent = None
    copy.matrix_world = obj.matrix_world.copy()
    _own(copy, scene)
    bridge.set_shading(copy.data, smooth=not FLAT_SHADING)
    return copy


def _neutral(obj):
    n = len(obj.data.vertices)
    colors = np.empty((n, 4), dtype=np.float32)
    colors[:, :3] = srgb_to_linear(NEUTRAL_COLOR)
    colors[:, 3] = 1.0
    bridge.write_point_color(obj, NEUTRAL_ATTRIBUTE, colors, make_active=True)


# ---------------------------------------------------------------------------
# Figure 7


@dataclass
class Figure7:
    """What :func:`build_figure7` made and measured."""

    scene_name: str
    source_name: str
    variant: str
    amplitude_percent: float
    seed: int
    classes_object: str
    report: MaskingReport        # the experiment, for this variant only
    n_rough: int
    n_smooth: int
    n_vertices: int
    computed_roughness: bool
    camera: str
    texts: List[str] = field(default_factory=list)
    seconds: float = 0.0
    notes: List[str] = field(default_factory=list)

    @property
    def smooth(self):
        return self.report.variants[self.variant.lower()]["smooth"]

    @property
    def rough(self):
        return self.report.variants[self.variant.lower()]["rough"]

    def message(self):
        s, r = self.smooth, self.rough
        msg = "Figure 7 of %s in scene '%s'" % (self.source_name, self.scene_name)
        if s.measured and r.measured:
            msg += ": noise on smooth: Hausdorff %s, MSDM2 %.3f; on rough: Hausdorff %s, MSDM2 %.3f" % (
                format_hausdorff(s.hausdorff_mean), s.msdm2,
                format_hausdorff(r.hausdorff_mean), r.msdm2)
        return msg


def _caption(noisy, amplitude_percent):
    moved = "%s vertices, noise %s%.3g%%" % (format(noisy.moved, ","), "\u00b1",
                                               amplitude_percent)
    if not noisy.measured:
        return moved
    return "Hausdorff mean %s\nMSDM2 %.3f\n%s" % (format_hausdorff(noisy.hausdorff_mean),
                                                  noisy.msdm2, moved)


def build_figure7(context, obj, amplitude_percent=0.15, seed=0, variant='CLUSTER', params=None,
                  settings=None, measure_distortion=True, scene_name=None,
                  resolution_width=DEFAULT_WIDTH, elevation_degrees=ELEVATION_DEGREES):
    """Build the Figure-7 scene of ``obj`` (see the module's docstring) and
    return a :class:`Figure7`.  ``variant`` 'CLUSTER' (the paper) or
    'EQUAL_COUNT' (spec §5).  The roughness is computed first if missing or
    stale, and the classes are written on ``obj`` too."""
    t0 = time.perf_counter()
    if variant not in {'CLUSTER', 'EQUAL_COUNT'}:
        raise ValueError("unknown variant %r" % (variant,))
    state = classify.ensure_roughness(context, obj, params, settings)
    classes = classify.classify_state(state)
    context.view_layer.update()  # obj.matrix_world after a change of its transform
    if not classes.split or not classes.n_rough or not classes.n_smooth:
        raise classify.MaskingError(
            "%s: the roughness does not split into a rough and a smooth cluster "
            "(%d rough, %d smooth vertices)" % (obj.name, classes.n_rough, classes.n_smooth))
    with bridge.object_mode(context):
        classify.write_classes(obj, classes)
    equal = variant == 'EQUAL_COUNT'
    name = scene_name or "Figure 7 - %s%s" % (obj.name, " (equal count)" if equal else "")
    scene = figure_scene(name)
    base = obj.name
    prefix = "%s_%s" % (base, "fig7_equal" if equal else "fig7")
    classes_copy = _figure_copy(obj, scene, "%s_classes" % prefix)
    classify.write_classes(classes_copy, classes)
    n_valid = max(int(classes.valid.sum()), 1)

    report = masking_experiment(state.vertices, state.faces, state.roughness,
                                amplitude=amplitude_percent / 100.0, seed=seed,
                                selections=(variant.lower(),), measure=measure_distortion,
                                rough=classes.rough)
    copies = {}
    for target in ('SMOOTH', 'ROUGH'):
        noisy = report.variants[variant.lower()][target.lower()]
        copy = _figure_copy(obj, scene, "%s_noise_%s" % (prefix, target.lower()))
        bridge.write_positions(copy, noisy.vertices)
        copy["masking_target"] = target
        copy["masking_selection"] = variant
        copy["masking_moved_vertices"] = noisy.moved
        _neutral(copy)
        copies[target] = copy
    pair = report.variants[variant.lower()]

    vertices = state.vertices
    share = 100.0 * classes.n_rough / n_valid
    slots = [
        Slot(classes_copy, world_points(obj, vertices), "Rough / smooth classes",
             "green: rough, %s vertices (%.0f%%)\nblue: smooth, %s vertices" % (
                 format(classes.n_rough, ","), share, format(classes.n_smooth, ","))),
        Slot(copies['SMOOTH'], world_points(obj, vertices),
             "Noise on smooth, equal count" if equal else "Noise on the smooth cluster",
             _caption(pair["smooth"], amplitude_percent)),
        Slot(copies['ROUGH'], world_points(obj, vertices),
             "Noise on rough, equal count" if equal else "Noise on the rough cluster",
             _caption(pair["rough"], amplitude_percent)),
    ]
    cam, texts = layout_row(scene, slots, name, resolution_width, elevation_degrees)
    notes = list(state.notes)
    if obj.modifiers:
        notes.append("The figure's copies have no modifiers: they show the measured base mesh")
    fig = Figure7(scene.name, base, variant, float(amplitude_percent), int(seed), classes_copy.name,
                  report, classes.n_rough, classes.n_smooth,
                  len(vertices), state.computed, cam.name, [t.name for t in texts], 0.0, notes)
    fig.seconds = time.perf_counter() - t0
    return fig


def store_figure(settings, fig):
    out = settings.demo_result
    out.done = True
    out.scene = fig.scene_name
    out.variant = fig.variant
    for target, noisy in (("smooth", fig.smooth), ("rough", fig.rough)):
        if noisy.measured:
            setattr(out, "hausdorff_" + target, noisy.hausdorff_mean)
            setattr(out, "msdm2_" + target, noisy.msdm2)


def render_scene(scene, path):
    """Render ``scene`` with its camera and render settings to the PNG ``path``."""
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True, scene=scene.name)
    return path


# ---------------------------------------------------------------------------
# The roughness map alone (headless demo)


def build_roughness_view(context, obj, scene_name=None, resolution_width=1000,
                         elevation_degrees=ELEVATION_DEGREES, epsilon_percent=None):
    """A scene with one copy of ``obj`` showing its roughness colours (the
    map must be there, e.g. from :func:`build_figure7`), framed by a camera."""
    name = scene_name or "Roughness - %s" % obj.name
    context.view_layer.update()
    scene = figure_scene(name)
    copy = _figure_copy(obj, scene, "%s_roughness_view" % obj.name)
    me = copy.data
    if me.color_attributes.get(bridge.COLOR_ATTRIBUTE) is None:
        raise classify.MaskingError("%s has no roughness colours" % obj.name)
    bridge._make_active_color(me, bridge.COLOR_ATTRIBUTE)
    vertices = bridge.read_vertices(me)
    label = "Roughness map"
    if epsilon_percent is not None:
        label += " (epsilon %.3g%% of the box)" % epsilon_percent
    layout_row(scene, [Slot(copy, world_points(copy, vertices), label,
                            "from dark blue (smooth) to red (rough)")],
               name, resolution_width, elevation_degrees)
    return scene
