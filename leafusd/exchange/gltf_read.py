"""Reading glTF 2.0 files (.glb, .gltf) back into the renderer-neutral :class:`~leafusd.renderscene.RenderScene`:
the node hierarchy, the first animation sampled in numpy (LINEAR, STEP and CUBICSPLINE), the textures and the
first camera. pygltflib parses the container.
"""

from __future__ import annotations

import json
import logging
import os
import struct
import warnings
from pathlib import Path

import numpy as np
import orjson

try:
    import pygltflib as gl
except ImportError:  # pragma: no cover - pygltflib is a dependency
    raise ImportError("reading glTF needs pygltflib: pip install pygltflib") from None

from ..errors import InputError
from ..files import image, jsonio
from ..files.confine import outside, read_inside
from ..renderscene import (
    BLEND_CUTOFF,
    DEFAULT_ASPECT,
    MAX_CARDS,
    MAX_FPS,
    MAX_FRAMES,
    Camera,
    Card,
    RenderScene,
    SceneBuilder,
    camera_at,
    flat_texture,
)
from .gltf_check import check_structure

log = logging.getLogger("leafusd.gltf")

#: The largest image file a glTF may name (a texture of 8192 x 8192 RGBA, uncompressed, is 256 MiB).
MAX_IMAGE_BYTES = 256 * 2**20
#: The frame rate of a file that does not say its own (leafusd writes ``scenes[0].extras.leafusd.fps``).
DEFAULT_FPS = 30.0

_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def _refuse_too_many_nodes(path: Path) -> None:
    """Refuse a glTF file whose JSON (a .gltf, or a GLB's JSON chunk) holds more than ``MAX_CARDS`` nodes, before
    pygltflib parses it (1-2 ms a node); the JSON's own reading is bounded as a leafusd JSON file's is. A file that
    is not JSON is left to pygltflib, whose error names the problem."""
    if not path.is_file():  # a FIFO or a device is refused by name before, and a missing file after
        return
    try:
        with open(path, "rb") as f:
            head = f.read(20)
            size = os.fstat(f.fileno()).st_size
            if head[:4] == b"glTF" and len(head) == 20 and head[16:20] == b"JSON":
                size = min(struct.unpack_from("<I", head, 12)[0], size)
            else:
                f.seek(0)
            jsonio.refuse_over_reading(path, size)
            doc = orjson.loads(f.read(size))
    except (OSError, orjson.JSONDecodeError):
        return
    nodes = doc.get("nodes") if isinstance(doc, dict) else None
    if isinstance(nodes, list) and len(nodes) > MAX_CARDS:
        raise InputError(f"{path}: the glTF file holds {len(nodes):,} nodes; leafusd reads at most {MAX_CARDS:,} "
                         "(pygltflib parses each in about a millisecond)")


