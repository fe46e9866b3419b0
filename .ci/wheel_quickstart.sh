#!/usr/bin/env bash
# The wheel as a newcomer gets it: build it (quietly, leaving nothing in the tree), install it into a fresh venv, and
# run the README's quick start from a folder outside the checkout: samples copy, export, render (its first 2 s),
# validate, and the preview page and the .glb fetched with curl. `make wheel-quickstart`; about 2-3 minutes, most of it pip fetching the
# dependencies (pip's cache makes a second run faster).
# Environment: PYTHON (the python that builds the wheel and makes the venv; default the checkout's .venv one).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
PYTHON="${PYTHON:-$ROOT/.venv/bin/python}"
WORK="$(mktemp -d /tmp/leafusd-wheel.XXXXXX)"
PREVIEW_PID=""
cleanup() {
    if [ -n "$PREVIEW_PID" ]; then kill "$PREVIEW_PID" 2>/dev/null || true; fi
    rm -rf "$WORK"
}
trap cleanup EXIT
step() { printf '== %s\n' "$*"; }

step "build the wheel"
"$PYTHON" -m pip wheel --no-deps --no-cache-dir -w "$WORK/dist" "$ROOT" >"$WORK/build.log" 2>&1 \
    || { cat "$WORK/build.log"; exit 1; }
if grep -iE "warning|deprecat" "$WORK/build.log"; then
    echo "the wheel build printed warnings (above)"; exit 1
fi
for left in build leafusd.egg-info; do
    if [ -e "$ROOT/$left" ]; then echo "the wheel build left $left/ in the tree"; exit 1; fi
done
WHEEL="$(ls "$WORK"/dist/leafusd-*.whl)"

step "install $(basename "$WHEEL") into a fresh venv"
"$PYTHON" -m venv "$WORK/venv"
"$WORK/venv/bin/python" -m pip install -q "$WHEEL"
LEAFUSD="$WORK/venv/bin/leafusd"
if [ -d "$ROOT/tests/interop/node_modules/gltf-validator" ]; then  # what `make engines` installed: validate runs it
    export LEAFUSD_NODE_MODULES="$ROOT/tests/interop/node_modules"
fi

mkdir "$WORK/user"
cd "$WORK/user"  # outside the checkout: only the wheel's files are there
step "leafusd samples copy s"
"$LEAFUSD" samples copy s
test -f s/samples/scenes/autumn_street.toml
cd s  # the README's quick start, as written, from where the samples were copied
step "export"
"$LEAFUSD" export samples/patterns/maple.json -o out --scene samples/scenes/autumn_street.toml
step "render"
"$LEAFUSD" render out/autumn_street.glb -o preview.mp4 --frames 0:60
test -s preview.mp4
step "validate"
"$LEAFUSD" validate out/
step "preview, fetched with curl"
"$LEAFUSD" preview out/ --port 0 --no-open >"$WORK/preview.log" 2>&1 &
PREVIEW_PID=$!
URL=""
for _ in $(seq 100); do
    URL="$(grep -oE 'http://[^ ]+' "$WORK/preview.log" | head -1 || true)"
    [ -n "$URL" ] && break
    sleep 0.1
done
if [ -z "$URL" ]; then cat "$WORK/preview.log"; echo "leafusd preview printed no address"; exit 1; fi
curl -fsS "$URL" -o page.html
grep -q "<html" page.html || { echo "$URL: not the viewer page"; exit 1; }
curl -fsS "${URL%/*}/autumn_street.glb" -o served.glb
cmp served.glb out/autumn_street.glb
step "the wheel's quick start works outside the checkout"
