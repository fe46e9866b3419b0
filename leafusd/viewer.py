"""The web viewer's files: the page that plays an export with three.js, its script and the vendored three.js.

``leafusd preview`` serves them beside an export, and ``leafusd export --viewer`` writes them into the export
folder, so that any static server shows the export: the page is ``viewer.html`` and its assets are under
``viewer/``. three.js r187 ships in the package (``leafusd/data/viewer/three/``, copied from the npm package
pinned in ``tests/interop/package.json`` by ``tests/interop/vendor_three.py``), so nothing comes from a CDN.
"""

from __future__ import annotations

import html
from pathlib import Path
from urllib.parse import quote

from .errors import InputError
from .files.atomic import atomic_write_bytes

DATA = Path(__file__).resolve().parent / "data" / "viewer"
#: The page's name in an export folder, and the folder of its assets (URLs ``viewer/<asset>``).
PAGE = "viewer.html"
ASSET_DIR = "viewer"
#: Every asset the page loads, relative to ``leafusd/data/viewer/`` and to ``viewer/`` beside the page.
ASSETS = (
    "viewer.js",
    "viewer.css",
    "three/three.module.js",
    "three/three.core.js",
    "three/jsm/loaders/GLTFLoader.js",
    "three/jsm/utils/BufferGeometryUtils.js",
    "three/jsm/utils/SkeletonUtils.js",
    "three/jsm/controls/OrbitControls.js",
    "three/LICENSE",
)
#: What the page can play.
MODEL_SUFFIXES = (".glb", ".gltf")
_PLACEHOLDER = "__LEAFUSD_MODEL__"


def page(model: str) -> str:
    """The viewer page, set to play ``model`` (a path relative to the page, e.g. ``autumn_street.glb``)."""
    template = (DATA / PAGE).read_text(encoding="utf-8")
    return template.replace(_PLACEHOLDER, html.escape(quote(model), quote=True))


def asset(name: str) -> Path:
    """The packaged file of asset ``name`` (one of :data:`ASSETS`)."""
    if name not in ASSETS:
        raise InputError(f"{name}: not one of the viewer's assets", parameter="name")
    return DATA / name


def files() -> list[str]:
    """The viewer's files in an export folder, relative to it: the page, then its assets."""
    return [PAGE] + [f"{ASSET_DIR}/{a}" for a in ASSETS]


def write(folder: Path, model: str) -> list[Path]:
    """Write the page (playing ``model``, relative to ``folder``) and its assets into ``folder``; each file goes to
    a temporary name first and is renamed into place. Returns the paths written, page first."""
    written = [folder / PAGE]
    atomic_write_bytes(written[0], page(model).encode("utf-8"))
    for a in ASSETS:
        target = folder / ASSET_DIR / a
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(target, asset(a).read_bytes())
        written.append(target)
    return written
