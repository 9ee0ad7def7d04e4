"""The add-on in the bpy module: registration, the Compute Roughness
operator, its attributes, undo, cancel, skipped objects, Edit mode and
modifiers.  Every test starts from an empty factory scene (``clean``)."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs the bpy module (pip install bpy)")
import bmesh  # noqa: E402  (only exists next to bpy)
from blender_helpers import FakeLayout, add_suzanne, select_only  # noqa: E402

from blender_addon import bridge  # noqa: E402
from blender_addon.core import compute_roughness  # noqa: E402
from blender_addon.core.colormap import auto_range, roughness_colors  # noqa: E402
from blender_addon.core.mesh import referenced_vertices  # noqa: E402
from blender_addon.tasks import compute, writeback  # noqa: E402

USER_ATTRIBUTES = ("roughness", "roughness_color")


# -- helpers ------------------------------------------------------------------


def arrays(me):
    """Positions and triangles read straight from the mesh, independently of
    the bridge."""
    n = len(me.vertices)
    co = np.empty(3 * n, np.float32)
    me.vertices.foreach_get("co", co)
    me.calc_loop_triangles()
    tris = np.empty(3 * len(me.loop_triangles), np.int32)
    me.loop_triangles.foreach_get("vertices", tris)
    return co.reshape(-1, 3).astype(np.float64), tris.reshape(-1, 3).astype(np.int64)


def point_float(me, name):
    a = me.attributes[name]
    out = np.empty(len(me.vertices), np.float32)
    a.data.foreach_get("value", out)
    return out


def point_color(me, name):
    a = me.attributes[name]
    out = np.empty(4 * len(me.vertices), np.float32)
    a.data.foreach_get("color", out)
    return out.reshape(-1, 4)


def user_attributes(me):
    return sorted(a.name for a in me.attributes if a.name in USER_ATTRIBUTES)


def run_operator(undo=False):
    # From Python an operator pushes an undo step only when asked (undo=True).
    return bpy.ops.mesh.roughness_compute("EXEC_DEFAULT", undo)


def run_operator_error(match):
    """Run the operator where it must fail: an ERROR report is raised as a
    RuntimeError when an operator is called from Python."""
    with pytest.raises(RuntimeError, match=match):
        run_operator()


def core_values(vertices, faces, settings):
    return compute_roughness(
        vertices,
        faces,
        epsilon=settings.epsilon_percent / 100.0,
        curvature_radius=settings.curvature_radius_percent / 100.0,
        iterations=settings.iterations,
    ).roughness


def assert_map_matches_core(obj, vertices, faces):
    me = obj.data
    settings = bpy.context.scene.roughness
    n = len(me.vertices)
    rough = me.attributes["roughness"]
    color = me.attributes["roughness_color"]
    assert (rough.domain, rough.data_type) == ("POINT", "FLOAT")
    assert (color.domain, color.data_type) == ("POINT", "FLOAT_COLOR")
    assert len(rough.data) == n and len(color.data) == n
    assert me.color_attributes.active_color.name == "roughness_color"

    expected = core_values(vertices, faces, settings)
    got = point_float(me, "roughness")
    np.testing.assert_array_equal(got, expected.astype(np.float32))
    lo, hi = auto_range(expected)
    colors, _ = roughness_colors(expected, lo, hi, linear=True)
    np.testing.assert_allclose(point_color(me, "roughness_color"), colors, atol=1e-6)
    return expected


# -- registration -------------------------------------------------------------


def test_register_exposes_operator_settings_and_panels(clean):
    assert hasattr(bpy.types, "MESH_OT_roughness_compute")
    assert hasattr(bpy.types, "VIEW3D_PT_roughness")
    assert hasattr(bpy.types, "VIEW3D_PT_roughness_advanced")
    s = bpy.context.scene.roughness
    assert s.epsilon_percent == pytest.approx(1.0)
    assert s.curvature_radius_percent == pytest.approx(0.5)
    assert s.iterations == 5
    assert s.color_range_mode == "AUTO"
    assert not s.use_modifiers
    op = bpy.types.MESH_OT_roughness_compute
    assert op.bl_options == {"REGISTER", "UNDO"}
    assert bpy.types.VIEW3D_PT_roughness.bl_category == "Roughness"


def test_register_unregister_cycle(clean, addon):
    addon.unregister()
    try:
        assert not hasattr(bpy.types.Scene, "roughness")
        assert not hasattr(bpy.types, "MESH_OT_roughness_compute")
    finally:
        addon.register()
    assert hasattr(bpy.types.Scene, "roughness")


def test_poll_needs_a_selection(clean):
    assert not bpy.ops.mesh.roughness_compute.poll()
    add_suzanne()
    assert bpy.ops.mesh.roughness_compute.poll()


# -- the map ------------------------------------------------------------------


def test_suzanne_attributes_equal_core(clean):
    obj = add_suzanne()
    vertices, faces = arrays(obj.data)
    assert run_operator() == {"FINISHED"}
    values = assert_map_matches_core(obj, vertices, faces)

    s = bpy.context.scene.roughness
    assert s.compute_result.done and s.compute_result.objects == 1 and s.compute_result.vertices == len(vertices)
    assert s.compute_result.min == pytest.approx(values.min(), rel=1e-6)
    assert s.compute_result.max == pytest.approx(values.max(), rel=1e-6)
    assert s.compute_result.seconds > 0.0
    assert s.compute_result.mean_edge_percent > s.compute_result.epsilon_percent  # Suzanne is coarse
    assert 0.0 < s.compute_result.rough_share < 1.0
    assert s.compute_result.backend in {"numpy", "native"} and s.compute_result.threads >= 1
    assert obj.data[writeback.FINGERPRINT_PROPERTY] == writeback.fingerprint(
        vertices, faces, compute.ComputeOptions.from_settings(s).measure
    )


def test_subdivided_mesh_attributes_equal_core(clean):
    obj = add_suzanne(subdivisions=2)
    vertices, faces = arrays(obj.data)
    assert len(vertices) > 7000
    assert run_operator() == {"FINISHED"}
    values = assert_map_matches_core(obj, vertices, faces)
    assert values.max() > 0.0


def test_bridge_arrays_equal_direct_reads(clean):
    obj = add_suzanne()
    v, f = bridge.mesh_arrays(obj)
    v2, f2 = arrays(obj.data)
    assert v.dtype == np.float64 and f.dtype == np.int64
    np.testing.assert_array_equal(v, v2)
    np.testing.assert_array_equal(f, f2)


def test_rerun_replaces_attributes(clean):
    obj = add_suzanne()
    me = obj.data
    # A user attribute of the same name but another kind is replaced too.
    me.color_attributes.new("roughness", "BYTE_COLOR", "CORNER")
    assert run_operator() == {"FINISHED"}
    first = point_float(me, "roughness")
    n_attrs = len(me.attributes)
    n_colors = len(me.color_attributes)
    bpy.context.scene.roughness.epsilon_percent = 2.0
    assert run_operator() == {"FINISHED"}
    assert len(me.attributes) == n_attrs
    assert len(me.color_attributes) == n_colors
    assert user_attributes(me) == ["roughness", "roughness_color"]
    assert me.attributes["roughness"].data_type == "FLOAT"
    assert not np.array_equal(first, point_float(me, "roughness"))


def test_fixed_colour_range(clean):
    obj = add_suzanne()
    s = bpy.context.scene.roughness
    s.color_range_mode = "FIXED"
    s.color_min, s.color_max = 0.0, 1.0e-6
    assert run_operator() == {"FINISHED"}
    values = point_float(obj.data, "roughness")
    colors = point_color(obj.data, "roughness_color")
    rough = values > 1.0e-6
    assert rough.any() and (~rough).any()
    np.testing.assert_allclose(colors[rough][:, :3], np.broadcast_to([1.0, 0.0, 0.0], (rough.sum(), 3)), atol=1e-6)
    assert s.compute_result.color_min == 0.0 and s.compute_result.color_max == pytest.approx(1.0e-6)


def test_several_objects_share_one_colour_range(clean):
    a = add_suzanne("A")
    b = add_suzanne("B", subdivisions=1)
    b.location.x = 3.0
    select_only(a, b)
    assert run_operator() == {"FINISHED"}
    s = bpy.context.scene.roughness
    assert s.compute_result.objects == 2
    assert s.compute_result.vertices == len(a.data.vertices) + len(b.data.vertices)
    both = np.concatenate([point_float(a.data, "roughness"), point_float(b.data, "roughness")])
    lo, hi = auto_range(both.astype(np.float64))
    assert s.compute_result.color_min == pytest.approx(lo, rel=1e-5, abs=1e-9)
    assert s.compute_result.color_max == pytest.approx(hi, rel=1e-5)


def test_linked_duplicates_are_computed_once(clean):
    a = add_suzanne()
    b = a.copy()  # shares the mesh, like Alt-D
    bpy.context.collection.objects.link(b)
    select_only(a, b)
    summary = compute.compute_objects(bpy.context)
    assert len(summary.done) == 1
    assert [name for name, _ in summary.skipped] == [b.name]
    assert user_attributes(a.data) == ["roughness", "roughness_color"]


# -- undo -----------------------------------------------------------------------


def test_one_undo_removes_what_the_operator_wrote(clean):
    obj = add_suzanne()
    # In background mode the undo stack only exists once a push created it.
    bpy.ops.ed.undo_push(message="start")
    obj.location.x = 1.0
    bpy.ops.ed.undo_push(message="moved")
    assert run_operator(undo=True) == {"FINISHED"}
    assert user_attributes(obj.data) == ["roughness", "roughness_color"]
    assert bpy.context.scene.roughness.compute_result.done

    assert bpy.ops.ed.undo() == {"FINISHED"}
    obj = bpy.data.objects["Suzanne"]  # undo reloads the data
    assert user_attributes(obj.data) == []
    assert obj.location.x == 1.0  # only the operator's step was undone
    assert not bpy.context.scene.roughness.compute_result.done

    assert bpy.ops.ed.redo() == {"FINISHED"}
    obj = bpy.data.objects["Suzanne"]
    assert user_attributes(obj.data) == ["roughness", "roughness_color"]


def test_undo_in_edit_mode(clean):
    obj = add_suzanne()
    bpy.ops.ed.undo_push(message="start")
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.ed.undo_push(message="edit")
    assert run_operator(undo=True) == {"FINISHED"}
    assert obj.mode == "EDIT"
    bm = bmesh.from_edit_mesh(obj.data)
    assert "roughness" in bm.verts.layers.float.keys()
    assert bpy.ops.ed.undo() == {"FINISHED"}
    obj = bpy.data.objects["Suzanne"]
    assert obj.mode == "EDIT"
    bm = bmesh.from_edit_mesh(obj.data)
    assert "roughness" not in bm.verts.layers.float.keys()


# -- cancel -------------------------------------------------------------------


def test_cancel_leaves_a_fresh_mesh_untouched(clean):
    obj = add_suzanne()
    before_v, before_f = arrays(obj.data)
    names_before = sorted(a.name for a in obj.data.attributes)
    calls = []

    def progress(fraction, stage):
        calls.append(fraction)
        return fraction < 0.3

    summary = compute.compute_objects(bpy.context, progress=progress)
    assert summary.cancelled and not summary.done
    assert calls and max(calls) >= 0.3
    assert sorted(a.name for a in obj.data.attributes) == names_before
    v, f = arrays(obj.data)
    np.testing.assert_array_equal(v, before_v)
    np.testing.assert_array_equal(f, before_f)
    assert not bpy.context.scene.roughness.compute_result.done


def test_cancel_keeps_the_previous_map(clean):
    obj = add_suzanne()
    assert run_operator() == {"FINISHED"}
    first = point_float(obj.data, "roughness")
    first_colors = point_color(obj.data, "roughness_color")
    s = bpy.context.scene.roughness
    first_max = s.compute_result.max
    s.epsilon_percent = 3.0
    summary = compute.compute_objects(bpy.context, progress=lambda f, stage: False)
    assert summary.cancelled
    np.testing.assert_array_equal(point_float(obj.data, "roughness"), first)
    np.testing.assert_array_equal(point_color(obj.data, "roughness_color"), first_colors)
    assert s.compute_result.max == first_max


def test_cancel_of_several_objects_writes_none(clean):
    a = add_suzanne("A")
    b = add_suzanne("B")
    select_only(a, b)
    # Cancel while the second object is computed: the first is done by then.
    summary = compute.compute_objects(bpy.context, progress=lambda f, stage: f < 0.75)
    assert summary.cancelled
    assert user_attributes(a.data) == [] and user_attributes(b.data) == []


def test_threaded_job_gives_the_same_map_and_cancels(clean):
    obj = add_suzanne(subdivisions=1)
    context = bpy.context
    options = compute.ComputeOptions.from_settings(context.scene.roughness)
    summary = compute.Summary()
    tasks = compute.prepare_tasks(context, [obj], options, summary)
    job = compute.RoughnessJob(tasks, options)
    job.start()
    job.join(120)
    assert job.finished and not job.cancelled and job.exception is None
    compute.apply_results(context, job, summary, context.scene.roughness)
    v, f = arrays(obj.data)
    np.testing.assert_array_equal(
        point_float(obj.data, "roughness"), core_values(v, f, context.scene.roughness).astype(np.float32)
    )

    # Cancel from the main thread while the job runs in its thread.
    context.scene.roughness.epsilon_percent = 2.0
    before = point_float(obj.data, "roughness")
    options = compute.ComputeOptions.from_settings(context.scene.roughness)
    summary = compute.Summary()
    tasks = compute.prepare_tasks(context, [obj], options, summary)
    job = compute.RoughnessJob(tasks, options)
    job.cancel()
    job.start()
    job.join(120)
    assert job.finished and job.cancelled
    compute.apply_results(context, job, summary, context.scene.roughness)
    assert summary.cancelled
    np.testing.assert_array_equal(point_float(obj.data, "roughness"), before)


# -- objects that are skipped ----------------------------------------------------


def test_non_mesh_objects_are_skipped_and_meshes_done(clean):
    bpy.ops.object.camera_add()
    cam = bpy.context.active_object
    bpy.ops.object.empty_add()
    empty = bpy.context.active_object
    bpy.ops.curve.primitive_bezier_curve_add()
    curve = bpy.context.active_object
    obj = add_suzanne()
    select_only(obj, cam, empty, curve)
    summary = compute.compute_objects(bpy.context)
    assert summary.done == ["Suzanne"]
    assert sorted(n for n, _ in summary.skipped) == sorted([cam.name, empty.name, curve.name])
    assert all("not a mesh" in reason for _, reason in summary.skipped)
    assert user_attributes(obj.data) == ["roughness", "roughness_color"]


def test_only_non_mesh_objects_cancels(clean):
    bpy.ops.object.camera_add()
    run_operator_error("No mesh object")
    assert not bpy.context.scene.roughness.compute_result.done


def test_linked_objects_are_skipped(clean, tmp_path):
    lib_obj = add_suzanne("LibMonkey")
    path = str(tmp_path / "library.blend")
    bpy.data.libraries.write(path, {lib_obj})
    bpy.ops.wm.read_factory_settings(use_empty=True)

    with bpy.data.libraries.load(path, link=True) as (src, dst):
        dst.objects = ["LibMonkey"]
    linked = dst.objects[0]
    bpy.context.collection.objects.link(linked)
    local = add_suzanne()
    select_only(local, linked)
    assert linked.library is not None and not bridge.is_editable(linked)

    summary = compute.compute_objects(bpy.context)
    assert summary.done == ["Suzanne"]
    assert [n for n, _ in summary.skipped] == ["LibMonkey"]
    assert "linked" in summary.skipped[0][1]
    assert user_attributes(linked.data) == []
    assert run_operator() == {"FINISHED"}


def test_bad_meshes_give_a_clear_error_and_are_left_untouched(clean):
    # A mesh of loose vertices (no faces), and one with a NaN coordinate.
    loose = bpy.data.meshes.new("Loose")
    loose.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [])
    nan = bpy.data.meshes.new("NaN")
    nan.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)], [], [(0, 1, 2), (0, 1, 3), (1, 2, 3), (0, 2, 3)])
    co = np.empty(12, np.float32)
    nan.vertices.foreach_get("co", co)
    co[3] = np.nan
    nan.vertices.foreach_set("co", co)
    objs = []
    for me in (loose, nan):
        o = bpy.data.objects.new(me.name, me)
        bpy.context.collection.objects.link(o)
        objs.append(o)
    select_only(*objs)
    summary = compute.compute_objects(bpy.context)
    assert not summary.done
    messages = dict(summary.failed)
    assert "no faces" in messages["Loose"]
    assert "nan" in messages["NaN"].lower() or "finite" in messages["NaN"].lower()
    assert user_attributes(loose) == [] and user_attributes(nan) == []
    run_operator_error("no faces")
    assert not bpy.context.scene.roughness.compute_result.done


# -- Edit mode -------------------------------------------------------------------


def test_edit_mode_uses_the_edit_mesh_and_the_result_survives(clean):
    obj = add_suzanne()
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="DESELECT")
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    bm.verts[0].co.x += 0.3  # an edit not yet in the Mesh
    bm.verts[5].select = True
    bmesh.update_edit_mesh(obj.data)
    edited_x = bm.verts[0].co.x

    assert run_operator() == {"FINISHED"}
    assert obj.mode == "EDIT"  # still editing
    bm = bmesh.from_edit_mesh(obj.data)
    assert "roughness" in bm.verts.layers.float.keys()

    bpy.ops.object.mode_set(mode="OBJECT")
    me = obj.data
    vertices, faces = arrays(me)
    assert vertices[0, 0] == pytest.approx(edited_x)  # the map used the edit
    assert_map_matches_core(obj, vertices, faces)
    selected = np.empty(len(me.vertices), bool)
    me.vertices.foreach_get("select", selected)
    assert np.flatnonzero(selected).tolist() == [5]


def test_edit_mode_edit_changes_the_result(clean):
    obj = add_suzanne()
    assert run_operator() == {"FINISHED"}
    before = point_float(obj.data, "roughness")
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    for i in range(0, len(bm.verts), 7):  # a few bumps
        bm.verts[i].co.z += 0.05
    bmesh.update_edit_mesh(obj.data)
    assert run_operator() == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    assert not np.array_equal(before, point_float(obj.data, "roughness"))


# -- modifiers -------------------------------------------------------------------


def evaluated_arrays(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    me = ev.to_mesh()
    try:
        return arrays(me)
    finally:
        ev.to_mesh_clear()


def test_rough_share_leaves_out_vertices_no_face_uses(clean):
    """The share is the 2-means over the used vertices, as Classify and the
    batch take it: an unused vertex (roughness 0) cannot pull the threshold."""
    from blender_addon.core import classify_rough

    obj = add_suzanne(subdivisions=1)
    vertices, faces = arrays(obj.data)
    me = obj.data
    # Many loose vertices, roughness 0: with them the threshold would drop.
    n_loose = len(vertices) // 2
    me.vertices.add(n_loose)
    loose = np.tile([[5.0, 5.0, 5.0]], (n_loose, 1)).astype(np.float32)
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    co[3 * len(vertices) :] = loose.ravel()
    me.vertices.foreach_set("co", co)
    me.update()
    assert run_operator() == {"FINISHED"}
    values = point_float(me, "roughness").astype(np.float64)
    assert np.all(values[len(vertices) :] == 0.0)
    used = referenced_vertices(len(values), faces)
    expected = int(classify_rough(values, used).sum())
    unmasked = int(classify_rough(values).sum())
    assert expected != unmasked  # the mask matters on this mesh
    share = bpy.context.scene.roughness.compute_result.rough_share
    assert share == pytest.approx(expected / len(values))


def test_use_modifiers_computes_on_the_evaluated_mesh(clean):
    obj = add_suzanne()
    mod = obj.modifiers.new("Smooth", "SMOOTH")
    mod.factor, mod.iterations = 1.0, 5
    plain_v, plain_f = arrays(obj.data)
    eval_v, eval_f = evaluated_arrays(obj)
    assert not np.allclose(plain_v, eval_v)

    s = bpy.context.scene.roughness
    assert run_operator() == {"FINISHED"}
    np.testing.assert_array_equal(
        point_float(obj.data, "roughness"), core_values(plain_v, plain_f, s).astype(np.float32)
    )
    s.use_modifiers = True
    assert run_operator() == {"FINISHED"}
    np.testing.assert_array_equal(point_float(obj.data, "roughness"), core_values(eval_v, eval_f, s).astype(np.float32))
    # The modifier stack is left as it was.
    assert [m.name for m in obj.modifiers] == ["Smooth"]


def test_modifiers_that_change_the_vertex_count_give_a_clear_error(clean):
    obj = add_suzanne()
    obj.modifiers.new("Subdivision", "SUBSURF")
    bpy.context.scene.roughness.use_modifiers = True
    summary = compute.compute_objects(bpy.context)
    assert not summary.done
    ((name, message),) = summary.failed
    assert name == "Suzanne" and "vertex count" in message and "507" in message
    assert user_attributes(obj.data) == []
    run_operator_error("vertex count")
    # Without the option the original mesh is used.
    bpy.context.scene.roughness.use_modifiers = False
    assert run_operator() == {"FINISHED"}


def test_use_modifiers_in_edit_mode(clean):
    obj = add_suzanne()
    mod = obj.modifiers.new("Smooth", "SMOOTH")
    mod.factor, mod.iterations = 1.0, 3
    mod.show_in_editmode = True  # else Blender does not apply it in Edit mode
    bpy.context.scene.roughness.use_modifiers = True
    bpy.ops.object.mode_set(mode="EDIT")
    assert run_operator() == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    eval_v, eval_f = evaluated_arrays(obj)
    assert not np.allclose(eval_v, arrays(obj.data)[0])
    np.testing.assert_array_equal(
        point_float(obj.data, "roughness"), core_values(eval_v, eval_f, bpy.context.scene.roughness).astype(np.float32)
    )


# -- the panel -------------------------------------------------------------------


def draw_panel(panel_cls):
    log = []
    fake = type("P", (), {"layout": FakeLayout(log)})()
    panel_cls.draw(fake, bpy.context)
    return log


def test_panels_draw_settings_and_results_without_computing(clean):
    from blender_addon.ui import panels

    obj = add_suzanne()
    assert panels.VIEW3D_PT_roughness.poll(bpy.context)
    log = draw_panel(panels.VIEW3D_PT_roughness)
    assert ("prop", "epsilon_percent") in log
    assert ("operator", "mesh.roughness_compute") in log
    eps_label = [t for kind, t in log if kind == "label" and t.startswith("=")]
    assert eps_label and obj.name in eps_label[0]  # the scene-unit value of epsilon
    assert not any("Range" in t for kind, t in log if kind == "label")

    advanced = draw_panel(panels.VIEW3D_PT_roughness_advanced)
    for name in ("curvature_radius_percent", "iterations", "color_range_mode", "color_min", "color_max"):
        assert ("prop", name) in advanced
    assert not any(name == "use_workers" for _, name in advanced)

    assert run_operator() == {"FINISHED"}
    log = draw_panel(panels.VIEW3D_PT_roughness)
    labels = [t for kind, t in log if kind == "label"]
    assert any(t.startswith("Range:") for t in labels)
    assert any(t.startswith("Rough cluster") for t in labels)

    bpy.ops.object.mode_set(mode="EDIT")
    assert panels.VIEW3D_PT_roughness.poll(bpy.context)
    draw_panel(panels.VIEW3D_PT_roughness)


def test_bridge_vertex_group_holds_the_mask(clean):
    obj = add_suzanne()
    n = len(obj.data.vertices)
    mask = np.zeros(n, bool)
    mask[::3] = True
    group = bridge.write_vertex_group(obj, "rough", mask)
    assert group.name == "rough"
    member = np.array([any(g.group == group.index for g in v.groups) for v in obj.data.vertices])
    np.testing.assert_array_equal(member, mask)
    mask2 = ~mask
    bridge.write_vertex_group(obj, "rough", mask2)  # rewritten, not added to
    member = np.array([any(g.group == group.index for g in v.groups) for v in obj.data.vertices])
    np.testing.assert_array_equal(member, mask2)
    assert len(obj.vertex_groups) == 1


def test_a_mostly_empty_box_is_named_in_the_report_and_the_panel(clean):
    """Issue 20, item 11, in the add-on: a dense patch 1% of the box wide and
    one far triangle. Epsilon is relative to the whole box, so every window
    holds most of the patch; the report and the panel say why, with numbers."""
    from blender_addon.core import shapes
    from blender_addon.ui import panels

    v, f = shapes.grid(30)  # 961 vertices: the 3 far ones are under the 1% that bulk_side leaves out
    v = np.asarray(v, dtype=np.float64)
    v = v / np.ptp(v[:, :2]) * 0.01
    far = np.array([[1.0, 1.0, 1.0], [1.01, 1.0, 1.0], [1.0, 1.01, 1.0]])
    me = bpy.data.meshes.new("Patch")
    me.from_pydata(np.vstack([v, far]).tolist(), [], (np.vstack([f, np.array([[0, 1, 2]]) + len(v)])).tolist())
    obj = bpy.data.objects.new("Patch", me)
    bpy.context.collection.objects.link(obj)
    select_only(obj)
    summary = compute.compute_objects(bpy.context)
    assert summary.done == ["Patch"]
    (line,) = [w for w in summary.warnings if "mostly empty" in w]
    assert line.startswith("Patch: ") and "98% of the vertices" in line
    result = bpy.context.scene.roughness.compute_result
    assert 0.0 < result.bulk_percent < 2.0  # the patch is ~1% of the box
    labels = [t for kind, t in draw_panel(panels.VIEW3D_PT_roughness) if kind == "label"]
    assert "Box mostly empty:" in labels and "to the whole box." in labels
    # A mesh that fills its box gets no such line.
    select_only(add_suzanne())
    summary = compute.compute_objects(bpy.context)
    assert not [w for w in summary.warnings if "mostly empty" in w]
    assert bpy.context.scene.roughness.compute_result.bulk_percent > 50.0
    labels = [t for kind, t in draw_panel(panels.VIEW3D_PT_roughness) if kind == "label"]
    assert "Box mostly empty:" not in labels
