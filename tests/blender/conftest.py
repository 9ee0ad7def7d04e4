"""Fixtures for the tests that need Blender's Python API (the ``bpy``
module from PyPI).  Modules that need ``bpy`` call ``pytest.importorskip``,
so without it they are skipped with a reason, not failed."""

import pytest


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
    if bpy.context.object is not None and bpy.context.object.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
