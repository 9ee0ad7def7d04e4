"""Visual masking in the bpy module (paper §6, spec §5-6): the Classify,
Masking Noise and Masking Demo operators, the masking effect on the
generated shape, and the headless demo (PNG + JSON).

The meshes are small generated ones (core.shapes.feature_shape: a cylinder
with sharp rims, a smooth side, flat caps and a noisy patch), so that every
test takes a second or two."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs the bpy module (pip install bpy)")

from blender_helpers import FakeLayout, select_only  # noqa: E402

from blender_addon import bridge  # noqa: E402
from blender_addon.core import ALGORITHM_VERSION, compute_roughness  # noqa: E402
from blender_addon.core.colormap import srgb_to_linear  # noqa: E402
from blender_addon.core.distance import surface_distance  # noqa: E402
from blender_addon.core.masking import classify_rough, equal_count_masks, masking_noise  # noqa: E402
from blender_addon.core.mesh import maxdim, referenced_vertices  # noqa: E402
from blender_addon.core.msdm2 import msdm2  # noqa: E402
from blender_addon.core.shapes import feature_shape  # noqa: E402
from blender_addon.operators.base import fill_from_settings  # noqa: E402
from blender_addon.operators.figure7 import MESH_OT_roughness_masking_demo  # noqa: E402
from blender_addon.operators.masking import MESH_OT_roughness_masking_noise  # noqa: E402
from blender_addon.tasks import clusters as classify  # noqa: E402
from blender_addon.tasks import compute  # noqa: E402
from blender_addon.tasks import figure as demo  # noqa: E402
from blender_addon.tasks import noise as masking  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


# -- helpers ------------------------------------------------------------------


def add_shape(name="Shape", n=20):
    v, f, noisy = feature_shape(n, epsilon=0.01)
    obj = bridge.new_mesh_object(name, v, f, bpy.context.scene.collection)
    select_only(obj)
    return obj, noisy


def positions(obj):
    me = obj.data
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def triangles(obj):
    return bridge.read_triangles(obj.data)


def group_members(obj, name):
    group = obj.vertex_groups[name]
    member = np.zeros(len(obj.data.vertices), bool)
    weight = np.zeros(len(obj.data.vertices))
    for v in obj.data.vertices:
        for g in v.groups:
            if g.group == group.index:
                member[v.index] = True
                weight[v.index] = g.weight
    return member, weight


def expected_classes(obj):
    """The rough cluster from the core, on the stored roughness attribute."""
    values = bridge.read_point_float(obj).astype(np.float64)
    valid = referenced_vertices(len(values), triangles(obj))
    return classify_rough(values, valid), valid


def noise_op(**kwargs):
    return bpy.ops.mesh.roughness_masking_noise("EXEC_DEFAULT", **kwargs)


# -- registration -------------------------------------------------------------------


def test_operators_panel_and_settings_are_registered(clean):
    for name in ("MESH_OT_roughness_classify", "MESH_OT_roughness_masking_noise", "MESH_OT_roughness_masking_demo"):
        op = getattr(bpy.types, name)
        assert op.bl_options == {"REGISTER", "UNDO"}, name
    assert bpy.types.VIEW3D_PT_roughness_masking.bl_parent_id == "VIEW3D_PT_roughness"
    s = bpy.context.scene.roughness
    assert (s.masking_target, s.masking_selection, s.masking_output) == ("ROUGH", "CLUSTER", "NEW_OBJECT")
    assert s.masking_amplitude_percent == pytest.approx(0.15)
    assert not bpy.ops.mesh.roughness_masking_noise.poll()  # nothing active
    add_shape()
    assert bpy.ops.mesh.roughness_masking_noise.poll()
    assert bpy.ops.mesh.roughness_classify.poll()


# -- classify -------------------------------------------------------------------------


def test_classify_writes_groups_and_colours_of_the_core_2_means(clean):
    obj, noisy = add_shape()
    assert bridge.read_point_float(obj) is None
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    # computed first: the attribute is the core's roughness with the settings
    v, f = positions(obj), triangles(obj)
    core = compute_roughness(v, f, epsilon=0.01, curvature_radius=0.005, iterations=5).roughness
    np.testing.assert_array_equal(bridge.read_point_float(obj), core.astype(np.float32))

    rough, valid = expected_classes(obj)
    assert 0 < rough.sum() < 0.5 * len(rough)
    # The noisy patch is most of what is rough: 153 of the 212 rough vertices
    # (72%). This 20x20 shape is a coarse mesh (mean edge 5.1% of the box side,
    # five times epsilon), and there the spec's §2 curvature finds 56 of the 59
    # others on the caps' rims (z = +-1), where a window holds little more than
    # a vertex and its neighbours. The patch's share grows with the resolution
    # (n = 48: 1,338 of 1,423 rough vertices, 94%).
    assert (rough & noisy).sum() > 0.7 * rough.sum()
    assert (rough & noisy).sum() > 0.5 * noisy.sum()
    member, weight = group_members(obj, "rough")
    np.testing.assert_array_equal(member, rough)
    assert np.all(weight[member] == 1.0)
    member, weight = group_members(obj, "smooth")
    np.testing.assert_array_equal(member, valid & ~rough)
    assert np.all(weight[member] == 1.0)

    me = obj.data
    assert me.color_attributes.active_color.name == "roughness_classes"
    attr = me.attributes["roughness_classes"]
    assert (attr.domain, attr.data_type) == ("POINT", "FLOAT_COLOR")
    col = np.empty(4 * len(me.vertices), np.float32)
    attr.data.foreach_get("color", col)
    col = col.reshape(-1, 4)[:, :3]
    green = srgb_to_linear(classify.ROUGH_COLOR)
    blue = srgb_to_linear(classify.SMOOTH_COLOR)
    np.testing.assert_allclose(col[rough], np.broadcast_to(green, (rough.sum(), 3)), atol=1e-6)
    np.testing.assert_allclose(col[~rough], np.broadcast_to(blue, ((~rough).sum(), 3)), atol=1e-6)
    assert green[1] > green[0] + 0.3 and green[1] > green[2] + 0.3  # green
    assert blue[2] > blue[0] + 0.3 and blue[2] > blue[1] + 0.3  # blue

    s = bpy.context.scene.roughness
    assert s.classes_result.done and s.classes_result.rough_count == rough.sum()
    assert s.classes_result.smooth_count == (valid & ~rough).sum()
    assert me[classify.FINGERPRINT_PROPERTY].startswith("roughness-v%d eps=0.01 " % ALGORITHM_VERSION)


def test_roughness_is_reused_when_fresh_and_recomputed_when_stale(clean, monkeypatch):
    obj, _ = add_shape()
    calls = []
    real = compute.compute_objects

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(compute, "compute_objects", counting)
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert len(calls) == 1  # fresh: reused

    bpy.context.scene.roughness.epsilon_percent = 2.0  # other settings: stale
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert len(calls) == 2

    me = obj.data  # moved vertex: stale
    co = positions(obj)
    co[0, 0] += 0.01
    me.vertices.foreach_set("co", co.astype(np.float32).ravel())
    me.update()
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert len(calls) == 3

    # Compute Roughness stores the fingerprint of its map: Classify reuses it.
    assert bpy.ops.mesh.roughness_compute() == {"FINISHED"}
    assert len(calls) == 4
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert len(calls) == 4

    # A map without a fingerprint (another tool's) is redone once.
    del me[classify.FINGERPRINT_PROPERTY]
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert len(calls) == 5


def test_compute_then_classify_then_noise_computes_the_map_once(clean, monkeypatch):
    """The core runs once: Classify and Masking Noise find Compute's map fresh."""
    obj, _ = add_shape()
    runs = []
    real = compute.compute_roughness

    def counting(*args, **kwargs):
        runs.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(compute, "compute_roughness", counting)
    assert bpy.ops.mesh.roughness_compute() == {"FINISHED"}
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert noise_op(target="ROUGH", measure=False) == {"FINISHED"}
    assert len(runs) == 1


