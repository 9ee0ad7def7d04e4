"""pytest plugin for the extra bpy-module runs of ``scripts/test.sh``
(``-p pytest_bpy_only`` with ``scripts`` on ``sys.path``): deselects the
tests that drive Debian's Blender 3.4 binary or a window under Xvfb.

Those tests never import the ``bpy`` module of the venv that runs pytest:
they start the binary, so every venv would run the same thing again. The
main run (``.venv``) runs them once; the 4.2, 4.5, 5.2 and 5.3 runs test the
module. A user's own ``-k`` still applies (this is not a ``-k``)."""

BINARY_FILES = (
    "tests/blender/test_blender_binary.py",
    "tests/blender/test_live_window.py",
    "tests/blender/test_noise_window.py",
)


def _drives_the_binary(item):
    path = item.nodeid.split("::", 1)[0]
    return (
        path in BINARY_FILES
        or item.nodeid.endswith("[blender-binary]")  # test_cli.py's runner on the binary
        or "in_the_blender_binary" in item.name  # test_blender_install.py's legacy install
    )


def pytest_collection_modifyitems(config, items):
    keep, drop = [], []
    for item in items:
        (drop if _drives_the_binary(item) else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
