"""Live roughness in the bpy module: a change of the settings computes in a
worker thread, a newer change cancels the running one, only the newest value's
map is written, and it equals the core's at that value.

The bpy module runs no event loop, so the tests call the scheduler's timer
function (``live._poll``) themselves, as Blender's timer would; the worker
threads are real. The windowed test (``test_live_window.py``) runs the same
in Blender 3.4's own event loop."""

import threading
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs the bpy module (pip install bpy)")

from blender_helpers import FakeLayout, add_suzanne, select_only  # noqa: E402

from blender_addon import live  # noqa: E402
from blender_addon.core import compute_roughness  # noqa: E402

# -- helpers ------------------------------------------------------------------


def arrays(me):
    n = len(me.vertices)
    co = np.empty(3 * n, np.float32)
    me.vertices.foreach_get("co", co)
    me.calc_loop_triangles()
    tris = np.empty(3 * len(me.loop_triangles), np.int32)
    me.loop_triangles.foreach_get("vertices", tris)
    return co.reshape(-1, 3).astype(np.float64), tris.reshape(-1, 3).astype(np.int64)


def stored(obj):
    a = obj.data.attributes.get("roughness")
    if a is None:
        return None
    out = np.empty(len(obj.data.vertices), np.float32)
    a.data.foreach_get("value", out)
    return out


def core_map(vertices, faces, epsilon_percent, settings):
    return compute_roughness(
        vertices,
        faces,
        epsilon=epsilon_percent / 100.0,
        curvature_radius=settings.curvature_radius_percent / 100.0,
        iterations=settings.iterations,
    ).roughness.astype(np.float32)


def pump(timeout=60.0, until=None):
    """Run the scheduler's timer until it has nothing left to do (or ``until()``)."""
    deadline = time.perf_counter() + timeout
    while time.perf_counter() < deadline:
        interval = live._poll()
        if until is not None and until():
            return
        if interval is None:
            return
        time.sleep(min(interval, 0.02))
    raise AssertionError("the live scheduler did not settle in %g s" % timeout)


@pytest.fixture
def scene(clean):
    live.clear()
    live.status.writes.clear()
    yield bpy.context.scene.roughness
    live.clear()


@pytest.fixture
def gate(monkeypatch):
    """Hold every computation at its first progress call until ``gate.open()``."""
    real = live.workers.compute_roughness
    g = type("Gate", (), {})()
    g.started, g.released = threading.Event(), threading.Event()
    g.open = g.released.set

    def held(*args, progress, **kwargs):
        def wait_then(fraction, stage):
            g.started.set()
            g.released.wait(30)
            return progress(fraction, stage)

        return real(*args, progress=wait_then, **kwargs)

    monkeypatch.setattr(live.workers, "compute_roughness", held)
    return g


def live_on(settings):
    settings.live = True
    pump()


# -- the computation ------------------------------------------------------------


def test_setting_epsilon_computes_the_core_map_in_the_background(scene):
    obj = add_suzanne(subdivisions=1)
    v, f = arrays(obj.data)
    live_on(scene)
    np.testing.assert_array_equal(stored(obj), core_map(v, f, 1.0, scene))
    scene.epsilon_percent = 2.5
    assert stored(obj) is not None and live.status.writes[-1][1] == pytest.approx(0.01)
    pump()
    np.testing.assert_array_equal(stored(obj), core_map(v, f, 2.5, scene))
    assert live.status.writes[-1][1] == pytest.approx(0.025)
    assert scene.compute_result.epsilon_percent == pytest.approx(2.5)
    assert obj.data.color_attributes.active_color.name == "roughness_color"
    assert live.status.last_seconds > 0.0 and live.status.last_latency >= live.status.last_seconds


def test_curvature_radius_and_iterations_recompute_too(scene):
    obj = add_suzanne(subdivisions=1)
    v, f = arrays(obj.data)
    live_on(scene)
    scene.curvature_radius_percent = 1.0
    pump()
    scene.iterations = 3
    pump()
    expected = compute_roughness(v, f, epsilon=0.01, curvature_radius=0.01, iterations=3).roughness
    np.testing.assert_array_equal(stored(obj), expected.astype(np.float32))
    assert len(live.status.writes) == 3


def test_nothing_happens_while_live_is_off(scene):
    obj = add_suzanne()
    scene.epsilon_percent = 2.0
    assert live._changed_at is None  # the change was not even noted
    pump()
    assert stored(obj) is None and live.status.writes == []


def test_a_second_change_cancels_the_first_and_only_the_last_is_written(scene, gate):
    obj = add_suzanne(subdivisions=1)
    v, f = arrays(obj.data)
    scene.live = True
    live._poll()  # the first value (1%) goes to the worker
    assert gate.started.wait(10)  # ... and is computing
    cancelled = live.workers.cancelled_count
    for eps in (1.5, 2.0, 3.0):  # newer values while it runs
        scene.epsilon_percent = eps
        live._poll()
    gate.open()
    pump()
    assert live.status.writes == [("Suzanne", 0.03, 5, pytest.approx(0.005))]
    assert live.workers.cancelled_count > cancelled
    np.testing.assert_array_equal(stored(obj), core_map(v, f, 3.0, scene))


