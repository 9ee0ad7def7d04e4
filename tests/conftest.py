"""Shared pytest fixtures, kept small and general."""

import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:  # so that `import blender_addon` works from any cwd
    sys.path.insert(0, ROOT)

SHARED_DIR = os.path.normpath(os.path.join(ROOT, "..", "shared"))


@pytest.fixture(scope="session")
def repo_root():
    """The repository's root folder."""
    return ROOT


@pytest.fixture(scope="session")
def shared_dir():
    """The shared folder next to the repository (meshes, papers, reference
    data); the test is skipped when it is absent."""
    if not os.path.isdir(SHARED_DIR):
        pytest.skip("shared data folder %s is absent" % SHARED_DIR)
    return SHARED_DIR
