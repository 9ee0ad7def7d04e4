#!/usr/bin/env bash
# Creates (once) the Python environments the project runs in, beside the sources,
# and says what it installs and why while it does:
#   .venv        Python 3.11 + bpy 5.0.1 (Blender as a module) + numpy<2 + pytest + hypothesis + dask + ruff
#   .venv-core   Python + the newest numpy + pytest + hypothesis + dask + ruff, no Blender: the core on numpy 2
#   .venv-bpy42  Python 3.11 + bpy 4.2 LTS + numpy<2 + pytest + hypothesis
#   .venv-bpy45  Python 3.11 + bpy 4.5 LTS + numpy<2 + pytest + hypothesis
# and, when run as root with apt-get, Debian's Blender 3.4 binary with
# python3-numpy and python3-pytest (the tests run pytest inside it) and xvfb
# (a screen for the windowed tests).  Each bpy venv weighs about 1-1.6 GB.
# pip's downloads are shared between the venvs through one cache folder,
# $PIP_CACHE_DIR (default: pip's own, ~/.cache/pip), so numpy and pytest are
# fetched once.
# Usage: scripts/setup_env.sh [bpy] [core] [bpy42] [bpy45] [blender]   (default: bpy)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
want=${*:-bpy}
export PIP_CACHE_DIR=${PIP_CACHE_DIR:-$HOME/.cache/pip}
TEST_TOOLS=(pytest hypothesis)
# The batch's cluster executor (--executor dask) and the linter, in the two main runs.
EXTRA_TOOLS=("dask[distributed]" ruff)

venv() {  # venv DIR WHY PACKAGES...
    local dir=$1 why=$2; shift 2
    if [ ! -x "$dir/bin/python" ] || ! "$dir/bin/python" -c "import pytest, hypothesis" 2>/dev/null \
       || [ "$(cat "$dir/.requirements" 2>/dev/null)" != "$*" ]; then
        echo "== setting up $dir: $why"
        echo "   installing $* (pip cache: $PIP_CACHE_DIR)"
        # An existing venv (or a worktree's link to one) only gets the missing packages.
        [ -x "$dir/bin/python" ] || "$PY" -m venv "$dir"
        # pip's progress bars show what is being fetched; the "Requirement
        # already satisfied" chatter is left out.
        "$dir/bin/python" -m pip install --disable-pip-version-check --progress-bar on "$@" \
            | grep -v "^Requirement already satisfied" || true
        "$dir/bin/python" -c "import pytest" || { echo "== $dir: the install failed" >&2; exit 1; }
        echo "$*" > "$dir/.requirements"
        echo "   $dir is ready ($(du -sh "$dir" 2>/dev/null | cut -f1))"
    fi
}

for w in $want; do
    case $w in
        bpy)   venv .venv "the add-on in Blender 5.0 as a Python module (the main test run, the demo)" \
                   "bpy==5.0.1" "numpy>=1.26,<2" "${TEST_TOOLS[@]}" "${EXTRA_TOOLS[@]}" ;;
        bpy42) venv .venv-bpy42 "the add-on in Blender 4.2 LTS" \
                   "bpy==4.2.0" "numpy>=1.26,<2" "${TEST_TOOLS[@]}" ;;
        bpy45) venv .venv-bpy45 "the add-on in Blender 4.5 LTS" \
                   "bpy>=4.5,<4.6" "numpy>=1.26,<2" "${TEST_TOOLS[@]}" ;;
        core)  venv .venv-core "the numpy core on numpy 2, without Blender" \
                   "numpy>=2" "${TEST_TOOLS[@]}" "${EXTRA_TOOLS[@]}" ;;
        blender)
            pkgs=(blender python3-numpy python3-pytest xvfb xauth)
            if command -v blender >/dev/null 2>&1 && /usr/bin/python3 -c "import numpy, pytest" 2>/dev/null \
               && command -v xvfb-run >/dev/null 2>&1; then
                :
            elif [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
                echo "== installing Debian packages: ${pkgs[*]}"
                echo "   blender: the real Blender 3.4 binary (the add-on installed as a user would);"
                echo "   python3-numpy, python3-pytest: its Python's numpy, and pytest to run the tests in it;"
                echo "   xvfb, xauth: a virtual screen for the tests that need a Blender window."
                echo "   apt pulls in about 200 dependencies (libraries, fonts) and may upgrade"
                echo "   installed Mesa packages; the list follows."
                apt-get update -qq
                DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${pkgs[@]}" \
                    | grep -E "^(The following|Need to get|After this operation|[0-9]+ upgraded)" || true
                echo "   done: $(blender --version 2>/dev/null | head -1)"
            else
                echo "== no blender binary and no root: the real-binary tests will skip"
                echo "   (as root: apt-get install ${pkgs[*]})"
            fi ;;
        *) echo "unknown environment: $w" >&2; exit 2 ;;
    esac
done
