"""Shared pytest fixtures, kept small and general."""

import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:  # so that `import blender_addon` works from any cwd
    sys.path.insert(0, ROOT)

SHARED_DIR = os.path.normpath(os.path.join(ROOT, "..", "shared"))


def pytest_addoption(parser):
    # Here, not in tests/core/conftest.py: options must be known before
    # collection, and `pytest tests` reads only this conftest (and
    # tests/test*/conftest.py) that early.
    group = parser.getgroup("fuzz", "mesh reader fuzzer (tests/core/test_fuzz_io.py)")
    group.addoption(
        "--fuzz-count",
        type=int,
        default=None,
        help="number of mutated files to try (default 2500, or $ROUGHNESS_FUZZ_COUNT)",
    )
    group.addoption(
        "--fuzz-seed", type=int, default=None, help="seed of the mutations (default 11, or $ROUGHNESS_FUZZ_SEED)"
    )


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "in_blender: needs the real Blender binary (tests/blender/run.py runs pytest inside it)"
    )


@pytest.fixture(scope="session")
def repo_root():
    """The repository's root folder."""
    return ROOT


@pytest.fixture(scope="session")
def shared_dir():
    """The shared folder next to the repository (meshes, papers, reference
    data); the test is skipped when it is absent."""
    if not os.path.isdir(SHARED_DIR):
        pytest.skip("../shared is absent (the data folder beside the checkout: meshes, reference values)")
    return SHARED_DIR


# The bpy 4.2 module crashes (SIGSEGV) while Python shuts down once an
# operator class has been registered, even a trivial one that is unregistered
# again: the tests pass, then the process dies with exit code 139. 4.5 and 5.0
# exit cleanly. Under 4.2 only, the test run ends with os._exit and the
# session's own exit status, after pytest has printed and closed everything.
_exit_status = []


def pytest_sessionfinish(session, exitstatus):
    _exit_status.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    bpy = sys.modules.get("bpy")
    version = getattr(getattr(bpy, "app", None), "version", None)
    if version is not None and tuple(version[:2]) == (4, 2) and _exit_status:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_exit_status[-1])
