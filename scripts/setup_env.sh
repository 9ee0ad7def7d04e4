#!/usr/bin/env bash
# Creates (once) the Python environments the project runs in, beside the sources,
# and says what it installs and why while it does:
#   .venv        Python 3.11 + bpy 5.0.1 (Blender as a module) + numpy<2 + pytest + hypothesis + dask + ruff + ziglang
#   .venv-core   Python + the newest numpy + pytest + hypothesis + dask + ruff, no Blender: the core on numpy 2
#   .venv-bpy42  Python 3.11 + bpy 4.2 LTS + numpy<2 + pytest + hypothesis
#   .venv-bpy45  Python 3.11 + bpy 4.5 LTS + numpy<2 + pytest + hypothesis
#   .venv-bpy52  Python 3.13 + bpy 5.2 LTS + numpy 2 + pytest + hypothesis
#   .venv-bpy53  Python 3.13 + bpy 5.3 + numpy 2 + pytest + hypothesis
# and, when run as root with apt-get, Debian's Blender 3.4 binary with
# python3-numpy and python3-pytest (the tests run pytest inside it) and xvfb
# (a screen for the windowed tests).  Each bpy venv weighs about 1-1.6 GB.
# pip's downloads are shared between the venvs through one cache folder,
# $PIP_CACHE_DIR (default: pip's own, ~/.cache/pip), so numpy and pytest are
# fetched once.
# Blender 5.1 and later embed Python 3.13, and their bpy wheels need it (and
# numpy >= 2.2, so no numpy<2 pin there).  The 3.13 is looked for in this order,
# each candidate run to see that it works (pyenv's shim is on PATH even where
# its version is not selected, and then fails): $PYTHON313, python3.13 on PATH,
# pyenv's newest 3.13 under $(pyenv root)/versions, /usr/bin/python3.13.
# Usage: scripts/setup_env.sh [bpy] [core] [bpy42] [bpy45] [bpy52] [bpy53] [blender]   (default: bpy)
#        scripts/setup_env.sh --find-python313   prints the 3.13 it would use (exit 1: none)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
want=${*:-bpy}
export PIP_CACHE_DIR=${PIP_CACHE_DIR:-$HOME/.cache/pip}
TEST_TOOLS=(pytest hypothesis)
# The batch's cluster executor (--executor dask) and the linter, in the two main runs.
EXTRA_TOOLS=("dask[distributed]" ruff)
# zig (PyPI's ziglang) builds the native kernel for every platform. It goes into
# .venv before any test runs, so that the first pass (.venv-core, which borrows
# .venv's zig) runs the zig build tests instead of skipping them until
# build_native.py has installed it. The version range is build_native.py's.
ZIGLANG=$(sed -n 's/^ZIGLANG = "\(.*\)"$/\1/p' scripts/build_native.py)
ZIGLANG=${ZIGLANG:-ziglang}

find_python313() {  # prints the first Python 3.13 that runs, or nothing (exit 1)
    local c candidates=()
    [ -n "${PYTHON313:-}" ] && candidates+=("$PYTHON313")
    candidates+=(python3.13)
    if command -v pyenv >/dev/null 2>&1 || [ -d "${PYENV_ROOT:-$HOME/.pyenv}/versions" ]; then
        local root
        root=$(pyenv root 2>/dev/null || echo "${PYENV_ROOT:-$HOME/.pyenv}")
        # Newest first: 3.13.10 sorts after 3.13.9 with sort -V.
        for c in $(ls -d "$root"/versions/3.13.* 2>/dev/null | sort -rV); do candidates+=("$c/bin/python3.13"); done
    fi
    candidates+=(/usr/bin/python3.13)
    for c in "${candidates[@]}"; do
        if "$c" -c 'import sys, venv; sys.exit(sys.version_info[:2] != (3, 13))' >/dev/null 2>&1; then
            command -v "$c" 2>/dev/null || echo "$c"
            return 0
        fi
    done
    return 1
}
if [ "${1:-}" = --find-python313 ]; then find_python313; exit; fi

