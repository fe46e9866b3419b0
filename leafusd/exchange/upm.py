"""Unity packages (UPM) of an export: ``leafusd export --package upm``.

The package folder ``com.leafusd.<name>/`` follows Unity's package layout: ``package.json`` at the root, the
assets under ``Runtime/`` (the .glb, which Unity's glTFast imports, and the self-contained .usdz for Unity's USD
importer), and ``README.md``, ``CHANGELOG.md`` and ``LICENSE.md`` beside the manifest. The manifest is checked
against ``schemas/upm-package.schema.json`` (Unity's documented rules) before it is written.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from .. import __version__
from ..errors import InputError
from ..files.atomic import atomic_write_bytes
from ..files.schema import check_schema

#: The glTF importer that the package depends on (Unity's own glTFast) and the Unity version it needs.
GLTFAST = ("com.unity.cloud.gltfast", "6.10.1")
UNITY = "2022.3"
USD_IMPORTER = "com.unity.importer.usd"


def package_name(name: str) -> str:
    """``com.leafusd.<name>``, with the export's name lowercased and cut to the characters Unity allows."""
    part = re.sub(r"[^a-z0-9_-]+", "-", name.lower()).strip("-_") or "leaffall"
    if not part[0].isalnum():
        part = "x" + part
    return f"com.leafusd.{part}"[:214]


def manifest(name: str, *, leaves: int, frames: int, fps: float, usdz: bool = True, version: str = "1.0.0") -> dict:
    title = name.replace("_", " ").replace("-", " ").title()
    usd = f" and USD (Runtime/{name}.usdz, for {USD_IMPORTER})" if usdz else ""
    return {
        "name": package_name(name),
        "version": version,
        "displayName": f"Leaf fall: {title}"[:50],
        "description": f"{leaves} falling leaves over {frames / fps:g} s ({frames} frames at {fps:g} fps), generated "
                       f"by leafusd {__version__}: animated card meshes as glTF (Runtime/{name}.glb, imported by "
                       f"glTFast){usd}.",
        "unity": UNITY,
        "dependencies": {GLTFAST[0]: GLTFAST[1]},
        "keywords": ["leafusd", "animation", "leaves", "gltf", "usd"],
        "author": {"name": "leafusd"},
        "license": "CC0-1.0",
    }


def write_package(out: Path, name: str, assets: list[Path], *, leaves: int, frames: int, fps: float) -> Path:
    """Write ``out/com.leafusd.<name>/`` with ``assets`` (a .glb, and a .usdz if exported) under Runtime/."""
    if not any(a.suffix == ".glb" for a in assets):
        raise InputError("a Unity package needs the .glb: add glb to formats=LIST", parameter="formats")
    usdz = any(a.suffix == ".usdz" for a in assets)
    doc = manifest(name, leaves=leaves, frames=frames, fps=fps, usdz=usdz)
    check_schema(doc, "upm-package.schema.json", source="package.json")
    root = out / doc["name"]
    (root / "Runtime").mkdir(parents=True, exist_ok=True)
    for a in assets:
        atomic_write_bytes(root / "Runtime" / a.name, a.read_bytes())
    atomic_write_bytes(root / "package.json", (json.dumps(doc, indent=2) + "\n").encode())
    files = ", ".join(f"`Runtime/{a.name}`" for a in assets)
    atomic_write_bytes(root / "README.md", (
        f"# {doc['displayName']}\n\n{doc['description']}\n\n"
        f"Add it with Window > Package Manager > + > Add package from disk..., choosing this package.json. "
        f"Unity then imports {files}: glTFast ({GLTFAST[0]}, a dependency) turns the .glb into a prefab with its "
        "animation clip" + ("; the .usdz needs Unity's USD importer" if usdz else "") + ". Drag the prefab into a "
        "scene and play it: each leaf is a node with front and back cards, and hidden sides are scaled to zero.\n"
    ).encode())
    atomic_write_bytes(root / "CHANGELOG.md", f"# Changelog\n\n## [{doc['version']}]\n\n- Exported by leafusd "
                                              f"{__version__}.\n".encode())
    atomic_write_bytes(root / "LICENSE.md", (
        b"The textures are the scene's own sprites and plate, under their own licences (leafusd's samples are "
        b"CC0 1.0: ambientCG LeafSet021 and Poly Haven autumn_forest_04, and what leafusd derived from them). "
        b"The generated motion carries no licence of leafusd's: use it freely.\n"))
    return root
