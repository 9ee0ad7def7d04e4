"""The project's PEP 517 build backend: setuptools', leaving the checkout as it was.

``pip install .`` builds in the source tree, and setuptools leaves its
``build/`` copy of the package and a ``mesh_roughness.egg-info`` there: a
second copy of every source that every grep of the checkout then finds
twice.  This backend is setuptools' own, with the wheel build followed by
the removal of those two folders, when the build made them (one that was
there before is left alone).
"""

import os
import shutil

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F403 (the other hooks are setuptools' own)

_LEFTOVERS = ("build", "mesh_roughness.egg-info")


def _made_by(hook, *args, **kwargs):
    before = {name for name in _LEFTOVERS if os.path.lexists(name)}
    try:
        return hook(*args, **kwargs)
    finally:
        for name in _LEFTOVERS:
            if name not in before and os.path.isdir(name) and not os.path.islink(name):
                shutil.rmtree(name, ignore_errors=True)


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    return _made_by(_setuptools.build_wheel, wheel_directory, config_settings, metadata_directory)


def build_sdist(sdist_directory, config_settings=None):
    return _made_by(_setuptools.build_sdist, sdist_directory, config_settings)


def prepare_metadata_for_build_wheel(metadata_directory, config_settings=None):
    return _made_by(_setuptools.prepare_metadata_for_build_wheel, metadata_directory, config_settings)


# setuptools runs egg_info to answer these too, which writes the .egg-info folder.
def get_requires_for_build_wheel(config_settings=None):
    return _made_by(_setuptools.get_requires_for_build_wheel, config_settings)


def get_requires_for_build_sdist(config_settings=None):
    return _made_by(_setuptools.get_requires_for_build_sdist, config_settings)