class _Reader:
    """The arrays of a glTF file: accessors as (count, n) float64, images as RGBA uint8."""

    def __init__(self, path: Path, *, allow_outside: bool = False):
        self.path, self.allow_outside = path, allow_outside
        _refuse_too_many_nodes(path)
        try:
            with warnings.catch_warnings(record=True) as said:  # pygltflib's asides on a damaged file
                warnings.simplefilter("always")
                self.doc = gl.GLTF2.load(str(path))
        except json.JSONDecodeError as e:
            raise InputError(f"{path}: not a readable glTF file (its JSON is not valid: {e.msg} at line {e.lineno}, "
                             f"column {e.colno})") from None
        except Exception as e:  # pygltflib raises whatever its parser meets: its text is for --debug's log
            log.debug("%s: pygltflib: %s: %s", path, type(e).__name__, e)
            raise InputError(f"{path}: not a readable glTF file (a value of the wrong type where glTF wants an "
                             "object, a list or a number, or a GLB whose chunks are cut short)") from None
        finally:
            for w in said:  # leafusd's own message says what matters; --debug shows these too
                log.debug("%s: %s", path, w.message)
        if self.doc is None or not self.doc.asset or not str(self.doc.asset.version).startswith("2"):
            raise InputError(f"{path}: not a glTF 2.0 file")
        self._buffers: dict[int, bytes] = {}

    def buffer(self, index: int) -> bytes:
        if index not in self._buffers:
            buf = self.doc.buffers[index]
            if buf.uri is None:
                data = self.doc.binary_blob()
                if data is None:
                    raise InputError(f"{self.path}: buffer {index} has no data (" + (
                        "a GLB without its BIN chunk)" if self.path.suffix.lower() == ".glb" else "and no uri)"))
            elif buf.uri.startswith("data:"):
                data = self.doc.decode_data_uri(buf.uri)
            else:  # a file beside the asset, never outside its folder, and no larger than it says (+ padding)
                data = read_inside(self.path.parent, buf.uri, named_by=self.path, what=f"buffer {index}",
                                   limit=int(buf.byteLength) + 3, allow_outside=self.allow_outside)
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
        if not isinstance(acc.count, int) or acc.count < 1:  # glTF's minimum: an empty accessor is not allowed
            raise InputError(f"{self.path}: accessor {index} holds {acc.count!r} elements; glTF accessors hold at "
                             "least 1")
        if acc.bufferView is None:  # zeros, which the file does not hold: no more of them than it has bytes
            if acc.count > self.path.stat().st_size:
                raise InputError(f"{self.path}: accessor {index} claims {acc.count} elements of zeros (it has no "
                                 f"bufferView), more than the file's {self.path.stat().st_size} bytes")
            return np.zeros((acc.count, n))
        v = self.doc.bufferViews[acc.bufferView]
        data = self.buffer(v.buffer)
        start = (v.byteOffset or 0) + (acc.byteOffset or 0)
        stride = v.byteStride or n * dtype.itemsize
        if start + stride * (acc.count - 1) + n * dtype.itemsize > len(data):
            raise InputError(f"{self.path}: accessor {index} reaches past the end of its buffer")
        rows = np.ndarray((acc.count, n), dtype, buffer=data, offset=start, strides=(stride, dtype.itemsize))
        with np.errstate(invalid="ignore", over="ignore"):  # damaged bytes: refused just below, not warned of
            out = rows.astype(np.float64)
        if not np.isfinite(out).all():  # glTF's floats are finite (the validator's ACCESSOR_INVALID_FLOAT)
            raise InputError(f"{self.path}: accessor {index} holds values that are not finite numbers")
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
            data = read_inside(self.path.parent, im.uri, named_by=self.path, what=f"image {index}",
                               limit=MAX_IMAGE_BYTES, allow_outside=self.allow_outside)
            where = f"{self.path} image {index} ({im.uri})"
        else:
            raise InputError(f"{self.path}: image {index} has neither data nor a URI")
        return image.decode_rgba(data, where)


def outside_references(path: str | os.PathLike) -> list[str]:
    """Every buffer and image URI of a glTF file that does not name a file inside its folder (``data:`` URIs and a
    GLB's own chunk name no file), each as ``"<what> <uri> (<why>)"``; nothing it names is opened."""
    path = Path(path)
    doc = _Reader(path).doc
    found = []
    for what, items in (("buffer", doc.buffers), ("image", doc.images)):
        for k, item in enumerate(items or []):
            uri = getattr(item, "uri", None)
            if uri and not uri.startswith("data:") and (why := outside(path.parent, uri)) is not None:
                found.append(f"{what} {k} {uri} ({why})")
    return found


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


def read_render_scene(path: str | os.PathLike, *, allow_outside: bool = False) -> RenderScene:
    """A glTF file as a :class:`~leafusd.renderscene.RenderScene`: every mesh primitive as a textured card with
    its world matrix at each output frame (the first animation, sampled in numpy), and the first camera, at the
    file's frame rate (``scenes[0].extras.leafusd.fps``, which leafusd writes), else ``DEFAULT_FPS``, over the frames
    its animation's keys reach (``extras.leafusd.frames`` may say fewer, not more). A buffer or
    image URI must name a regular file inside the file's folder (:mod:`leafusd.files.confine`), unless
    ``allow_outside``.

    Raises
    ------
    InputError
        The file cannot be read, or its JSON breaks the structure glTF requires (an index out of range, an
        unknown accessor type or component type, a malformed value); the message names the file.
    """
    try:
        return _read_render_scene(Path(path), allow_outside=allow_outside)
    except (IndexError, KeyError, TypeError, ValueError, AttributeError, ArithmeticError) as e:
        raise InputError(f"{path}: not a well-formed glTF file ({type(e).__name__}: {e})") from None


