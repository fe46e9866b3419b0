#!/usr/bin/env bash
# Create (or reuse) a separate virtual environment with Blender as a Python module.
# Usage: tests/interop/setup_blender.sh [VENV_DIR]   (default: .venv-blender next to the repo root)
# bpy pins numpy<2, so it cannot live in the project's main venv.
# Environment: PYTHON (default python3; bpy 5.0.x ships cp311 wheels only), BPY_VERSION (default 5.0.1).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="${1:-$here/../../.venv-blender}"
python="${PYTHON:-python3}"
bpy_version="${BPY_VERSION:-5.0.1}"

if [ -x "$venv/bin/python" ] && "$venv/bin/python" -c 'import bpy' >/dev/null 2>&1; then
    echo "setup_blender: $venv already has bpy $("$venv/bin/python" -c 'import bpy; print(bpy.app.version_string)' 2>/dev/null | tail -n1), nothing to do"
    exit 0
fi

start=$(date +%s)
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q --disable-pip-version-check "bpy==$bpy_version"
"$venv/bin/python" -c 'import bpy' >/dev/null 2>&1 || { echo "setup_blender: bpy installed in $venv but does not import" >&2; exit 1; }
echo "setup_blender: installed bpy==$bpy_version into $venv in $(( $(date +%s) - start )) s"
