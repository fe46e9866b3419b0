"""The structure a glTF file's JSON must have before :mod:`.gltf_read` indexes into it: every index names an
element that exists (a node's mesh, a primitive's accessors, a channel's sampler, ...), every array holds its
element count (a translation 3 numbers, a matrix 16), and accessor types and component types are ones leafusd
reads. A file that breaks one is refused with what is wrong and where ("node 2: its mesh 9 is past the file's 1
mesh"), never with the exception an index past a list would raise.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..text import plural

#: How many numbers a node's transform fields hold.
TRANSFORM_SIZES = {"translation": 3, "rotation": 4, "scale": 3, "matrix": 16}


def _references(doc: Any) -> Iterator[tuple[str, str, Any, str]]:
    """Every index the file's JSON holds: (where, field, index, the top-level array it indexes)."""
    yield "", "scene", doc.scene, "scenes"
    for k, scene in enumerate(doc.scenes or []):
        for n in scene.nodes or []:
            yield f"scene {k}", "node", n, "nodes"
    for k, node in enumerate(doc.nodes or []):
        for child in node.children or []:
            yield f"node {k}", "child", child, "nodes"
        yield f"node {k}", "mesh", node.mesh, "meshes"
        yield f"node {k}", "camera", node.camera, "cameras"
    for k, mesh in enumerate(doc.meshes or []):
        for j, prim in enumerate(mesh.primitives or []):
            where = f"mesh {k} primitive {j}"
            for name, index in vars(prim.attributes or {}).items():
                yield where, f"attribute {name}", index, "accessors"
            yield where, "indices", prim.indices, "accessors"
            yield where, "material", prim.material, "materials"
    for k, material in enumerate(doc.materials or []):
        pbr = material.pbrMetallicRoughness
        infos = {"normalTexture": material.normalTexture, "occlusionTexture": material.occlusionTexture,
                 "emissiveTexture": material.emissiveTexture}
        if pbr is not None:
            infos |= {"baseColorTexture": pbr.baseColorTexture,
                      "metallicRoughnessTexture": pbr.metallicRoughnessTexture}
        for name, info in infos.items():
            yield f"material {k}", name, getattr(info, "index", None), "textures"
    for k, texture in enumerate(doc.textures or []):
        yield f"texture {k}", "source", texture.source, "images"
        yield f"texture {k}", "sampler", texture.sampler, "samplers"
    for k, im in enumerate(doc.images or []):
        yield f"image {k}", "bufferView", im.bufferView, "bufferViews"
    for k, acc in enumerate(doc.accessors or []):
        yield f"accessor {k}", "bufferView", acc.bufferView, "bufferViews"
    for k, view in enumerate(doc.bufferViews or []):
        yield f"bufferView {k}", "buffer", view.buffer, "buffers"
    for k, anim in enumerate(doc.animations or []):
        for j, channel in enumerate(anim.channels or []):
            yield f"animation {k} channel {j}", "target node", getattr(channel.target, "node", None), "nodes"
        for j, sampler in enumerate(anim.samplers or []):
            yield f"animation {k} sampler {j}", "input", sampler.input, "accessors"
            yield f"animation {k} sampler {j}", "output", sampler.output, "accessors"


def _count(array: str, n: int) -> str:
    """``1 mesh``, ``5 nodes``: how many elements the top-level array ``array`` holds."""
    return plural(n, "mesh" if array == "meshes" else array[:-1], array)


def check_structure(doc: Any, path: str | Path, *, types: dict[str, int], components: dict[int, Any]) -> None:
    """Refuse (InputError naming ``path``) a loaded glTF document (pygltflib's ``GLTF2``) whose indices or arrays
    :mod:`.gltf_read` cannot follow: see the module's docstring. ``types`` and ``components`` are the accessor
    types and component types it reads."""
    for where, field, index, array in _references(doc):
        if index is None:
            continue
        size = len(getattr(doc, array) or [])
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < size:
            place = f"{where}: its" if where else "its default"
            raise InputError(f"{path}: {place} {field} {index!r} is past the file's {_count(array, size)}")
    for k, anim in enumerate(doc.animations or []):  # a channel's sampler is the animation's own
        for j, channel in enumerate(anim.channels or []):
            size = len(anim.samplers or [])
            if isinstance(channel.sampler, bool) or not isinstance(channel.sampler, int) \
                    or not 0 <= channel.sampler < size:
                raise InputError(f"{path}: animation {k} channel {j}: its sampler {channel.sampler!r} is past the "
                                 f"animation's {plural(size, 'sampler')}")
    for k, node in enumerate(doc.nodes or []):
        for field, n in TRANSFORM_SIZES.items():
            value = getattr(node, field)
            if value is not None and (not isinstance(value, list) or len(value) != n
                                      or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                                 for v in value)):
                raise InputError(f"{path}: node {k}: its {field} must be {n} numbers; got {value!r:.80}")
    for k, acc in enumerate(doc.accessors or []):
        if acc.type not in types:
            raise InputError(f"{path}: accessor {k}: type {acc.type!r} is none that leafusd reads "
                             f"({', '.join(types)})")
        if acc.componentType not in components:
            raise InputError(f"{path}: accessor {k}: componentType {acc.componentType!r} is none of glTF's "
                             f"({', '.join(map(str, components))})")
    for k, scene in enumerate(doc.scenes or []):
        extras = scene.extras if isinstance(scene.extras, dict) else {}
        if "leafusd" in extras and not isinstance(extras["leafusd"], dict):
            raise InputError(f"{path}: scene {k}: extras.leafusd must be an object; got "
                             f"{type(extras['leafusd']).__name__}")