def _read_render_scene(path: Path, *, allow_outside: bool) -> RenderScene:
    r = _Reader(path, allow_outside=allow_outside)
    doc = r.doc
    check_structure(doc, path, types=_WIDTH, components=_COMPONENTS)  # before any index is followed
    scene_index = doc.scene or 0
    if not doc.scenes:
        raise InputError(f"{path}: the glTF file has no scene")
    scene = doc.scenes[scene_index]
    meta = (scene.extras or {}).get("leafusd", {}) if isinstance(scene.extras, dict) else {}
    fps = _frame_rate(path, meta)
    anim = doc.animations[0] if doc.animations else None
    builder = SceneBuilder(path, kind="glTF file")
    frames = _frame_count(r, anim, meta, fps=fps, builder=builder)
    # every node's local and world matrix
    builder.refuse_oversized_matrices(frames, cards=len(doc.nodes), per_card=2 * 16 * 8)
    local = _local_matrices(r, anim, np.arange(frames) / fps)
    world = _world_matrices(path, doc, scene.nodes, local)
    builder.cards += _cards(r, builder, world)
    builder.camera = _first_camera(doc, world)
    return builder.finish(name=str(meta.get("name") or path.stem), fps=fps, frames=frames)


def _frame_rate(path: Path, meta: dict) -> float:
    """The file's frame rate (``extras.leafusd.fps``), else ``DEFAULT_FPS``."""
    fps = float(meta.get("fps") or DEFAULT_FPS)
    if not (np.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise InputError(f"{path}: scenes[0].extras.leafusd.fps is {fps}; it must be a frame rate from 0 to {MAX_FPS}")
    return fps


def _frame_count(r: _Reader, anim: gl.Animation | None, meta: dict, *, fps: float, builder: SceneBuilder) -> int:
    """The frames to read: those the animation's keys reach, or fewer where ``extras.leafusd.frames`` says so
    (never more: frames past the last key would repeat it, memory spent on what the file does not hold)."""
    path = r.path
    end = 0.0
    if anim:
        end = max(float(r.accessor(s.input)[:, 0].max()) for s in anim.samplers)
    if not np.isfinite(end):
        raise InputError(f"{path}: an animation's key times are not finite")
    # the frames the keys reach (one past MAX_FRAMES stands for any more, refused below)
    span = MAX_FRAMES + 1 if end * fps > MAX_FRAMES else max(1, round(end * fps) + 1)
    claimed = meta.get("frames") or span
    if isinstance(claimed, bool) or not isinstance(claimed, int | float) or (isinstance(claimed, float)
                                                                             and not claimed.is_integer()):
        raise InputError(f"{path}: scenes[0].extras.leafusd.frames is {claimed!r}; it must be a whole number of "
                         "frames")
    frames = builder.check_frames(int(claimed))
    if frames > span:
        raise InputError(f"{path}: scenes[0].extras.leafusd.frames claims {frames} frames, but its animation's keys "
                         f"end at frame {span - 1} ({end:g} s at {fps:g} fps)")
    return frames


def _local_matrices(r: _Reader, anim: gl.Animation | None, times: np.ndarray) -> np.ndarray:
    """Every node's local matrix at ``times`` (F,): static from the node, its animated paths sampled.
    (N, F, 4, 4)"""
    doc, frames = r.doc, len(times)
    trs = []
    for node in doc.nodes:
        if node.matrix and len(node.matrix) == 16:
            trs.append(np.array(node.matrix, dtype=np.float64).reshape(4, 4).T)  # column-major in the file
        else:
            trs.append([np.array(node.translation or [0, 0, 0], np.float64),
                        np.array(node.rotation or [0, 0, 0, 1], np.float64),
                        np.array(node.scale or [1, 1, 1], np.float64)])
    animated = _animated_paths(r, anim, times)
    local = np.empty((len(doc.nodes), frames, 4, 4))
    for k in range(len(doc.nodes)):
        if isinstance(trs[k], np.ndarray):
            local[k] = trs[k]
            continue
        t, q, s = trs[k]
        paths = animated.get(k, {})
        local[k] = trs_matrices(paths.get("translation", np.tile(t, (frames, 1))),
                                paths.get("rotation", np.tile(q, (frames, 1))),
                                paths.get("scale", np.tile(s, (frames, 1))))
    return local


def _animated_paths(r: _Reader, anim: gl.Animation | None, times: np.ndarray) -> dict[int, dict[str, np.ndarray]]:
    """The animation's translation, rotation and scale channels sampled at ``times``, by node and path."""
    animated: dict[int, dict[str, np.ndarray]] = {}
    for ch in anim.channels if anim else []:
        target = ch.target
        if target.node is None or target.path not in ("translation", "rotation", "scale"):
            continue  # weights and extensions are not drawn
        smp = anim.samplers[ch.sampler]
        if smp.interpolation not in (None, "LINEAR", "STEP", "CUBICSPLINE"):
            raise InputError(f"{r.path}: animation sampler {ch.sampler}: interpolation must be LINEAR, STEP or "
                             f"CUBICSPLINE, not {smp.interpolation!r}")
        values = sample(times, r.accessor(smp.input)[:, 0], r.accessor(smp.output), smp.interpolation,
                        rotation=target.path == "rotation")
        animated.setdefault(target.node, {})[target.path] = values
    return animated


#: The largest entry of a node's world matrix the reader takes (metres, or a scale): a scene spans metres, a
#: plate kilometres; far past that, projecting it overflows float64.
MAX_COORDINATE = 1e9


def _world_matrices(path: Path, doc: gl.GLTF2, roots: list[int], local: np.ndarray) -> np.ndarray:
    """Every node's world matrix, down the hierarchy from the scene's ``roots``; NaN for a node the scene does
    not reach. (N, F, 4, 4)"""
    frames = local.shape[1]
    world = np.full(local.shape, np.nan)
    stack = [(k, np.broadcast_to(np.eye(4), (frames, 4, 4))) for k in roots]
    seen: set[int] = set()
    while stack:
        k, parent = stack.pop()
        if k in seen:  # glTF node trees are trees: a node reached twice is a cycle or a shared child
            raise InputError(f"{path}: node {k} is reached twice in the node hierarchy (a cycle or a shared child)")
        seen.add(k)
        with np.errstate(over="ignore", invalid="ignore"):  # refused just below
            world[k] = parent @ local[k]
        if not (np.abs(world[k]) <= MAX_COORDINATE).all():
            raise InputError(f"{path}: node {k}: its world transform holds values past +-{MAX_COORDINATE:g} (or not "
                             "finite); a renderer's arithmetic on it overflows")
        stack.extend((c, world[k]) for c in doc.nodes[k].children or [])
    return world


def _cards(r: _Reader, builder: SceneBuilder, world: np.ndarray) -> list[Card]:
    """A card for every triangle primitive of every mesh node the scene reaches."""
    doc, frames = r.doc, world.shape[1]
    cards = []
    for k, node in enumerate(doc.nodes):
        if node.mesh is None or np.isnan(world[k]).any():
            continue
        for p, prim in enumerate(doc.meshes[node.mesh].primitives):
            if (prim.mode if prim.mode is not None else 4) != 4 or prim.attributes.POSITION is None:
                continue
            # counted from the accessor's count before a vertex is read (the accessor itself is checked then)
            corners = _declared_count(doc, prim.indices if prim.indices is not None else prim.attributes.POSITION)
            if corners > 6:  # more than a quad's two triangles, which the compositor warps whole
                builder.add_triangles(corners // 3, where=f"{r.path}: mesh {node.mesh} primitive {p}")
            points = r.accessor(prim.attributes.POSITION)
            uv = (r.accessor(prim.attributes.TEXCOORD_0) if prim.attributes.TEXCOORD_0 is not None
                  else np.zeros((len(points), 2)))
            faces = _triangles(r, prim, len(points), len(uv), f"mesh {node.mesh} primitive {p}")
            texture, cutoff = _material(r, builder, prim.material)
            name = node.name or f"node_{k}"
            cards.append(Card(
                name=name if len(doc.meshes[node.mesh].primitives) == 1 else f"{name}/{p}", points=points, uv=uv,
                faces=faces, texture=texture, cutoff=cutoff, world=world[k], visible=np.ones(frames, bool)))
    return cards


def _declared_count(doc: gl.GLTF2, index: int) -> int:
    """The element count accessor ``index`` claims (0 when there is no such accessor or it claims no number)."""
    accessors = doc.accessors or []
    count = accessors[index].count if isinstance(index, int) and 0 <= index < len(accessors) else 0
    return count if isinstance(count, int) and count > 0 else 0


def _triangles(r: _Reader, prim, points: int, uvs: int, what: str) -> np.ndarray:
    """The (n, 3) int64 vertex indices of a triangle primitive, refused (naming it) unless each indexes one of its
    ``points`` vertices, they come in threes, and the texture coordinates are one a vertex."""
    if uvs != points:
        raise InputError(f"{r.path}: {what}: {uvs} texture coordinates for {points} vertices")
    if prim.indices is None:
        flat = np.arange(points)
    else:
        flat = r.accessor(prim.indices)[:, 0].astype(np.int64)
        if flat.min() < 0 or flat.max() >= points:
            bad = int(flat[(flat < 0) | (flat >= points)][0])
            raise InputError(f"{r.path}: {what}: index {bad} points past its {points} vertices (accessor "
                             f"{prim.indices})")
    if len(flat) % 3:
        raise InputError(f"{r.path}: {what}: {len(flat)} vertex indices, not a whole number of triangles")
    return flat.reshape(-1, 3)


def _material(r: _Reader, builder: SceneBuilder, index: int | None) -> tuple[np.ndarray, float | None]:
    """A primitive's texture (RGBA uint8, its base colour texture times its base colour factor, each image decoded
    once) and alpha cut-off (None: opaque; BLEND is drawn as a cut-out at ``BLEND_CUTOFF``)."""
    texture, cutoff = flat_texture(), None
    if index is None:
        return texture, cutoff
    mat = r.doc.materials[index]
    pbr = mat.pbrMetallicRoughness
    factor = np.array(pbr.baseColorFactor if pbr and pbr.baseColorFactor else [1, 1, 1, 1])
    if pbr and pbr.baseColorTexture is not None:
        source = r.doc.textures[pbr.baseColorTexture.index].source
        texture = builder.texture(source, lambda: r.image(source))
    if not np.allclose(factor, 1.0):
        texture = np.clip(texture * factor, 0, 255).astype(np.uint8)
    if mat.alphaMode in ("MASK", "BLEND"):
        cutoff = float(mat.alphaCutoff if mat.alphaCutoff is not None and mat.alphaMode == "MASK" else BLEND_CUTOFF)
    return texture, cutoff


def _first_camera(doc: gl.GLTF2, world: np.ndarray) -> Camera | None:
    """The camera of the first node the scene reaches that has a perspective or orthographic camera, at that node's
    first-frame matrix; None without one."""
    for k, node in enumerate(doc.nodes):
        if node.camera is not None and not np.isnan(world[k]).any():
            cam = doc.cameras[node.camera]
            if cam.type == "perspective" and cam.perspective is not None:
                return camera_at(world[k][0], fov=np.degrees(cam.perspective.yfov),
                                 aspect=cam.perspective.aspectRatio or DEFAULT_ASPECT,
                                 near=cam.perspective.znear or 0.01)
            if cam.type == "orthographic" and cam.orthographic is not None and cam.orthographic.ymag:
                o = cam.orthographic
                return camera_at(world[k][0], fov=0.0, aspect=abs(o.xmag / o.ymag), near=o.znear or 0.0,
                                 projection="orthographic", half_height=abs(o.ymag))
    return None
