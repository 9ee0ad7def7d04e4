"""Epsilon dragged in a real Blender window, then the panel's stale figures (issue 21 items 12 and 5).

    xvfb-run -a -s "-screen 0 1280x800x24" blender --factory-startup \\
        --enable-event-simulate --python-exit-code 1 \\
        --python tests/blender/params_in_window.py -- --result out.json [--screenshot panel.png]

Classifies Suzanne (subdivided once) at epsilon 2%, opens the sidebar's
Roughness tab, drags the Epsilon field 70 px to the left with simulated
events, computes again at the value the drag left, and writes what happened
to ``--result`` (JSON): the value after each 5 px, the final value, and why
the Classify figures are out of date.  The tab and the field are found from
the sidebar region's corner (Debian's Blender 3.4, factory settings: the tab
is the fourth, below Item, Tool and View).  Everything runs from
``bpy.app.timers``, since the interface handles events only while Blender's
event loop runs.
"""

import json
import os
import sys
import traceback

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(os.path.dirname(HERE)))
sys.path.insert(0, HERE)

from blender_helpers import add_suzanne, script_option, select_only  # noqa: E402

import blender_addon  # noqa: E402
from blender_addon.tasks import writeback  # noqa: E402

RESULT = script_option("--result")
RESULT = os.path.abspath(RESULT) if RESULT else None
SCREENSHOT = script_option("--screenshot")
SCREENSHOT = os.path.abspath(SCREENSHOT) if SCREENSHOT else None
#: Pixels from the sidebar region's top right corner, at the factory UI scale.
TAB_FROM_CORNER = (13, 174)
#: The Epsilon field: 60% across the region, 45 px below its top.
FIELD_ACROSS, FIELD_BELOW = 0.6, 45
DRAG_PIXELS, DRAG_STEP = 70, 5

out = {"errors": [], "values": []}
state = {"step": 0}


def sidebar():
    win = bpy.context.window_manager.windows[0]
    area = max((a for a in win.screen.areas if a.type == "VIEW_3D"), key=lambda a: a.width)
    return win, area, next(r for r in area.regions if r.type == "UI")


def click(win, x, y):
    win.event_simulate(type="MOUSEMOVE", value="NOTHING", x=x, y=y)
    win.event_simulate(type="LEFTMOUSE", value="PRESS", x=x, y=y)
    win.event_simulate(type="LEFTMOUSE", value="RELEASE", x=x, y=y)


def setup():
    blender_addon.register()
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    win, area, region = sidebar()
    settings = bpy.context.scene.roughness
    settings.epsilon_percent = 2.0
    with bpy.context.temp_override(window=win, area=area):
        obj = add_suzanne(subdivisions=1)
        select_only(obj)
        assert bpy.ops.mesh.roughness_classify("EXEC_DEFAULT") == {"FINISHED"}
    out["stale_before"] = writeback.stale_reason(settings.classes_result.maps)
    area.spaces.active.show_region_ui = True
    win.event_simulate(type="ESC", value="PRESS")  # the splash screen
    win.event_simulate(type="ESC", value="RELEASE")


def field(region, scale):
    return int(region.x + FIELD_ACROSS * region.width), int(region.y + region.height - FIELD_BELOW * scale)


def tick():
    try:
        state["step"] += 1
        step = state["step"]
        if step == 1:
            setup()
            return 1.0
        win, area, region = sidebar()
        scale = bpy.context.preferences.system.ui_scale
        settings = bpy.context.scene.roughness
        x, y = field(region, scale)
        moves = DRAG_PIXELS // DRAG_STEP
        if step == 2:
            dx, dy = TAB_FROM_CORNER
            click(win, int(region.x + region.width - dx * scale), int(region.y + region.height - dy * scale))
            return 1.0
        if step == 3:
            out["start"] = settings.epsilon_percent
            win.event_simulate(type="MOUSEMOVE", value="NOTHING", x=x, y=y)
            win.event_simulate(type="LEFTMOUSE", value="PRESS", x=x, y=y)
            return 0.2
        if step < 4 + moves:
            win.event_simulate(type="MOUSEMOVE", value="NOTHING", x=x - DRAG_STEP * (step - 3), y=y)
            out["values"].append(settings.epsilon_percent)
            return 0.05
        if step == 4 + moves:
            win.event_simulate(type="LEFTMOUSE", value="RELEASE", x=x - DRAG_PIXELS, y=y)
            return 0.5
        if step == 5 + moves:
            out["after_drag"] = settings.epsilon_percent
            with bpy.context.temp_override(window=win, area=area):
                out["compute"] = sorted(bpy.ops.mesh.roughness_compute("EXEC_DEFAULT"))
            out["stale_after"] = writeback.stale_reason(settings.classes_result.maps)
            return 1.0
        if SCREENSHOT:
            with bpy.context.temp_override(window=win, area=area):
                bpy.ops.screen.screenshot(filepath=SCREENSHOT)
    except Exception:
        out["errors"].append(traceback.format_exc())
    if RESULT:
        with open(RESULT, "w") as f:
            json.dump(out, f)
    print("PARAMS " + json.dumps(out), flush=True)
    bpy.ops.wm.quit_blender()
    return None


bpy.app.timers.register(tick, first_interval=1.0)
