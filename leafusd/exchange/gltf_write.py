"""Writing glTF 2.0 assets (.glb, .gltf) of an export, with pygltflib.

pygltflib holds the object model and writes the container (JSON, GLB chunks and their padding). The arrays, the
accessors' min/max and the 4-byte alignment of every buffer view are laid out here, since pygltflib leaves them
to its caller. (trimesh writes glTF geometry but has no animation API.)

Asset layout, the same scene as the USD stage
---------------------------------------------
glTF is Y-up in metres, as the scene is; output frame f is at time f / fps.

- ``World`` (the scene's one root) with children ``Camera`` (a perspective camera at the scene camera, looking
  along -Z; orthographic, ``xmag``/``ymag`` the frame's half width and height, with flat layers), ``Background``
  (translated; child ``plate``, the plate's card, when the scene has one) and ``Leaves``.
- ``Leaves/leaf_NNNN``: one node per leaf, the only animated nodes (one per leaf: Godot 3 plays at most
  ``ENGINE_NODE_LIMIT`` animated nodes in one animation), with the species' card mesh: two primitives back to
  back, the front facing +Z and the back -Z, each single-sided with its own material, so back-face culling shows
  the side the leaf turns to the camera. ``extras`` are flat scalars (``layer``, ``depthCoefficient`` (c_k, the
  layer's screen-space coefficient), ``species``, ``appearFrame``): importers copy them into their own metadata,
  and assimp aborts on nested ones.
- One animation: translation, rotation and scale of every leaf at every output frame, LINEAR, on one shared time
  accessor; the leaf's scale is zero while it is hidden, as in the USD stage. There is no STEP channel: engines
  that resample animations (Godot 3 bakes every channel into linear keys) would switch a step late.
- Materials: ``KHR_materials_unlit``, the sprite as ``baseColorTexture``, ``alphaMode`` MASK with
  ``alphaCutoff`` the layout's cut-off (``layout.ALPHA_CUTOFF``, the USD materials' ``opacityThreshold``); the
  plate is OPAQUE. For an engine that ignores unlit, the PBR fallback is metallic 0 and roughness 1: the
  texture's colour under the engine's light.
- The scene's ``extras.leafusd`` holds ``name``, ``mode``, ``fps``, ``frames``, ``background`` and ``leaves``:
  each leaf's full record (``id``, ``species``, ``layer``, ``depthCoefficient``, ``appearFrame``, ``patterns``).

A .glb embeds its textures; a .gltf has ``<name>.bin`` beside it and names the textures by relative URI
(``textures/…``, the files that the USD stages use too).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..files.atomic import atomic_path, atomic_write_bytes
from ..scene.model import card_geometry
from .layout import ExportLayout

try:
    import pygltflib as gl
except ImportError:  # pragma: no cover - pygltflib is a dependency
    raise ImportError("glTF export needs pygltflib: pip install pygltflib") from None

TYPES = {1: gl.SCALAR, 2: gl.VEC2, 3: gl.VEC3, 4: gl.VEC4}
UNLIT = "KHR_materials_unlit"
#: The most animated nodes Godot 3's AnimationPlayer applies a frame (``NODE_CACHE_UPDATE_MAX`` in every Godot 3
#: release); the rest stay at rest. An export that animates more says so (:func:`engine_warnings`).
ENGINE_NODE_LIMIT = 1024


def engine_warnings(leaves: int) -> list[str]:
    """What an engine will not play right in a glTF animation of ``leaves`` animated leaf nodes."""
    if leaves <= ENGINE_NODE_LIMIT:
        return []
    parts = -(-leaves // ENGINE_NODE_LIMIT)
    return [f"the glTF animation moves {leaves} leaf nodes; Godot 3 plays at most {ENGINE_NODE_LIMIT} animated nodes "
            f"in one animation and leaves the rest still: split the export into {parts} or more .glb parts "
            f"(--split {parts}), or use USD's PointInstancer for tens of thousands of leaves"]


class _Blob:
    """The binary buffer under construction: buffer views appended at 4-byte aligned offsets."""

    def __init__(self, doc: gl.GLTF2):
        self.doc = doc
        self.parts: list[bytes] = []
        self.size = 0

    def view(self, data: bytes, *, target: int | None = None, stride: int | None = None) -> int:
        pad = -self.size % 4
        if pad:
            self.parts.append(b"\0" * pad)
            self.size += pad
        self.doc.bufferViews.append(gl.BufferView(buffer=0, byteOffset=self.size, byteLength=len(data),
                                                  target=target, byteStride=stride))
        self.parts.append(data)
        self.size += len(data)
        return len(self.doc.bufferViews) - 1

    def bytes(self) -> bytes:
        return b"".join(self.parts) + b"\0" * (-self.size % 4)


def _accessor(doc: gl.GLTF2, view: int, offset: int, array: np.ndarray, *, bounds: bool,
              component: int = gl.FLOAT) -> int:
    """An accessor of ``array`` (count, n) or (count,) at ``offset`` in buffer view ``view``."""
    count = array.shape[0]
    n = 1 if array.ndim == 1 else array.shape[1]
    acc = gl.Accessor(bufferView=view, byteOffset=offset, componentType=component, count=count, type=TYPES[n],
                      normalized=None)
    if bounds:  # required for positions and animation inputs; as float32, exactly the stored values
        flat = array.reshape(count, n)
        acc.min = [v.item() for v in flat.min(axis=0)]
        acc.max = [v.item() for v in flat.max(axis=0)]
        if component == gl.FLOAT:
            acc.min = [float(np.float32(v)) for v in acc.min]
            acc.max = [float(np.float32(v)) for v in acc.max]
    doc.accessors.append(acc)
    return len(doc.accessors) - 1


def key_times(frames: int, fps: float) -> np.ndarray:
    """The times of output frames 0..F-1 as float32, each rounded down, so that a player at exactly f / fps is
    at or past key f (a STEP key rounded up would switch a frame late). (F,) float32"""
    exact = np.arange(frames) / fps
    t = exact.astype(np.float32)
    late = t.astype(np.float64) > exact
    t[late] = np.nextafter(t[late], np.float32(-np.inf))
    return t


def _short(values) -> list[float]:
    """Float32 values as the shortest decimals that read back as the same float32s (JSON needs no more)."""
    return [float(np.format_float_positional(v, unique=True)) for v in np.asarray(values, dtype=np.float32).ravel()]


def _continuous(quats: np.ndarray) -> np.ndarray:
    """Quaternions (L, F, 4) with each one in the hemisphere of the one before, so that loaders which interpolate
    component-wise (Blender's f-curves) turn the short way, as slerp does."""
    q = quats.copy()
    dots = np.einsum("lfk,lfk->lf", q[:, 1:], q[:, :-1])
    flips = np.cumsum(dots < 0, axis=1) % 2 == 1
    q[:, 1:][flips] *= -1.0
    return q


def _leaf_record(tracks, i: int, species: str, *, patterns: bool = True) -> dict:
    """Leaf ``i``'s metadata: flat scalars (a node's extras), and with ``patterns`` the patterns it plays too (the
    scene's record of every leaf)."""
    record = {"layer": int(tracks.layer[i]), "depthCoefficient": _short(tracks.coefficient[i])[0], "species": species,
              "appearFrame": int(tracks.appear[i])}
    if patterns:
        record["patterns"] = list(tracks.patterns[i])
    return record


def _material(doc: gl.GLTF2, name: str, texture: int, *, cutoff: float | None) -> int:
    """An unlit material of ``texture``: a MASK cut-out at ``cutoff``, or OPAQUE when it is None."""
    doc.materials.append(gl.Material(
        name=name,
        pbrMetallicRoughness=gl.PbrMetallicRoughness(baseColorTexture=gl.TextureInfo(index=texture),
                                                     metallicFactor=0.0, roughnessFactor=1.0),
        alphaMode=gl.MASK if cutoff is not None else gl.OPAQUE, alphaCutoff=cutoff,
        doubleSided=False, extensions={UNLIT: {}}))
    return len(doc.materials) - 1


def _textures(doc: gl.GLTF2, blob: _Blob, folder: Path, files: list[str], *, embed: bool) -> list[int]:
    """One texture per file (relative to ``folder``), embedded in the buffer or named by URI."""
    doc.samplers.append(gl.Sampler(magFilter=gl.LINEAR, minFilter=gl.LINEAR_MIPMAP_LINEAR, wrapS=gl.CLAMP_TO_EDGE,
                                   wrapT=gl.CLAMP_TO_EDGE))
    out = []
    for rel in files:
        if embed:
            try:
                data = (folder / rel).read_bytes()
            except OSError as e:
                raise InputError(f"{folder / rel}: cannot read the texture ({e.strerror})") from None
            doc.images.append(gl.Image(bufferView=blob.view(data), mimeType="image/png", name=Path(rel).stem))
        else:
            doc.images.append(gl.Image(uri=rel, name=Path(rel).stem))
        doc.textures.append(gl.Texture(sampler=0, source=len(doc.images) - 1))
        out.append(len(doc.textures) - 1)
    return out


def build(layout: ExportLayout, *, embed: bool = True) -> tuple[gl.GLTF2, bytes]:
    """The glTF document and its binary buffer for an export.

    ``embed`` puts the textures in the buffer (.glb) rather than naming them by URI relative to the layout's
    folder (.gltf).
    """
    tracks, textures, background = layout.tracks, layout.textures, layout.background
    if len(tracks.ids) == 0:
        raise InputError("the scene has no leaves to export")
    doc = gl.GLTF2(asset=gl.Asset(version="2.0", generator="leafusd"), extensionsUsed=[UNLIT], scene=0)
    blob = _Blob(doc)
    files = [f for pair in textures for f in pair] + ([background[0]] if background else [])
    tex = _textures(doc, blob, layout.folder, files, embed=embed)
    centre = _card_meshes(doc, blob, layout, tex)
    _camera(doc, layout)
    leaves_node = _scene_nodes(doc, layout, centre)
    _leaf_animation(doc, blob, layout, leaves_node)
    doc.scenes.append(gl.Scene(name=layout.name, nodes=[0], extras={"leafusd": _scene_record(layout)}))
    data = blob.bytes()
    doc.buffers.append(gl.Buffer(byteLength=len(data)))
    return doc, data


def _card_meshes(doc: gl.GLTF2, blob: _Blob, layout: ExportLayout, tex: list[int]) -> np.ndarray | None:
    """One card mesh per species (front and back primitives, back to back), and the plate's, on vertex views
    shared by all of them. Returns the plate's centre, or None without a plate."""
    tracks, species, background = layout.tracks, layout.species, layout.background
    cards = [card for k in range(len(species)) for card in layout.side_cards(k)]
    centre = None
    if background:
        centre, w, h = tracks.background_card(background[1])
        cards.append(card_geometry(w, h))
    vertex = []
    for pts, st, normal in cards:
        uv = np.column_stack([st[:, 0], 1.0 - st[:, 1]])  # glTF's v runs down the image
        vertex.append((pts, np.tile(normal, (4, 1)), uv.astype(np.float32)))
    # one buffer view per attribute (each with its stride, as glTF asks of shared vertex views) and the indices
    views = [blob.view(b"".join(block[j].tobytes() for block in vertex), target=gl.ARRAY_BUFFER, stride=stride)
             for j, stride in enumerate((12, 12, 8))]
    iview = blob.view(np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16).tobytes(), target=gl.ELEMENT_ARRAY_BUFFER)
    indices = _accessor(doc, iview, 0, np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16), bounds=False,
                        component=gl.UNSIGNED_SHORT)
    primitives = []
    for m, block in enumerate(vertex):
        attrs = [_accessor(doc, views[j], m * a.nbytes, a, bounds=j == 0) for j, a in enumerate(block)]
        if m < 2 * len(species):
            material = _material(doc, f"{species[m // 2]}_{('front', 'back')[m % 2]}", tex[m], cutoff=layout.cutoff)
        else:
            material = _material(doc, "background", tex[-1], cutoff=None)
        primitives.append(gl.Primitive(attributes=gl.Attributes(POSITION=attrs[0], NORMAL=attrs[1],
                                                                TEXCOORD_0=attrs[2]), indices=indices,
                                       material=material))
    for k, sp in enumerate(species):
        doc.meshes.append(gl.Mesh(name=sp, primitives=primitives[2 * k: 2 * k + 2]))
    if background:
        doc.meshes.append(gl.Mesh(name="plate", primitives=[primitives[-1]]))
    return centre