def test_classify_in_edit_mode_keeps_edit_mode(clean):
    obj, _ = add_shape()
    bpy.ops.object.mode_set(mode="EDIT")
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert obj.mode == "EDIT"
    bpy.ops.object.mode_set(mode="OBJECT")
    rough, _ = expected_classes(obj)
    np.testing.assert_array_equal(group_members(obj, "rough")[0], rough)


def test_constant_roughness_has_no_rough_cluster(clean):
    v, f = feature_shape(8)[:2]
    bpy.ops.mesh.primitive_plane_add()  # flat: roughness 0 everywhere
    obj = bpy.context.active_object
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert not group_members(obj, "rough")[0].any()
    with pytest.raises(RuntimeError, match="rough cluster is empty"):
        noise_op(target="ROUGH")


# -- noise -------------------------------------------------------------------------------


@pytest.mark.parametrize("target", ["ROUGH", "SMOOTH", "ALL"])
def test_noise_moves_only_the_cluster_by_at_most_the_amplitude(clean, target):
    obj, _ = add_shape()
    before = positions(obj)
    assert noise_op(target=target, seed=3) == {"FINISHED"}
    copy = bpy.data.objects["Shape_noise_%s" % target.lower()]
    np.testing.assert_array_equal(positions(obj), before)  # the original is left alone
    rough, valid = expected_classes(obj)
    mask = {"ROUGH": rough, "SMOOTH": valid & ~rough, "ALL": valid}[target]
    after = positions(copy)
    delta = after - before
    a = 0.0015 * maxdim(before)
    moved = np.any(delta != 0, axis=1)
    np.testing.assert_array_equal(moved, mask)
    assert np.abs(delta).max() <= a * (1 + 1e-5)
    assert np.abs(delta).max() > 0.8 * a  # and the noise is that large
    expected = masking_noise(before, mask, amplitude=0.0015, seed=3, maxdim=maxdim(before))
    np.testing.assert_allclose(after, expected, atol=1e-6)
    # Beside the original, selected and active; the copy remembers its origin.
    # (on the left: the sidebar covers the right of the view; test_noise_placement.py has the sizes)
    assert copy.location.x < obj.location.x - 0.9 * obj.dimensions.x
    assert bpy.context.active_object == copy
    assert copy[masking.SOURCE_PROPERTY] == "Shape"


