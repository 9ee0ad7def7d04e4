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

.venv/bin/python -m blender_addon.demo "$@"
echo
echo "== the demo's outputs are in $(cd "$out" && pwd): figure7.png, roughness.png, masking.json"
