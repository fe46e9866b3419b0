#!/usr/bin/env bash
# Install the engine-side consumers that the glTF tests run, on a fresh Debian machine:
#   - tinygltf (apt: libtinygltf-dev, with g++ and pkg-config to build tests/interop/tinygltf_sample.cpp)
#   - Node.js with the Khronos glTF-Validator, three.js and playwright-core (npm ci from the committed
#     package-lock.json)
#   - Debian's chromium (apt), the headless browser that tests/test_preview.py drives through playwright-core
#   - Debian's godot3-server (Godot 3.2.3, the headless editor build) and assimp-utils (assimp 5.2.5), and from npm
#     @babylonjs/core + @babylonjs/loaders and @gltf-transform/cli: tests/test_interop_engines.py
# Usage: setup_engines.sh [node]   (node: only Node.js and the npm packages, what `leafusd validate` uses)
# It does nothing that is already done. apt-get needs root (or sudo); CI runs as root.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"

sudo_cmd=""
if [ "$(id -u)" -ne 0 ]; then
    sudo_cmd="sudo"
fi

missing=()
if [ "${1:-all}" != "node" ]; then
    [ -f /usr/include/tiny_gltf.h ] || missing+=(libtinygltf-dev)
    command -v g++ >/dev/null || missing+=(g++)
    command -v pkg-config >/dev/null || missing+=(pkg-config)
    [ -x /usr/bin/chromium ] || missing+=(chromium)
    command -v godot3-server >/dev/null || missing+=(godot3-server)
    command -v assimp >/dev/null || missing+=(assimp-utils)
fi
command -v node >/dev/null || missing+=(nodejs)
command -v npm >/dev/null || missing+=(npm)
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup_engines: apt-get install ${missing[*]}"
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq "${missing[@]}" >/dev/null
fi

stamp="$here/node_modules/.leafusd-installed"
if [ ! -f "$stamp" ] || [ "$here/package-lock.json" -nt "$stamp" ]; then
    echo "setup_engines: npm ci in $here"
    (cd "$here" && npm ci --no-audit --no-fund --loglevel=error)
    touch "$stamp"
fi