def test_noise_reports_hausdorff_mean_and_msdm2_of_the_core(clean):
    obj, _ = add_shape()
    assert noise_op(target="SMOOTH") == {"FINISHED"}
    copy = bpy.data.objects["Shape_noise_smooth"]
    v, f = positions(obj), triangles(obj)
    rough, valid = expected_classes(obj)
    noisy = masking_noise(v, valid & ~rough, amplitude=0.0015, seed=0, maxdim=maxdim(v))
    sd = surface_distance(v, f, noisy, f)
    value = msdm2(v, f, noisy, f)
    s = bpy.context.scene.roughness
    assert s.masking_result.done and s.masking_result.measured
    assert s.masking_result.object == copy.name and s.masking_result.source == "Shape"
    assert s.masking_result.moved == (valid & ~rough).sum()
    assert s.masking_result.hausdorff_relative == pytest.approx(sd.mean_relative, rel=1e-3)
    assert s.masking_result.msdm2 == pytest.approx(value, rel=1e-3)
    assert 0.0 < s.masking_result.msdm2 < 1.0
    assert 0.0 < s.masking_result.hausdorff_relative < 0.0015
    assert copy["masking_msdm2"] == pytest.approx(value, rel=1e-3)
    assert copy["masking_hausdorff_mean"] == pytest.approx(sd.mean_relative, rel=1e-3)


def test_noise_message_in_the_status_bar(clean):
    obj, _ = add_shape()
    res = masking.apply_masking_noise(bpy.context, obj, masking.NoiseOptions(target="ROUGH"))
    msg = res.message()
    assert "rough cluster" in msg and "Hausdorff mean" in msg and "MSDM2" in msg
    assert "Shape_noise_rough" in msg


def test_rerun_replaces_the_copy_and_same_seed_same_noise(clean):
    obj, _ = add_shape()
    assert noise_op(seed=5) == {"FINISHED"}
    first = positions(bpy.data.objects["Shape_noise_rough"])
    select_only(obj)
    n_objects, n_meshes = len(bpy.data.objects), len(bpy.data.meshes)
    assert noise_op(seed=5) == {"FINISHED"}
    assert len(bpy.data.objects) == n_objects and len(bpy.data.meshes) == n_meshes
    assert "Shape_noise_rough.001" not in bpy.data.objects
    np.testing.assert_array_equal(positions(bpy.data.objects["Shape_noise_rough"]), first)
    select_only(obj)
    assert noise_op(seed=6) == {"FINISHED"}
    assert not np.array_equal(positions(bpy.data.objects["Shape_noise_rough"]), first)


