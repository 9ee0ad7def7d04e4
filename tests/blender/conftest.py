"""Fixtures for the tests that need Blender's Python API: the ``bpy`` module
from PyPI, or a real Blender binary running pytest (``tests/blender/run.py``).
Modules that need ``bpy`` call ``pytest.importorskip``, so without it they
are skipped with a reason, not failed.  Tests marked ``in_blender`` need the
real binary and skip in the bpy module."""

import pytest


def _in_blender_binary():
    try:
        import bpy
    except ImportError:
        return False
    return bool(bpy.app.binary_path)


def pytest_collection_modifyitems(config, items):
    if _in_blender_binary():
        return
    skip = pytest.mark.skip(
        reason="needs the real Blender binary: run by test_blender_binary.py through tests/blender/run.py"
    )
    for item in items:
        if "in_blender" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def bpy_module():
    return pytest.importorskip("bpy", reason="needs the bpy module (pip install bpy)")


@pytest.fixture(scope="session")
def addon(bpy_module):
    """The add-on, registered once for the session."""
    import blender_addon

    blender_addon.register()
    yield blender_addon
    blender_addon.unregister()


@pytest.fixture
def clean(addon, bpy_module):
    """An empty factory scene for each test, with the add-on registered."""
    bpy = bpy_module
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield bpy
    if bpy.context.object is not None and bpy.context.object.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")


def pytest_sessionfinish(session, exitstatus):
    session.config._roughness_exitstatus = int(exitstatus)


def pytest_unconfigure(config):
    """Leave the bpy module's process without its C++ exit handlers.

    bpy 4.5 can deadlock at exit once a render has started its GPU threads:
    a static destructor destroys the condition variable its "delayed close"
    thread still waits on (seen in gdb: ``GlobalState::~GlobalState`` in
    ``pthread_cond_destroy``), and the test run then never ends. The summary
    is printed by now, so the process leaves with pytest's own status. The
    real binary (``tests/blender/run.py``) exits through Blender as usual,
    and so do the bpy 5.1+ modules (5.2 LTS and 5.3 were seen to exit
    cleanly after the whole of ``tests/blender``): the workaround stays on
    the versions that need it.
    """
    import sys

    bpy = sys.modules.get("bpy")
    status = getattr(config, "_roughness_exitstatus", None)
    if bpy is None or status is None or getattr(bpy.app, "binary_path", ""):
        return
    if tuple(bpy.app.version[:2]) >= (5, 1):
        return
    import os

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
