"""What the batch's tests share: the command line run in a subprocess, and the summary it writes."""

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def cli_env(env=None, **extra):
    """``env`` (default: this process's environment) with this checkout on PYTHONPATH, and ``extra``."""
    return dict(os.environ if env is None else env, PYTHONPATH=ROOT, **extra)


def _arg(value):
    # Paths and bytes as the file system names them (odd names stay as they are), the rest as text.
    return os.fsdecode(value) if isinstance(value, (bytes, os.PathLike)) else str(value)


def run_cli(*args, env=None, cwd=ROOT, timeout=120, **kw):
    """``python -m blender_addon.cli ARGS``, its output captured (bytes unless ``text=True``).

    ``env`` is taken as given (default :func:`cli_env`), so that a test can set its own PYTHONPATH.
    """
    return subprocess.run(
        [sys.executable, "-m", "blender_addon.cli", *map(_arg, args)],
        cwd=cwd,
        env=cli_env() if env is None else env,
        capture_output=True,
        timeout=timeout,
        **kw,
    )


def summary(out):
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)
