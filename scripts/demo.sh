#!/usr/bin/env bash
# The main job: the paper's Figure 7 (visual masking) for a mesh the project
# generates, or for --mesh FILE.  Sets up .venv (Python 3.11 + bpy 5.0.1, once),
# then runs python -m blender_addon.demo with the arguments given, e.g.
#   scripts/demo.sh
#   scripts/demo.sh --mesh model.off --variant equal_count --output-dir out/model
# Writes figure7.png, figure7_<other variant>.png, roughness.png, masking.json
# and roughness.npz to the output folder (default out/demo).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup_env.sh bpy

out=out/demo
args=("$@")
for ((i = 0; i < ${#args[@]}; i++)); do
    case ${args[i]} in
        -o|--output-dir) out=${args[i + 1]:-$out} ;;
        --output-dir=*) out=${args[i]#--output-dir=} ;;
    esac
done

# Headless, Blender's GPU set-up prints "EGL Error (0x3009): EGL_BAD_MATCH"
# while it tries a configuration it then does without: harmless, left out.
.venv/bin/python -m blender_addon.demo "$@" \
    2> >(grep -v --line-buffered "^EGL Error (0x300[19])" >&2)
echo
echo "== the demo's outputs are in $(cd "$out" && pwd): figure7.png, roughness.png, masking.json"
