#!/usr/bin/env bash
# Sets up everything the tests need (once; scripts/setup_env.sh says what it
# installs as it goes), then runs the whole suite:
#   1. the core, the batch and the builds on the newest numpy, without Blender
#      (.venv-core: tests/core, tests/batch, tests/build);
#   2. everything (core + add-on) with the bpy 5.0.1 module (.venv), which also
#      drives the real Debian blender 3.4 binary, its window under Xvfb and
#      the extension install;
#   3. the add-on tests with the bpy modules of 4.2 LTS, 4.5 LTS (Python 3.11),
#      5.2 LTS and 5.3 (Python 3.13, when this machine has one): the module
#      only, since the binary and window tests would run the same 3.4 binary
#      again (scripts/pytest_bpy_only.py deselects them there);
# after ruff's lint and format checks over the whole tree.
# Extra arguments go to every pytest run (e.g. -k roughness, -x).  A run in
# which they select no test (pytest's exit code 5) is not a failure.
# Every run lists its skip reasons and expected failures (-rsx: one -r, since a second would replace the first), and the
# end says how many were skipped, one line for each reason.
set -uo pipefail
cd "$(dirname "$0")/.."
scripts/setup_env.sh bpy core bpy42 bpy45 bpy52 bpy53 blender || exit 1

logs=$(mktemp -d "${TMPDIR:-/tmp}/roughness-test.XXXXXX")
trap 'rm -rf "$logs"' EXIT
status=0
runs=0      # pytest runs started
selected=0  # of which selected at least one test
not_run=()  # what this machine could not test, said again at the end

run() {  # a plain command (ruff)
    echo
    echo "== $*"
    "$@" || status=1
}

run_pytest() {  # run_pytest PYTHON ARGS...: one pytest run, its output kept for the summary
    local python=$1; shift
    runs=$((runs + 1))
    echo
    echo "== $python -m pytest $*"
    "$python" -m pytest -q -rsx -p no:cacheprovider "$@" 2>&1 | tee "$logs/run$runs.log"
    local code=${PIPESTATUS[0]}
    if [ "$code" = 5 ]; then
        echo "== (no test selected in this run)"
    else
        selected=$((selected + 1))
        [ "$code" = 0 ] || status=1
    fi
}

bpy_only() {  # bpy_only VENV NAME ARGS...: tests/blender in one more bpy module, without the binary's tests
    local venv=$1 name=$2; shift 2
    if [ -x "$venv/bin/python" ]; then
        PYTHONPATH="scripts${PYTHONPATH:+:$PYTHONPATH}" run_pytest "$venv/bin/python" tests/blender -p pytest_bpy_only "$@"
    else
        echo
        echo "== $name: NOT TESTED: $venv does not exist (no Python 3.13 on this machine; see scripts/setup_env.sh)"
        not_run+=("$name: no Python 3.13 on this machine, so no $venv")
    fi
}

# Lint and format first: seconds, and a style slip is cheaper to see before the tests.
run .venv/bin/ruff check .
run .venv/bin/ruff format --check .
run_pytest .venv-core/bin/python tests/core tests/batch tests/build "$@"
run_pytest .venv/bin/python tests "$@"
bpy_only .venv-bpy42 "Blender 4.2 LTS" "$@"
bpy_only .venv-bpy45 "Blender 4.5 LTS" "$@"
bpy_only .venv-bpy52 "Blender 5.2 LTS" "$@"
bpy_only .venv-bpy53 "Blender 5.3" "$@"

report() {  # the end of the output: skips by reason, what was not tested, the verdict
    echo
    # -rs prints "SKIPPED [N] path:line: reason": one line per reason, counted over every run.
    cat "$logs"/run*.log 2>/dev/null | awk '
        /^SKIPPED \[[0-9]+\] / {
            n = $2; gsub(/[^0-9]/, "", n)
            reason = $0; sub(/^SKIPPED \[[0-9]+\] [^ ]+: /, "", reason)
            count[reason] += n; total += n
        }
        /^XFAIL / { xfail++ }
        END {
            if (total) {
                printf "== %d skipped, by reason (over all runs):\n", total
                for (r in count) printf "%7d  %s\n", count[r], r | "sort -rn"
                close("sort -rn")
            } else print "== nothing skipped"
            if (xfail) printf "== %d expected failure(s) (XFAIL above, with the reason)\n", xfail
        }'
    local line
    for line in "${not_run[@]}"; do echo "== not tested: $line"; done
    if [ $status != 0 ]; then
        echo "== some test runs FAILED"
    elif [ $selected = 0 ]; then
        echo "== no test selected (by the arguments: $*)"
    else
        echo "== all test runs passed ($selected of $runs pytest runs selected tests)"
    fi
}
report "$@"
exit $status