def _camera(doc: gl.GLTF2, layout: ExportLayout) -> None:
    """The scene camera: orthographic (``xmag`` and ``ymag`` the half width and half height of the frame) or
    perspective."""
    cam = layout.tracks.camera
    if layout.orthographic:
        half = float(cam["half_height"])
        doc.cameras.append(gl.Camera(type="orthographic", name="Camera", orthographic=gl.Orthographic(
            xmag=half * float(cam["aspect"]), ymag=half, znear=layout.clip[0], zfar=layout.clip[1])))
    else:
        doc.cameras.append(gl.Camera(type="perspective", name="Camera", perspective=gl.Perspective(
            yfov=float(np.radians(cam["fov"])), aspectRatio=float(cam["aspect"]), znear=layout.clip[0],
            zfar=layout.clip[1])))


def _scene_nodes(doc: gl.GLTF2, layout: ExportLayout, centre: np.ndarray | None) -> int:
    """The nodes above the leaves: World, Camera, Background (+ plate, centred at ``centre``) and Leaves. Returns
    the index of Leaves."""
    nodes = doc.nodes
    nodes.append(gl.Node(name="World", children=[]))
    nodes.append(gl.Node(name="Camera", camera=0, translation=[float(v) for v in layout.tracks.camera["position"]]))
    nodes[0].children.append(1)
    if layout.background:
        nodes.append(gl.Node(name="Background", translation=centre.tolist(), children=[3]))
        nodes.append(gl.Node(name="plate", mesh=len(doc.meshes) - 1))
        nodes[0].children.append(2)
    leaves_node = len(nodes)
    nodes.append(gl.Node(name="Leaves", children=[]))
    nodes[0].children.append(leaves_node)
    return leaves_node