venv() {  # venv DIR WHY PACKAGES...   ($VENV_PYTHON: the Python that creates it, default $PY)
    local dir=$1 why=$2; shift 2
    local py=${VENV_PYTHON:-$PY}
    if [ ! -x "$dir/bin/python" ] || ! "$dir/bin/python" -c "import pytest, hypothesis" 2>/dev/null \
       || [ "$(cat "$dir/.requirements" 2>/dev/null)" != "$*" ]; then
        echo "== setting up $dir: $why"
        echo "   installing $* (pip cache: $PIP_CACHE_DIR)"
        # An existing venv (or a worktree's link to one) only gets the missing packages.
        # A worktree's link to a shared venv (maybe dangling): venv refuses a link,
        # so it is created at the folder the link points at.
        [ -x "$dir/bin/python" ] || "$py" -m venv "$(readlink -f "$dir")"
        # pip's progress bars show what is being fetched; the "Requirement
        # already satisfied" chatter is left out.
        "$dir/bin/python" -m pip install --disable-pip-version-check --progress-bar on "$@" \
            | grep -v "^Requirement already satisfied" || true
        "$dir/bin/python" -c "import pytest" || { echo "== $dir: the install failed" >&2; exit 1; }
        echo "$*" > "$dir/.requirements"
        echo "   $dir is ready ($(du -sh "$dir/" 2>/dev/null | cut -f1))"
    fi
}

for w in $want; do
    case $w in
        bpy)   venv .venv "the add-on in Blender 5.0 as a Python module (the main test run, the demo)" \
                   "bpy==5.0.1" "numpy>=1.26,<2" "${TEST_TOOLS[@]}" "${EXTRA_TOOLS[@]}" "$ZIGLANG" ;;
        bpy42) venv .venv-bpy42 "the add-on in Blender 4.2 LTS" \
                   "bpy==4.2.0" "numpy>=1.26,<2" "${TEST_TOOLS[@]}" ;;
        bpy45) venv .venv-bpy45 "the add-on in Blender 4.5 LTS" \
                   "bpy>=4.5,<4.6" "numpy>=1.26,<2" "${TEST_TOOLS[@]}" ;;
        bpy52|bpy53)
            # bpy 5.2 is the LTS line; 5.3 the newest release (check: pip index versions bpy).
            if [ "$w" = bpy52 ]; then spec="bpy>=5.2,<5.3" name="Blender 5.2 LTS"; else spec="bpy>=5.3,<5.4" name="Blender 5.3"; fi
            if py313=$(find_python313); then
                VENV_PYTHON=$py313 venv ".venv-$w" "the add-on in $name (Python 3.13: $py313)" \
                    "$spec" "numpy>=2.2" "${TEST_TOOLS[@]}"
            else
                echo "== no Python 3.13 found: .venv-$w ($name) is not set up and its tests will not run"
                echo "   (looked at \$PYTHON313, python3.13 on PATH, pyenv's versions/3.13.*, /usr/bin/python3.13;"
                echo "    Debian 13: apt-get install python3.13 python3.13-venv; or: pyenv install 3.13)"
            fi ;;
        core)  venv .venv-core "the numpy core on numpy 2, without Blender" \
                   "numpy>=2" "${TEST_TOOLS[@]}" "${EXTRA_TOOLS[@]}" ;;
        blender)
            pkgs=(blender python3-numpy python3-pytest xvfb xauth qemu-user)
            if command -v blender >/dev/null 2>&1 && /usr/bin/python3 -c "import numpy, pytest" 2>/dev/null \
               && command -v xvfb-run >/dev/null 2>&1 && command -v qemu-aarch64 >/dev/null 2>&1; then
                :
            elif [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
                echo "== installing Debian packages: ${pkgs[*]}"
                echo "   blender: the real Blender 3.4 binary (the add-on installed as a user would);"
                echo "   python3-numpy, python3-pytest: its Python's numpy, and pytest to run the tests in it;"
                echo "   xvfb, xauth: a virtual screen for the tests that need a Blender window;"
                echo "   qemu-user: runs the kernel's arm64 build here, to check its NEON code against x86's."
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
