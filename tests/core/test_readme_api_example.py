"""The README's Python API example runs and prints what the README says it
prints (the backend and thread count may differ from machine to machine)."""

import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIMBA = os.path.join(ROOT, "..", "shared", "meshes", "bimba_original.off")


def readme_blocks():
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as fh:
        text = fh.read()
    section = text.split("## Python API", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    printed = re.search(r"```text\n(.*?)```", section, re.S).group(1)
    return code, printed.splitlines()


@pytest.mark.skipif(
    not os.path.isfile(BIMBA),
    reason="../shared/meshes/bimba_original.off is absent (the sample meshes beside the checkout)",
)
def test_the_api_example_prints_what_the_readme_shows():
    code, expected = readme_blocks()
    env = dict(os.environ, PYTHONPATH=ROOT)
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    assert len(lines) == len(expected), proc.stdout
    which = r"(native|numpy) kernel, \d+ thread\(s\)"
    assert re.fullmatch(re.escape(expected[0].split(": ")[0]) + ": " + which, lines[0]), lines[0]
    assert lines[1:] == expected[1:]