def _leaf_animation(doc: gl.GLTF2, blob: _Blob, layout: ExportLayout, leaves_node: int) -> None:
    """One node per leaf under ``leaves_node``, and the one animation of their translation, rotation and scale at
    every output frame, all in one buffer view: the shared time input, then every leaf's T, R and S."""
    tracks, species = layout.tracks, layout.species
    nodes = doc.nodes
    position = tracks.position.astype(np.float32)
    rotation = _continuous(layout.rotation_xyzw).astype(np.float32)
    rotation /= np.linalg.norm(rotation, axis=-1, keepdims=True)
    scale = tracks.exported_scale().astype(np.float32)
    times = key_times(tracks.frames, tracks.fps)
    parts = [times, position, rotation, scale]
    offsets = np.cumsum([0] + [p.nbytes for p in parts[:-1]]).tolist()
    aview = blob.view(b"".join(p.tobytes() for p in parts))
    time_acc = _accessor(doc, aview, 0, times, bounds=True)
    anim = gl.Animation(name=layout.name, samplers=[], channels=[])
    for i, leaf in enumerate(tracks.ids):
        node = len(nodes)
        k = int(tracks.species[i])
        nodes.append(gl.Node(
            name=leaf, mesh=k, translation=_short(position[i, 0]), rotation=_short(rotation[i, 0]),
            scale=_short(scale[i, 0]), extras=_leaf_record(tracks, i, species[k], patterns=False)))
        nodes[leaves_node].children.append(node)
        for part, path in ((1, "translation"), (2, "rotation"), (3, "scale")):
            row = parts[part][i]
            anim.samplers.append(gl.AnimationSampler(input=time_acc, output=_accessor(
                doc, aview, offsets[part] + i * row.nbytes, row, bounds=False)))
            anim.channels.append(gl.AnimationChannel(sampler=len(anim.samplers) - 1,
                                                     target=gl.AnimationChannelTarget(node=node, path=path)))
    doc.animations.append(anim)


