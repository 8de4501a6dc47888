#!/usr/bin/env bash
# A virtual environment with Blender as a Python module (the `bpy` wheel from PyPI), for the export
# checks in real Blender. Prints the environment's python on success.
#
#   bash scripts/blender_env.sh            # create it on first use (~400 MB download), then reuse it
#
# bpy wheels exist for one Python minor each: 4.2-4.5 for Python 3.11, 5.x for Python 3.13. The
# environment is made with this machine's python3.11 or python3.13 and lives in
# ${MATFORGE_CACHE:-~/.cache/matforge}/blender-<python>, outside the source tree.
set -euo pipefail
cache="${MATFORGE_CACHE:-$HOME/.cache/matforge}"
for py in python3.11 python3.13; do
  if command -v "$py" >/dev/null 2>&1; then
    case "$py" in
      python3.11) spec='bpy>=4.2,<4.6' ;;
      python3.13) spec='bpy>=5.0,<6' ;;
    esac
    env_dir="$cache/blender-$py"
    if [ ! -x "$env_dir/bin/python" ] || ! "$env_dir/bin/python" -c 'import bpy' >/dev/null 2>&1; then
      rm -rf "$env_dir"
      mkdir -p "$cache"
      "$py" -m venv "$env_dir" >&2
      "$env_dir/bin/pip" install -q --disable-pip-version-check "$spec" >&2
    fi
    echo "$env_dir/bin/python"
    exit 0
  fi
done
echo "no python3.11 or python3.13 on this machine: the bpy wheels need one of them" >&2
exit 1