def test_in_place_and_one_undo_restores(clean):
    obj, _ = add_shape()
    before = positions(obj)
    bpy.ops.ed.undo_push(message="start")
    assert bpy.ops.mesh.roughness_masking_noise("EXEC_DEFAULT", True, output="IN_PLACE", target="SMOOTH") == {
        "FINISHED"
    }
    obj = bpy.data.objects["Shape"]
    after = positions(obj)
    moved = np.any(after != before, axis=1)
    rough, valid = expected_classes(obj)  # the attribute still holds the original's map
    np.testing.assert_array_equal(moved, valid & ~rough)
    assert "Shape_noise_smooth" not in bpy.data.objects
    assert bpy.context.scene.roughness.masking_result.object == "Shape"

    assert bpy.ops.ed.undo() == {"FINISHED"}
    obj = bpy.data.objects["Shape"]
    np.testing.assert_array_equal(positions(obj), before)
    assert not bpy.context.scene.roughness.masking_result.done


def test_equal_count_draws_as_many_vertices_from_each_cluster(clean):
    obj, _ = add_shape()
    assert noise_op(target="ROUGH", selection="EQUAL_COUNT", seed=2) == {"FINISHED"}
    select_only(obj)
    assert noise_op(target="SMOOTH", selection="EQUAL_COUNT", seed=2) == {"FINISHED"}
    before = positions(obj)
    rough, valid = expected_classes(obj)
    k = min(rough.sum(), (valid & ~rough).sum())
    moved_r = np.any(positions(bpy.data.objects["Shape_noise_rough_equal"]) != before, axis=1)
    moved_s = np.any(positions(bpy.data.objects["Shape_noise_smooth_equal"]) != before, axis=1)
    assert moved_r.sum() == moved_s.sum() == k
    assert not (moved_r & ~rough).any()
    assert not (moved_s & ~(valid & ~rough)).any()
    pick_r, pick_s = equal_count_masks(rough, valid, seed=2)
    np.testing.assert_array_equal(moved_r, pick_r)
    np.testing.assert_array_equal(moved_s, pick_s)


def test_invoke_takes_the_scene_settings_the_caller_did_not_set(clean):
    # Background Blender runs execute() even for INVOKE_DEFAULT, so the
    # helper invoke() uses is tested on a stand-in for the operator's properties.
    class Props:
        def __init__(self, given):
            self.given = dict(given)
            self.__dict__.update(given)

        def is_property_set(self, name):
            return name in self.given

    s = bpy.context.scene.roughness
    s.masking_target, s.masking_amplitude_percent, s.masking_seed = "SMOOTH", 0.3, 7
    s.masking_selection, s.masking_output, s.masking_measure = "EQUAL_COUNT", "IN_PLACE", False
    props = Props({"seed": 1})
    op = MESH_OT_roughness_masking_noise
    fill_from_settings(props, s, op.SETTINGS)
    assert (props.target, props.amplitude_percent, props.seed) == ("SMOOTH", pytest.approx(0.3), 1)
    assert (props.selection, props.output, props.measure) == ("EQUAL_COUNT", "IN_PLACE", False)
    s.demo_variant = "EQUAL_COUNT"
    props = Props({})
    fill_from_settings(props, s, MESH_OT_roughness_masking_demo.SETTINGS)
    assert (props.variant, props.seed) == ("EQUAL_COUNT", 7)


def test_shape_keys_in_place_move_every_key_and_copy_is_the_basis(clean):
    obj, _ = add_shape()
    obj.shape_key_add(name="Basis")
    key = obj.shape_key_add(name="Bulge")
    n = len(obj.data.vertices)
    base = positions(obj)
    bulge = base * 1.1
    key.data.foreach_set("co", bulge.astype(np.float32).ravel())
    key.value = 0.5

    assert noise_op(target="SMOOTH") == {"FINISHED"}  # a copy: the noisy basis
    copy = bpy.data.objects["Shape_noise_smooth"]
    assert copy.data.shape_keys is None
    assert obj.data.shape_keys is not None  # the original keeps its keys
    assert np.any(positions(copy) != base)

    select_only(obj)
    assert noise_op(target="SMOOTH", output="IN_PLACE") == {"FINISHED"}
    noisy = positions(obj)
    delta = noisy - base
    co = np.empty(3 * n, np.float32)
    keys = obj.data.shape_keys.key_blocks
    keys["Basis"].data.foreach_get("co", co)
    np.testing.assert_allclose(co.reshape(-1, 3), noisy, atol=1e-6)
    keys["Bulge"].data.foreach_get("co", co)
    np.testing.assert_allclose(co.reshape(-1, 3), bulge + delta, atol=1e-5)  # offset kept


