#!/usr/bin/env bash
# Sets up everything the tests need (once; scripts/setup_env.sh says what it
# installs as it goes), then runs the whole suite:
#   1. the core on the newest numpy, without Blender (.venv-core);
#   2. everything (core + add-on) with the bpy 5.0.1 module (.venv), which also
#      drives the real Debian blender 3.4 binary and the extension install;
#   3. the add-on tests with the bpy 4.2 LTS module (.venv-bpy42);
#   4. the add-on tests with the bpy 4.5 LTS module (.venv-bpy45);
# after ruff's lint and format checks over the whole tree.
# Extra arguments go to every pytest run (e.g. -k roughness, -x).  A run in
# which they select no test (pytest's exit code 5) is not a failure.
set -uo pipefail
cd "$(dirname "$0")/.."
scripts/setup_env.sh bpy core bpy42 bpy45 blender || exit 1

status=0
run() {
    echo
    echo "== $*"
    "$@"
    local code=$?
    if [ $code = 5 ]; then
        echo "== (no test selected in this run)"
    elif [ $code != 0 ]; then
        status=1
    fi
}
# Lint and format first: seconds, and a style slip is cheaper to see before the tests.
run .venv/bin/ruff check .
run .venv/bin/ruff format --check .
run .venv-core/bin/python -m pytest tests/core -q -p no:cacheprovider "$@"
run .venv/bin/python -m pytest tests -q -p no:cacheprovider "$@"
run .venv-bpy42/bin/python -m pytest tests/blender -q -p no:cacheprovider "$@"
run .venv-bpy45/bin/python -m pytest tests/blender -q -p no:cacheprovider "$@"
echo
if [ $status = 0 ]; then echo "== all test runs passed"; else echo "== some test runs FAILED"; fi
exit $status
