#!/usr/bin/env bash
# Creates (once) the Python environments the project runs in, beside the sources:
#   .venv        Python 3.11 + bpy 5.0.1 (Blender as a module) + numpy<2 + pytest
#   .venv-core   Python + the newest numpy + pytest, no Blender: the core on numpy 2
#   .venv-bpy42  Python 3.11 + bpy 4.2 LTS, when ROUGHNESS_BPY42=1 (the test script sets it)
# and, when run as root with apt-get, Debian's Blender 3.4 binary with python3-numpy
# (and xvfb, to test the modal operator in a real window).
# Usage: scripts/setup_env.sh [bpy] [core] [bpy42] [blender]   (default: bpy)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
want=${*:-bpy}

venv() {  # venv DIR PACKAGES...
    local dir=$1; shift
    if [ ! -x "$dir/bin/python" ] || ! "$dir/bin/python" -c "import pytest" 2>/dev/null \
       || [ "$(cat "$dir/.requirements" 2>/dev/null)" != "$*" ]; then
        echo "== setting up $dir ($*)"
        "$PY" -m venv "$dir"
        "$dir/bin/python" -m pip install -q --disable-pip-version-check "$@"
        echo "$*" > "$dir/.requirements"
    fi
}

for w in $want; do
    case $w in
        bpy)   venv .venv "bpy==5.0.1" "numpy>=1.26,<2" pytest ;;
        bpy42) venv .venv-bpy42 "bpy==4.2.0" "numpy>=1.26,<2" pytest ;;
        core)  venv .venv-core "numpy>=2" pytest ;;
        blender)
            if command -v blender >/dev/null 2>&1 && /usr/bin/python3 -c "import numpy" 2>/dev/null \
               && command -v xvfb-run >/dev/null 2>&1; then
                :
            elif [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
                # xvfb (with xauth) gives the windowed Blender a screen for the modal-operator test.
                echo "== installing Debian's blender, python3-numpy and xvfb"
                apt-get update -qq
                DEBIAN_FRONTEND=noninteractive apt-get install -y -qq blender python3-numpy xvfb xauth >/dev/null
            else
                echo "== no blender binary and no root: the real-binary tests will skip"
            fi ;;
        *) echo "unknown environment: $w" >&2; exit 2 ;;
    esac
done
