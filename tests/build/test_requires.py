"""Without numpy the entry points say in one line what is missing and how to get it."""

import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# sys.modules["numpy"] = None makes "import numpy" fail as in a Python without it.
NO_NUMPY = "import sys, runpy; sys.modules['numpy'] = None; sys.argv = ['x', '--help']; "


def run(code):
    return subprocess.run([sys.executable, "-c", NO_NUMPY + code], cwd=ROOT, capture_output=True, text=True, timeout=60)


def test_demo_help_without_numpy_is_one_line_and_exit_1():
    proc = run("runpy.run_module('blender_addon.demo', run_name='__main__')")
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "numpy is missing" in lines[0] and "pip install" in lines[0]
    assert "python3-numpy" in lines[0] and "Traceback" not in proc.stderr


def test_inside_blender_it_is_an_import_error_not_an_exit():
    proc = run(
        "sys.modules['bpy'] = type(sys)('bpy')\n"
        "try:\n    import blender_addon._requires\n"
        "except ImportError as exc:\n    print('IMPORT ERROR', exc)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert "IMPORT ERROR mesh roughness: numpy is missing" in proc.stdout


def test_cli_help_without_numpy_is_one_line_and_exit_1():
    proc = run("runpy.run_module('blender_addon.cli', run_name='__main__')")
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "numpy is missing" in lines[0] and "Traceback" not in proc.stderr
    assert proc.stdout == ""  # not argparse's help, which would need the batch and numpy


def test_cli_as_a_script_without_numpy_is_one_line_and_exit_1():
    proc = run("runpy.run_path('blender_addon/cli.py', run_name='__main__')")
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "numpy is missing" in lines[0], proc.stderr


def test_core_import_without_numpy_is_one_line_and_exit_1():
    proc = run("import blender_addon.core")
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "numpy is missing" in lines[0], proc.stderr
