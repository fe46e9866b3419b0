"""Copy the parts of three.js that leafusd's viewer loads from the pinned npm package into the package data.

    bash tests/interop/setup_engines.sh node   # npm ci: tests/interop/node_modules/three at package.json's pin
    python tests/interop/vendor_three.py       # -> leafusd/data/viewer/three/

The viewer (``leafusd preview``, ``leafusd export --viewer``) must work offline, so three.js ships in the wheel
instead of coming from a CDN. Only the files the page imports are copied, laid out so that their own relative
imports still resolve: ``three/three.module.js`` and ``three/three.core.js`` (from ``build/``), and
``three/jsm/...`` (from ``examples/jsm/``), with three's MIT licence beside them. ``tests/test_preview.py``
checks that the copies are byte-identical to the pinned package.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
TARGET = HERE.parent.parent / "leafusd" / "data" / "viewer" / "three"

#: npm package path -> path under leafusd/data/viewer/three/
FILES = {
    "build/three.module.js": "three.module.js",
    "build/three.core.js": "three.core.js",
    "examples/jsm/loaders/GLTFLoader.js": "jsm/loaders/GLTFLoader.js",
    "examples/jsm/utils/BufferGeometryUtils.js": "jsm/utils/BufferGeometryUtils.js",
    "examples/jsm/utils/SkeletonUtils.js": "jsm/utils/SkeletonUtils.js",
    "examples/jsm/controls/OrbitControls.js": "jsm/controls/OrbitControls.js",
    "LICENSE": "LICENSE",
}


def pinned_version() -> str:
    return json.loads((HERE / "package.json").read_text())["dependencies"]["three"]


def source() -> Path:
    src = HERE / "node_modules" / "three"
    if not (src / "package.json").is_file():
        sys.exit(f"{src}: missing; run `bash tests/interop/setup_engines.sh node` first")
    got = json.loads((src / "package.json").read_text())["version"]
    if got != pinned_version():
        sys.exit(f"{src}: three {got}, but package.json pins {pinned_version()}; run npm ci")
    return src


def main() -> None:
    src = source()
    if TARGET.exists():
        shutil.rmtree(TARGET)
    for rel, dest in FILES.items():
        (TARGET / dest).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src / rel, TARGET / dest)
    print(f"copied {len(FILES)} files of three {pinned_version()} to {TARGET}")


if __name__ == "__main__":
    main()
