"""glTF 2.0 assets (.glb, .gltf) of a scene's tracks, written with pygltflib.

pygltflib holds the object model and writes the container (JSON, GLB chunks and their padding). The arrays, the
accessors' min/max and the 4-byte alignment of every buffer view are laid out here, since pygltflib leaves them
to its caller. (trimesh writes glTF geometry but has no animation API.)

Asset layout, the same scene as the USD stage
---------------------------------------------
glTF is Y-up in metres, as the scene is; output frame f is at time f / fps.

- ``World`` (the scene's one root) with children ``Camera`` (a perspective camera at the scene camera, looking
  along -Z), ``Background`` (translated; child ``plate``, the plate's card, when the scene has one) and ``Leaves``.
- ``Leaves/leaf_NNNN``: one node per leaf with ``extras.leafusd`` = ``layer``, ``depthCoefficient``,
  ``species``, ``appearFrame``, ``patterns``; children ``leaf_NNNN_front`` and ``leaf_NNNN_back``, single-sided
  card meshes (in sprite mode both face the camera; in tilt mode they are back to back and the card turns over).
- One animation: translation, rotation and scale of every leaf at every output frame, LINEAR, on one shared time
  accessor; the leaf's scale is zero while it is hidden, as in the USD stage. Each side node has a STEP scale
  channel of 0 or 1: it shows while the leaf is visible and that side is the one shown. A side that never
  changes has no channel.
- Materials: ``KHR_materials_unlit``, the sprite as ``baseColorTexture``, ``alphaMode`` MASK with
  ``alphaCutoff`` 0.5 (the USD materials' ``opacityThreshold``); the plate is OPAQUE.
- The scene's ``extras.leafusd`` holds ``name``, ``mode``, ``fps``, ``frames`` and ``background``.

A .glb embeds its textures; a .gltf has ``<name>.bin`` beside it and names the textures by relative URI
(``textures/…``, the files that the USD stages use too).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..scene import card_geometry
from . import image
from .jsonio import atomic_path, atomic_write_bytes

try:
    import pygltflib as gl
except ImportError:  # pragma: no cover - pygltflib is a dependency
    raise ImportError("glTF export needs pygltflib: pip install pygltflib") from None

FORMATS = ("glb", "gltf")
ALPHA_CUTOFF = 0.5
Z_NEAR, Z_FAR = 0.1, 1000.0

TYPES = {1: gl.SCALAR, 2: gl.VEC2, 3: gl.VEC3, 4: gl.VEC4}
UNLIT = "KHR_materials_unlit"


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


def _side_channels(tracks) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per leaf, the (F,) 0/1 show masks of its front and back sides."""
    visible = tracks.visible
    if tracks.mode == "sprite":
        return list(zip(visible & tracks.front, visible & ~tracks.front, strict=True))
    return [(v, v) for v in visible]


