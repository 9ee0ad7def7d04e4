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

import time
from dataclasses import dataclass, field
from typing import List

import bpy
import numpy as np

from .. import bridge
from ..core.colormap import srgb_to_linear
from ..core.experiment import MaskingReport, masking_experiment
from . import clusters, noise
from .layout import DEFAULT_WIDTH, ELEVATION_DEGREES, FIGURE_PROPERTY, Slot, layout_row, own, setup_render, world_points  # noqa: F401

#: Colour attribute of the noisy copies (neutral grey).
NEUTRAL_ATTRIBUTE = "masking_neutral"
NEUTRAL_COLOR = (0.80, 0.80, 0.80)  # sRGB
BACKGROUND_COLOR = (0.06, 0.06, 0.07)  # scene-linear (Workbench's world colour)
#: The copies are flat shaded: each face's own normal shows a displacement
#: of a vertex fully, where smooth shading averages it away (with flat
#: shading the noise of the paper's amplitude is plain to see on a smooth
#: surface, and on the generated shape the fine detail of the smooth-noised
#: copy's smooth parts is 4 times that of the rough-noised copy's).
FLAT_SHADING = True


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


_DATA_COLLECTIONS = {"MESH": "meshes", "FONT": "curves", "CAMERA": "cameras", "LIGHT": "lights"}


def remove_figure_object(obj):
    """Remove ``obj`` and its data when nothing else uses it."""
    data = obj.data
    kind = obj.type
    bpy.data.objects.remove(obj)
    coll = getattr(bpy.data, _DATA_COLLECTIONS.get(kind, ""), None)
    if data is not None and coll is not None and data.users == 0:
        coll.remove(data)


def _figure_copy(obj, scene, name):
    copy = noise.make_copy(obj, name, [scene.collection], keep_modifiers=False)
    copy.parent = None
    copy.matrix_world = obj.matrix_world.copy()
    own(copy, scene)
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
    report: MaskingReport  # the experiment, for this variant only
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
                format_hausdorff(s.hausdorff_mean),
                s.msdm2,
                format_hausdorff(r.hausdorff_mean),
                r.msdm2,
            )
        return msg


def _caption(noisy, amplitude_percent):
    moved = "%s vertices, noise %s%.3g%%" % (format(noisy.moved, ","), "\u00b1", amplitude_percent)
    if not noisy.measured:
        return moved
    return "Hausdorff mean %s\nMSDM2 %.3f\n%s" % (format_hausdorff(noisy.hausdorff_mean), noisy.msdm2, moved)


def build_figure7(
    context,
    obj,
    amplitude_percent=0.15,
    seed=0,
    variant="CLUSTER",
    *,
    compute_options=None,
    settings=None,
    measure_distortion=True,
    scene_name=None,
    resolution_width=DEFAULT_WIDTH,
):
    """Build the Figure-7 scene of ``obj`` (see the module's docstring) and
    return a :class:`Figure7`.  ``variant`` 'CLUSTER' (the paper) or
    'EQUAL_COUNT' (spec §5).  The roughness is computed first if missing or
    stale, and the classes are written on ``obj`` too."""
    t0 = time.perf_counter()
    if variant not in {"CLUSTER", "EQUAL_COUNT"}:
        raise ValueError("unknown variant %r" % (variant,))
    state = clusters.ensure_roughness(context, obj, compute_options, settings)
    classes = clusters.classify_state(state)
    context.view_layer.update()  # obj.matrix_world after a change of its transform
    if not classes.split or not classes.n_rough or not classes.n_smooth:
        raise clusters.MaskingError(
            "%s: the roughness does not split into a rough and a smooth cluster "
            "(%d rough, %d smooth vertices)" % (obj.name, classes.n_rough, classes.n_smooth)
        )
    with bridge.object_mode(context):
        clusters.write_classes(obj, classes)
    equal = variant == "EQUAL_COUNT"
    name = scene_name or "Figure 7 - %s%s" % (obj.name, " (equal count)" if equal else "")
    scene = figure_scene(name)
    base = obj.name
    prefix = "%s_%s" % (base, "fig7_equal" if equal else "fig7")
    classes_copy = _figure_copy(obj, scene, "%s_classes" % prefix)
    clusters.write_classes(classes_copy, classes)
    n_valid = max(int(classes.valid.sum()), 1)

    report = masking_experiment(
        state.vertices,
        state.faces,
        state.roughness,
        amplitude=amplitude_percent / 100.0,
        seed=seed,
        selections=(variant.lower(),),
        measure=measure_distortion,
        rough=classes.rough,
    )
    copies = {}
    for target in ("SMOOTH", "ROUGH"):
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
        Slot(
            classes_copy,
            world_points(obj, vertices),
            "Rough / smooth classes",
            "green: rough, %s vertices (%.0f%%)\nblue: smooth, %s vertices"
            % (format(classes.n_rough, ","), share, format(classes.n_smooth, ",")),
        ),
        Slot(
            copies["SMOOTH"],
            world_points(obj, vertices),
            "Noise on smooth, equal count" if equal else "Noise on the smooth cluster",
            _caption(pair["smooth"], amplitude_percent),
        ),
        Slot(
            copies["ROUGH"],
            world_points(obj, vertices),
            "Noise on rough, equal count" if equal else "Noise on the rough cluster",
            _caption(pair["rough"], amplitude_percent),
        ),
    ]
    cam, texts = layout_row(scene, slots, name, resolution_width, ELEVATION_DEGREES)
    notes = list(state.notes)
    if obj.modifiers:
        notes.append("The figure's copies have no modifiers: they show the measured base mesh")
    fig = Figure7(
        scene.name,
        base,
        variant,
        float(amplitude_percent),
        int(seed),
        classes_copy.name,
        report,
        classes.n_rough,
        classes.n_smooth,
        len(vertices),
        state.computed,
        cam.name,
        [t.name for t in texts],
        0.0,
        notes,
    )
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


def build_roughness_view(
    context, obj, scene_name=None, resolution_width=1000, elevation_degrees=ELEVATION_DEGREES, epsilon_percent=None
):
    """A scene with one copy of ``obj`` showing its roughness colours (the
    map must be there, e.g. from :func:`build_figure7`), framed by a camera."""
    name = scene_name or "Roughness - %s" % obj.name
    context.view_layer.update()
    scene = figure_scene(name)
    copy = _figure_copy(obj, scene, "%s_roughness_view" % obj.name)
    me = copy.data
    if me.color_attributes.get(bridge.COLOR_ATTRIBUTE) is None:
        raise clusters.MaskingError("%s has no roughness colours" % obj.name)
    bridge._make_active_color(me, bridge.COLOR_ATTRIBUTE)
    vertices = bridge.read_vertices(me)
    label = "Roughness map"
    if epsilon_percent is not None:
        label += " (epsilon %.3g%% of the box)" % epsilon_percent
    layout_row(
        scene,
        [Slot(copy, world_points(copy, vertices), label, "from dark blue (smooth) to red (rough)")],
        name,
        resolution_width,
        elevation_degrees,
    )
    return scene