def test_modifiers_noise_goes_on_the_base_mesh(clean):
    obj, _ = add_shape()
    obj.modifiers.new("Subdivision", "SUBSURF")
    before = positions(obj)
    res = masking.apply_masking_noise(bpy.context, obj, masking.NoiseOptions(target="SMOOTH"))
    assert any("modifiers" in note for note in res.notes)
    copy = bpy.data.objects[res.object_name]
    assert [m.type for m in copy.modifiers] == ["SUBSURF"]  # kept, on top of the noise
    assert len(copy.data.vertices) == len(before)
    rough, valid = expected_classes(obj)
    np.testing.assert_array_equal(np.any(positions(copy) != before, axis=1), valid & ~rough)


def test_not_a_mesh_or_linked_gives_a_clear_error(clean):
    bpy.ops.object.camera_add()
    assert not bpy.ops.mesh.roughness_masking_noise.poll()
    cam = bpy.context.active_object
    with pytest.raises(classify.MaskingError, match="not a mesh"):
        classify.ensure_roughness(bpy.context, cam)


# -- the masking effect on the generated shape --------------------------------------------


def test_masking_effect_on_the_generated_shape(clean):
    """The paper's claim: the same noise is less visible (lower MSDM2) on the
    rough cluster than on the smooth one.  With whole clusters the rough one
    is smaller (it is the noisy patch), which alone lowers every measure, so
    the fair check is the equal count: there the geometric errors are
    comparable and MSDM2 is still clearly lower on the rough cluster."""
    obj, _ = add_shape(n=24)
    figures = {}
    for selection in ("CLUSTER", "EQUAL_COUNT"):
        for target in ("ROUGH", "SMOOTH"):
            select_only(obj)
            res = masking.apply_masking_noise(
                bpy.context, obj, masking.NoiseOptions(target=target, selection=selection, seed=0)
            )
            figures[selection, target] = res
    for selection in ("CLUSTER", "EQUAL_COUNT"):
        r = figures[selection, "ROUGH"].noisy
        s = figures[selection, "SMOOTH"].noisy
        assert r.msdm2 < 0.6 * s.msdm2, (selection, r, s)
    r = figures["EQUAL_COUNT", "ROUGH"]
    s = figures["EQUAL_COUNT", "SMOOTH"]
    assert r.moved == s.moved
    ratio = r.noisy.hausdorff_mean / s.noisy.hausdorff_mean
    assert 0.5 < ratio < 2.0, ratio
    # Whole clusters: the Hausdorff means follow the cluster sizes.
    rc, sc = figures["CLUSTER", "ROUGH"], figures["CLUSTER", "SMOOTH"]
    assert rc.moved < sc.moved
    assert rc.noisy.hausdorff_mean < sc.noisy.hausdorff_mean


# -- the demo --------------------------------------------------------------------------------


