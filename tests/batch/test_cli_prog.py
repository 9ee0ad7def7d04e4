"""The command line names the command that was run (``--help``'s usage
line), and its "needs Blender" error gives a command that works from where
the user is: the path of the installed ``cli.py``, which exists, not a path
inside the repository."""

import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HAVE_BPY = subprocess.run([sys.executable, "-c", "import bpy"], capture_output=True).returncode == 0


def run(args, cwd):
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    "args, usage",
    [
        (["-m", "blender_addon.cli", "--help"], "usage: python -m blender_addon.cli [-h] COMMAND"),
        (["-m", "blender_addon.cli", "roughness", "--help"], "usage: python -m blender_addon.cli roughness "),
        (["blender_addon/cli.py", "--help"], "usage: python blender_addon/cli.py [-h] COMMAND"),
    ],
)
def test_usage_names_the_command_that_was_run(args, usage):
    proc = run(args, ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(usage), proc.stdout[:200]


def test_a_console_script_named_mesh_roughness_is_named_so(tmp_path):
    # What pip's entry point does: a file called mesh-roughness calling main().
    script = tmp_path / "mesh-roughness"
    script.write_text("import sys\nfrom blender_addon.cli import main\nsys.exit(main())\n")
    proc = run([str(script), "--help"], str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: mesh-roughness [-h] COMMAND"), proc.stdout[:200]
    assert "Run 'mesh-roughness roughness --help'" in proc.stdout


@pytest.mark.skipif(HAVE_BPY, reason="this Python has bpy, so png works")
def test_png_without_blender_gives_a_command_with_an_existing_path(tmp_path):
    mesh = tmp_path / "tri.off"
    mesh.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    proc = run(
        ["-m", "blender_addon.cli", "roughness", str(mesh), "-o", str(tmp_path / "out"), "--formats", "png"], "/"
    )
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "needs Blender" in proc.stderr and "pip install bpy" in proc.stderr
    command = re.search(r"`(blender --background [^`]*)`", proc.stderr).group(1)
    path = command.split(" --python ", 1)[1].split(" -- ", 1)[0].strip("'\"")
    assert os.path.isabs(path) and os.path.isfile(path) and path.endswith("cli.py"), command
    assert not (tmp_path / "out").exists()  # nothing computed or written
