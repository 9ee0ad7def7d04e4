"""scripts/test.sh: a pytest run that selects nothing (exit code 5) is not a failure."""

import os
import shutil
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(ROOT, "scripts", "test.sh")


def status_after(*codes):
    """The script's overall status after runs that exit with ``codes``,
    using its own run() function (taken from the script, not restated)."""
    shell = (
        "eval \"$(sed -n '/^run() {/,/^}/p' %s)\"; status=0; " % SCRIPT
        + "".join('run bash -c "exit %d" >/dev/null; ' % c for c in codes)
        + 'echo "$status"'
    )
    out = subprocess.run(["bash", "-c", shell], capture_output=True, text=True, timeout=30)
    return int(out.stdout.strip())


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_no_test_selected_is_not_a_failure_but_a_failure_is():
    assert status_after(0, 5, 0) == 0
    assert status_after(5, 5, 5) == 0
    assert status_after(0, 1, 5) == 1
    assert status_after(2) == 1