def test_demo_builds_figure_7_in_its_own_scene(clean):
    obj, _ = add_shape()
    user_scene = bpy.context.scene
    engine = user_scene.render.engine
    assert bpy.ops.mesh.roughness_masking_demo() == {"FINISHED"}
    s = user_scene.roughness
    assert s.demo_result.done and s.demo_result.scene == "Figure 7 - Shape"
    fig = bpy.data.scenes["Figure 7 - Shape"]
    assert user_scene.render.engine == engine  # the user's scene is left alone
    assert fig.render.engine == "BLENDER_WORKBENCH"
    assert fig.display.shading.color_type == "VERTEX"

    names = ["Shape_fig7_classes", "Shape_fig7_noise_smooth", "Shape_fig7_noise_rough"]
    copies = [bpy.data.objects[n] for n in names]
    assert all(c.name in fig.objects for c in copies)
    assert all(c.name not in user_scene.objects for c in copies)
    xs = [c.matrix_world.translation.x for c in copies]
    assert xs[0] < xs[1] < xs[2]  # side by side, in that order
    assert copies[0].data.color_attributes.active_color.name == "roughness_classes"
    for c in copies[1:]:
        assert c.data.color_attributes.active_color.name == demo.NEUTRAL_ATTRIBUTE
        assert not c.modifiers and c.data.shape_keys is None

    texts = [o for o in fig.objects if o.type == "FONT"]
    bodies = [t.data.body for t in texts]
    assert any("smooth cluster" in b for b in bodies) and any("rough cluster" in b for b in bodies)
    captions = [b for b in bodies if "MSDM2" in b]
    assert len(captions) == 2
    assert any(demo.format_hausdorff(s.demo_result.hausdorff_smooth) in b for b in captions)
    assert any("MSDM2 %.3f" % s.demo_result.msdm2_rough in b for b in captions)
    assert fig.camera is not None and fig.camera.data.type == "ORTHO"
    assert any(o.type == "LIGHT" for o in fig.objects)
    assert s.demo_result.msdm2_rough < s.demo_result.msdm2_smooth

    # The copies are in the camera's frame (their centres project inside it).
    from bpy_extras.object_utils import world_to_camera_view

    for c in copies + texts:
        p = world_to_camera_view(fig, fig.camera, c.matrix_world.translation)
        assert 0.0 < p.x < 1.0 and 0.0 < p.y < 1.0, (c.name, p)

    # A rerun replaces the figure.
    n_objects = len(bpy.data.objects)
    bpy.context.window_manager  # noqa: B018 - (no window in background)
    select_only(obj)
    assert bpy.ops.mesh.roughness_masking_demo(variant="EQUAL_COUNT") == {"FINISHED"}
    assert "Figure 7 - Shape (equal count)" in bpy.data.scenes
    select_only(obj)
    assert bpy.ops.mesh.roughness_masking_demo() == {"FINISHED"}
    assert len([o for o in bpy.data.objects if o.name.startswith("Shape_fig7_")]) == 6
    assert "Shape_fig7_classes.001" not in bpy.data.objects
    del n_objects


def read_png(path):
    img = bpy.data.images.load(path)
    try:
        w, h = img.size
        px = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    return px.reshape(h, w, 4)[::-1, :, :3]


def high_frequency(img):
    """Mean absolute difference of each pixel from its 3x3 neighbourhood."""
    g = img.mean(axis=2)
    pad = np.pad(g, 1, mode="edge")
    blur = sum(pad[i : i + g.shape[0], j : j + g.shape[1]] for i in range(3) for j in range(3)) / 9.0
    return np.abs(g - blur)


