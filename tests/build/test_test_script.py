"""scripts/test.sh: a pytest run that selects nothing (exit code 5) is not a
failure; the end lists the skips by reason, and says "no test selected" when
no run selected any test. The script's own functions are run (taken from the
script, not restated), with a stand-in for pytest that prints what pytest
would and exits with a given code."""

import os
import shutil
import subprocess
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(ROOT, "scripts", "test.sh")

pytestmark = pytest.mark.skipif(shutil.which("bash") is None or shutil.which("awk") is None, reason="needs bash")


def run_script_functions(tmp_path, runs):
    """The script's output and status after pytest runs that print
    ``runs[i][1]`` and exit with ``runs[i][0]``, then its report()."""
    tmp_path = tmp_path / ("call%d" % len(list(tmp_path.iterdir())))
    tmp_path.mkdir()
    fake = tmp_path / "fake-python"
    fake.write_text('#!/bin/sh\ncat "$FAKE_OUT"\nexit "$FAKE_CODE"\n')
    fake.chmod(0o755)
    logs = tmp_path / "logs"
    logs.mkdir()
    calls = ""
    for i, (code, out) in enumerate(runs):
        (tmp_path / ("out%d" % i)).write_text(textwrap.dedent(out))
        calls += "FAKE_OUT=%s/out%d FAKE_CODE=%d run_pytest %s tests; " % (tmp_path, i, code, fake)
    shell = (
        'for f in run_pytest report; do eval "$(sed -n "/^$f() {/,/^}/p" %s)"; done; ' % SCRIPT
        + "logs=%s; status=0; runs=0; selected=0; not_run=(); " % logs
        + calls
        + 'report -k nothing; echo "status=$status"'
    )
    proc = subprocess.run(["bash", "-c", shell], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def status(out):
    return int(out.rsplit("status=", 1)[1])


def test_no_test_selected_is_not_a_failure_but_a_failure_is(tmp_path):
    assert status(run_script_functions(tmp_path, [(0, ""), (5, ""), (0, "")])) == 0
    assert status(run_script_functions(tmp_path, [(0, ""), (1, ""), (5, "")])) == 1
    assert status(run_script_functions(tmp_path, [(2, "")])) == 1


def test_nothing_selected_says_so_instead_of_passed(tmp_path):
    out = run_script_functions(tmp_path, [(5, ""), (5, "")])
    assert "== no test selected (by the arguments: -k nothing)" in out
    assert "passed" not in out
    out = run_script_functions(tmp_path, [(5, ""), (0, "")])
    assert "== all test runs passed (1 of 2 pytest runs selected tests)" in out


def test_the_skips_are_counted_by_reason_over_all_runs(tmp_path):
    first = """\
        SKIPPED [3] tests/core/test_real_meshes.py:20: shared data folder ../shared is absent
        SKIPPED [1] tests/core/test_native.py:40: the native kernel is unavailable: no library
        XFAIL tests/blender/test_x.py::test_y - a reason
        """
    second = """\
        SKIPPED [2] tests/blender/test_io.py:7: shared data folder ../shared is absent
        """
    out = run_script_functions(tmp_path, [(0, first), (0, second)])
    assert "== 6 skipped, by reason (over all runs):" in out
    lines = out.splitlines()
    at = lines.index("== 6 skipped, by reason (over all runs):")
    assert [ln.split(None, 1) for ln in lines[at + 1 : at + 3]] == [
        ["5", "shared data folder ../shared is absent"],
        ["1", "the native kernel is unavailable: no library"],
    ]
    assert "== 1 expected failure(s) (XFAIL above, with the reason)" in out
    out = run_script_functions(tmp_path, [(0, "")])
    assert "== nothing skipped" in out