def test_a_replaced_value_that_finished_is_not_written(scene, gate):
    obj = add_suzanne()
    scene.live = True
    live._poll()
    assert gate.started.wait(10)
    worker = live._workers["Suzanne"]
    gate.open()
    live.wait_idle()  # the 1% map is done but not yet written ...
    scene.epsilon_percent = 4.0  # ... when a newer value arrives
    pump()
    assert [w[1] for w in live.status.writes] == [0.04]
    assert worker.cache.geometry_hits >= 1
    v, f = arrays(obj.data)
    np.testing.assert_array_equal(stored(obj), core_map(v, f, 4.0, scene))


# -- reuse ------------------------------------------------------------------------


def test_geometry_work_is_reused_and_dropped_when_the_mesh_changes(scene):
    obj = add_suzanne(subdivisions=1)
    live_on(scene)
    cache = live._workers["Suzanne"].cache
    for eps in (1.5, 2.0):
        scene.epsilon_percent = eps
        pump()
    assert cache.geometry_hits == 2 and cache.curvature_hits == 2
    key = cache.key
    obj.data.vertices[0].co.x += 0.05  # an edit: the hash of the positions changes
    scene.epsilon_percent = 2.5
    pump()
    assert cache.key != key and cache.geometry_hits == 2
    v, f = arrays(obj.data)
    np.testing.assert_array_equal(stored(obj), core_map(v, f, 2.5, scene))


def test_loading_a_file_drops_the_workers_and_their_caches(scene):
    add_suzanne()
    live_on(scene)
    assert live._workers
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert live._workers == {}


def test_an_unchanged_value_is_not_recomputed(scene):
    add_suzanne()
    live_on(scene)
    scene.epsilon_percent = 1.0  # the same value again: the fingerprint matches
    pump()
    assert len(live.status.writes) == 1


# -- undo ---------------------------------------------------------------------------


def test_undo_brings_back_the_map_of_the_restored_value(scene):
    obj = add_suzanne(subdivisions=1)
    v, f = arrays(obj.data)
    live_on(scene)
    bpy.ops.ed.undo_push(message="start")  # the 1% map is in this step
    scene.epsilon_percent = 3.0
    bpy.ops.ed.undo_push(message="Epsilon")  # what releasing the slider pushes
    pump()  # the live write pushes nothing
    np.testing.assert_array_equal(stored(obj), core_map(v, f, 3.0, scene))
    writes = len(live.status.writes)

    assert bpy.ops.ed.undo() == {"FINISHED"}  # one step back: the slider's change
    scene = bpy.context.scene.roughness
    obj = bpy.data.objects["Suzanne"]
    assert scene.epsilon_percent == pytest.approx(1.0)
    pump()
    np.testing.assert_array_equal(stored(obj), core_map(v, f, 1.0, scene))
    assert len(live.status.writes) == writes  # the restored map was the right one

    assert bpy.ops.ed.redo() == {"FINISHED"}  # the 3% step holds the 1% map: recomputed
    scene = bpy.context.scene.roughness
    obj = bpy.data.objects["Suzanne"]
    assert scene.epsilon_percent == pytest.approx(3.0)
    pump()
    np.testing.assert_array_equal(stored(obj), core_map(v, f, 3.0, scene))


def test_undo_during_a_computation_drops_its_result(scene, gate):
    obj = add_suzanne()
    scene.live = True
    gate.open()
    pump()
    bpy.ops.ed.undo_push(message="start")
    gate.released.clear()
    gate.started.clear()
    scene.epsilon_percent = 3.0
    bpy.ops.ed.undo_push(message="Epsilon")
    live._poll()
    assert gate.started.wait(10)
    bpy.ops.ed.undo()  # back to 1% while 3% computes
    gate.open()
    pump()
    assert [w[1] for w in live.status.writes] == [0.01]
    v, f = arrays(bpy.data.objects["Suzanne"].data)
    np.testing.assert_array_equal(stored(bpy.data.objects["Suzanne"]), core_map(v, f, 1.0, bpy.context.scene.roughness))
    del obj


# -- what the user may do meanwhile ---------------------------------------------------


def test_edit_mode_pauses_live_until_it_is_left(scene):
    obj = add_suzanne()
    live_on(scene)
    bpy.ops.object.mode_set(mode="EDIT")
    scene.epsilon_percent = 2.0
    pump(timeout=1.0, until=lambda: live.status.message != "")
    assert live.status.message == "Live paused in Edit mode"
    assert len(live.status.writes) == 1
    assert live._poll() == live.PAUSED_INTERVAL  # waiting, cheaply
    bpy.ops.object.mode_set(mode="OBJECT")
    pump()
    v, f = arrays(obj.data)
    np.testing.assert_array_equal(stored(obj), core_map(v, f, 2.0, scene))
    assert live.status.message == ""