def _scene_record(layout: ExportLayout) -> dict:
    """The scene's ``extras.leafusd``: the export's name, mode, fps, frames and plate, and every leaf's record."""
    tracks, species, background = layout.tracks, layout.species, layout.background
    return {"name": layout.name, "mode": tracks.mode, "fps": float(tracks.fps), "frames": int(tracks.frames),
            "background": background[0] if background else None,
            "leaves": [{"id": leaf, **_leaf_record(tracks, i, species[int(tracks.species[i])])}
                       for i, leaf in enumerate(tracks.ids)]}


def write_gltf(path: str | os.PathLike, layout: ExportLayout) -> None:
    """Write an export as ``path`` (.glb, or .gltf with ``<stem>.bin`` beside it), atomically."""
    path = Path(path)
    fmt = path.suffix.lower()
    if fmt not in (".glb", ".gltf"):
        raise InputError(f"{path}: a glTF asset must end in .glb or .gltf")
    doc, data = build(layout, embed=fmt == ".glb")
    if fmt == ".glb":
        doc.set_binary_blob(data)
        with atomic_path(path) as tmp:
            tmp.write_bytes(b"".join(doc.save_to_bytes()))
    else:
        bin_path = path.with_suffix(".bin")
        doc.buffers[0].uri = bin_path.name
        atomic_write_bytes(bin_path, data)
        atomic_write_bytes(path, doc.gltf_to_json().encode("utf-8"))