def _material(doc: gl.GLTF2, name: str, texture: int, *, cutout: bool) -> int:
    doc.materials.append(gl.Material(
        name=name,
        pbrMetallicRoughness=gl.PbrMetallicRoughness(baseColorTexture=gl.TextureInfo(index=texture),
                                                     metallicFactor=0.0, roughnessFactor=1.0),
        alphaMode=gl.MASK if cutout else gl.OPAQUE, alphaCutoff=ALPHA_CUTOFF if cutout else None,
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


def build(tracks, *, species: list[str], textures: list[tuple[str, str]], folder: str | os.PathLike,
          background: tuple[str, float] | None = None, name: str = "leaffall", embed: bool = True,
          ) -> tuple[gl.GLTF2, bytes]:
    """The glTF document and its binary buffer for ``tracks``.

    Parameters
    ----------
    species : names, one per species index of the tracks
    textures : (front, back) PNG paths relative to ``folder``, one pair per species
    background : (PNG path relative to ``folder``, width / height of the image), or None
    embed : put the textures in the buffer (.glb) rather than name them by URI (.gltf)
    """
    folder = Path(folder)
    n_leaves, frames = len(tracks.ids), tracks.frames
    if n_leaves == 0:
        raise InputError("the scene has no leaves to export")
    doc = gl.GLTF2(asset=gl.Asset(version="2.0", generator="leafusd"), extensionsUsed=[UNLIT], scene=0)
    blob = _Blob(doc)
    files = [f for pair in textures for f in pair] + ([background[0]] if background else [])
    tex = _textures(doc, blob, folder, files, embed=embed)

    # geometry: one card mesh per species and side, and the plate
    sprite_mode = tracks.mode == "sprite"
    cards = []
    for k in range(len(species)):
        length, width = tracks.card[k]
        cards += [card_geometry(length, width), card_geometry(length, width, facing_back=not sprite_mode)]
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
    for m, block in enumerate(vertex):
        attrs = [_accessor(doc, views[j], m * a.nbytes, a, bounds=j == 0) for j, a in enumerate(block)]
        if m < 2 * len(species):
            mesh_name = f"{species[m // 2]}_{('front', 'back')[m % 2]}"
            material = _material(doc, mesh_name, tex[m], cutout=True)
        else:
            mesh_name, material = "plate", _material(doc, "background", tex[-1], cutout=False)
        doc.meshes.append(gl.Mesh(name=mesh_name, primitives=[gl.Primitive(
            attributes=gl.Attributes(POSITION=attrs[0], NORMAL=attrs[1], TEXCOORD_0=attrs[2]),
            indices=indices, material=material)]))

    # nodes: World, Camera, Background (+ plate), Leaves, then each leaf and its two sides
    cam = tracks.camera
    doc.cameras.append(gl.Camera(type="perspective", name="Camera", perspective=gl.Perspective(
        yfov=float(np.radians(cam["fov"])), aspectRatio=float(cam["aspect"]), znear=Z_NEAR, zfar=Z_FAR)))
    nodes = doc.nodes
    nodes.append(gl.Node(name="World", children=[]))
    nodes.append(gl.Node(name="Camera", camera=0, translation=[float(v) for v in cam["position"]]))
    nodes[0].children.append(1)
    if background:
        nodes.append(gl.Node(name="Background", translation=centre.tolist(), children=[3]))
        nodes.append(gl.Node(name="plate", mesh=len(doc.meshes) - 1))
        nodes[0].children.append(2)
    leaves_node = len(nodes)
    nodes.append(gl.Node(name="Leaves", children=[]))
    nodes[0].children.append(leaves_node)

    position = tracks.position.astype(np.float32)
    rotation = _continuous(tracks.orientation[..., [1, 2, 3, 0]]).astype(np.float32)  # glTF: (x, y, z, w)
    rotation /= np.linalg.norm(rotation, axis=-1, keepdims=True)
    scale = tracks.exported_scale().astype(np.float32)
    times = key_times(frames, tracks.fps)
    # the side keys: one input per leaf (frame 0 and each frame where either side changes) and a 0/1 VEC3
    # output per side; a side that always shows has no channel. Outputs are shared: a value sequence (say
    # 1, 0, 1, 0, ... over 59 keys) is stored once, with one accessor, for every side that plays it
    side_keys = []  # per leaf: None, or (key times, [output key or None for front and back])
    outputs: dict[bytes, np.ndarray] = {}
    for front, back in _side_channels(tracks):
        change = np.flatnonzero(np.r_[True, (front[1:] != front[:-1]) | (back[1:] != back[:-1])])
        keys = []
        for shown in (front, back):
            if change.size == 1 and shown[0]:
                keys.append(None)
                continue
            values = np.repeat(shown[change].astype(np.float32)[:, None], 3, axis=1)
            keys.append(outputs.setdefault(values.tobytes(), values).tobytes())
        side_keys.append(None if keys == [None, None] else (times[change], keys))
    # all animation data in one view: the time input, every leaf's T, R, S, the shared side outputs, the key times
    parts = [times, position, rotation, scale, *outputs.values()] + [keys[0] for keys in side_keys if keys]
    offsets = np.cumsum([0] + [p.nbytes for p in parts[:-1]]).tolist()
    output_part = {key: 4 + j for j, key in enumerate(outputs)}
    output_accessor: dict[bytes, int] = {}
    aview = blob.view(b"".join(p.tobytes() for p in parts))
    time_acc = _accessor(doc, aview, 0, times, bounds=True)
    anim = gl.Animation(name=name, samplers=[], channels=[])

    def channel(node: int, path: str, inp: int, out: int, interpolation: str | None = None) -> None:
        anim.samplers.append(gl.AnimationSampler(input=inp, output=out, interpolation=interpolation))
        anim.channels.append(gl.AnimationChannel(sampler=len(anim.samplers) - 1,
                                                 target=gl.AnimationChannelTarget(node=node, path=path)))

    next_part = 4 + len(outputs)
    for i, leaf in enumerate(tracks.ids):
        node = len(nodes)
        k = int(tracks.species[i])
        nodes.append(gl.Node(
            name=leaf, children=[node + 1, node + 2], translation=_short(position[i, 0]),
            rotation=_short(rotation[i, 0]), scale=_short(scale[i, 0]),
            extras={"leafusd": {"layer": int(tracks.layer[i]), "depthCoefficient": _short(tracks.coefficient[i])[0],
                                "species": species[k], "appearFrame": int(tracks.appear[i]),
                                "patterns": list(tracks.patterns[i])}}))
        nodes[leaves_node].children.append(node)
        for part, path in ((1, "translation"), (2, "rotation"), (3, "scale")):
            row = parts[part][i]
            channel(node, path, time_acc, _accessor(doc, aview, offsets[part] + i * row.nbytes, row, bounds=False))
        keys = side_keys[i]
        for s, side in enumerate(("front", "back")):
            hidden_at_0 = keys is not None and keys[1][s] is not None and outputs[keys[1][s]][0, 0] == 0.0
            nodes.append(gl.Node(name=f"{leaf}_{side}", mesh=2 * k + s, scale=[0.0, 0.0, 0.0] if hidden_at_0 else None))
        if keys is None:
            continue
        inp = _accessor(doc, aview, offsets[next_part], keys[0], bounds=True)
        next_part += 1
        for s, key in enumerate(keys[1]):
            if key is None:
                continue
            if key not in output_accessor:
                output_accessor[key] = _accessor(doc, aview, offsets[output_part[key]], outputs[key], bounds=False)
            channel(node + 1 + s, "scale", inp, output_accessor[key], gl.ANIM_STEP)
    doc.animations.append(anim)
    doc.scenes.append(gl.Scene(name=name, nodes=[0], extras={"leafusd": {
        "name": name, "mode": tracks.mode, "fps": float(tracks.fps), "frames": int(frames),
        "background": background[0] if background else None}}))
    data = blob.bytes()
    doc.buffers.append(gl.Buffer(byteLength=len(data)))
    return doc, data


def write_gltf(path: str | os.PathLike, tracks, **kwargs) -> None:
    """Write ``tracks`` as ``path`` (.glb, or .gltf with ``<stem>.bin`` beside it), atomically.

    The keyword arguments are those of :func:`build` (``embed`` follows the suffix).
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise InputError(f"{path}: a glTF asset must end in .glb or .gltf")
    doc, data = build(tracks, embed=fmt == "glb", **kwargs)
    if fmt == "glb":
        doc.set_binary_blob(data)
        with atomic_path(path) as tmp:
            tmp.write_bytes(b"".join(doc.save_to_bytes()))
    else:
        bin_path = path.with_suffix(".bin")
        doc.buffers[0].uri = bin_path.name
        atomic_write_bytes(bin_path, data)
        atomic_write_bytes(path, doc.gltf_to_json().encode("utf-8"))


# ---------------------------------------------------------------------------------------------- reading back
_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


class _Reader:
    """The arrays of a glTF file: accessors as (count, n) float64, images as RGBA uint8."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.doc = gl.GLTF2.load(str(path))
        except Exception as e:  # pygltflib raises whatever its parser meets
            raise InputError(f"{path}: not a readable glTF file ({type(e).__name__}: {e})") from None
        if self.doc is None or not self.doc.asset or not str(self.doc.asset.version).startswith("2"):
            raise InputError(f"{path}: not a glTF 2.0 file")
        self._buffers: dict[int, bytes] = {}

    def buffer(self, index: int) -> bytes:
        if index not in self._buffers:
            buf = self.doc.buffers[index]
            if buf.uri is None:
                data = self.doc.binary_blob()
                if data is None:
                    raise InputError(f"{self.path}: buffer {index} has no data (a GLB without its BIN chunk)")
            elif buf.uri.startswith("data:"):
                data = self.doc.decode_data_uri(buf.uri)
            else:
                try:
                    data = (self.path.parent / buf.uri).read_bytes()
                except OSError as e:
                    raise InputError(f"{self.path.parent / buf.uri}: cannot read the buffer ({e.strerror})") from None
            if len(data) < buf.byteLength:
                raise InputError(f"{self.path}: buffer {index} holds {len(data)} bytes, not {buf.byteLength}")
            self._buffers[index] = bytes(data)
        return self._buffers[index]

    def view_bytes(self, index: int) -> bytes:
        v = self.doc.bufferViews[index]
        start = v.byteOffset or 0
        return self.buffer(v.buffer)[start: start + v.byteLength]

    def accessor(self, index: int) -> np.ndarray:
        acc = self.doc.accessors[index]
        n = _WIDTH[acc.type]
        dtype = np.dtype(_COMPONENTS[acc.componentType])
        if acc.bufferView is None:
            return np.zeros((acc.count, n))
        v = self.doc.bufferViews[acc.bufferView]
        data = self.buffer(v.buffer)
        start = (v.byteOffset or 0) + (acc.byteOffset or 0)
        stride = v.byteStride or n * dtype.itemsize
        if start + stride * (acc.count - 1) + n * dtype.itemsize > len(data):
            raise InputError(f"{self.path}: accessor {index} reaches past the end of its buffer")
        rows = np.ndarray((acc.count, n), dtype, buffer=data, offset=start, strides=(stride, dtype.itemsize))
        out = rows.astype(np.float64)
        if acc.normalized and dtype.kind in "iu":
            out = np.maximum(out / np.iinfo(dtype).max, -1.0)
        return out

    def image(self, index: int) -> np.ndarray:
        im = self.doc.images[index]
        if im.bufferView is not None:
            data, where = self.view_bytes(im.bufferView), f"{self.path} image {index}"
        elif im.uri and im.uri.startswith("data:"):
            data, where = self.doc.decode_data_uri(im.uri), f"{self.path} image {index}"
        elif im.uri:
            file = self.path.parent / im.uri
            try:
                data = file.read_bytes()
            except OSError as e:
                raise InputError(f"{file}: cannot read the texture ({e.strerror})") from None
            where = str(file)
        else:
            raise InputError(f"{self.path}: image {index} has neither data nor a URI")
        return image.decode_rgba(data, where)


def sample(times: np.ndarray, inputs: np.ndarray, outputs: np.ndarray, interpolation: str, *,
           rotation: bool = False) -> np.ndarray:
    """A glTF animation sampler at ``times`` (T,): inputs (K,), outputs (K, n) (CUBICSPLINE: (3K, n), in-tangent,
    value, out-tangent per key). LINEAR rotations slerp (shortest arc); values are held outside the keys. (T, n)"""
    interpolation = interpolation or "LINEAR"
    k = len(inputs)
    values = outputs.reshape(k, 3, -1)[:, 1] if interpolation == "CUBICSPLINE" else outputs
    if k == 1:
        return np.repeat(values[:1], len(times), axis=0)
    i = np.clip(np.searchsorted(inputs, times, side="right") - 1, 0, k - 2)
    dt = inputs[i + 1] - inputs[i]
    u = np.clip((times - inputs[i]) / np.where(dt > 0, dt, 1.0), 0.0, 1.0)[:, None]
    if interpolation == "STEP":
        j = np.clip(np.searchsorted(inputs, times, side="right") - 1, 0, k - 1)
        return values[j].copy()
    if interpolation == "CUBICSPLINE":
        tri = outputs.reshape(k, 3, -1)
        p0, m0 = tri[i, 1], tri[i, 2] * dt[:, None]
        p1, m1 = tri[i + 1, 1], tri[i + 1, 0] * dt[:, None]
        u2, u3 = u * u, u * u * u
        out = (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1
        return out / np.linalg.norm(out, axis=1, keepdims=True) if rotation else out
    if interpolation != "LINEAR":
        raise InputError(f"animation interpolation must be LINEAR, STEP or CUBICSPLINE, not {interpolation!r}")
    a, b = values[i], values[i + 1]
    if not rotation:
        return (1 - u) * a + u * b
    d = np.sum(a * b, axis=1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.abs(d)
    angle = np.arccos(np.clip(d, -1.0, 1.0))
    small = angle < 1e-9
    sin = np.where(small, 1.0, np.sin(angle))
    wa = np.where(small, 1 - u, np.sin((1 - u) * angle) / sin)
    wb = np.where(small, u, np.sin(u * angle) / sin)
    q = wa * a + wb * b
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def trs_matrices(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Column-vector matrices T·R·S from (F, 3), (F, 4) quaternions (x, y, z, w) and (F, 3): (F, 4, 4)."""
    x, y, z, w = (r / np.linalg.norm(r, axis=1, keepdims=True)).T
    m = np.zeros((len(t), 4, 4))
    m[:, 0, 0], m[:, 0, 1], m[:, 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    m[:, 1, 0], m[:, 1, 1], m[:, 1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    m[:, 2, 0], m[:, 2, 1], m[:, 2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    m[:, :3, :3] *= s[:, None, :]
    m[:, :3, 3] = t
    m[:, 3, 3] = 1.0
    return m


def read_render_scene(path: str | os.PathLike, *, fps: float | None = None):
    """A glTF file as a :class:`leafusd.compositor.RenderScene`: every mesh primitive as a textured card with
    its world matrix at each output frame (the first animation, sampled in numpy), and the first camera.

    ``fps`` defaults to the file's own (``scenes[0].extras.leafusd.fps``, which leafusd writes), else 30.

    Raises
    ------
    InputError
        The file cannot be read, or its JSON breaks the structure glTF requires (an index out of range, an
        unknown accessor type or component type, a malformed value); the message names the file.
    """
    try:
        return _read_render_scene(Path(path), fps=fps)
    except (IndexError, KeyError, TypeError, ValueError, AttributeError) as e:
        raise InputError(f"{path}: not a well-formed glTF file ({type(e).__name__}: {e})") from None


def _read_render_scene(path: Path, *, fps: float | None):
    from ..compositor import Camera, Card, RenderScene, default_camera

    r = _Reader(path)
    doc = r.doc
    scene_index = doc.scene or 0
    if not doc.scenes:
        raise InputError(f"{path}: the glTF file has no scene")
    scene = doc.scenes[scene_index]
    meta = (scene.extras or {}).get("leafusd", {}) if isinstance(scene.extras, dict) else {}
    fps = float(fps or meta.get("fps") or 30.0)
    anim = doc.animations[0] if doc.animations else None
    end = 0.0
    if anim:
        end = max(float(r.accessor(s.input)[:, 0].max()) for s in anim.samplers)
    frames = int(meta.get("frames") or (round(end * fps) + 1))
    times = np.arange(frames) / fps

    # local matrices: static from the node, animated paths sampled
    n = len(doc.nodes)
    trs = []
    for node in doc.nodes:
        if node.matrix and len(node.matrix) == 16:
            trs.append(np.array(node.matrix, dtype=np.float64).reshape(4, 4).T)  # column-major in the file
        else:
            trs.append([np.array(node.translation or [0, 0, 0], np.float64),
                        np.array(node.rotation or [0, 0, 0, 1], np.float64),
                        np.array(node.scale or [1, 1, 1], np.float64)])
    animated: dict[int, dict[str, np.ndarray]] = {}
    if anim:
        for ch in anim.channels:
            target = ch.target
            if target.node is None or target.path not in ("translation", "rotation", "scale"):
                continue  # weights and extensions are not drawn
            smp = anim.samplers[ch.sampler]
            values = sample(times, r.accessor(smp.input)[:, 0], r.accessor(smp.output), smp.interpolation,
                            rotation=target.path == "rotation")
            animated.setdefault(target.node, {})[target.path] = values
    local = np.empty((n, frames, 4, 4))
    for k in range(n):
        if isinstance(trs[k], np.ndarray):
            local[k] = trs[k]
            continue
        t, q, s = trs[k]
        paths = animated.get(k, {})
        local[k] = trs_matrices(paths.get("translation", np.tile(t, (frames, 1))),
                                paths.get("rotation", np.tile(q, (frames, 1))),
                                paths.get("scale", np.tile(s, (frames, 1))))
    world = np.full((n, frames, 4, 4), np.nan)
    stack = [(k, np.broadcast_to(np.eye(4), (frames, 4, 4))) for k in scene.nodes]
    seen: set[int] = set()
    while stack:
        k, parent = stack.pop()
        if k in seen:  # glTF node trees are trees: a node reached twice is a cycle or a shared child
            raise InputError(f"{path}: node {k} is reached twice in the node hierarchy (a cycle or a shared child)")
        seen.add(k)
        world[k] = parent @ local[k]
        stack.extend((c, world[k]) for c in doc.nodes[k].children or [])

    images: dict[int, np.ndarray] = {}
    cards = []
    for k, node in enumerate(doc.nodes):
        if node.mesh is None or np.isnan(world[k]).any():
            continue
        for p, prim in enumerate(doc.meshes[node.mesh].primitives):
            if (prim.mode if prim.mode is not None else 4) != 4 or prim.attributes.POSITION is None:
                continue
            points = r.accessor(prim.attributes.POSITION)
            uv = (r.accessor(prim.attributes.TEXCOORD_0) if prim.attributes.TEXCOORD_0 is not None
                  else np.zeros((len(points), 2)))
            faces = (r.accessor(prim.indices)[:, 0].astype(np.int64) if prim.indices is not None
                     else np.arange(len(points))).reshape(-1, 3)
            texture, cutoff = np.full((1, 1, 4), 255, np.uint8), None
            if prim.material is not None:
                mat = doc.materials[prim.material]
                pbr = mat.pbrMetallicRoughness
                factor = np.array(pbr.baseColorFactor if pbr and pbr.baseColorFactor else [1, 1, 1, 1])
                if pbr and pbr.baseColorTexture is not None:
                    source = doc.textures[pbr.baseColorTexture.index].source
                    if source not in images:
                        images[source] = r.image(source)
                    texture = images[source]
                if not np.allclose(factor, 1.0):
                    texture = np.clip(texture * factor, 0, 255).astype(np.uint8)
                if mat.alphaMode in ("MASK", "BLEND"):  # BLEND is drawn as a cut-out at 0.5
                    cutoff = float(mat.alphaCutoff if mat.alphaCutoff is not None and mat.alphaMode == "MASK"
                                   else 0.5)
            name = node.name or f"node_{k}"
            cards.append(Card(name=name if len(doc.meshes[node.mesh].primitives) == 1 else f"{name}/{p}",
                              points=points, uv=uv, faces=faces, texture=texture, cutoff=cutoff, world=world[k],
                              visible=np.ones(frames, bool)))
    if not cards:
        raise InputError(f"{path}: the glTF file has no mesh to draw")
    camera = None
    for k, node in enumerate(doc.nodes):
        if node.camera is not None and not np.isnan(world[k]).any():
            cam = doc.cameras[node.camera]
            if cam.type == "perspective" and cam.perspective is not None:
                m = world[k][0].copy()
                m[:3, :3] /= np.linalg.norm(m[:3, :3], axis=0)  # a camera's scale does not zoom
                camera = Camera(world=m, fov=float(np.degrees(cam.perspective.yfov)),
                                aspect=float(cam.perspective.aspectRatio or 16 / 9),
                                near=float(cam.perspective.znear or 0.01))
                break
    if camera is None:
        camera = default_camera(cards)
    return RenderScene(name=str(meta.get("name") or path.stem), fps=fps, frames=frames, cards=cards,
                       camera=camera, source=str(path))