def test_use_modifiers_computes_on_the_evaluated_mesh(scene):
    obj = add_suzanne()
    mod = obj.modifiers.new("Displace", "DISPLACE")
    mod.strength = 0.05
    scene.use_modifiers = True
    live_on(scene)
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = evaluated.to_mesh()  # (evaluated.data is the original mesh in Blender 3.4)
    try:
        v, f = arrays(me)
    finally:
        evaluated.to_mesh_clear()
    np.testing.assert_array_equal(stored(obj), core_map(v, f, 1.0, scene))
    plain_v, plain_f = arrays(obj.data)
    assert not np.array_equal(stored(obj), core_map(plain_v, plain_f, 1.0, scene))


def test_modifiers_that_change_the_vertex_count_say_so_and_write_nothing(scene):
    obj = add_suzanne()
    obj.modifiers.new("Subdivision", "SUBSURF")
    scene.use_modifiers = True
    live_on(scene)
    assert stored(obj) is None
    assert "vertex count" in live.status.message


def test_live_follows_the_active_object(scene):
    a = add_suzanne("A")
    b = add_suzanne("B")
    b.location.x = 3.0
    select_only(b, a)
    live_on(scene)
    assert stored(b) is not None and stored(a) is None
    bpy.context.view_layer.objects.active = a
    before_b = stored(b).copy()
    scene.epsilon_percent = 2.0
    pump()
    v, f = arrays(a.data)
    np.testing.assert_array_equal(stored(a), core_map(v, f, 2.0, scene))
    np.testing.assert_array_equal(stored(b), before_b)  # B keeps its 1% map


def test_a_mesh_deleted_during_the_computation_gets_nothing_and_nothing_breaks(scene, gate):
    obj = add_suzanne()
    scene.live = True
    live._poll()
    assert gate.started.wait(10)
    bpy.data.objects.remove(obj)
    gate.open()
    pump()
    assert live.status.writes == []
    assert "deleted" in live.status.message
    pump()
    assert "Suzanne" not in live._workers  # its worker and cache are gone too


def test_a_large_mesh_waits_until_the_value_stops_changing(scene, monkeypatch):
    monkeypatch.setattr(live, "LIVE_VERTEX_LIMIT", 100)
    monkeypatch.setattr(live, "SETTLE_SECONDS", 0.3)
    obj = add_suzanne()
    scene.live = True
    t0 = time.perf_counter()
    for eps in (1.5, 2.0, 2.5):
        scene.epsilon_percent = eps
        live._poll()
        assert not live._workers  # nothing computes while the value moves
    assert "stops changing" in live.status.message
    pump()
    assert time.perf_counter() - t0 >= 0.3
    assert [w[1] for w in live.status.writes] == [0.025]
    v, f = arrays(obj.data)
    np.testing.assert_array_equal(stored(obj), core_map(v, f, 2.5, scene))


def test_the_panel_shows_live_running_and_its_cost(scene, gate, monkeypatch):
    from blender_addon.ui import panels

    def draw():
        log = []
        panels.VIEW3D_PT_roughness.draw(type("P", (), {"layout": FakeLayout(log)})(), bpy.context)
        return [t for kind, t in log if kind == "label"], log

    add_suzanne()
    labels, log = draw()
    assert ("prop", "live") in log
    scene.live = True
    live._poll()
    assert gate.started.wait(10)
    live._poll()
    labels, _ = draw()
    assert any(t.startswith("Computing") for t in labels)
    gate.open()
    pump()
    labels, _ = draw()
    assert any(t.startswith("Map: ") for t in labels)
    monkeypatch.setattr(live, "LIVE_VERTEX_LIMIT", 100)
    labels, _ = draw()
    assert "Over 100 vertices:" in labels and "computes on release" in labels


def test_a_live_map_is_written_as_compute_roughness_writes_it(scene):
    obj = add_suzanne(subdivisions=1)
    scene.epsilon_percent = 2.5
    live_on(scene)

    def written():
        a = obj.data.attributes["roughness_color"]
        colors = np.empty(4 * len(obj.data.vertices), np.float32)
        a.data.foreach_get("color", colors)
        r = scene.compute_result
        figures = (
            r.vertices,
            r.min,
            r.max,
            r.color_min,
            r.color_max,
            r.rough_share,
            r.mean_edge_percent,
            r.epsilon_percent,
            r.object_names,
        )
        return stored(obj), colors, obj.data["roughness_fingerprint"], figures

    by_live = written()
    scene.live = False
    assert bpy.ops.mesh.roughness_compute("EXEC_DEFAULT") == {"FINISHED"}
    by_operator = written()
    np.testing.assert_array_equal(by_live[0], by_operator[0])
    np.testing.assert_array_equal(by_live[1], by_operator[1])
    assert by_live[2:] == by_operator[2:]