def test_headless_demo_writes_png_and_json_and_the_noise_shows(clean, tmp_path):
    from blender_addon import demo as main_job

    out = tmp_path / "demo"
    # Links planted at the names the demo once wrote through, and at a final
    # name: the files they point to are never written.
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    for name in ("masking.json.partial", "roughness.npz.partial.npz", "masking.json", "figure7.png"):
        os.symlink(victim, out / name)
    code = main_job.main(["--output-dir", str(out), "--shape-n", "32", "--width", "900"])
    assert code == 0
    assert victim.read_text() == "keep"
    for name in ("figure7.png", "figure7_equal_count.png", "roughness.png", "roughness.npz", "masking.json"):
        assert (out / name).is_file() and not (out / name).is_symlink(), name
    assert not [n for n in os.listdir(out) if n.startswith(".rtmp-")]  # no temporary left
    data = json.loads((out / "masking.json").read_text())
    for variant in ("cluster", "equal_count"):
        for cluster in ("rough", "smooth"):
            e = data["variants"][variant][cluster]
            assert 0.0 < e["hausdorff_mean"] < 0.0015 and 0.0 < e["msdm2"] < 1.0
        v = data["variants"][variant]
        assert v["msdm2_rough_over_smooth"] < 0.6
    eq = data["variants"]["equal_count"]
    assert eq["rough"]["moved_vertices"] == eq["smooth"]["moved_vertices"] == data["clusters"]["rough"]
    assert 0.5 < eq["hausdorff_rough_over_smooth"] < 2.0
    assert data["settings"]["amplitude_percent"] == 0.15 and data["settings"]["epsilon_percent"] == 1.0
    assert data["timings_seconds"]["total"] > 0
    z = np.load(out / "roughness.npz")
    assert z["roughness"].shape == (data["vertices"],) and z["rough"].sum() == data["clusters"]["rough"]

    img = read_png(str(out / "figure7.png"))
    h, w = img.shape[:2]
    assert w == 900
    third = w // 3  # the three copies sit at the same place in each third
    left = img[:, :third]
    green = (left[..., 1] > left[..., 0] + 0.2) & (left[..., 1] > left[..., 2] + 0.2)
    blue = (left[..., 2] > left[..., 0] + 0.3) & (left[..., 2] > left[..., 1] + 0.2)
    assert green.sum() > 0.01 * left[..., 0].size and blue.sum() > 0.1 * left[..., 0].size
    # Where the classes copy is blue (smooth), the smooth-noised copy shows
    # much more fine detail than the rough-noised one: there the noise is
    # plainly visible, and the rough-noised copy is as smooth as the original.
    inner = blue.copy()
    for di in range(-2, 3):
        for dj in range(-2, 3):
            inner &= np.roll(np.roll(blue, di, 0), dj, 1)
    hf = high_frequency(img)
    middle = hf[:, third : 2 * third][inner].mean()
    right = hf[:, 2 * third : 3 * third][inner].mean()
    assert middle > 1.5 * right, (middle, right)


def test_demo_command_line_missing_and_bad_mesh(tmp_path):
    # The usage errors, which need no bpy, are in tests/batch/test_demo_usage.py.
    from blender_addon import demo as main_job

    assert main_job.main(["--mesh", str(tmp_path / "missing.off"), "-o", str(tmp_path)]) == 1
    bad = tmp_path / "bad.off"
    bad.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n")
    assert main_job.main(["--mesh", str(bad), "-o", str(tmp_path)]) == 1


@pytest.mark.skipif(
    bool(bpy.app.binary_path), reason="inside the Blender binary, sys.executable is a Python without bpy"
)
def test_python_m_blender_addon_demo_runs(tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ)
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run(
        [sys.executable, "-m", "blender_addon.demo", "--shape-n", "12", "--width", "400", "-o", str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "figure7.png" in proc.stdout and (out / "figure7.png").is_file()
    assert (out / "masking.json").is_file()


# -- the panel ----------------------------------------------------------------------------


def draw_masking_panel():
    from blender_addon.ui import panels

    log = []
    panels.VIEW3D_PT_roughness_masking.draw(type("P", (), {"layout": FakeLayout(log)})(), bpy.context)
    return log


def test_panel_draws_the_buttons_and_the_last_figures(clean):
    obj, _ = add_shape()
    log = draw_masking_panel()
    for op in ("mesh.roughness_classify", "mesh.roughness_masking_noise", "mesh.roughness_masking_demo"):
        assert ("operator", op) in log
    for prop in (
        "masking_target",
        "masking_amplitude_percent",
        "masking_seed",
        "masking_selection",
        "masking_output",
        "demo_variant",
    ):
        assert ("prop", prop) in log
    assert not any("MSDM2" in t for kind, t in log if kind == "label")

    assert noise_op(target="SMOOTH") == {"FINISHED"}
    s = bpy.context.scene.roughness
    labels = [t for kind, t in draw_masking_panel() if kind == "label"]
    assert "MSDM2: %.3f" % s.masking_result.msdm2 in labels
    assert "Hausdorff/box: %s" % demo.format_hausdorff(s.masking_result.hausdorff_relative) in labels
    assert "Noise on smooth cluster" in labels and "Shape_noise_smooth" in labels
    # The sidebar shows about 24 characters uncut at its default width.
    assert max(len(t) for t in labels) <= 24, labels
    select_only(obj)
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    labels = [t for kind, t in draw_masking_panel() if kind == "label"]
    assert "Shape" in labels
    assert any(t.startswith("Rough: %s (" % format(s.classes_result.rough_count, ",")) for t in labels)
    assert "Smooth: %s" % format(s.classes_result.smooth_count, ",") in labels
