"""The headless demo's command line refuses bad options before it needs
Blender, and without bpy says in one line how to run it."""

import importlib.util

import pytest

from blender_addon import demo

HAVE_BPY = importlib.util.find_spec("bpy") is not None


@pytest.mark.parametrize("args", [["--variant", "nope"], ["--amplitude", "-1"], ["--epsilon", "0"]])
def test_bad_options_are_a_usage_error(args, capsys):
    assert demo.main(args) == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.skipif(HAVE_BPY, reason="this Python has bpy, so the demo runs")
def test_without_bpy_the_demo_says_how_to_run_it(tmp_path, capsys):
    assert demo.main(["-o", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs Blender's Python API" in err[0] and "pip install bpy" in err[0]
    assert list(tmp_path.iterdir()) == []  # nothing written
