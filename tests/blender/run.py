"""Run pytest inside a real Blender binary, on the add-on's tests.

    blender --background --factory-startup --python-exit-code 1 \\
        --python tests/blender/run.py -- [pytest arguments]

(default arguments: ``tests/blender -q``).  The tests see the binary's own
``bpy``, so the same test files run in the bpy module and in Blender; the
ones that need the binary (a legacy install, ``bpy.app.binary_path``) are
marked ``in_blender`` and skip elsewhere.

Blender's Python must have pytest.  Debian's Blender uses the system Python:
``apt-get install python3-pytest`` (``scripts/setup_env.sh blender`` does).
Without it, the site-packages of a venv of the same Python version in this
checkout (``.venv-core``, ``.venv``) are appended to ``sys.path`` (after
Blender's own folders, so that its numpy comes first), and the run says so.

Debian's Blender finds its Python through PATH: with a venv or pyenv Python
first on PATH it cannot import numpy, so put ``/usr/bin`` first
(``test_blender_binary.py`` does).
"""

import glob
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def _find_pytest():
    try:
        import pytest

        return pytest
    except ImportError:
        pass
    version = "python%d.%d" % sys.version_info[:2]
    for venv in (".venv-core", ".venv"):
        for site in glob.glob(os.path.join(ROOT, venv, "lib", version, "site-packages")):
            sys.path.append(site)
            try:
                import pytest
            except ImportError:
                sys.path.remove(site)
                continue
            print("run.py: pytest from %s (Blender's Python has none)" % site, flush=True)
            return pytest
    sys.stderr.write(
        "run.py: Blender's Python (%s) has no pytest: apt-get install "
        "python3-pytest, or make .venv-core with scripts/setup_env.sh core\n" % sys.executable
    )
    sys.exit(2)


def main():
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    pytest = _find_pytest()
    if ROOT not in sys.path:
        sys.path.insert(0, ROOT)
    os.chdir(ROOT)
    args = argv or ["tests/blender", "-q"]
    # The cache would be written into the checkout by another Python than the venvs'.
    code = pytest.main(["-p", "no:cacheprovider"] + args)
    sys.stdout.flush()
    sys.stderr.flush()
    # sys.exit inside --python is caught by Blender, which then keeps running
    # in background mode only to quit with 0: leave with pytest's own code.
    os._exit(int(code))


main()
